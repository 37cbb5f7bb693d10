r"""The KKT Newton polish of a rest state or a study candidate (docs/model.md section 9).


$$\nabla V(q) = \sum_j \lambda_j \nabla g_j(q),\quad \lambda \ge 0,\quad g \ge 0,\quad \lambda_j g_j = 0.$$

Its $(x, y)$ rows are the force balance of the disc, its angle rows the torque balance of the
fingers: the multipliers are the contact forces. They are solved by an active-set Newton method
on the square system $(\nabla V - J_A^T\lambda_A = 0,\ g_A = 0,\ \lambda_{\bar A} = 0)$ in
$(q, \lambda)$, dropping a constraint with a negative multiplier and adding a violated one
between rounds, and differentiated implicitly (one linear solve in a ``custom_jvp``).

**Stable** means a strict local minimum, checked by the second-order sufficient conditions:

:func:`active_set_solve` runs the rounds in one loop; :class:`SolveState` and :func:`solve_tick`
advance a solve one Newton step at a time, for the batched pools (:mod:`.batched`). The implicit
derivatives of the solved point are taken in :func:`gripdesign.models.complete.evaluate.evaluate`,
through :func:`kkt_system`.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from gripdesign.design import Design
from gripdesign.models.complete.constraints import closing_derivatives, constraint_derivatives, constraints, potential_q
from gripdesign.models.complete.options import CompleteOptions
from gripdesign.models.study.equilibria import tolerances
from gripdesign.numerics import value_and_jacfwd


def kkt_residual(q, multipliers, design: Design, radius, options: CompleteOptions = CompleteOptions()):
    r"""$\nabla V(q) - \sum_j \lambda_j \nabla g_j(q)$ (6,): zero at an equilibrium (F = -grad V in 6-D)."""
    gfun = lambda z: constraints(z, design, radius, options)[0]  # noqa: E731
    jac = jax.jacfwd(gfun)(q)
    return jax.grad(potential_q)(q, design) - jac.T @ multipliers


def _kkt_value(z, active, g, jac, design):
    """The KKT system's value from the constraints g and their Jacobian at q = z[:6]: the
    stationarity rows, then g on the active constraints and lambda on the inactive ones."""
    q, lam = z[:6], z[6:]
    stat = jax.grad(potential_q)(q, design) - jac.T @ jnp.where(active, lam, 0.0)
    return jnp.concatenate([stat, jnp.where(active, g, lam)])


def kkt_system(z, active, design, radius, options):
    gfun = lambda w: constraints(w, design, radius, options)[0]  # noqa: E731
    g, jac = value_and_jacfwd(gfun, z[:6])
    return _kkt_value(z, active, g, jac, design)


def kkt_trial(z, active, design, radius, options):
    """:func:`kkt_system`'s value where the Newton step's line search tries a point: without finger
    contact from the links' closed-form Jacobian (:func:`constraint_derivatives`, whose Hessians
    the program drops unused), else the same forward mode."""
    if options.finger_contact:
        return kkt_system(z, active, design, radius, options)
    d = constraint_derivatives(z[:6], design, radius, options)
    return _kkt_value(z, active, d.g, d.jac, design)


def kkt_and_jacobian(z, active, design, radius, options):
    r""":func:`kkt_system` at z = (q, lam) and its Jacobian, assembled from the constraints' derivatives:

    $$\begin{pmatrix} \nabla^2 V - \sum_{j \in A} \lambda_j \nabla^2 g_j & -J_A^T \\ J_A & 0 \\ 0 & I_{\bar A} \end{pmatrix}$$

    (rows: stationarity, active constraints, inactive multipliers). The same matrix as forward
    mode over the whole system, which nests a ``jacfwd`` of the constraints in 6 + m tangents.
    """
    q, lam = z[:6], z[6:]
    lam_a = jnp.where(active, lam, 0.0)
    g, _, jac, h_g = closing_derivatives(q, lam_a, design, radius, options, mask_present=False)
    value = _kkt_value(z, active, g, jac, design)
    top = jnp.concatenate([jax.hessian(potential_q)(q, design) - h_g, -jac.T * active[None, :]], axis=1)
    bottom = jnp.concatenate([jac * active[:, None], jnp.diag(jnp.where(active, 0.0, 1.0).astype(z.dtype))], axis=1)
    return value, jnp.concatenate([top, bottom])


def _newton_iteration(w, active, design, radius, options):
    """One damped Newton step on the KKT system of the active set: (w', stop).

    The best of a few step lengths, never worse: a step that lowers no trial's merit is rejected
    and ``w`` returned unchanged. ``stop``: the step was rejected, or it reached the round-off
    floor of the residual (max |r| <= 100 eps (1 + max |w|)), where a further step could only
    move w by round-off and would then be rejected: the tick that rejection cost is saved.
    """
    alphas = jnp.asarray([1.0, 0.5, 0.25, 0.1], w.dtype)
    fun = lambda v: kkt_trial(v, active, design, radius, options)  # noqa: E731

    def merit_of(r):
        m = r @ r
        return jnp.where(jnp.isfinite(m), m, jnp.inf)

    r_w, jac = kkt_and_jacobian(w, active, design, radius, options)
    step = jnp.linalg.solve(jac, r_w)
    ok = jnp.all(jnp.isfinite(step))
    trials = w[None, :] - alphas[:, None] * jnp.where(ok, step, 0.0)[None, :]
    vals = jax.vmap(lambda v: merit_of(fun(v)))(trials)
    k = jnp.argmin(vals)
    better = ok & (vals[k] < merit_of(r_w))
    floor = 100 * jnp.finfo(w.dtype).eps * (1.0 + jnp.max(jnp.abs(w)))
    return jnp.where(better, trials[k], w), ~better | (vals[k] <= floor**2)


def _newton(z, active, design, radius, options):
    """Damped Newton (:func:`_newton_iteration`), at most ``newton_iters`` steps.

    A rejected step leaves z as it was, and every later iteration would reject the same step:
    stopping at the first rejection ends exactly where the full ``newton_iters`` iterations end
    (at the residual's round-off floor, to round-off).
    """

    def body(carry):
        i, w, _ = carry
        return (i + 1, *_newton_iteration(w, active, design, radius, options))

    return jax.lax.while_loop(lambda c: (c[0] < options.newton_iters) & ~c[2], body, (jnp.asarray(0), z, jnp.asarray(False)))[1]


def _round_update(z, active, i, design, radius, options):
    """The active-set update before round ``i`` (none before the first): drop the most negative
    multiplier's constraint, else add the most violated inactive one."""
    g, present = constraints(z[:6], design, radius, options)
    return active_set_update(z, active, i, g, present, 6)


def active_set_update(z, active, i, g, present, n: int):
    """The update of :func:`_round_update` for z = (q (n,), lam) and the constraints (g, present) at
    q: shared with the shape model (:mod:`.shape_kkt`, n = 7)."""
    _, feas_tol = tolerances(z.dtype)
    lam = z[n:]
    neg = active & (lam < 0) & (i > 0)
    viol = present & ~active & (g < -feas_tol) & (i > 0)
    j_drop = jnp.argmin(jnp.where(neg, lam, jnp.inf))
    j_add = jnp.argmin(jnp.where(viol, g, jnp.inf))
    drop, add = jnp.any(neg), ~jnp.any(neg) & jnp.any(viol)
    active = jnp.where(drop, active.at[j_drop].set(False), jnp.where(add, active.at[j_add].set(True), active))
    z = z.at[n + j_drop].set(jnp.where(drop, 0.0, z[n + j_drop]))
    return z, active


def active_set_solve(q, lam, active, design, radius, options):
    """Active-set Newton from (q, lam, active): returns (z = (q, lam), active)."""
    z = jnp.concatenate([q, jnp.where(active, lam, 0.0)])

    def round_(i, carry):
        z, active = _round_update(*carry, i, design, radius, options)
        return _newton(z, active, design, radius, options), active

    return jax.lax.fori_loop(0, options.active_set_rounds + 1, round_, (z, active))


class SolveState(NamedTuple):
    """State of one active-set Newton solve advanced one Newton step at a time (:func:`solve_tick`).

    z (6 + m,), active (m,); round (0 .. active_set_rounds + 1), it (Newton steps in this round),
    done (every round has ended).
    """

    z: jnp.ndarray
    active: jnp.ndarray
    round: jnp.ndarray
    it: jnp.ndarray
    done: jnp.ndarray


def solve_init(q, lam, active) -> SolveState:
    """The start states (numpy, on the host) of a batch of solves from seeds q (n, 6), lam (n, m), active (n, m).

    On the host so that no device program takes the shape of the number of seeded slots.
    """
    zeros = np.zeros(len(q), int)
    return SolveState(np.concatenate([q, np.where(active, lam, 0.0)], axis=1), np.asarray(active), zeros, zeros.copy(), zeros.astype(bool))


def solve_tick(st: SolveState, design, radius, options) -> SolveState:
    """One Newton step of :func:`active_set_solve` (with the active-set update at a round's start).

    A round ends at its first rejected step, at the residual's round-off floor or after
    ``newton_iters``, as in :func:`_newton`, so ticking a state until ``done`` ends where
    :func:`active_set_solve` ends.

    It is also done early, where the remaining rounds cannot change anything beyond round-off: a
    round after the first whose update drops and adds nothing and whose first step stops leaves
    (z, active) as they were (to round-off), so every later round repeats the same no-op (the
    update and the step are functions of (z, active) alone). A tick per remaining round saved.
    """
    start = st.it == 0
    z, active = jax.lax.cond(start, lambda: _round_update(st.z, st.active, st.round, design, radius, options), lambda: (st.z, st.active))
    z, stop = _newton_iteration(z, active, design, radius, options)
    it = st.it + 1
    end = stop | (it >= options.newton_iters)
    rnd = jnp.where(end, st.round + 1, st.round)
    idle = start & (st.round > 0) & stop & jnp.all(active == st.active)
    return SolveState(z, active, rnd, jnp.where(end, 0, it), (rnd > options.active_set_rounds) | idle)
