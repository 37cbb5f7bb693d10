r"""The frictional closing (docs/friction.md): the complete model's damped quasi-static descent
with the friction cones' rays in each step's LCP.

Each step of the disc-free phases is the proximal step of :mod:`gripdesign.models.complete.proximal`
in the same metric, $D/h + [H_L]_+$ over $(\theta, x, y)$ and $d R^2 / h$ over the disc's angle
$\phi$ (so that a point of the disc's rim moves as fast under a tangential force as its centre under
the same normal force), with the constraint rows of :func:`~gripdesign.models.friction.contacts.ray_rows`:

    min  grad V . dq + dq^T M dq / 2   s.t.  g_j + (J_n,j +- mu_j J_t,j) dq >= 0,  stops g + J dq >= 0

solved in its dual, an LCP in the rays' multipliers $a_\pm \ge 0$ (the complete model's
:func:`~gripdesign.models.complete.lcp.lcp_solver`). At $\mu = 0$ the minus rays are left out and
the LCP is the complete model's. The phase with the disc held (``closing="conform"``) is the complete
model's, frictionless (:func:`~gripdesign.models.complete.proximal.hold_direction`): the fingers
conform to the held disc, and friction acts once it is let go. The step's length, the rest test,
the nudge and the refinement are :func:`~gripdesign.models.complete.closing.closing_step`'s.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from gripdesign.codes import ClosingStatus
from gripdesign.design import Design
from gripdesign.models.complete.closing import (
    REFINE_LEVELS, RUNNING, ClosingState, after_rest_check, closing_init, closing_start, closing_step,
)
from gripdesign.models.complete.constraints import closing_derivatives
from gripdesign.models.complete.lcp import lcp_solver
from gripdesign.models.complete.options import CompleteOptions
from gripdesign.models.complete.proximal import hold_direction, holds_apart, metric_solve
from gripdesign.models.friction.contacts import FRICTION_CONTACTS, contact_friction, ray_rows, tangential_jacobian


class FrictionClosingState(NamedTuple):
    """The frictional closing's loop state: the complete model's :class:`ClosingState` (its ``lam``
    holds the normal forces and stop torques), the minus rays' multipliers ``minus`` (5,) (the plus
    rays' are lam[:5] - minus) and the disc's angle ``phi`` (rad)."""

    closing: ClosingState
    minus: jnp.ndarray
    phi: jnp.ndarray


def friction_direction(q, lam, minus, h, phase, design: Design, radius, options: CompleteOptions, live=True):
    """(dq (6,), lam_new (7,), g, present, minus_new (5,), dphi) of the frictional proximal step at q
    (module docstring), before its scale; phase 0 holds the disc (only with finger contact)."""
    dtype = q.dtype
    mu = contact_friction(design).astype(dtype)
    d = options.object_damping
    hold = phase == 0
    g, present, jac, h_g = closing_derivatives(q, lam, design, radius, options)
    jt, _ = tangential_jacobian(q, design, radius)
    rows, rows_phi = ray_rows(jac, jt, mu, radius)
    ok = jnp.concatenate([present, present[:FRICTION_CONTACTS] & (mu > 0)])
    rows, rows_phi = rows * ok[:, None], rows_phi * ok
    g_rows = jnp.where(ok, jnp.concatenate([g, g[:FRICTION_CONTACTS]]), 1.0)
    plus = jnp.where(present[:FRICTION_CONTACTS], lam[:FRICTION_CONTACTS] - minus, 0.0)
    a0 = jnp.where(ok, jnp.concatenate([jnp.maximum(plus, 0.0), lam[FRICTION_CONTACTS:], minus]), 0.0)
    m_g, m_j = metric_solve(q, h, hold, h_g, rows, design, options)
    phi_gain = jnp.where(hold, 0.0, h / (d * radius**2))  # the angle's metric d R^2 / h
    a_mat = rows @ m_j + phi_gain * jnp.outer(rows_phi, rows_phi)
    a = lcp_solver(options.pgs_iters)(a_mat, g_rows - rows @ m_g, a0, ok & live)
    dq = -m_g + m_j @ a
    dphi = phi_gain * (rows_phi @ a)
    n = FRICTION_CONTACTS
    lam_new = jnp.concatenate([a[:n] + a[n + 2:], a[n:n + 2]])
    return jnp.where(hold, dq.at[4:].set(0.0), dq), lam_new, g, present, a[n + 2:], dphi


def friction_step(state: FrictionClosingState, design: Design, radius, options: CompleteOptions, held_phase: bool) -> FrictionClosingState:
    """One step of the frictional closing: :func:`closing_step` in the frictional direction (in the
    held phase, ``held_phase``, the complete model's :func:`hold_direction`), the disc's angle
    advanced by the same fraction of the step."""
    st = state.closing
    q = st.q.at[4].add(jnp.where((st.phase == 2) & (st.k_phase == 0), options.nudge, 0.0))  # as closing_step nudges
    if held_phase:
        dq, lam_new, g, present = hold_direction(q, st.lam, st.h, st.phase, design, radius, options, live=st.status == RUNNING)
        minus_new, dphi = jnp.zeros_like(state.minus), jnp.zeros_like(state.phi)
    else:
        dq, lam_new, g, present, minus_new, dphi = friction_direction(q, st.lam, state.minus, st.h, st.phase, design, radius, options, live=st.status == RUNNING)
    new = closing_step(st, design, radius, options, lambda *args, **kwargs: (dq, lam_new, g, present))
    taken = jnp.where(jnp.any(dq != 0), ((new.q - q) @ dq) / jnp.maximum(dq @ dq, 1e-300), 0.0)
    finite = jnp.all(jnp.isfinite(minus_new)) & jnp.isfinite(dphi)
    restarted = new.level != st.level  # a closing rerun from its start after a timeout
    minus = jnp.where(restarted, 0.0, jnp.where(finite, minus_new, state.minus))
    phi = jnp.where(restarted, 0.0, state.phi + jnp.where(finite, taken * dphi, 0.0))
    return FrictionClosingState(new, minus, phi)


def friction_stages(options: CompleteOptions):
    """[(held_phase, outside)]: as :func:`~gripdesign.models.complete.closing.closing_stages`."""
    if not holds_apart(options):
        return [(False, lambda st: st.closing.phase < 0)]
    return [(True, lambda st: st.closing.phase != 0), (False, lambda st: st.closing.phase == 0)]


def friction_closing(design: Design, radius, start, options: CompleteOptions = CompleteOptions()):
    """The frictional closing from the open pose with the disc at ``start``:
    (q (6,), lam (7,), minus (5,), phi, steps, status), unpolished; the rounds as the complete
    model's closing (a rest check after each, two per refinement level)."""
    q0, ok = closing_start(design, radius, start, options)

    def stage(_, state):
        for held, outside in friction_stages(options):
            step = lambda st, held=held: friction_step(st, design, radius, options, held)  # noqa: E731
            state = jax.lax.while_loop(lambda st, outside=outside: (st.closing.status == RUNNING) & ~outside(st), step, state)
        return state._replace(closing=state.closing._replace(status=after_rest_check(state.closing, design, radius, options)))

    init = FrictionClosingState(closing_init(q0, options), jnp.zeros(FRICTION_CONTACTS, q0.dtype), jnp.zeros((), q0.dtype))
    state = jax.lax.fori_loop(0, 2 * (REFINE_LEVELS + 1), stage, init)
    c = state.closing
    return c.q, c.lam, state.minus, state.phi, c.k, jnp.where(ok, c.status, ClosingStatus.INVALID_START).astype(jnp.int32)

