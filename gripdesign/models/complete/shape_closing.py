r"""The closing process of an object shape (docs/objects.md, "The closing process"): the complete
model's damped quasi-static descent (:mod:`.closing`) in $q = (\theta_1..\theta_4, x, y, \phi)$.

Each step is the proximal step of the disc model (:func:`~gripdesign.models.complete.proximal.proximal_direction`),
$\min_{\Delta q} \nabla V\cdot\Delta q + \tfrac12\Delta q^T(D/h + [H_L]_+)\Delta q$ s.t. $g + J\Delta q \ge 0$,
solved in its dual (the same LCP solver, :func:`~gripdesign.models.complete.lcp.lcp_solver`) with
$D = \operatorname{diag}(1, 1, 1, 1, d, d, d\,\rho_g^2)$ (:func:`~gripdesign.models.complete.shape_constraints.gyration_squared`),
capped at ``max_step`` with $h$ adapted to the cap as there. Phases as there: the object held
(``closing="conform"``), let go, and at a rest state that is not a strict local minimum nudged
by ``nudge`` in $+x$ and in $\phi$ and let go again. A round object (``turn`` False) keeps its
rotation: its $\phi$ has no force on it. Not built here (the disc model's): the free-flight
step, the rerun after a timeout and the mirror-symmetric steps.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

from gripdesign.codes import ClosingStatus
from gripdesign.design import Design
from gripdesign.models.complete.closing import AT_NUDGE, H_MAX, RUNNING, STRICT_FORCE, STRICT_MARGIN, open_angles
from gripdesign.models.complete.constraints import in_contact, potential_q
from gripdesign.models.complete.options import CompleteOptions
from gripdesign.models.complete.shape_constraints import gyration_squared, layout, shape_constraints, shape_derivatives
from gripdesign.models.complete.stiffness import margin_of
from gripdesign.objects import object_extent, palm_contact


class ShapeClosing(NamedTuple):
    """The closing's loop state: steps (all, this phase), phase (0 held, 1 free, 2 after the nudge),
    q (7,), lam (m,), the time step h, status (RUNNING -1, AT_NUDGE -2 or a ClosingStatus)."""

    k: jnp.ndarray
    k_phase: jnp.ndarray
    phase: jnp.ndarray
    q: jnp.ndarray
    lam: jnp.ndarray
    h: jnp.ndarray
    status: jnp.ndarray


def _mask(turn: bool, dtype):
    """(7,) 1 on the coordinates that move: phi only where the object turns."""
    return jnp.asarray([1.0] * 6 + [1.0 if turn else 0.0], dtype)


def shape_direction(q, lam, h, hold, design: Design, obj, options: CompleteOptions, turn: bool):
    """(dq, lam_new, g, present) of one proximal step (module docstring), before its scale."""
    dtype = q.dtype
    g, present, jac, h_g = shape_derivatives(q, lam, design, obj)
    jac = jac * present[:, None] * _mask(turn, dtype)[None, :]
    g = jnp.where(present, g, 1.0)
    d = options.object_damping
    big = jnp.asarray(1e12, dtype)
    d_obj = jnp.stack([d + 0.0 * h, d + 0.0 * h, d * gyration_squared(obj) if turn else big])
    diag = jnp.concatenate([jnp.ones(4, dtype), jnp.where(hold, big, d_obj)])
    h_l = (jax.hessian(potential_q)(q, design) - h_g) * jnp.outer(_mask(turn, dtype), _mask(turn, dtype))
    w, u = jnp.linalg.eigh(0.5 * (h_l + h_l.T))
    metric = jnp.diag(diag / h) + (u * jnp.maximum(w, 0.0)) @ u.T
    grad_v = jax.grad(potential_q)(q, design)
    sol = jnp.linalg.solve(metric, jnp.concatenate([grad_v[:, None], jac.T], axis=1))
    m_g, m_j = sol[:, 0], sol[:, 1:]
    lam_new = vector_lcp(jac @ m_j, g - jac @ m_g, jnp.where(present, lam, 0.0), present, options.pgs_iters)
    dq = (-m_g + m_j @ lam_new) * _mask(turn, dtype)
    dq = jnp.where(hold, dq.at[4:].set(0.0), dq)
    return dq, lam_new, g, present


def _support_solve(a, b, sup, ok):
    """(lam, good): the LCP's solution with w = 0 on the support ``sup`` and lam = 0 elsewhere, and
    whether it is one (lam >= 0 on it, w >= 0 off it, over the rows ``ok``)."""
    mat = jnp.where(sup[:, None] & sup[None, :], a, 0.0) + jnp.diag(jnp.where(sup, 0.0, 1.0))
    exact = jnp.linalg.solve(mat, jnp.where(sup, -b, 0.0))
    w = a @ exact + b
    tol = 1e-9 * (1.0 + jnp.max(jnp.abs(b)))
    good = jnp.all(jnp.isfinite(exact)) & jnp.all(jnp.where(sup, exact >= 0, True)) & jnp.all(jnp.where(ok & ~sup, w >= -tol, True))
    return jnp.where(sup, exact, 0.0), good


def vector_lcp(a, b, lam0, ok, iters):
    r"""The step's LCP $w = a\lambda + b \ge 0$, $\lambda \ge 0$, $w\cdot\lambda = 0$: the exact
    solution on the support of ``lam0`` where it is one, else ``iters`` projected Gauss-Seidel
    sweeps polished on the support they find. The disc model's solver
    (:func:`~gripdesign.models.complete.lcp.lcp_solver`) written on arrays (a loop over the rows)
    rather than on scalars: a shape has up to 4 (N + 2) + N + 2 rows, and the scalar form's
    program grows with their square."""
    diag = jnp.diag(a)
    ok = ok & (diag > 1e-13 * (1.0 + jnp.max(diag)))
    inv = jnp.where(ok, 1.0 / jnp.where(ok, diag, 1.0), 0.0)
    warm, good = _support_solve(a, b, ok & (lam0 > 0), ok)

    def row(j, lam):
        return lam.at[j].set(jnp.where(ok[j], jnp.maximum(0.0, lam[j] - (b[j] + a[j] @ lam) * inv[j]), 0.0))

    swept = jax.lax.fori_loop(0, iters, lambda _, lam: jax.lax.fori_loop(0, a.shape[0], row, lam), jnp.where(ok, jnp.maximum(lam0, 0.0), 0.0))
    exact, good_pgs = _support_solve(a, b, swept > 0, ok)
    return jnp.where(good, warm, jnp.where(good_pgs, exact, swept))


def shape_margin(q, lam, active, design: Design, obj, turn: bool):
    """The reduced Hessian's smallest eigenvalue (:func:`~gripdesign.models.complete.stiffness.margin_of`)
    over the coordinates that move (phi dropped for a round object)."""
    n = 7 if turn else 6
    lam = jnp.where(active, lam, 0.0)
    _, _, jac, h_g = shape_derivatives(q, lam, design, obj)
    h_l = jax.hessian(potential_q)(q, design) - h_g
    return margin_of(h_l[:n, :n], jac[:, :n], lam, active)


def _strict(q, lam, design, obj, turn):
    """A rest state that is a strict local minimum with margin (STRICT_FORCE, STRICT_MARGIN)."""
    g, present = shape_constraints(q, design, obj)
    near = in_contact(g, present, object_extent(obj))
    active = near & (lam > 0)
    strict = jnp.all(jnp.where(near, lam > STRICT_FORCE, True))
    return strict & (shape_margin(q, lam, active, design, obj, turn) > STRICT_MARGIN)


def _step(st: ShapeClosing, design, obj, options: CompleteOptions, turn: bool) -> ShapeClosing:
    dtype = st.q.dtype
    rest_tol = 0.7 * jnp.finfo(dtype).eps ** 0.5
    nudge = jnp.where((st.phase == 2) & (st.k_phase == 0), options.nudge, 0.0)
    q = st.q.at[4].add(nudge).at[6].add(nudge if turn else 0.0)
    dq, lam, g, present = shape_direction(q, st.lam, st.h, st.phase == 0, design, obj, options, turn)
    size = jnp.max(jnp.abs(dq))
    scale = jnp.minimum(1.0, options.max_step / jnp.maximum(size, 1e-300))
    q_new = q + scale * dq
    finite = jnp.all(jnp.isfinite(q_new)) & jnp.all(jnp.isfinite(lam))
    q_new = jnp.where(finite, q_new, q)
    lam = jnp.where(finite, lam, jnp.where(present, st.lam, 0.0))
    h_new = jnp.where(scale < 1 - 64 * jnp.finfo(dtype).eps, st.h * scale, jnp.minimum(2 * st.h, H_MAX))
    wrapped = jnp.any(jnp.abs(q_new[:4]) > 2 * math.pi)
    at_rest = size < rest_tol
    timeout = st.k_phase + 1 >= options.max_steps
    status = jnp.select(
        [wrapped, ~finite | (timeout & ~at_rest), at_rest & (st.phase == 2), at_rest & (st.phase == 1)],
        [ClosingStatus.WRAPPED, ClosingStatus.NOT_AT_REST, ClosingStatus.REST, AT_NUDGE],
        RUNNING,
    ).astype(jnp.int32)
    next_phase = st.phase + (at_rest & ~wrapped & finite)
    h_new = jnp.where(next_phase != st.phase, jnp.asarray(options.max_step, dtype), h_new)
    k_phase = jnp.where(next_phase != st.phase, 0, st.k_phase + 1)
    return ShapeClosing(st.k + 1, k_phase, next_phase, q_new, lam, h_new, status)


def shape_closing(design: Design, obj, q0, options: CompleteOptions, turn: bool):
    """The closing from q0 (7,): (q, lam, steps, status), unpolished (module docstring)."""
    dtype = q0.dtype
    m = layout(obj).m
    phase = 0 if options.closing == "conform" else 1
    st = ShapeClosing(jnp.asarray(0), jnp.asarray(0), jnp.asarray(phase), q0, jnp.zeros(m, dtype), jnp.asarray(options.max_step, dtype),
                      jnp.asarray(RUNNING, jnp.int32))
    step = lambda s: _step(s, design, obj, options, turn)  # noqa: E731
    st = jax.lax.while_loop(lambda s: s.status == RUNNING, step, st)
    # at the rest state of phase 1: end at a strict local minimum, else go on nudged (phase 2)
    strict = _strict(st.q, st.lam, design, obj, turn)
    st = st._replace(status=jnp.where(st.status == AT_NUDGE, jnp.where(strict, ClosingStatus.REST, RUNNING), st.status).astype(jnp.int32))
    st = jax.lax.while_loop(lambda s: s.status == RUNNING, step, st)
    return st.q, st.lam, st.k, st.status


def shape_start(design: Design, obj, gap=0.05, step=0.01, tries=4000):
    """The default start pose (x0, y0, phi0) = (0, y0, 0): the lowest y0 on the grid
    (lowest point + ``gap`` + k ``step``) at which every gap to the open fingers and the palm is at
    least ``gap`` (the disc model's :func:`~gripdesign.models.complete.closing.default_start`, for a shape)."""
    dtype = jnp.asarray(design.base).dtype
    angles = open_angles(design)
    lowest = -palm_gap_at(obj, jnp.zeros(3, dtype))  # the object's lowest point below its origin
    ys = lowest + gap + step * jnp.arange(tries, dtype=dtype)

    def clear(y):
        q = jnp.concatenate([angles, jnp.stack([0.0 * y, y, 0.0 * y])])
        g, _ = shape_constraints(q, design, obj)
        return jnp.all(g[:-2] >= gap - 1e-12)  # the links and the palm (the open fingers sit on their stops)

    ok = jax.vmap(clear)(ys)
    return jnp.stack([0.0 * lowest, ys[jnp.argmax(ok)], 0.0 * lowest])


def palm_gap_at(obj, pose):
    """The object's palm gap at ``pose`` (its lowest point's height)."""
    return palm_contact(obj, pose).gap


def start_is_clear(design: Design, obj, start):
    """Whether the object at ``start`` (x, y, phi) clears the palm and the open fingers (g >= 0)."""
    q0 = jnp.concatenate([open_angles(design), jnp.asarray(start)])
    g, present = shape_constraints(q0, design, obj)
    return jnp.all(jnp.where(present, g >= 0, True))
