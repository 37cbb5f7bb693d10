r"""The complete contact model (MODEL.md section 9): capsule links, lift-off, fingertips, the closing process.

Configuration $q = (\theta_1, \theta_2, \theta_3, \theta_4, x, y)$ (rad, rad, rad, rad, r1, r1).
The links are capsules of radius $t$ around their axis segments (proximal $J_1 \to J_2$,
distal $J_2 \to$ tip; the right finger mirrored in $x$, MODEL.md section 2). Constraints
$g(q) \ge 0$, in this order (:data:`CONSTRAINT_NAMES`):

==========  =======================================================  ===================
index       $g_j(q)$                                                  multiplier $\lambda_j$
==========  =======================================================  ===================
0..3        $\operatorname{dist}(p, \text{segment}_i) - (O_r + t)$     contact force on link i+1 (units of T)
4           $y - O_r$                                                 palm force (T)
5, 6        $\theta_1 - \theta_L$, $\theta_3 - \theta_R$ (where set)   stop torque (T r1)
7..10       $\operatorname{dist}(\text{seg}_a, \text{seg}_b) - 2t$, links 1-3, 1-4, 2-3, 2-4
            (only with ``CompleteOptions(finger_contact=True)``)       finger-finger force (T)
==========  =======================================================  ===================

The distance to a segment includes its rounded ends, so a contact on the fingertip (or a
knuckle) is a contact of the same constraint whose closest point is an end of the segment.
The potential is $V(q)$ = :func:`gripdesign._statics.potential_of_angles` of the four angles
(units of T r1): it does not depend on $(x, y)$.

**Equilibria** are KKT points of $\min V$ s.t. $g \ge 0$:

$$\nabla V(q) = \sum_j \lambda_j \nabla g_j(q),\quad \lambda \ge 0,\quad g \ge 0,\quad \lambda_j g_j = 0.$$

Its $(x, y)$ rows are the force balance of the disc, its angle rows the torque balance of the
fingers: the multipliers are the contact forces. They are solved by an active-set Newton method
on the square system $(\nabla V - J_A^T\lambda_A = 0,\ g_A = 0,\ \lambda_{\bar A} = 0)$ in
$(q, \lambda)$, dropping a constraint with a negative multiplier and adding a violated one
between rounds, and differentiated implicitly (one linear solve in a ``custom_jvp``).

**Stable** means a strict local minimum, checked by the second-order sufficient conditions:
every active multiplier $> 0$ and the Hessian of the Lagrangian $\nabla^2 V - \sum_j
\lambda_j \nabla^2 g_j$ positive definite on the null space of the active constraints' gradients
(with six independent active constraints the point is a vertex, stable when every multiplier is
positive). Because $V$ does not depend on $(x, y)$, a motion of the disc alone changes $V$ only
through the fingers it pushes open: the disc is held only if every disc motion the active
contacts allow is paid for by a rise of $V$. A disc that could slide without moving a finger
(e.g. a disc on the palm touched only from above) has a zero curvature in that direction: it is
not a strict local minimum, and not a grasp.

With all four link constraints active and the contacts inside the links this is exactly the
study's model (sections 2-4): the four tangency equations fix the angles as the functions of
$p$ of :func:`gripdesign.hand_geometry`, the angle rows give the tendon forces of section 3, the
$(x, y)$ rows $F + \sum \lambda \nabla g = 0$, and the reduced Hessian is $K_g$ (plus the stop
terms) in the chart $p \mapsto q(p)$.

**Closing process.** From the open pose (each $\theta_1$ at its stop or 0, straight distal
links) and the disc at a start position, the hand descends $V$ by the damped gradient flow
$D\dot q = -\nabla V + J^T\lambda$ with complementary contacts, $D = \operatorname{diag}(1,1,1,1,
d, d)$, $d$ = ``object_damping`` (0.05: the MuJoCo validation's slide / joint damping). Each step
is a proximal (implicit-Euler) step with linearized constraints: $\min_{\Delta q} \nabla V\cdot
\Delta q + \tfrac12\Delta q^T(D/h + [H_L]_+)\Delta q$ s.t. $g + J\Delta q \ge 0$, solved in its
dual (an LCP in $\lambda$, projected Gauss-Seidel; the six-coordinate step first solves it
exactly on the last step's support, :func:`_lcp`), $[H_L]_+$ the positive part of the
Lagrangian's Hessian (so that the steps turn into Newton steps near rest), the step capped at
``max_step`` (rad or r1) and $h$ adapted to it. Where no contact is within reach the cap is
lifted (``free_flight``): the links' lever arms bound how fast each constraint can fall, so a
longer step provably crosses none, and in free flight (no springs) it follows the same line.
``closing="conform"`` (default, as in ``gripdesign validate``) first holds the disc while the
fingers close onto it, then lets it go; ``"free"`` lets it go from the start. While the disc is
held (without finger contact) each finger steps on its own two angles, in the metric
$I/h + [H_{\theta\theta}]_+$ of their block of the Lagrangian's Hessian (:func:`_hold_direction`).
At rest the disc is displaced by ``nudge`` in $+x$ and the descent resumed (leaving a symmetric unstable rest
state, as the validation's nudge does), unless that rest state is a strict local minimum
(:func:`rest_is_strict_minimum`), from which the nudged descent only comes back. A mirror-
symmetric design's closing from a mirror-symmetric state stays on such states until the nudge,
bit for bit (:func:`_mirror_step`), so the nudge, not rounding, picks the side. The
rest state is polished by the active-set Newton method above; a joint beyond $2\pi$ means a
finger slid off the disc and wrapped around: failed. A closing whose phase runs out of steps
(``max_steps``) without coming to rest starts over once with half the step cap (REFINE_LEVELS).
"""

from __future__ import annotations

import functools
import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import _aot
from ._analyze import analyze_for_seeds, broadcast_inputs
from ._batching import MAX_BATCH, RowLayout, bucket_size, chunk_sizes, chunked_map, shard_batch, sure_chunk_sizes, to_device
from ._design import Design, finger, has_stop, normalize, safe_stop, validate
from ._equilibrium import Equilibria, SolverOptions, tolerances, equilibria, slot_count
from .codes import ACTIVE_CONSTRAINTS, CandidateStatus, ClosingStatus, ContactEnd, Outcome, Status
from ._geometry import segment_distance
from ._numerics import det2, implicit_root, safe_norm, solve_dense, value_and_jacfwd
from ._statics import potential_of_angles
from ._workers import can_share_buffers, check_processes, default_processes, pinned, populate, run_shared, shared_buffers

#: Constraint names, in the order of the multipliers.
CONSTRAINT_NAMES = ("link1", "link2", "link3", "link4", "palm", "stop_left", "stop_right", "fingers_1_3", "fingers_1_4", "fingers_2_3", "fingers_2_4")
LINK_NAMES = CONSTRAINT_NAMES[:4]
#: Names of the ends per link (as ``gripdesign validate`` prints them): (near, far).
END_NAMES = (("base", "knuckle"), ("knuckle", "tip"), ("base", "knuckle"), ("knuckle", "tip"))


class CompleteOptions(NamedTuple):
    """Static settings of the complete model (hashable: a ``jit`` static argument).

    finger_contact     add the finger-finger non-penetration constraints (links of opposite
                       fingers keep 2t apart); off: the fingers pass through each other, as in the study
    reject_collisions  without finger_contact: equilibria where the fingers' links overlap are invalid
    closing            "conform" (disc held while the fingers close onto it, then let go) or "free"
    object_damping     d of the closing metric D = diag(1, 1, 1, 1, d, d)
    max_step           largest step of the closing in any coordinate (rad, r1)
    max_steps          step limit of each closing phase; a closing whose phase reaches it (not at rest)
                       is rerun once from its start with half the max_step (:data:`REFINE_LEVELS`)
    nudge              +x displacement of the disc at rest before the last phase (r1); a rest state
                       that is a strict local minimum (:func:`rest_is_strict_minimum`) ends the closing unnudged
    pgs_iters          projected Gauss-Seidel sweeps of each step's LCP
    newton_iters       Newton iterations per active-set round
    active_set_rounds  rounds of (Newton, drop a negative multiplier or add a violated constraint)
    study              options of the study model, whose equilibria seed the search
    free_flight        lift the max_step cap where no nonlinear constraint can be reached within the
                       step (:func:`_step_scale`; up to FREE_FLIGHT_STEP): the same path in fewer
                       steps while the fingers close through free space
    """

    finger_contact: bool = False
    reject_collisions: bool = False
    closing: str = "conform"
    object_damping: float = 0.05
    max_step: float = 0.05
    max_steps: int = 1500
    nudge: float = 1e-3
    pgs_iters: int = 40
    newton_iters: int = 12
    active_set_rounds: int = 4
    study: SolverOptions = SolverOptions()
    free_flight: bool = True


def _n_constraints(options: CompleteOptions) -> int:
    return 11 if options.finger_contact else 7


def _finger_lengths(design: Design):
    """(l1_left, l2_left, l1_right, l2_right)."""
    fl, fr = finger(design, 0), finger(design, 1)
    return fl.l1, fl.l2, fr.l1, fr.l2


def link_segments(q, design: Design):
    """Axis segments of links 1..4: (starts (4, 2), ends (4, 2)) = (J1, J2, J3, J4), (J2, tip_L, J4, tip_R)."""
    th1, th2, th3, th4 = q[0], q[1], q[2], q[3]
    half = design.base / 2
    l1l, l2l, l1r, l2r = _finger_lengths(design)
    zero = jnp.zeros_like(half)
    j1 = jnp.stack([-half, zero])
    j2 = j1 + l1l * jnp.stack([-jnp.cos(th1), jnp.sin(th1)])
    tl = j2 + l2l * jnp.stack([-jnp.cos(th1 + th2), jnp.sin(th1 + th2)])
    j3 = jnp.stack([half, zero])
    j4 = j3 + l1r * jnp.stack([jnp.cos(th3), jnp.sin(th3)])
    tr = j4 + l2r * jnp.stack([jnp.cos(th3 + th4), jnp.sin(th3 + th4)])
    return jnp.stack([j1, j2, j3, j4]), jnp.stack([j2, tl, j4, tr])


def _point_segment(p, a, b):
    """(distance from p to segment ab, parameter s in [0, 1] of the closest point), NaN-free."""
    e = b - a
    ee = e @ e
    ok = ee > 0
    s = jnp.clip(jnp.where(ok, (p - a) @ e / jnp.where(ok, ee, 1.0), 0.0), 0.0, 1.0)
    return safe_norm(p - (a + s * e)), s


def _linear_constraints(q, design: Design, radius):
    """(g (3,), present (3,), Jacobian (3, 6)) of the palm (y - O_r) and the two stops (th1 - stop,
    th3 - stop; present only where set)."""
    g = jnp.stack([q[5] - radius, q[0] - safe_stop(design.stop_left), q[2] - safe_stop(design.stop_right)])
    present = jnp.stack([jnp.asarray(True), has_stop(design.stop_left), has_stop(design.stop_right)])
    jac = jnp.zeros((3, 6), q.dtype).at[0, 5].set(1.0).at[1, 0].set(1.0).at[2, 2].set(1.0)
    return g, present, jac


def constraints(q, design: Design, radius, options: CompleteOptions = CompleteOptions()):
    """(g (m,), present (m,)): the constraint values of the table above (m = 7, or 11 with finger contact).

    ``present`` is False for a stop that is not set (its g is then replaced by 1 elsewhere).
    """
    starts, ends = link_segments(q, design)
    p = q[4:]
    reach = radius + design.thickness
    dist, _ = jax.vmap(_point_segment, in_axes=(None, 0, 0))(p, starts, ends)
    g_lin, present_lin, _ = _linear_constraints(q, design, radius)
    g = [dist - reach, g_lin]
    present = [jnp.ones(4, bool), present_lin]
    if options.finger_contact:
        pairs = [(0, 2), (0, 3), (1, 2), (1, 3)]
        g.append(jnp.stack([segment_distance(starts[a], ends[a], starts[b], ends[b]) for a, b in pairs]) - 2 * design.thickness)
        present.append(jnp.ones(4, bool))
    return jnp.concatenate(g), jnp.concatenate(present)


class ConstraintDerivatives(NamedTuple):
    """:func:`constraints` at q with its first and second derivatives in q (one trace of them)."""

    g: jnp.ndarray  # (m,)
    present: jnp.ndarray  # (m,)
    jac: jnp.ndarray  # (m, 6)
    hess: jnp.ndarray  # (m, 6, 6)


def constraint_derivatives(q, design: Design, radius, options: CompleteOptions = CompleteOptions()) -> ConstraintDerivatives:
    r"""g, present, $\partial g/\partial q$ and every $\nabla^2 g_j$ at q: one evaluation serves the
    multipliers' Hessian $\sum_j \lambda_j \nabla^2 g_j$ for any $\lambda$ (linear in it).

    Without finger contact the links' derivatives come in closed form
    (:func:`_link_distance_derivatives`) and the palm and stops are linear (zero Hessians): the
    evaluation of a solved slot spent half its time in the nested forward pass
    (:func:`forward_constraint_derivatives`, 13.5 of 26.6 us a slot on 4096 slots).
    """
    if options.finger_contact:
        return forward_constraint_derivatives(q, design, radius, options)
    g4, jac4, hess4 = _link_distance_derivatives(q, design, radius)
    g_lin, present_lin, jac_lin = _linear_constraints(q, design, radius)
    hess = jnp.concatenate([hess4, jnp.zeros((3, 6, 6), hess4.dtype)])
    return ConstraintDerivatives(jnp.concatenate([g4, g_lin]), jnp.concatenate([jnp.ones(4, bool), present_lin]), jnp.concatenate([jac4, jac_lin]), hess)


def forward_constraint_derivatives(q, design: Design, radius, options: CompleteOptions = CompleteOptions()) -> ConstraintDerivatives:
    r""":func:`constraint_derivatives` by nested forward mode over :func:`constraints`, the lower
    orders as primals (``has_aux``), for any options (finger contact's segment distances included)."""

    def value(w):
        g, present = constraints(w, design, radius, options)
        return g, (g, present)

    def first(w):
        jac, (g, present) = jax.jacfwd(value, has_aux=True)(w)
        return jac, (jac, g, present)

    hess, (jac, g, present) = jax.jacfwd(first, has_aux=True)(q)
    return ConstraintDerivatives(g, present, jac, hess)


def weighted_hessian(lam, derivs: ConstraintDerivatives):
    r"""$\sum_j \lambda_j \nabla^2 g_j$ (6, 6)."""
    return jnp.einsum("j,jkl->kl", lam, derivs.hess)


def potential_q(q, design: Design):
    """V(q) = potential_of_angles(q[:4]) (units of T r1); independent of the disc position."""
    return potential_of_angles(q[:4], design)


def kkt_residual(q, multipliers, design: Design, radius, options: CompleteOptions = CompleteOptions()):
    r"""$\nabla V(q) - \sum_j \lambda_j \nabla g_j(q)$ (6,): zero at an equilibrium (F = -grad V in 6-D)."""
    gfun = lambda z: constraints(z, design, radius, options)[0]  # noqa: E731
    jac = jax.jacfwd(gfun)(q)
    return jax.grad(potential_q)(q, design) - jac.T @ multipliers


# ----------------------------------------------------------------------------- start pose


def open_angles(design: Design):
    """(4,) the open pose: each theta1 at its stop (or 0), straight distal links."""
    z = jnp.zeros_like(design.base)
    return jnp.stack([safe_stop(design.stop_left) + z, z, safe_stop(design.stop_right) + z, z])


def default_start(design: Design, radius, gap=0.05, step=0.01):
    """The disc start of ``gripdesign validate``: x = 0, as low as it can be without touching the
    open fingers or the palm with a clearance ``gap``, on the grid y = O_r + gap + k*step."""
    reach = radius + design.thickness + gap
    half = design.base / 2

    def lowest(stop):
        # distance from (0, y) to the open finger grows with y: its joint end first, then its side
        ang = safe_stop(stop)
        y_joint = jnp.sqrt(jnp.maximum(reach**2 - half**2, 0.0))
        on_joint = -half * jnp.cos(ang) + y_joint * jnp.sin(ang) <= 0
        return jnp.where(on_joint, y_joint, (reach - half * jnp.sin(ang)) / jnp.cos(ang))

    y0 = radius + gap
    need = jnp.maximum(lowest(design.stop_left), lowest(design.stop_right))
    k = jnp.maximum(jnp.ceil((need - y0) / step - 1e-9), 0.0)
    return jnp.stack([jnp.zeros_like(y0), y0 + k * step])


# ----------------------------------------------------------------------------- closing


def _lcp_rows(a, ok):
    """The rows of the LCP with matrix ``a`` that take part: ``ok`` and a diagonal above round-off."""
    diag = jnp.diag(a)
    return ok & (diag > 1e-13 * (1.0 + jnp.max(diag)))


def _cholesky_solve(m, b):
    r"""$m x = b$ for a symmetric positive definite m (n x n, its lower triangle read) and b (n, k),
    by Cholesky, written on scalars like :func:`_pgs`'s sweeps: once vmapped each is a vector over
    the lanes, where LAPACK's batched LU spent 1-3 us per small matrix in call overhead. Not
    positive definite: non-finite values (a negative or zero pivot's square root)."""
    n, k = b.shape
    low = [[None] * n for _ in range(n)]
    for j in range(n):
        s = m[j, j]
        for i in range(j):
            s = s - low[j][i] * low[j][i]
        low[j][j] = jnp.sqrt(s)
        inv = 1.0 / low[j][j]
        for i in range(j + 1, n):
            s = m[i, j]
            for t in range(j):
                s = s - low[i][t] * low[j][t]
            low[i][j] = s * inv
    cols = []
    for c in range(k):
        y = [None] * n
        for i in range(n):
            s = b[i, c]
            for t in range(i):
                s = s - low[i][t] * y[t]
            y[i] = s / low[i][i]
        x = [None] * n
        for i in reversed(range(n)):
            s = y[i]
            for t in range(i + 1, n):
                s = s - low[t][i] * x[t]
            x[i] = s / low[i][i]
        cols.append(jnp.stack(x))
    return jnp.stack(cols, axis=1)


def _support_solve(a, b, sup, ok):
    r"""(lam, good): the solution of the LCP $w = a \lambda + b \ge 0$, $\lambda \ge 0$,
    $w \cdot \lambda = 0$ on the support ``sup`` ($w = 0$ there, $\lambda = 0$ elsewhere), and
    whether it is one of the LCP (to 1e-9 (1 + max |b|) in w, over the rows ``ok``).

    A step's $a = J M^{-1} J^T$ is symmetric positive semidefinite, so the support's block is
    positive definite where its rows of J are independent (:func:`_cholesky_solve`); where they
    are not, the solve is not finite and not ``good``."""
    mat = jnp.where(sup[:, None] & sup[None, :], a, 0.0) + jnp.diag(jnp.where(sup, 0.0, 1.0))
    exact = _cholesky_solve(mat, jnp.where(sup, -b, 0.0)[:, None])[:, 0]
    w = a @ exact + b
    tol = 1e-9 * (1.0 + jnp.max(jnp.abs(b)))
    good = jnp.all(jnp.isfinite(exact)) & jnp.all(jnp.where(sup, exact >= 0, True)) & jnp.all(jnp.where(ok & ~sup, w >= -tol, True))
    return jnp.where(sup, exact, 0.0), good


def _pgs(a, b, lam0, ok, iters):
    """Projected Gauss-Seidel for the LCP  w = a lam + b >= 0, lam >= 0, w.lam = 0."""
    m = a.shape[0]
    ok = _lcp_rows(a, ok)
    inv = jnp.where(ok, 1.0 / jnp.where(ok, jnp.diag(a), 1.0), 0.0)

    # the sweeps work on m scalars and write the row products out: once vmapped, each is a
    # vector over the lanes, where a vector lam with a select per update, and a dot per row,
    # cost 2-5x as much (1 ulp apart: the sums' order)
    rows = [[a[j, k] for k in range(m)] for j in range(m)]

    def sweep(_, lam):
        lam = list(lam)
        for j in range(m):
            r = rows[j][0] * lam[0]
            for k in range(1, m):
                r = r + rows[j][k] * lam[k]
            lam[j] = jnp.where(ok[j], jnp.maximum(0.0, lam[j] - (b[j] + r) * inv[j]), 0.0)
        return tuple(lam)

    start = jnp.where(ok, jnp.maximum(lam0, 0.0), 0.0)
    lam = jnp.stack(jax.lax.fori_loop(0, iters, sweep, tuple(start[j] for j in range(m)), unroll=2))
    # PGS crawls on ill-conditioned contact sets: solve exactly on the support it found, and keep
    # that solution where it is a solution of the LCP
    exact, good = _support_solve(a, b, lam > 0, ok)
    return jnp.where(good, exact, lam)


def _warm_lcp(a, b, lam0, ok):
    """(lam, good): the LCP's solution on the support of ``lam0`` (:func:`_support_solve`)."""
    ok = _lcp_rows(a, ok)
    return _support_solve(a, b, ok & (lam0 > 0), ok)


@functools.lru_cache(maxsize=None)
def _lcp(iters: int):
    r"""The LCP $w = a \lambda + b \ge 0$, $\lambda \ge 0$, $w \cdot \lambda = 0$ of a proximal step,
    ``lcp(a, b, lam0, ok)``, from the last step's multipliers ``lam0``: its exact solution on their
    support where that is one of the LCP (:func:`_warm_lcp`), else :func:`_pgs` from them
    (``iters`` sweeps).

    From one step to the next the contact set rarely changes, and where it does not, :func:`_pgs`
    ends on the same support with the same exact solve: the same answer (to rounding), without the sweeps. So,
    vmapped (its batching rule), the sweeps run only for the lanes that need them, gathered a
    sixteenth of the lanes at a time (:func:`_spare_lanes`): in the free stage of 512 closings
    3% of the lane-steps needed them (about one of a closing's first steps in two, then 1%),
    and they are a quarter of a free-stage step. Not differentiable (``custom_vmap``): the closing
    runs on stopped gradients."""

    @jax.custom_batching.custom_vmap
    def lcp(a, b, lam0, ok):
        warm, good = _warm_lcp(a, b, lam0, ok)
        return jnp.where(good, warm, _pgs(a, b, lam0, ok, iters))

    @lcp.def_vmap
    def lcp_batched(lanes, batched, a, b, lam0, ok):
        a, b, lam0, ok = (x if bat else jnp.broadcast_to(x, (lanes,) + x.shape) for x, bat in zip((a, b, lam0, ok), batched))
        warm, good = jax.vmap(_warm_lcp)(a, b, lam0, ok)
        spare = _spare_lanes(lanes)

        def sweep_next(carry):  # the next ``spare`` lanes whose support is not the answer
            lam, need = carry
            rows = jnp.nonzero(need, size=spare, fill_value=lanes)[0]  # ``lanes``: none (dropped)
            at = jnp.minimum(rows, lanes - 1)
            swept = jax.vmap(lambda *x: _pgs(*x, iters))(a[at], b[at], lam0[at], ok[at])
            return lam.at[rows].set(swept, mode="drop"), need.at[rows].set(False, mode="drop")

        return jax.lax.while_loop(lambda c: jnp.any(c[1]), sweep_next, (warm, ~good))[0], True

    return lcp


def _spare_lanes(lanes: int) -> int:
    """The lanes :func:`_lcp`'s batching rule sweeps at a time, of ``lanes``: a sixteenth, at least 4."""
    return min(lanes, max(4, lanes // 16))


class ClosingState(NamedTuple):
    """State of one closing (the ``while_loop`` carry; a host-side pool of them in :func:`closings`).

    k        steps taken in all phases
    k_phase  steps taken in the current phase
    phase    0 disc held (conform closing), 1 disc free, 2 after the nudge
    q (6,), lam (m,)  configuration and contact multipliers
    h        the proximal step's time step
    q0 (6,)  the start, where a closing that timed out starts again with half the step
    level    how often the step was halved (0, or 1 after a timeout: REFINE_LEVELS)
    status   RUNNING (-1) while running, AT_NUDGE (-2) at rest after phase 1 (phase 2 and k_phase
             0: the nudge comes with the next step, unless :func:`after_rest_check` ends the
             closing there), else a :class:`ClosingStatus` code
    """

    k: jnp.ndarray
    k_phase: jnp.ndarray
    phase: jnp.ndarray
    q: jnp.ndarray
    lam: jnp.ndarray
    h: jnp.ndarray
    q0: jnp.ndarray
    level: jnp.ndarray
    status: jnp.ndarray


#: How often a closing that reaches ``max_steps`` in a phase without coming to rest is rerun from
#: its start with the step cap halved. On the study grid at max_step 0.05, 6 closings without stops
#: and 20 with stops 0.40/0.35 timed out (slow crawls of a finger along the disc); at 0.025, 5 and 10
#: of them came to rest, each at MuJoCo's grasp (the ``validate --grid`` maps) to 1e-3; the others
#: cycled at large time steps, which the rerun now caps (REFINED_H_MAX): all 26 come to rest.
#: Since the step's LCP is solved exactly on the last support where that solves it (:func:`_lcp`,
#: 2026-12-18), no closing of the study grid reaches max_steps, with or without stops (at most 721
#: and 830 steps; the four tested cases rest at MuJoCo's grasp), and the rerun is a fallback. Where
#: the 40 sweeps end off the answer they return an inexact force: the likely cause, not shown.
REFINE_LEVELS = 1

#: The longest time step h of the closing's proximal steps (H_MAX), and of a closing rerun after a
#: timeout (REFINED_H_MAX). At large h a step is nearly a Newton step of the convexified Lagrangian,
#: and near some contact switches it cycles: O_r = 9.4, b_r = 8 with stops 0.40/0.35 (a fingertip
#: grasp) repeats four states, h 860-1840 at max_step 0.05 and 640-1430 at half of it, and times
#: out; so did O_r = 5.8, b_r = 8, rho = 1.8. Rerun with h <= 100 (caps of 10 and 100 alike on six
#: of them), each of the 11 timeouts of the study grid (1 without stops, 10 with 0.40/0.35) comes to
#: rest at MuJoCo's grasp.
#: Only a rerun uses it: a closing that ends within max_steps keeps its path.
H_MAX, REFINED_H_MAX = 1e4, 100.0

#: ClosingState.status of a closing still descending, and of one at rest after phase 1 whose
#: nudge waits on :func:`after_rest_check` (both internal: every closing ends in a ClosingStatus).
RUNNING, AT_NUDGE = -1, -2


def closing_init(q0, options: CompleteOptions) -> ClosingState:
    """The state of a closing from q0, before its first step, in the options' first phase."""
    dtype = q0.dtype
    m = _n_constraints(options)
    return ClosingState(
        jnp.asarray(0), jnp.asarray(0), jnp.asarray(_first_phase(options)), q0, jnp.zeros(m, dtype), jnp.asarray(options.max_step, dtype), q0, jnp.asarray(0),
        jnp.asarray(RUNNING, jnp.int32),
    )


def _step_cap(level, options: CompleteOptions):
    """The step cap of refinement ``level``: max_step / 2^level (exact; max_step itself at level 0)."""
    caps = [options.max_step / 2**i for i in range(REFINE_LEVELS + 1)]
    return jnp.select([level == i for i in range(1, REFINE_LEVELS + 1)], caps[1:], caps[0])


def _link_rates(q, design: Design):
    r"""Per link (left proximal, left distal, right proximal, right distal): the derivatives in q
    (2, 6) of its start a and axis e = b - a, and what their second derivatives need.

    A link's axis is $e = l\,u(\phi)$, $\phi$ a sum of joint angles, and $u'' = -u$: so
    $\partial^2 e$ is $-e$ on the block of $\phi$'s angles, and $\partial^2 a = -l_1 u_1$ on
    $\theta_1$ (or $\theta_3$) for a distal link. Returns (da, de, a_block, e_block, a_curv) per link:
    the blocks are (6,) 0/1 indicators of those angles, a_curv (2,) = $l_1 u_1$ (0 for a proximal link).
    """
    l1l, l2l, l1r, l2r = _finger_lengths(design)
    zero, one = jnp.zeros_like(l1l), jnp.ones_like(l1l)

    def unit(phi, sign):  # u(phi) and u'(phi); the left finger is mirrored in x
        c, s_ = jnp.cos(phi), jnp.sin(phi)
        return jnp.stack([sign * c, s_]), jnp.stack([-sign * s_, c])

    def block(*ks):
        return jnp.stack([one if k in ks else zero for k in range(6)])

    (u1, du1), (u2, du2) = unit(q[0], -1.0), unit(q[0] + q[1], -1.0)
    (u3, du3), (u4, du4) = unit(q[2], 1.0), unit(q[2] + q[3], 1.0)
    links = ((zero, u1, du1, block(), l1l, du1, block(0)), (l1l, u1, du1, block(0), l2l, du2, block(0, 1)),
             (zero, u3, du3, block(), l1r, du3, block(2)), (l1r, u3, du3, block(2), l2r, du4, block(2, 3)))
    return [((l_a * du_a)[:, None] * a_blk[None, :], (l * du)[:, None] * e_blk[None, :], a_blk, e_blk, l_a * u_a)
            for l_a, u_a, du_a, a_blk, l, du, e_blk in links]


def _link_distance_derivatives(q, design: Design, radius):
    r"""(g (4,), Jacobian (4, 6), Hessians (4, 6, 6)) of the disc-link constraints, in closed form.

    $g = |r| - (O_r + t)$ with $r = p - a - s e$, $s = \mathrm{clip}((p - a) \cdot e / e \cdot e, 0, 1)$
    (:func:`constraints`' values, the same operations), $n = r / |r|$. Let $G = \partial r / \partial q$
    at fixed s, $\nabla s = (G^T e + \partial e^T r) / e \cdot e$ where s is not clipped (|e| is
    constant) and 0 where it is, $J = G - e \nabla s^T$ and $v = \partial e^T n$. Then
    $\nabla g = J^T n$ and
    $\nabla^2 g = J^T (I - n n^T) J / |r| - n \cdot \partial^2 a - s\, n \cdot \partial^2 e - \nabla s\, v^T - v \nabla s^T$
    (the term $(n \cdot e) \nabla^2 s$ drops: n is normal to e where s is free). Equal to forward mode
    over :func:`constraints` to 1e-13 (tests), at a third to a half of its cost on 512 lanes.
    """
    starts, ends = link_segments(q, design)
    p = q[4:]
    dp = jnp.zeros((2, 6), q.dtype).at[0, 4].set(1.0).at[1, 5].set(1.0)
    out = []
    for j, (da, de, a_blk, e_blk, a_curv) in enumerate(_link_rates(q, design)):
        a, e = starts[j], ends[j] - starts[j]
        ee = e @ e
        ok = ee > 0
        s_raw = jnp.where(ok, (p - a) @ e / jnp.where(ok, ee, 1.0), 0.0)
        s = jnp.clip(s_raw, 0.0, 1.0)
        r = p - (a + s * e)
        dist = safe_norm(r)
        inv_d = jnp.where(dist > 0, 1.0 / jnp.where(dist > 0, dist, 1.0), 0.0)
        n = r * inv_d
        G = dp - da - s * de
        ds = jnp.where((s_raw > 0) & (s_raw < 1), (G.T @ e + de.T @ r) / jnp.where(ok, ee, 1.0), 0.0)
        jac = G - e[:, None] * ds[None, :]
        jn, v = jac.T @ n, de.T @ n
        curv = (n @ a_curv) * jnp.outer(a_blk, a_blk) + s * (n @ e) * jnp.outer(e_blk, e_blk)  # -n.d2a - s n.d2e
        out.append((dist, jn, (jac.T @ jac - jnp.outer(jn, jn)) * inv_d + curv - (jnp.outer(ds, v) + jnp.outer(v, ds))))
    g, jac, hess = (jnp.stack(x) for x in zip(*out))
    return g - (radius + design.thickness), jac, hess


def _closing_derivatives(q, lam, design: Design, radius, options: CompleteOptions, mask_present: bool = True):
    r"""(g, present) of :func:`constraints`, the Jacobian of g (m, 6) and $\nabla^2 (\lambda \cdot g)$ (6, 6)
    over the present constraints (over all, ``mask_present`` False), from one trace of the constraints.

    The forward pass over $q \mapsto (g, \nabla(\lambda \cdot g))$ (a vjp inside a jacfwd) gives
    both derivatives, with g as its primal: separate ``jacfwd`` and ``hessian`` calls traced the
    constraints three times, and the closing step is the complete model's largest program. Not
    :func:`forward_constraint_derivatives`: the step needs one multiplier vector's Hessian, and this
    hot loop would pay for all m constraint Hessians (36 tangent pairs) there.

    Without finger contact it is :func:`constraint_derivatives`' closed form (the links'
    :func:`_link_distance_derivatives`, equal to this forward pass to 1e-14, at a third to a half
    of its cost; the other constraints linear), weighted by the links' multipliers: that is the
    default model's route.
    """

    if not options.finger_contact:  # the links' closed forms, as in :func:`constraint_derivatives`
        d = constraint_derivatives(q, design, radius, options)
        # the links alone carry curvature, and are always present: mask_present changes nothing here
        return d.g, d.present, d.jac, jnp.einsum("j,jkl->kl", lam[:4], d.hess[:4])

    def g_and_grad(z):
        g, pullback, present = jax.vjp(lambda w: constraints(w, design, radius, options), z, has_aux=True)
        return (g, pullback(jnp.where(present, lam, 0.0) if mask_present else lam)[0]), (g, present)

    (jac, h_g), (g, present) = jax.jacfwd(g_and_grad, has_aux=True)(q)
    return g, present, jac, h_g


#: The longest step of the closing (rad, r1) where no contact is within reach (``free_flight``).
FREE_FLIGHT_STEP = 0.5


def _lever_bounds(design: Design, options: CompleteOptions):
    r"""(m, 6) bounds $L_{jk} \ge |\partial g_j / \partial q_k|$ over all q of the nonlinear constraints
    (the linear ones, palm and stops, have zero rows: the step's linearized constraints hold them
    exactly).

    A point of a link moves at most its distance from the joint per radian: $l_1$ for the
    proximal link about $J_1$, $l_1 + l_2$ (about $J_1$) and $l_2$ (about $J_2$) for the distal
    one; the disc's centre moves 1 per unit of x or y. A distance changes no faster than its
    end points move, so $|g_j(q + \delta) - g_j(q)| \le \sum_k L_{jk} |\delta_k|$ along a straight
    step; a finger pair adds both links' bounds."""
    l1l, l2l, l1r, l2r = _finger_lengths(design)
    z = jnp.zeros_like(l1l)
    one = z + 1.0
    rows = [
        [l1l, z, z, z, one, one],
        [l1l + l2l, l2l, z, z, one, one],
        [z, z, l1r, z, one, one],
        [z, z, l1r + l2r, l2r, one, one],
    ]
    lev = [r[:4] for r in rows]
    rows += [[z] * 6] * 3
    if options.finger_contact:
        for a, b in [(0, 2), (0, 3), (1, 2), (1, 3)]:
            rows.append([lev[a][k] + lev[b][k] for k in range(4)] + [z, z])
    return jnp.stack([jnp.stack(r) for r in rows])


def _step_scale(dq, g, present, design: Design, options: CompleteOptions, cap):
    r"""The fraction $a \le 1$ of the proximal step dq to take, under the step ``cap`` (``max_step``,
    halved after a timeout: :func:`_step_cap`).

    At least the cap ($a |dq|_\infty \le$ ``cap``). With ``free_flight`` also
    any $a$ for which no nonlinear constraint can lose more than its slack plus ``cap``/10
    along the step, $a \sum_k L_{jk} |dq_k| \le \max(g_j, 0) + $ ``cap``/10
    (:func:`_lever_bounds`), up to a step of FREE_FLIGHT_STEP. A contact within reach, or an
    active one whose coordinates move, keeps the cap; a finger in free space, or one whose
    contacts do not move, takes the whole step.
    """
    size = jnp.max(jnp.abs(dq))
    base = jnp.minimum(1.0, cap / jnp.maximum(size, 1e-300))
    if not options.free_flight:
        return base
    reach = _lever_bounds(design, options) @ jnp.abs(dq)  # 0 on the linear constraints' zero rows
    slack = jnp.maximum(g, 0.0) + 0.1 * cap
    a_j = jnp.where(present & (reach > 0), slack / jnp.where(reach > 0, reach, 1.0), jnp.inf)
    free = jnp.minimum(jnp.min(a_j), FREE_FLIGHT_STEP / jnp.maximum(size, 1e-300))
    return jnp.minimum(1.0, jnp.maximum(base, free))


def _proximal_direction(q, lam, h, phase, design: Design, radius, options: CompleteOptions, live=True):
    r"""(dq, lam_new, g, present) of the proximal step at q (module docstring): the step before its
    scale, in the metric $D/h + [H_L]_+$ over all six coordinates, the disc held (phase 0) by
    $d = 10^{12}$ and dq's (x, y) set to 0. ``live`` False: a finished closing's step, which no one
    takes (a vmapped loop computes it for every lane), solves an empty LCP (:func:`_lcp`)."""
    dtype = q.dtype
    d_free = jnp.asarray([1.0, 1.0, 1.0, 1.0, options.object_damping, options.object_damping], dtype)
    d_hold = jnp.asarray([1.0, 1.0, 1.0, 1.0, 1e12, 1e12], dtype)
    hold = phase == 0
    g, present, jac, h_g = _closing_derivatives(q, lam, design, radius, options)
    lam = jnp.where(present, lam, 0.0)
    jac = jac * present[:, None]
    g = jnp.where(present, g, 1.0)
    grad_v = jax.grad(potential_q)(q, design)
    h_l = jax.hessian(potential_q)(q, design) - h_g
    w, u = jnp.linalg.eigh(0.5 * (h_l + h_l.T))
    mat = jnp.diag(jnp.where(hold, d_hold, d_free) / h) + (u * jnp.maximum(w, 0.0)) @ u.T
    sol = _cholesky_solve(mat, jnp.concatenate([grad_v[:, None], jac.T], axis=1))
    m_g, m_j = sol[:, 0], sol[:, 1:]
    lam_new = _lcp(options.pgs_iters)(jac @ m_j, g - jac @ m_g, lam, present & live)
    dq = -m_g + m_j @ lam_new
    return jnp.where(hold, dq.at[4:].set(0.0), dq), lam_new, g, present


def _positive_part_2x2(a, b, c):
    r"""$[M]_+$ of the symmetric $M = \begin{pmatrix} a & b \\ b & c \end{pmatrix}$ in closed form, as
    (a, b, c): M where both eigenvalues $\mu_\pm = (a + c)/2 \pm \sqrt{(a - c)^2/4 + b^2}$ are
    $\ge 0$, 0 where both are $\le 0$, else $\mu_+ (M - \mu_- I)/(\mu_+ - \mu_-)$ (the projector
    onto the positive eigenvector is $(M - \mu_- I)/(\mu_+ - \mu_-)$)."""
    mean, rad = 0.5 * (a + c), jnp.sqrt(0.25 * (a - c) ** 2 + b * b)
    hi, lo = mean + rad, mean - rad
    mixed = (hi > 0) & (lo < 0)
    w = jnp.where(mixed, hi / jnp.where(mixed, hi - lo, 1.0), 0.0)
    psd = lo >= 0
    return jnp.where(psd, a, w * (a - lo)), jnp.where(psd, b, w * b), jnp.where(psd, c, w * (c - lo))


def _finger_hold_step(hess, grad_v, jac, g, present, lam, inv_h, iters):
    r"""One finger's proximal step on a held disc, before its scale: (dq (2,), lam (3,)).

    $\min_{\delta} \nabla V \cdot \delta + \tfrac12 \delta^T (I/h + [H]_+) \delta$ s.t.
    $g + J \delta \ge 0$ over the finger's two angles: ``hess`` = (a, b, c) of the Lagrangian's
    Hessian H in them, ``grad_v`` (2,), J (3, 2) its links' and stop's gradients. The 2 x 2
    inverse in closed form (its determinant is at least $1/h^2$), the LCP by :func:`_pgs`. Written
    on scalars, like :func:`_pgs`'s sweeps: once vmapped each is a vector over the lanes (a 2 x 2
    ``dot`` per lane costs more, and rounds differently with the batch's width)."""
    pa, pb, pc = _positive_part_2x2(*hess)  # hess = (a, b, c)
    ma, mc = inv_h + pa, inv_h + pc
    det = ma * mc - pb * pb
    ia, ib, ic = mc / det, -pb / det, ma / det

    def times_inv(v0, v1):
        return ia * v0 + ib * v1, ib * v0 + ic * v1

    m_g = times_inv(grad_v[0], grad_v[1])
    m_j = [times_inv(jac[j, 0], jac[j, 1]) for j in range(3)]
    a = jnp.stack([jnp.stack([jac[j, 0] * m_j[k][0] + jac[j, 1] * m_j[k][1] for k in range(3)]) for j in range(3)])
    b = jnp.stack([g[j] - (jac[j, 0] * m_g[0] + jac[j, 1] * m_g[1]) for j in range(3)])
    lam = _pgs(a, b, lam, present, iters)
    dq = [-m_g[i] + m_j[0][i] * lam[0] + m_j[1][i] * lam[1] + m_j[2][i] * lam[2] for i in range(2)]
    return jnp.stack(dq), lam


def _hold_direction(q, lam, h, phase, design: Design, radius, options: CompleteOptions, live=True):
    r"""(dq, lam_new, g, present) of the proximal step of phase 0 (the disc held), without finger
    contact: the disc's (x, y) are not free, so the step is over the four angles alone, in the
    metric $I/h + [H_{\theta\theta}]_+$ ($H_{\theta\theta}$ the angles' block of the Lagrangian's
    Hessian), and the fingers, which only the disc couples, step apart (:func:`_finger_hold_step`).

    The limit $d \to \infty$ of :func:`_proximal_direction` takes the angles' block of $[H_L]_+$
    instead, which mixes in the curvature of the held coordinates; here each finger is a 2 x 2
    problem in closed form, a quarter of the six-coordinate step's cost (no ``eigh``, no 6 x 6
    solve, two LCPs of 3). The palm's multiplier is 0: with the disc held it bears nothing."""
    del phase, live  # its LCPs are swept in every lane
    # the links' own Hessians (not _closing_derivatives' lambda-weighted sum): each finger's block
    # takes its two links' terms alone, as scalars
    g4, jac4, hess4 = _link_distance_derivatives(q, design, radius)
    g_lin, present_lin, jac_lin = _linear_constraints(q, design, radius)
    present = jnp.concatenate([jnp.ones(4, bool), present_lin])
    g = jnp.where(present, jnp.concatenate([g4, g_lin]), 1.0)
    jac = jnp.concatenate([jac4, jac_lin]) * present[:, None]
    lam = jnp.where(present, lam, 0.0)
    grad_v, hess_v = jax.grad(potential_q)(q, design), jax.hessian(potential_q)(q, design)
    # finger f (left 0, right 1): angles 2f, 2f + 1, links 2f, 2f + 1, stop 5 + f; without finger
    # contact no constraint couples the fingers
    blocks = [slice(0, 2), slice(2, 4)]
    hess = jnp.stack([hess_v[b, b] - lam[b][0] * hess4[b][0][b, b] - lam[b][1] * hess4[b][1][b, b] for b in blocks])  # (2, 2, 2)
    own = lambda x: jnp.stack([jnp.concatenate([x[b], x[5 + f:6 + f]]) for f, b in enumerate(blocks)])  # noqa: E731  (2, 3, ...)
    jac_f = jnp.stack([rows[:, b] for rows, b in zip(own(jac), blocks)])  # (2, 3, 2)
    dq, lam_f = jax.vmap(_finger_hold_step, in_axes=(0, 0, 0, 0, 0, 0, None, None))(
        (hess[:, 0, 0], hess[:, 0, 1], hess[:, 1, 1]), grad_v[:4].reshape(2, 2), jac_f, own(g), own(present), own(lam), 1.0 / h, options.pgs_iters)
    lam_new = jnp.concatenate([lam_f[:, :2].reshape(4), jnp.zeros(1, q.dtype), lam_f[:, 2]])
    return jnp.concatenate([dq.reshape(4), jnp.zeros(2, q.dtype)]), lam_new, g, present


def _holds_apart(options: CompleteOptions) -> bool:
    """Whether phase 0 takes :func:`_hold_direction`: without finger contact (with it, the fingers
    can touch each other and phase 0 keeps the six-coordinate step)."""
    return not options.finger_contact


def _mirror_symmetric(design: Design):
    """Whether the design is its own mirror image (traced): the right finger's parameters equal
    the left's, and so do the stops (or both are absent)."""
    left, right = finger(design, 0), finger(design, 1)
    return jnp.all(jnp.stack([a == b for a, b in zip(left, right)])) & (design.stop_left == design.stop_right)


def _mirror_constraints(options: CompleteOptions) -> np.ndarray:
    """Each constraint's mirror image (CONSTRAINT_NAMES): link 1 <-> 3, 2 <-> 4, the stops, and
    the finger pairs 1-4 <-> 2-3 (1-3, 2-4 and the palm are their own)."""
    return np.asarray([2, 3, 0, 1, 4, 6, 5] + ([7, 9, 8, 10] if options.finger_contact else []))


def _mirror_step(q, dq, lam, design: Design, options: CompleteOptions):
    r"""(q, dq, lam) of a step made mirror-symmetric where the design is its own mirror image and q
    is within rounding of a mirror-symmetric state: $|x|$, $|\theta_1 - \theta_3|$ and
    $|\theta_2 - \theta_4|$ all at most $\epsilon^{0.7}$ (1.1e-11 in float64, 1.4e-5 in float32).
    There q is put on that state, and the step dq and the multipliers are averaged with their
    mirror images (so the step's x is 0 and both fingers move alike, bit for bit).

    In exact arithmetic a symmetric design's closing from x = 0 stays symmetric until phase 2's
    nudge (+x, :data:`AT_NUDGE`) breaks the symmetry on purpose, as the simulation's +x push does.
    In floating point the fingers' terms round differently (and the LCP's sweeps update the left
    links first), and at a symmetric saddle that asymmetry grew and chose the side before the
    nudge came: a change of the step's small solves turned 9 of the study grid's closings into
    their mirror images, 8 of them away from MuJoCo's grasp (``validate --grid``)."""
    tol = jnp.finfo(q.dtype).eps ** 0.7
    sym = _mirror_symmetric(design) & (jnp.abs(q[4]) <= tol) & (jnp.abs(q[0] - q[2]) <= tol) & (jnp.abs(q[1] - q[3]) <= tol)
    a, b = 0.5 * (q[0] + q[2]), 0.5 * (q[1] + q[3])
    q_sym = jnp.stack([a, b, a, b, jnp.zeros_like(a), q[5]])
    da, db = 0.5 * (dq[0] + dq[2]), 0.5 * (dq[1] + dq[3])
    dq_sym = jnp.stack([da, db, da, db, jnp.zeros_like(da), dq[5]])
    lam_sym = 0.5 * (lam + lam[_mirror_constraints(options)])
    return jnp.where(sym, q_sym, q), jnp.where(sym, dq_sym, dq), jnp.where(sym, lam_sym, lam)


def _closing_step(state: ClosingState, design: Design, radius, options: CompleteOptions, direction) -> ClosingState:
    """One proximal step of the closing (module docstring) in ``direction`` (:func:`_hold_direction`
    or :func:`_proximal_direction`, :func:`_stages`); a phase ends at rest or after max_steps."""
    dtype = state.q.dtype
    rest_tol = 0.7 * jnp.finfo(dtype).eps ** 0.5  # 1e-8 in float64, 2.4e-4 in float32: then Newton polishes
    k, k_phase, phase, q, lam, h, q0, level, status = state
    cap = _step_cap(level, options)
    h_max = jnp.where(level > 0, REFINED_H_MAX, H_MAX)
    q = q.at[4].add(jnp.where((phase == 2) & (k_phase == 0), options.nudge, 0.0))  # phase 2 starts nudged
    dq, lam_new, g, present = direction(q, lam, h, phase, design, radius, options, live=status == RUNNING)
    q, dq, lam_new = _mirror_step(q, dq, lam_new, design, options)
    size = jnp.max(jnp.abs(dq))
    scale = _step_scale(dq, g, present, design, options, cap)
    q_new = q + scale * dq
    finite = jnp.all(jnp.isfinite(q_new)) & jnp.all(jnp.isfinite(lam_new))
    q_new = jnp.where(finite, q_new, q)
    lam_new = jnp.where(finite, lam_new, jnp.where(present, lam, 0.0))
    # a step cut to the cap shrinks h to the step taken, a whole one doubles it; a step that the cap
    # cuts by less than rounding (|dq| = cap: h was cut to it last step) counts as whole, so that the
    # choice does not turn on the last bit, which differs between compiled programs
    h_new = jnp.where(scale < 1 - 64 * jnp.finfo(dtype).eps, h * scale, jnp.minimum(2 * h, h_max))
    wrapped = jnp.any(jnp.abs(q_new[:4]) > 2 * math.pi)
    at_rest = size < rest_tol
    timeout = k_phase + 1 >= options.max_steps
    # next phase at rest; the last phase (2) ends there; a timeout ends the closing; the rest
    # state of phase 1 waits for its check (after_rest_check), the nudge for phase 2's first step
    next_phase = phase + (at_rest & ~wrapped & finite)
    status = jnp.select(
        [wrapped, ~finite | (timeout & ~at_rest), at_rest & (phase == 2), at_rest & (phase == 1)],
        [ClosingStatus.WRAPPED, ClosingStatus.NOT_AT_REST, ClosingStatus.REST, AT_NUDGE],
        RUNNING,
    )
    h_new = jnp.where(next_phase != phase, cap, h_new)
    k_phase = jnp.where(next_phase != phase, 0, k_phase + 1)
    new = ClosingState(k + 1, k_phase, next_phase, q_new, lam_new, h_new, q0, level, status.astype(jnp.int32))
    return _refine_after_timeout(new, finite & timeout & ~at_rest & ~wrapped & (level < REFINE_LEVELS), options)


def _refine_after_timeout(state: ClosingState, again, options: CompleteOptions) -> ClosingState:
    """Where ``again``: the closing starts over from its start q0 with the step cap halved and its
    time step capped at REFINED_H_MAX (its steps go on counting); a slow crawl that ran out of steps
    at the coarser cap, or a cycle of large-h steps, comes to rest."""
    level = state.level + 1
    restart = closing_init(state.q0, options)._replace(k=state.k, h=_step_cap(level, options).astype(state.h.dtype), level=level)
    return jax.tree_util.tree_map(lambda a, b: jnp.where(again, a, b), restart, state)


def _stages(options: CompleteOptions):
    """[(direction, outside)] of the closing's stages, in order: a step of a stage is
    :func:`_closing_step` in its ``direction``, and a closing leaves it where ``outside(state)``.

    Where the fingers step apart on the held disc (:func:`_holds_apart`), phase 0 in
    :func:`_hold_direction` and the later phases in :func:`_proximal_direction` (a closing rerun
    after a timeout, :func:`_refine_after_timeout`, goes back to the first); else one stage.
    """
    if not _holds_apart(options):
        return [(_proximal_direction, lambda st: st.phase < 0)]  # never outside
    return [(_hold_direction, lambda st: st.phase != 0), (_proximal_direction, lambda st: st.phase == 0)]


def _closing_loop(q0, design: Design, radius, options: CompleteOptions):
    """The closing's descent (q, lam, steps, status): phase 0 holds the disc (conform closing),
    phase 1 lets it go, phase 2 starts after the nudge; a phase ends at rest or after max_steps.

    A round: each stage's ``while_loop`` (:func:`_stages`) to the end, the rest state of phase 1
    or the stage's end, then :func:`after_rest_check`. Four rounds (phase 2 after a failed check,
    and the same again after a rerun). A ``fori_loop`` of rounds, not ``while_loop``s in a row,
    which compiled each step again: 6.7 s against 2.5 s for this kernel of 4 lanes. The pools
    (:func:`closings`) run the same stages, each in a program of its own.
    """

    def stage(_, state):
        for direction, outside in _stages(options):
            step = lambda st, direction=direction: _closing_step(st, design, radius, options, direction)  # noqa: E731
            state = jax.lax.while_loop(lambda st, outside=outside: (st.status == RUNNING) & ~outside(st), step, state)
        return state._replace(status=after_rest_check(state, design, radius, options))

    # two rounds per refinement level: a closing rerun after a timeout (REFINE_LEVELS) may meet a
    # saddle again; a round after the end is a no-op (its while_loops do not start)
    state = jax.lax.fori_loop(0, 2 * (REFINE_LEVELS + 1), stage, closing_init(q0, options))
    return state.q, state.lam, state.k, state.status


def _burst(step, finished, state, burst: int):
    """At most ``burst`` more ``step``s of ``state`` until ``finished`` (a finished state is returned unchanged)."""
    return jax.lax.while_loop(lambda c: ~finished(c[1]) & (c[0] < burst), lambda c: (c[0] + 1, step(c[1])), (jnp.asarray(0), state))[1]


def closing_advance(state: ClosingState, design: Design, radius, options: CompleteOptions, burst: int, stage: int = 0) -> ClosingState:
    """At most ``burst`` more steps of a running closing in its ``stage`` (:func:`_stages`; a
    finished one, or one outside the stage, is returned unchanged).

    Steps are :func:`_closing_step`, so a closing advanced in bursts, each stage while it has
    lanes (with :func:`after_rest_check` applied where it stops AT_NUDGE), ends exactly where
    :func:`_closing_loop` ends.
    """
    direction, outside = _stages(options)[stage]
    step = lambda st: _closing_step(st, design, radius, options, direction)  # noqa: E731
    return _burst(step, lambda st: (st.status != RUNNING) | outside(st), state, burst)


#: The smallest margin (:func:`reduced_hessian_margin`) and contact force (T) of a rest state that
#: ends the closing without the nudge. On 1024 grid points the rest states of phase 1 have margins
#: down to 0.002 (each came back from the nudge, to 1.3e-7) and the saddles up to -0.004 (each
#: left it): the threshold sits in that gap.
STRICT_MARGIN, STRICT_FORCE = 1e-3, 1e-6


def rest_is_strict_minimum(q, lam, design: Design, radius, options: CompleteOptions = CompleteOptions()):
    r"""Whether the rest state (q, lam) is a strict local minimum of V on g >= 0, with margin.

    Strict complementarity (every constraint within 1e-4 (1 + O_r) of contact pushes with at least
    STRICT_FORCE) and a reduced Hessian $Z^T H_L Z$ on the active constraints' null space with
    smallest eigenvalue above STRICT_MARGIN (:func:`reduced_hessian_margin`). The second-order
    sufficient conditions then hold, so the descent from a nearby state (the nudge, 1e-3) returns to
    it: the nudge is there to leave saddles, the symmetric rest states that are unstable in x."""
    g, present = constraints(q, design, radius, options)
    near = _in_contact(g, present, radius)
    active = near & (lam > 0)  # :func:`_active_of`, from these g
    strict = jnp.all(jnp.where(near, lam > STRICT_FORCE, True))
    lam = jnp.where(active, lam, 0.0)
    # the closing step's derivatives (closed form without finger contact), not the evaluation's
    # every-constraint Hessians: the same margin at a fraction of the cost
    _, _, jac, h_g = _closing_derivatives(q, lam, design, radius, options)
    margin = _margin_of(jax.hessian(potential_q)(q, design) - h_g, jac, lam, active)
    return strict & (margin > STRICT_MARGIN)


def after_rest_check(state: ClosingState, design: Design, radius, options: CompleteOptions = CompleteOptions()):
    """The status after a closing stops: AT_NUDGE becomes REST at a strict local minimum
    (:func:`rest_is_strict_minimum`), else RUNNING (phase 2, nudged); any other status is kept."""
    sg = jax.lax.stop_gradient
    strict = rest_is_strict_minimum(sg(state.q), sg(state.lam), jax.tree_util.tree_map(sg, design), sg(radius), options)
    return jnp.where(state.status == AT_NUDGE, jnp.where(strict, ClosingStatus.REST, RUNNING), state.status).astype(jnp.int32)


def start_is_feasible(design: Design, radius, start, options: CompleteOptions = CompleteOptions()):
    """True where the disc at ``start`` clears the palm and the open fingers (g >= 0)."""
    q0 = jnp.concatenate([open_angles(design), jnp.asarray(start)])
    g, present = constraints(q0, design, radius, options)
    return jnp.all(jnp.where(present, g >= 0, True)) & jnp.all(jnp.isfinite(q0))


def closing_start(design: Design, radius, start, options: CompleteOptions):
    """(q0, ok): the open pose with the disc at ``start``; an infeasible start is replaced by a far one (ok False)."""
    dtype = radius.dtype
    start = jnp.asarray(start, dtype)
    ok = start_is_feasible(design, radius, start, options)
    q0 = jnp.concatenate([open_angles(design), jnp.where(ok, start, jnp.stack([0.0 * radius, 3 * radius + design.l1 + design.l2 + design.base]))])
    return q0, ok


def _first_phase(options: CompleteOptions) -> int:
    return 0 if options.closing == "conform" else 1


def closing(design: Design, radius, start, options: CompleteOptions = CompleteOptions()):
    """The closing process from the open pose with the disc at ``start``: (q, lam, steps, status).

    Unpolished end point of the descent (see the module docstring); ``status`` indexes
    :data:`CLOSING_STATUSES`.
    """
    q0, ok = closing_start(design, radius, start, options)
    q, lam, steps, status = _closing_loop(q0, design, radius, options)
    return q, lam, steps, jnp.where(ok, status, ClosingStatus.INVALID_START).astype(jnp.int32)


# ----------------------------------------------------------------------------- active-set Newton


def _kkt_value(z, active, g, jac, design):
    """The KKT system's value from the constraints g and their Jacobian at q = z[:6]: the
    stationarity rows, then g on the active constraints and lambda on the inactive ones."""
    q, lam = z[:6], z[6:]
    stat = jax.grad(potential_q)(q, design) - jac.T @ jnp.where(active, lam, 0.0)
    return jnp.concatenate([stat, jnp.where(active, g, lam)])


def _kkt_system(z, active, design, radius, options):
    gfun = lambda w: constraints(w, design, radius, options)[0]  # noqa: E731
    g, jac = value_and_jacfwd(gfun, z[:6])
    return _kkt_value(z, active, g, jac, design)


def _kkt_trial(z, active, design, radius, options):
    """:func:`_kkt_system`'s value where the Newton step's line search tries a point: without finger
    contact from the links' closed-form Jacobian (:func:`constraint_derivatives`, whose Hessians
    the program drops unused), else the same forward mode."""
    if options.finger_contact:
        return _kkt_system(z, active, design, radius, options)
    d = constraint_derivatives(z[:6], design, radius, options)
    return _kkt_value(z, active, d.g, d.jac, design)


def _kkt_and_jacobian(z, active, design, radius, options):
    r""":func:`_kkt_system` at z = (q, lam) and its Jacobian, assembled from the constraints' derivatives:

    $$\begin{pmatrix} \nabla^2 V - \sum_{j \in A} \lambda_j \nabla^2 g_j & -J_A^T \\ J_A & 0 \\ 0 & I_{\bar A} \end{pmatrix}$$

    (rows: stationarity, active constraints, inactive multipliers). The same matrix as forward
    mode over the whole system, which nests a ``jacfwd`` of the constraints in 6 + m tangents.
    """
    q, lam = z[:6], z[6:]
    lam_a = jnp.where(active, lam, 0.0)
    g, _, jac, h_g = _closing_derivatives(q, lam_a, design, radius, options, mask_present=False)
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
    fun = lambda v: _kkt_trial(v, active, design, radius, options)  # noqa: E731

    def merit_of(r):
        m = r @ r
        return jnp.where(jnp.isfinite(m), m, jnp.inf)

    r_w, jac = _kkt_and_jacobian(w, active, design, radius, options)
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
    _, feas_tol = tolerances(z.dtype)
    lam = z[6:]
    g, present = constraints(z[:6], design, radius, options)
    neg = active & (lam < 0) & (i > 0)
    viol = present & ~active & (g < -feas_tol) & (i > 0)
    j_drop = jnp.argmin(jnp.where(neg, lam, jnp.inf))
    j_add = jnp.argmin(jnp.where(viol, g, jnp.inf))
    drop, add = jnp.any(neg), ~jnp.any(neg) & jnp.any(viol)
    active = jnp.where(drop, active.at[j_drop].set(False), jnp.where(add, active.at[j_add].set(True), active))
    z = z.at[6 + j_drop].set(jnp.where(drop, 0.0, z[6 + j_drop]))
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


def solve_advance(st: SolveState, design, radius, options, burst: int) -> SolveState:
    """At most ``burst`` more :func:`solve_tick` steps of an unfinished solve."""
    return _burst(lambda s: solve_tick(s, design, radius, options), lambda s: s.done, st, burst)


# ----------------------------------------------------------------------------- evaluation


class CompleteEquilibria(NamedTuple):
    """Candidate equilibria of the complete model (leading axis: candidate slot; slot 0 = the closing's end).

    q                 (6,) th1..th4 (rad), x, y (r1)
    position, theta   (2,), (4,) the same, split
    active            (m,) constraints in contact (see ``CONSTRAINT_NAMES``)
    multipliers       (m,) lambda_j >= 0 (0 where inactive)
    link_forces       (4,) contact forces on links 1..4, units of T
    palm_force        units of T
    stop_torques      (2,) left, right, units of T r1
    finger_forces     (4,) finger-finger forces of pairs 1-3, 1-4, 2-3, 2-4 (0 without finger_contact)
    contact_lengths   (4,) distance from each link's joint to its closest point to the disc centre
    ends              (4,) where on its capsule each link is closest: ContactEnd.INSIDE, ContactEnd.NEAR_END (joint), ContactEnd.FAR_END (tip / knuckle)
    outcome           index into ``COMPLETE_OUTCOMES``
    stable            a strict local minimum (second-order sufficient conditions)
    converged         the KKT system is solved to tolerance
    unique            stable and not a repeat of an earlier slot
    stability_margin  smallest eigenvalue of the reduced Hessian of the Lagrangian (vertex: smallest multiplier)
    stiffness         (2, 2) grasp stiffness K_g of the disc, units of T / r1 (:func:`grasp_stiffness`)
    Q_k               det K_g (NaN where the fingers' passive stiffness is not defined)
    potential         V, units of T r1
    residual          max |KKT residual|
    fingers_collide   links of opposite fingers come closer than 2t
    immobilized       stable, and no load on the disc moves it below a threshold (:func:`holding_forces`)
    holding_force     (4,) H for +x, -x, +y and the minimum over directions, units of T (0 unless immobilized)
    margins           (2m + 1,) the quantities whose sign keeps this point a stable equilibrium: the active
                      multipliers (T, T r1), the inactive constraints' slacks g_j (r1, rad) and the
                      stability margin (``inf`` where not applicable); all > 0 at a stable point, and
                      the one that reaches 0 first ends the grasp's branch (``optimize``'s max-radius)
    """

    q: jnp.ndarray
    position: jnp.ndarray
    theta: jnp.ndarray
    active: jnp.ndarray
    multipliers: jnp.ndarray
    link_forces: jnp.ndarray
    palm_force: jnp.ndarray
    stop_torques: jnp.ndarray
    finger_forces: jnp.ndarray
    contact_lengths: jnp.ndarray
    ends: jnp.ndarray
    outcome: jnp.ndarray
    stable: jnp.ndarray
    converged: jnp.ndarray
    unique: jnp.ndarray
    stability_margin: jnp.ndarray
    stiffness: jnp.ndarray
    Q_k: jnp.ndarray
    potential: jnp.ndarray
    residual: jnp.ndarray
    fingers_collide: jnp.ndarray
    immobilized: jnp.ndarray
    holding_force: jnp.ndarray
    margins: jnp.ndarray


def _gauss_solve(m, b):
    """m x = b by Gaussian elimination with partial pivoting (m small, static size).

    Used instead of ``jnp.linalg.solve`` inside the complete model's batched evaluation: with
    LAPACK's LU there, batches of 256 points and more hung XLA's CPU runtime (every thread
    idle, the result never ready; JAX 0.10.2, 2 cores). A singular m gives non-finite values.
    Column j is eliminated in step j of a ``fori_loop``, and row j substituted back in step
    n - 1 - j: the same operations as written out for each j, bit for bit, in a program a
    fraction of the size (13 x 13, 4096 lanes: compiled in 0.37 s against 1.6-1.8 s, run alike).
    """
    n = m.shape[0]
    rows = jnp.arange(n)

    def eliminate(j, a):
        piv = jnp.argmax(jnp.where(rows >= j, jnp.abs(a[:, j]), -1.0))
        a = a[rows.at[j].set(piv).at[piv].set(j)]
        return a - jnp.where(rows[:, None] > j, a[:, j][:, None] / a[j, j], 0.0) * a[j][None, :]

    a = jax.lax.fori_loop(0, n, eliminate, jnp.concatenate([m, b.reshape(n, -1)], axis=1))

    def substitute(i, x):
        j = n - 1 - i
        return x.at[j].set((a[j, n:] - a[j, :n] @ x) / a[j, j])

    return jax.lax.fori_loop(0, n, substitute, jnp.zeros_like(a[:, n:])).reshape(b.shape)


def grasp_stiffness(q, multipliers, active, design: Design, radius, options: CompleteOptions = CompleteOptions(), derivs=None):
    r"""Grasp stiffness $K_g$ (2, 2) of the disc at a KKT point, units of T / r1, and whether it is defined.

    MODEL.md section 6 in the complete model: the Hessian of $V$ felt by the disc when the
    fingers follow it on their active link (and finger-finger) contacts, $g_F(\theta, p) = 0$;
    as in the study the palm and the stops are supports, not part of $K_g$ ("for a five-point
    grasp it is still the fingers' Hessian"). The link forces that balance the tendon alone
    solve $A_\theta^T \tilde\lambda = \nabla_\theta V$ ($A = \partial g_F/\partial q$); with
    $H = \nabla^2 V - \sum_j \tilde\lambda_j \nabla^2 g_j$ the fingers settle in the least
    energy for a disc displacement:
    $$\begin{pmatrix} H_{\theta\theta} & A_\theta^T \\ A_\theta & 0 \end{pmatrix}
      \begin{pmatrix} X \\ M \end{pmatrix} = -\begin{pmatrix} H_{\theta p} \\ A_p \end{pmatrix},\qquad
      K_g = \begin{pmatrix} X \\ I \end{pmatrix}^T H \begin{pmatrix} X \\ I \end{pmatrix}.$$
    With all four links in contact $X = \partial\theta/\partial p$ of the tangent construction,
    $\tilde\lambda$ are the tendon forces and $K_g$ is exactly the study's Hessian of
    $V(\theta(p))$, stops and palm included (tested). Not defined (``ok`` False, NaN) where the
    link contacts alone cannot balance the tendon (a stop holds a finger that touches the
    disc with fewer than two links) or the system is singular (a free finger direction of
    zero curvature). ``derivs``: :func:`constraint_derivatives` at q, if the caller has them.
    """
    dtype = q.dtype
    m = _n_constraints(options)
    derivs = constraint_derivatives(q, design, radius, options) if derivs is None else derivs
    idx = jnp.arange(m)
    follow = active & ((idx < 4) | (idx >= 7))
    jac = derivs.jac * follow[:, None]
    a_th, a_p = jac[:, :4], jac[:, 4:]
    dv = jax.grad(potential_q)(q, design)[:4]
    off = jnp.diag(jnp.where(follow, 0.0, 1.0).astype(dtype))
    finite = jnp.all(jnp.isfinite(jac)) & jnp.all(jnp.isfinite(dv))

    def solve(m, b, ok):
        eye = jnp.eye(m.shape[0], dtype=dtype)
        return _gauss_solve(jnp.where(ok, m, eye), jnp.where(ok, b, 0.0))

    lam = solve(a_th @ a_th.T + off, a_th @ dv, finite)
    balance = jnp.max(jnp.abs(a_th.T @ lam - dv))
    h = jax.hessian(potential_q)(q, design) - weighted_hessian(lam, derivs)
    h = 0.5 * (h + h.T)
    kkt = jnp.block([[h[:4, :4], a_th.T], [a_th, off]])
    rhs = -jnp.concatenate([h[:4, 4:], a_p])
    finite = finite & jnp.all(jnp.isfinite(kkt)) & jnp.all(jnp.isfinite(rhs))
    sol = solve(kkt, rhs, finite)
    # a singular system gives non-finite values or a solution that does not solve it
    err = jnp.max(jnp.abs(kkt @ sol - rhs))
    scale = 1.0 + jnp.max(jnp.abs(rhs))
    ok = finite & jnp.all(jnp.isfinite(sol)) & (err < 1e-8 * scale) & (balance < 1e-8 * (1.0 + jnp.max(jnp.abs(dv))))
    sol = jnp.where(ok, sol, 0.0)
    proj = jnp.concatenate([sol[:4], jnp.eye(2, dtype=dtype)])
    k = proj.T @ h @ proj
    return jnp.where(ok, 0.5 * (k + k.T), jnp.nan), ok


def reduced_hessian_margin(q, multipliers, active, design, radius, options: CompleteOptions = CompleteOptions(), derivs=None):
    r"""Smallest eigenvalue of $Z^T(\nabla^2 V - \sum_j \lambda_j\nabla^2 g_j)Z$, Z a basis of the
    null space of the active gradients (no null space: the smallest active multiplier).
    ``derivs``: :func:`constraint_derivatives` at q, if the caller has them."""
    derivs = constraint_derivatives(q, design, radius, options) if derivs is None else derivs
    lam = jnp.where(active, multipliers, 0.0)
    h_l = jax.hessian(potential_q)(q, design) - weighted_hessian(lam, derivs)
    return _margin_of(h_l, derivs.jac, lam, active)


def _margin_of(h_l, jac, lam, active):
    """:func:`reduced_hessian_margin` from the Lagrangian's Hessian h_l (6, 6), the constraints'
    Jacobian (m, 6) and the active multipliers lam (zero off the active set)."""
    jac = jax.lax.stop_gradient(jac * active[:, None])
    _, s, vt = jnp.linalg.svd(jac, full_matrices=True)
    s = jnp.concatenate([s, jnp.zeros(6 - s.shape[0], s.dtype)]) if s.shape[0] < 6 else s[:6]
    null = s <= 1e-8 * jnp.maximum(jnp.max(s), 1.0)
    red = vt @ (0.5 * (h_l + h_l.T)) @ vt.T
    big = 1e3 * (1.0 + jnp.max(jnp.abs(red)))
    red = jnp.where(null[:, None] & null[None, :], red, 0.0) + jnp.diag(jnp.where(null, 0.0, big))
    eig = jnp.linalg.eigvalsh(red)[0]
    return jnp.where(jnp.any(null), eig, jnp.min(jnp.where(active, lam, jnp.inf)))


def holding_forces(q, multipliers, active, design: Design, radius, options: CompleteOptions = CompleteOptions(), derivs=None):
    r"""Immobilization and holding forces of a KKT point (MODEL.md section 6 in the complete model).

    Returns ``(immobilized, H)``: H (4,) for +x, -x, +y (out of the hand) and the minimum over all
    directions, units of T (0 unless immobilized; ``inf``: that direction never breaks the grasp).

    An external force $w$ (T) on the disc, with $q$ held where it is ("the object does not move
    before that"), is balanced when $\nabla V(q) = G\lambda + E w$, $G = (\nabla g_j)_{j \in A}$
    (6, |A|), $E = (0_{2\times4}, I_2)^T$. The disc is **immobilized** when every $w$ is balanced
    so: $E$ lies in the range of $G$ (no motion the active contacts allow moves the disc), $G$ has
    full column rank (the multipliers are unique: no sensitivity above $10^6$) and every active
    multiplier is positive. Then
    $\lambda(w) = \lambda_0 + S w$, $S = -(G^TG)^{-1}G^TE$, and $w = s\,d$ holds until the first
    multiplier (a link, palm or finger force, or a stop torque) reaches zero:
    $H(d) = \min_{j: S_j d < 0} \lambda_{0j} / (-S_j d)$, $H_{min} = \min_j \lambda_{0j} / |S_j|$
    (the largest circle of loads inside the polygon $\lambda_0 + S w \ge 0$).
    With all four links in contact this is the study's definition: the unstopped fingers' rows fix
    their forces, and a stopped finger's proximal force $f_1 = f_a + \lambda_L / c_1$ is its
    multiplier here (tested against :func:`gripdesign.analyze`). ``derivs``: :func:`constraint_derivatives`
    at q, if the caller has them.
    """
    dtype = q.dtype
    m = _n_constraints(options)
    # alone, only the Jacobian (constraint_derivatives would build every Hessian to discard it)
    jac = jax.jacfwd(lambda w: constraints(w, design, radius, options)[0])(q) if derivs is None else derivs.jac
    g = (jac * active[:, None]).T  # (6, m), inactive columns zero
    e = jnp.concatenate([jnp.zeros((4, 2), dtype), jnp.eye(2, dtype=dtype)])
    gram = g.T @ g + jnp.diag(jnp.where(active, 0.0, 1.0).astype(dtype))
    finite = jnp.all(jnp.isfinite(gram))
    sens = -_gauss_solve(jnp.where(finite, gram, jnp.eye(m, dtype=dtype)), jnp.where(finite, g.T @ e, 0.0))  # (m, 2)
    # dependent active gradients (a redundant active set, where the multipliers are not unique)
    # leave a near-zero pivot: the sensitivities blow up (written-out elimination, no LAPACK call:
    # LAPACK calls in the batched evaluation have hung XLA:CPU here, see _gauss_solve)
    full_rank = finite & jnp.all(jnp.isfinite(sens)) & (jnp.max(jnp.abs(jnp.where(jnp.isfinite(sens), sens, 0.0))) < 1e6)
    sens = jnp.where(full_rank, sens, 0.0)
    in_range = jnp.max(jnp.abs(g @ sens + e)) < 1e-8
    lam = jnp.where(active, multipliers, 0.0)
    stable = jnp.all(jnp.where(active, lam > 0, True)) & jnp.any(active)
    immobilized = full_rank & in_range & stable
    sens = jnp.where(immobilized & active[:, None], sens, 0.0)
    dirs = jnp.asarray([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0]], dtype)
    rate = sens @ dirs.T  # (m, 3): d lambda / d s along each direction
    binding = rate < -1e-12
    h_dir = jnp.min(jnp.where(binding, lam[:, None] / jnp.where(binding, -rate, 1.0), jnp.inf), axis=0)
    size = jax.vmap(safe_norm)(sens)
    some = size > 1e-12
    h_min = jnp.min(jnp.where(some, lam / jnp.where(some, size, 1.0), jnp.inf))
    return immobilized, jnp.where(immobilized, jnp.concatenate([h_dir, h_min[None]]), 0.0)


def _evaluate(z, active, present_slot, design, radius, options):
    dtype = z.dtype
    residual_tol, feas_tol = tolerances(dtype)
    m = _n_constraints(options)
    r = _kkt_system(jax.lax.stop_gradient(z), active, jax.lax.stop_gradient(design), jax.lax.stop_gradient(radius), options)
    res = jnp.max(jnp.abs(r))
    scale = 1.0 + radius + design.l1 + design.l2
    converged = present_slot & jnp.isfinite(res) & (res < 10 * residual_tol * scale)
    z = jnp.where(converged, z, jax.lax.stop_gradient(jnp.where(jnp.isfinite(z), z, 0.0)))
    # dz/dxi = -(dr/dz)^{-1} dr/dxi at the solved KKT point: one linear solve, no unrolled Newton
    z = implicit_root(functools.partial(_kkt_system, options=options), solve_dense, z, converged, active, design, radius)
    q, lam = z[:6], jnp.where(active, z[6:], 0.0)
    derivs = constraint_derivatives(q, design, radius, options)  # shared by the margin, K_g and H
    g, present = derivs.g, derivs.present
    inactive_ok = jnp.all(jnp.where(present & ~active, g >= -feas_tol, True))
    active_ok = jnp.all(jnp.where(active, present & (lam > 0), True))
    starts, ends = link_segments(q, design)
    _, s = jax.vmap(_point_segment, in_axes=(None, 0, 0))(q[4:], starts, ends)
    l1l, l2l, l1r, l2r = _finger_lengths(design)
    lengths = jnp.stack([l1l, l2l, l1r, l2r])
    end_code = jnp.where(s <= 0, ContactEnd.NEAR_END, jnp.where(s >= 1, ContactEnd.FAR_END, ContactEnd.INSIDE)).astype(jnp.int32)
    pairs = [(0, 2), (0, 3), (1, 2), (1, 3)]
    sg = jax.lax.stop_gradient
    gap = jnp.min(jnp.stack([segment_distance(sg(starts[a]), sg(ends[a]), sg(starts[b]), sg(ends[b])) for a, b in pairs]))
    collide = gap < 2 * design.thickness - feas_tol
    feasible = inactive_ok & active_ok & ~(options.reject_collisions & collide)
    margin = reduced_hessian_margin(q, lam, active, design, radius, options, derivs=derivs)
    stable = converged & feasible & (margin > 1e-10) & jnp.any(active)
    k_g, k_ok = grasp_stiffness(q, lam, active, design, radius, options, derivs=derivs)
    q_k = jnp.where(k_ok, det2(k_g), jnp.nan)
    immobilized, holding = holding_forces(q, lam, active, design, radius, options, derivs=derivs)
    immobilized = immobilized & stable
    links_on = active[:4]
    study_like = jnp.all(links_on) & jnp.all(end_code == ContactEnd.INSIDE)
    if m > 7:
        study_like = study_like & ~jnp.any(active[7:])
    n_cons = jnp.sum(active[4:7].astype(jnp.int32))
    outcome = jnp.select(
        [~stable, study_like & (n_cons >= 2), study_like & active[4], study_like & (n_cons == 1), study_like],
        [Outcome.FAILED, Outcome.IMMOBILIZED, Outcome.FIVE_POINT, Outcome.ON_STOP, Outcome.FOUR_POINT],
        Outcome.OTHER_GRASP,
    ).astype(jnp.int32)
    finger = lam[7:] if m > 7 else jnp.zeros(4, dtype)
    return CompleteEquilibria(
        q=q,
        position=q[4:],
        theta=q[:4],
        active=active,
        multipliers=lam,
        link_forces=lam[:4],
        palm_force=lam[4],
        stop_torques=lam[5:7],
        finger_forces=finger,
        contact_lengths=s * lengths,
        ends=end_code,
        outcome=outcome,
        stable=stable,
        converged=converged,
        unique=stable,
        stability_margin=margin,
        stiffness=k_g,
        Q_k=q_k,
        potential=potential_q(q, design),
        residual=res,
        fingers_collide=collide,
        immobilized=immobilized,
        holding_force=jnp.where(immobilized, holding, 0.0),
        margins=jnp.concatenate([jnp.where(active, lam, jnp.inf), jnp.where(present & ~active, g, jnp.inf), margin[None]]),
    )


def solve_from(q, lam, active, design: Design, radius, options: CompleteOptions = CompleteOptions(), present=True):
    """Polish (q, lam, active) into a KKT point by the active-set Newton method and evaluate it."""
    sg = jax.lax.stop_gradient
    d0, r0 = jax.tree_util.tree_map(sg, design), sg(radius)
    z, act = active_set_solve(sg(q), sg(lam), active, d0, r0, options)
    return _evaluate(z, act, jnp.asarray(present), design, radius, options)


def _in_contact(g, present, radius):
    """The constraints within 1e-4 (1 + O_r) of contact: a rest state's candidates for its active set."""
    return present & (g < 1e-4 * (1.0 + radius))


def _active_of(q, lam, design, radius, options):
    g, present = constraints(q, design, radius, options)
    return _in_contact(g, present, radius) & (lam > 0)


def grasp_from_start(design: Design, radius, start, options: CompleteOptions = CompleteOptions()):
    """Closing process from ``start`` and its polished end point: (CompleteEquilibria of one slot, steps, closing status)."""
    sg = jax.lax.stop_gradient
    d0, r0 = jax.tree_util.tree_map(sg, design), sg(radius)
    q, lam, steps, status = closing(d0, r0, sg(start), options)
    active = _active_of(q, lam, d0, r0, options)
    eq = solve_from(q, lam, active, design, radius, options, present=status == ClosingStatus.REST)
    return eq, steps, status


# ----------------------------------------------------------------------------- analysis


class CompleteAnalysis(NamedTuple):
    """The grasp of the complete model for one start (or a batch: leading axes = the input shape).

    The grasp is the end of the closing process from ``start`` (MODEL.md section 9);
    ``equilibria`` also lists the KKT points found from the study model's candidates.

    outcome          index into ``COMPLETE_OUTCOMES`` (the study's, or other_grasp, or failed)
    status           index into ``STATUSES`` (converged, invalid, not_converged)
    converged        status == converged
    closing_status   index into ``CLOSING_STATUSES`` (rest, wrapped, not_at_rest, invalid_start)
    closing_steps    descent steps taken
    start            (2,) the disc's start position
    position, theta  the grasp (NaN when failed)
    active           (m,) constraints in contact
    link_forces      (4,) contact forces on links 1..4 (T); palm_force (T); stop_torques (2,) (T r1)
    finger_forces    (4,) finger-finger forces
    contact_lengths  (4,) closest point of each link to the disc centre, from its joint
    ends             (4,) ContactEnd.INSIDE / ContactEnd.NEAR_END / ContactEnd.FAR_END per link (a fingertip contact is ContactEnd.FAR_END of link 2 or 4)
    potential        V (T r1); stability_margin; fingers_collide
    stiffness, Q_k   (2, 2) grasp stiffness K_g (T / r1) and det K_g (:func:`grasp_stiffness`)
    immobilized      the grasp is immobilized: no load on the disc moves it until it exceeds the holding force
                     (the study's ``immobilized`` outcome, and also grasps with lifted or fingertip contacts)
    holding_force    (4,) holding force for +x, -x, +y and the minimum over directions, T (0 unless immobilized)
    margins          (2m + 1,) the grasp's sign margins (:class:`CompleteEquilibria`; NaN when failed)
    best             index in ``equilibria`` of the lowest-V stable equilibrium found (-1: none)
    any_stable       a stable equilibrium exists among those found
    equilibria       :class:`CompleteEquilibria`, slot 0 = the closing's end, then one per study candidate
    """

    outcome: jnp.ndarray
    status: jnp.ndarray
    converged: jnp.ndarray
    closing_status: jnp.ndarray
    closing_steps: jnp.ndarray
    start: jnp.ndarray
    position: jnp.ndarray
    theta: jnp.ndarray
    active: jnp.ndarray
    link_forces: jnp.ndarray
    palm_force: jnp.ndarray
    stop_torques: jnp.ndarray
    finger_forces: jnp.ndarray
    contact_lengths: jnp.ndarray
    ends: jnp.ndarray
    potential: jnp.ndarray
    stability_margin: jnp.ndarray
    fingers_collide: jnp.ndarray
    stiffness: jnp.ndarray
    Q_k: jnp.ndarray
    immobilized: jnp.ndarray
    holding_force: jnp.ndarray
    margins: jnp.ndarray
    best: jnp.ndarray
    any_stable: jnp.ndarray
    equilibria: CompleteEquilibria


def study_seeds(eq, options: CompleteOptions = CompleteOptions()):
    """The study model's candidates ``eq`` (:class:`gripdesign.Equilibria`, or the
    :class:`gripdesign._analyze.StudyCandidates` of ``analyze_for_seeds``, of one configuration) as
    seeds of the complete model: (q (k, 6), lam (k, m), active (k, m), present (k,)).

    Each starts with all four links in contact plus the study's active palm/stops; the
    active-set rounds then drop a link whose force is negative (it lifts off).
    """
    m = _n_constraints(options)
    dtype = eq.position.dtype
    k = eq.position.shape[0]
    q = jnp.concatenate([eq.theta, eq.position], axis=1)
    lam = jnp.concatenate([eq.contact_forces, eq.palm_force[:, None], eq.stop_torques, jnp.zeros((k, m - 7), dtype)], axis=1)
    study_active = jnp.asarray(ACTIVE_CONSTRAINTS)[eq.active_set]  # (k, 3): palm, left stop, right stop
    active = jnp.concatenate([jnp.ones((k, 4), bool), study_active, jnp.zeros((k, m - 7), bool)], axis=1)
    ok = solved_candidates(eq)
    return jnp.where(ok[:, None], q, 0.0), jnp.where(jnp.isfinite(lam), lam, 0.0), active, ok


def solved_candidates(eq):
    """Which of the study's candidates ``eq`` (leading axes ..., k) :func:`study_seeds` seeds from: the
    solved ones (``OK`` or ``INFEASIBLE``) with a finite configuration. Numpy or JAX arrays alike
    (numpy ones in numpy: a jnp op on them compiles a program of its own)."""
    xp = np if isinstance(eq.theta, np.ndarray) else jnp
    solved = (eq.status == CandidateStatus.OK) | (eq.status == CandidateStatus.INFEASIBLE)
    return solved & xp.all(xp.isfinite(eq.theta), axis=-1) & xp.all(xp.isfinite(eq.position), axis=-1)


def analyze_complete_point(design: Design, radius, start, options: CompleteOptions = CompleteOptions(), study=None) -> CompleteAnalysis:
    """Pure kernel: the complete model's grasp of one design for one radius and disc start.

    ``study``: the study model's :class:`gripdesign.Equilibria` of this configuration (seeds of
    the search), computed here when ``None``.
    """
    sg = jax.lax.stop_gradient
    d0, r0 = jax.tree_util.tree_map(sg, design), sg(radius)
    ended = closing(d0, r0, sg(jnp.asarray(start, r0.dtype)), options)
    if study is None:
        study = equilibria(d0, r0, options.study)
    return analysis_from_closing(design, radius, start, ended, study, options)


def slot_seeds(design: Design, radius, ended, study, options: CompleteOptions = CompleteOptions()):
    """Seeds (q, lam, active, present) of the 1 + k candidate slots: slot 0 the closing's end
    (``ended`` = (q, lam, steps, status) of :func:`closing`), then the study's candidates ``study``."""
    sg = jax.lax.stop_gradient
    d0, r0 = jax.tree_util.tree_map(sg, design), sg(radius)
    qc, lc, _, cstatus = ended
    q, lam, active, present = study_seeds(jax.tree_util.tree_map(sg, study), options)
    q = jnp.concatenate([qc[None], q])
    lam = jnp.concatenate([lc[None], lam])
    active = jnp.concatenate([_active_of(qc, lc, d0, r0, options)[None], active])
    present = jnp.concatenate([(cstatus == ClosingStatus.REST)[None], present])
    return q, lam, active, present


def _blank(eq: CompleteEquilibria) -> CompleteEquilibria:
    """The values of a slot without a seed: NaN, False and 0, outcome FAILED."""
    e = jax.tree_util.tree_map(lambda a: jnp.full_like(a, jnp.nan) if jnp.issubdtype(a.dtype, jnp.floating) else jnp.zeros_like(a), eq)
    return e._replace(outcome=jnp.full_like(eq.outcome, Outcome.FAILED))


def analysis_from_closing(design: Design, radius, start, ended, study, options: CompleteOptions = CompleteOptions()) -> CompleteAnalysis:
    """The rest of :func:`analyze_complete_point` once the closing has ended: ``ended`` = (q, lam, steps,
    status) of :func:`closing`, ``study`` the study model's equilibria (the other seeds)."""
    q, lam, active, present = slot_seeds(design, radius, ended, study, options)
    # one vmap over the slots: one compiled solver
    eq = jax.vmap(solve_from, in_axes=(0, 0, 0, None, None, None, 0))(q, lam, active, design, radius, options, present)
    return assemble(eq, present, radius, start, ended)


def assemble(eq: CompleteEquilibria, present, radius, start, ended) -> CompleteAnalysis:
    """The analysis of one configuration from its solved slots ``eq`` (slot 0: the closing's end).

    Slots that had no seed (``present`` False) read as blank (NaN, outcome FAILED), whatever ``eq`` holds there.
    """
    sg = jax.lax.stop_gradient
    r0 = sg(radius)
    _, _, steps, cstatus = ended
    eq = jax.tree_util.tree_map(lambda a, b: jnp.where(present.reshape(present.shape + (1,) * (a.ndim - 1)), a, b), eq, _blank(eq))
    first = jax.tree_util.tree_map(lambda a: a[0], eq)
    same = jnp.all(eq.active[:, None] == eq.active[None, :], axis=-1) & (
        jnp.max(jnp.abs(sg(eq.q)[:, None] - sg(eq.q)[None, :]), axis=-1) < 1e-6 * (1 + r0)
    )
    earlier = jnp.tril(same & eq.stable[None, :], k=-1)
    eq = eq._replace(unique=eq.stable & ~jnp.any(earlier, axis=1))
    v = jnp.where(eq.stable, sg(eq.potential), jnp.inf)
    # lowest V, the first slot among ties (MODEL.md section 4 then breaks ties by smaller y)
    tie = eq.stable & (v <= jnp.min(v) + 1e-9 * (1 + jnp.abs(jnp.min(v))))
    best = jnp.argmin(jnp.where(tie, sg(eq.position[:, 1]), jnp.inf))
    any_stable = jnp.any(eq.stable)
    held = first.stable

    def keep(x):
        return jnp.where(held, x, jnp.nan)

    status = jnp.select([cstatus == ClosingStatus.INVALID_START, (cstatus == ClosingStatus.NOT_AT_REST) | ((cstatus == ClosingStatus.REST) & ~first.converged)], [Status.INVALID, Status.NOT_CONVERGED], Status.CONVERGED)
    return CompleteAnalysis(
        outcome=jnp.where(held, first.outcome, Outcome.FAILED).astype(jnp.int32),
        status=status.astype(jnp.int32),
        converged=status == Status.CONVERGED,
        closing_status=cstatus,
        closing_steps=steps,
        start=jnp.asarray(start, radius.dtype),
        position=keep(first.position),
        theta=keep(first.theta),
        active=held & first.active,
        link_forces=keep(first.link_forces),
        palm_force=keep(first.palm_force),
        stop_torques=keep(first.stop_torques),
        finger_forces=keep(first.finger_forces),
        contact_lengths=keep(first.contact_lengths),
        ends=jnp.where(held, first.ends, ContactEnd.INSIDE),
        potential=keep(first.potential),
        stability_margin=first.stability_margin,
        fingers_collide=held & first.fingers_collide,
        stiffness=keep(first.stiffness),
        Q_k=keep(first.Q_k),
        immobilized=held & first.immobilized,
        holding_force=jnp.where(held, first.holding_force, 0.0),
        margins=keep(first.margins),
        best=jnp.where(any_stable, best, -1).astype(jnp.int32),
        any_stable=any_stable,
        equilibria=eq,
    )


# the exported kernels' inputs and outputs (gripdesign._aot serializes their structure)
_aot.register_pytrees(Design, Equilibria, CompleteEquilibria, CompleteAnalysis, ClosingState, SolveState)

#: Lane counts of the task pools (:func:`closings`, :func:`solves`), and steps per burst between two refills
#: (a lane whose task ends mid-burst idles to its end, a refill costs a host round trip: on the full
#: study grid the closings took 7.5-7.7 s in bursts of 16, 7.9-8.0 s in 8 and 8.3-9.1 s in 32). A
#: pool of 512 lanes runs as a queue instead (:func:`queue_advance`), in bursts only once it drains.
POOL_LANES = (512, 64, 8)
BURST = 16
SOLVE_BURST = 8

#: Fewest points per process for :func:`analyze_complete` to share a batch with helper processes:
#: a helper's first task loads the kernels (a few seconds), worth it only on a large batch.
SHARED_MIN_POINTS = 1024


@_aot.kernel_factory
def _closing_init_kernel(options: CompleteOptions):
    """jit: (start, ok, ClosingState) of a batch; a NaN start stands for :func:`default_start`."""

    def one(d, r, s):
        s = jnp.where(jnp.any(jnp.isnan(s)), default_start(d, r), s)
        q0, ok = closing_start(d, r, s, options)
        return s, ok, closing_init(q0, options)

    return jax.jit(jax.vmap(one))


@_aot.kernel_factory
def _closing_burst_kernel(options: CompleteOptions, burst: int, stage: int = 0):
    """jit: :func:`closing_advance` of a pool of lanes in ``stage`` (:func:`_stages`)."""
    return jax.jit(jax.vmap(lambda st, d, r: closing_advance(st, d, r, options, burst, stage)))


#: Lanes of the compiled :func:`after_rest_check` (one shape; a check costs a few of a closing's ~80 steps).
CHECK_LANES = 64


@_aot.kernel_factory
def _rest_check_kernel(options: CompleteOptions):
    """jit: :func:`after_rest_check` of CHECK_LANES closings."""
    return jax.jit(jax.vmap(lambda st, d, r: after_rest_check(st, d, r, options)))


@_aot.kernel_factory
def _seed_kernel(options: CompleteOptions):
    """jit: :func:`slot_seeds` of a batch."""
    return jax.jit(jax.vmap(lambda d, r, e, st: slot_seeds(d, r, e, st, options)))


@_aot.kernel_factory
def _solve_burst_kernel(options: CompleteOptions, burst: int):
    """jit: :func:`solve_advance` of a pool of lanes."""
    return jax.jit(jax.vmap(lambda st, d, r: solve_advance(st, d, r, options, burst)))


@_aot.kernel_factory
def _closing_queue_kernel(options: CompleteOptions, stage: int, lanes: int):
    """jit: :func:`queue_advance` of a block of closings in ``stage`` (:func:`_stages`), ``lanes`` at a time."""
    direction, outside = _stages(options)[stage]
    step = lambda st, d, r: _closing_step(st, d, r, options, direction)  # noqa: E731
    return jax.jit(functools.partial(queue_advance, step, lambda st: (st.status != RUNNING) | outside(st), lanes))


@_aot.kernel_factory
def _solve_queue_kernel(options: CompleteOptions, lanes: int):
    """jit: :func:`queue_advance` of a block of solves (:func:`solve_tick`), ``lanes`` at a time."""
    return jax.jit(functools.partial(queue_advance, lambda st, d, r: solve_tick(st, d, r, options), lambda st: st.done, lanes))


@_aot.kernel_factory
def _evaluate_kernel(options: CompleteOptions):
    """jit: :func:`_evaluate` of a batch of solved slots (each with its own design and radius)."""
    return jax.jit(jax.vmap(lambda z, act, d, r: _evaluate(z, act, jnp.asarray(True), d, r, options)))


@_aot.kernel_factory
def _assemble_kernel(options: CompleteOptions):
    """jit: :func:`assemble` of a batch."""
    return jax.jit(jax.vmap(assemble))


def _take(tree, rows):
    return jax.tree_util.tree_map(lambda a: a[rows], tree)


def _put(tree, rows, values):
    for a, v in zip(jax.tree_util.tree_leaves(tree), jax.tree_util.tree_leaves(values)):
        a[rows] = v


#: A pool of several sizes (``spread`` 1) leaves its largest for the next one down once at most
#: DRAIN_ROUNDS times the next one's lanes wait (:func:`_pool_size`).
DRAIN_ROUNDS = 4


def _pool_size(tasks: int, lanes=POOL_LANES, spread: int = 1) -> int:
    """The lanes :func:`run_pool` runs ``tasks`` waiting tasks in: the smallest pool that holds them
    (1/``spread`` of them), else the largest; but with ``spread`` 1, the next size down as soon as
    it can run them in DRAIN_ROUNDS rounds (256 tasks of (512, 64, 8)).

    Why: once the waiting tasks fit in the largest pool's lanes it drains them, and every lane
    whose task has ended idles (a vmapped step costs the same for it) until the longest ends. On
    the study grid 13.7% of the closings' 512-lane queue steps were idle lanes, nearly all in
    that drain. From 256 waiting closings down, the 64-lane bursts took the closings from
    2.11-2.35 s to 1.78-2.08 s (no stops) and 3.54-3.73 to 3.07-3.30 s (stops 0.40/0.35), with
    the same bits (alternating in one process). Not for a spread pool (the hold stage's 8 lanes
    would take 32 rounds)."""
    need = -(-tasks // spread)
    size = next((k for k in reversed(lanes) if k >= need), lanes[0])
    if spread == 1 and size == lanes[0] and len(lanes) > 1 and tasks <= DRAIN_ROUNDS * lanes[1]:
        return lanes[1]
    return size


#: A queue pool (:func:`queue_advance`) of L lanes takes its tasks from a block of QUEUE_BLOCK x L.
QUEUE_BLOCK = 4
#: A task pool of at least QUEUE_MIN_LANES lanes runs as a queue (:func:`queue_advance`): a smaller
#: one, the tail of a batch, has too few tasks waiting to refill from.
QUEUE_MIN_LANES = 512
#: The most steps of one :func:`queue_advance` call (a bound only: a call ends when its block runs out).
QUEUE_MAX_TICKS = 1 << 20


class QueueState(NamedTuple):
    """Loop state of :func:`queue_advance`: the block's task states ``tasks`` (leading axis Q), the
    block row each lane runs ``lane`` (L,; Q where it has none), how many of the block's waiting
    rows the lanes have taken, and the steps so far."""

    tasks: Any
    lane: jnp.ndarray
    taken: jnp.ndarray
    ticks: jnp.ndarray


def queue_advance(step, finished, lanes: int, tasks, design: Design, radius, valid, drain, max_ticks):
    """Advance the first ``valid`` tasks of a block of Q in ``lanes`` lanes, where a lane whose task
    ends takes the block's next waiting one before the next step.

    ``step(state, d, r)`` is one step of one task, ``finished(state)`` whether it has ended (both
    vmapped here). A burst (:func:`_burst`) leaves a lane whose task ends idle to the burst's end:
    on the study grid's solves, 8-tick bursts spent 35% of their lane-ticks so. Here every lane
    steps a task to the last step, and each task takes exactly the steps it takes alone.

    Ends (returning the block, tasks still running as they are) when an ended lane finds no task
    left; with ``drain``, once every lane's task has ended; or after ``max_ticks`` steps.
    """
    q = radius.shape[0]
    waiting = ~jax.vmap(finished)(tasks) & (jnp.arange(q) < valid)
    order = jnp.nonzero(waiting, size=q + lanes, fill_value=q)[0]  # waiting rows in block order, then q: none

    def body(c: QueueState) -> QueueState:
        take = lambda a: jnp.take(a, c.lane, axis=0, mode="clip")  # noqa: E731  (a lane without a task: its writes drop)
        s = jax.vmap(step)(jax.tree_util.tree_map(take, c.tasks), jax.tree_util.tree_map(take, design), take(radius))
        tasks = jax.tree_util.tree_map(lambda a, v: a.at[c.lane].set(v, mode="drop"), c.tasks, s)
        ended = (c.lane < q) & jax.vmap(finished)(s)
        nxt = order[jnp.minimum(lanes + c.taken + jnp.cumsum(ended) - 1, q + lanes - 1)]
        return QueueState(tasks, jnp.where(ended, nxt, c.lane), c.taken + jnp.sum(ended), c.ticks + 1)

    def cond(c: QueueState):
        busy = c.lane < q
        return jnp.where(drain, jnp.any(busy), jnp.all(busy)) & (c.ticks < max_ticks)

    return jax.lax.while_loop(cond, body, QueueState(tasks, order[:lanes], jnp.asarray(0), jnp.asarray(0))).tasks


def run_pool(step, init, design: Design, radius, finished, lanes=POOL_LANES, settle=None, spread: int = 1, queue=None):
    """Run every task of a batch (numpy states ``init``, leading axis n) to its end in a pool of lanes.

    ``step(states, design, radius)`` advances a pool of lanes by a burst of steps and leaves a
    finished state unchanged; ``finished(states)`` says which have ended. The steps a task
    needs vary from a few to thousands, and a vmapped ``while_loop`` waits for its slowest
    lane. The pool instead runs the first unfinished tasks, a burst at a time, so that a lane
    whose task has ended takes the next waiting one: the cost follows the total number of
    steps, not n times the largest. ``lanes`` are the pool sizes, largest first (one compiled
    program each): the tail, when few tasks are left, runs in the smallest that holds them.
    Each task takes the same steps as it would alone. ``settle(states, rows)``, if given, may
    update the rows just advanced (numpy, in place) before the next burst. ``spread``: the pool is
    the smallest that holds 1/spread of the waiting tasks (the others wait for its lanes to free).

    One pool at a time: two bursts executed at once from two Python threads deadlocked XLA's
    CPU runtime (every thread idle; JAX 0.10.2, 2 cores), as LAPACK in a large batch once did
    (:func:`_gauss_solve`).

    ``queue`` = (kernel, burst): the largest pool runs in ``kernel``, a :func:`queue_advance` of
    lanes[0] lanes on blocks of QUEUE_BLOCK x lanes[0] tasks, where a lane takes the next task as
    soon as its own ends; once the waiting tasks fit in its lanes, it drains them in bursts of
    ``burst`` steps (``step``'s own, so that it need not be compiled at that size).
    """
    cur = jax.tree_util.tree_map(np.array, init)
    while True:
        todo = np.flatnonzero(~finished(cur))
        if todo.size == 0:
            return cur
        size = _pool_size(todo.size, lanes, spread)
        queued = queue is not None and size == lanes[0]
        size = QUEUE_BLOCK * size if queued else size
        rows = todo[:size]
        fill = np.concatenate([rows, np.full(size - rows.size, rows[0])])  # a padded lane repeats a task, unused
        args = _take(cur, fill), _take(design, fill), radius[fill]
        if queued:  # the padded rows (past rows.size) are never run
            drain = todo.size <= lanes[0]
            ticks = queue[1] if drain else QUEUE_MAX_TICKS
            out = jax.device_get(queue[0](*args, np.int32(rows.size), np.bool_(drain), np.int32(ticks)))
        else:
            out = jax.device_get(step(*args))
        _put(cur, rows, _take(out, np.arange(rows.size)))
        if settle is not None:
            settle(cur, rows)


def closings(design: Design, radius, init: ClosingState, options: CompleteOptions, lanes=POOL_LANES, burst: int = BURST, rest_check: bool = True) -> ClosingState:
    """Every closing of a batch (numpy, leading axis n) run to its end by :func:`run_pool`: the
    same end states as :func:`closing`, at the cost of the total number of steps.

    As in :func:`_closing_loop`, a burst stops a closing at the rest state of phase 1; between
    bursts :func:`after_rest_check` (in chunks of CHECK_LANES) ends it there at a strict minimum,
    or sends it on to phase 2 in the same pool (on 1024 grid points, 11 of 606 rest states).

    Each stage of the closing (:func:`_stages`) runs in a pool of its own: where the fingers step
    apart on the held disc, phase 0's steps first, at a quarter of the cost of the later phases'
    steps, which follow; a closing rerun after a timeout goes back to the first (none of the
    study grid's 8528 closings since :func:`_lcp`, with or without stops: REFINE_LEVELS).
    A stage's largest pool, from QUEUE_MIN_LANES lanes on, runs as a queue (:func:`queue_advance`):
    a lane whose closing ends takes the next one at once; a closing at AT_NUDGE then waits for
    its check until the call ends. ``rest_check`` False: a closing stops at the rest state of
    phase 1 (status AT_NUDGE), unchecked."""
    check = _rest_check_kernel(options)

    def settle(cur, rows):
        wait = rows[cur.status[rows] == AT_NUDGE]
        if wait.size:
            cur.status[wait] = chunked_map(check, wait.size, CHECK_LANES, _take(cur, wait), _take(design, wait), radius[wait])

    stages = [(_closing_burst_kernel(options, int(burst), i), outside) for i, (_, outside) in enumerate(_stages(options))]
    cur = init
    while (cur.status == RUNNING).any():
        for i, (kernel, outside) in enumerate(stages):
            if ((cur.status == RUNNING) & ~outside(cur)).any():
                pool, spread = _stage_lanes(lanes, i, len(stages))
                queue = (_closing_queue_kernel(options, i, pool[0]), int(burst)) if pool[0] >= QUEUE_MIN_LANES else None
                last = i == len(stages) - 1
                cur = run_pool(kernel, cur, design, radius, lambda st, outside=outside: (st.status != RUNNING) | outside(st), pool,
                               settle if rest_check and last else None, spread, queue=queue)
    return cur


#: The hold stage's pools (:func:`_stage_lanes`) take up to HOLD_SPREAD times their lanes in waiting closings.
HOLD_SPREAD = 8


def _stage_lanes(lanes, stage: int, stages: int) -> tuple[tuple[int, ...], int]:
    """(pool sizes, spread) of a closing stage (:func:`run_pool`): ``lanes``, but for the hold stage
    of two (the first) no middle size, one program less to compile, and a pool that holds an eighth
    of the waiting closings (HOLD_SPREAD): up to 64 run in 8 lanes. Its steps are cheap, and on the
    study grid its 64-lane pool ran one burst.

    The free stage keeps its smallest pool in every batch. Stop 43 (3302f5a) left it out of
    batches of more than 64 closings without stops (on the even half of the study grid it ran one
    burst, for a program of 3.7-4.5 s of export and compile), but on the odd half a slow closing or
    two then drained in 22 bursts of the 64-lane pool (5.2 ms each), and that half is the one a
    shared full grid waits for: with the 8 lanes it took 1.59-1.65 s instead of 1.76-1.78 s (one
    pinned process), the even half unchanged, the same bits."""
    if stages == 1 or stage > 0 or len(lanes) < 3:
        return tuple(lanes), 1
    return (lanes[0], lanes[-1]), HOLD_SPREAD


def solves(design: Design, radius, init: SolveState, options: CompleteOptions, lanes=None, burst: int = SOLVE_BURST) -> SolveState:
    """Every active-set Newton solve of a batch of slots run to its end by :func:`run_pool`: the same
    end points as :func:`active_set_solve`, at the cost of the Newton steps each one takes.

    ``lanes`` default to one pool size, the one that holds the slots (:func:`solve_lanes`); from
    QUEUE_MIN_LANES lanes on it runs as a queue (:func:`queue_advance`)."""
    lanes = solve_lanes(int(radius.shape[0])) if lanes is None else lanes
    queue = (_solve_queue_kernel(options, lanes[0]), int(burst)) if lanes[0] >= QUEUE_MIN_LANES else None
    return run_pool(_solve_burst_kernel(options, int(burst)), init, design, radius, lambda st: st.done, lanes, queue=queue)


def solve_lanes(slots: int) -> tuple[int, ...]:
    """The solve pool's one size for ``slots`` slots (:func:`_pool_size`). Solves end within a few
    bursts of each other, so a tail pool has little to do: on the full study grid, 49 bursts of 512
    lanes and one of 8 with 1 to 8 slots left, whose program cost 3.2 s of export and compile."""
    return (_pool_size(slots),)


def _analyze_flat(design: Design, radius, start, study, options: CompleteOptions) -> CompleteAnalysis:
    """The batched analysis (numpy, leading axis n): start poses, the closings in a pool, the seeded
    slots only (most of the 1 + k slots of a point have no seed), then each point's analysis."""
    n = int(radius.shape[0])
    chunk = bucket_size(n, cap=MAX_BATCH)
    kernels = [k(options) for k in (_closing_init_kernel, _seed_kernel, _evaluate_kernel, _assemble_kernel)]
    init_k, seed_k, eval_k, assemble_k = [(lambda *a, k=k: k(*shard_batch(*a))) if jax.device_count() > 1 else k for k in kernels]
    start, ok, init = chunked_map(init_k, n, chunk, design, radius, start, tail=True)
    ended = closings(design, radius, init, options)
    ended = (ended.q, ended.lam, ended.k, np.where(ok, ended.status, ClosingStatus.INVALID_START).astype(np.int32))
    q, lam, active, present = chunked_map(seed_k, n, chunk, design, radius, ended, study, tail=True)
    point, slot = np.nonzero(present)
    if point.size == 0:  # nothing to solve: one dummy slot gives the shapes (every slot reads as blank)
        point, slot = np.zeros(1, int), np.zeros(1, int)
    for rows in _chunk_plan(point.size) if _aot.preparing() else ():
        _prepare_evaluation(design, radius, rows, options)  # now sure: compiled during the solves
    d_t, r_t = _take(design, point), radius[point]
    st = solves(d_t, r_t, solve_init(q[point, slot], lam[point, slot], active[point, slot]), options)
    solved = chunked_map(eval_k, point.size, bucket_size(point.size, cap=MAX_BATCH), st.z, st.active, d_t, r_t, tail=True)
    eq = jax.tree_util.tree_map(lambda a: np.zeros((n, present.shape[1]) + a.shape[1:], a.dtype), solved)
    for full, part in zip(jax.tree_util.tree_leaves(eq), jax.tree_util.tree_leaves(solved)):
        full[point, slot] = part
    return chunked_map(assemble_k, n, chunk, eq, present, radius, start, ended, tail=True)


def _check_options(options: CompleteOptions):
    if options.closing not in ("conform", "free"):
        raise ValueError(f"invalid closing: must be 'conform' or 'free' (got {options.closing!r})")


def analyze_complete(design: Design, radius, start=None, *, options: CompleteOptions | None = None, dtype=None,
                     processes: int | None = None) -> CompleteAnalysis:
    """Grasp of the complete contact model (MODEL.md section 9): the closing process from ``start``.

    ``start`` (..., 2) is the disc's start position (x0, y0) in units of r1; ``None`` takes
    :func:`default_start` (x = 0 just above the palm, clear of the open fingers, as
    ``gripdesign validate``). Design fields, ``radius`` and ``start`` broadcast; every leaf has
    the broadcast shape as its leading axes. A concrete start that overlaps the palm or the
    open fingers is a ``ValueError``. Takes concrete inputs (it batches on the host); for
    ``jit``/``vmap``/``grad`` use the kernel :func:`analyze_complete_point`, whose gradients come
    from implicit differentiation of the KKT system.

    ``processes``: the processes the batch is shared by, this one included (default
    ``GRIPDESIGN_PROCESSES``, else 1; :mod:`gripdesign._workers`). A batch of fewer than
    ``SHARED_MIN_POINTS`` points per process runs here alone. The answers do not depend on it.
    """
    options = CompleteOptions() if options is None else options
    _check_options(options)
    processes = default_processes() if processes is None else check_processes(processes)
    validate(design, radius)
    if dtype is None and hasattr(radius, "dtype") and jnp.issubdtype(radius.dtype, jnp.floating):
        dtype = radius.dtype
    d, r, shape = broadcast_inputs(design, radius, dtype)
    given = start is not None
    if given:
        s = np.asarray(start, dtype=float)
        if s.shape[-1:] != (2,):
            raise ValueError(f"invalid start: must have a last axis of length 2 (x0, y0) (got shape {s.shape})")
        if not np.all(np.isfinite(s)):
            raise ValueError("invalid start: must be finite numbers (x0, y0)")
        shape = jnp.broadcast_shapes(shape, s.shape[:-1])
    else:
        s = np.full(shape + (2,), np.nan)
    n = int(np.prod(shape))
    flat_d0 = Design(*(np.broadcast_to(np.asarray(f), shape).reshape(n) for f in d))
    flat_r0 = np.broadcast_to(np.asarray(r), shape).reshape(n)
    flat_s0 = np.broadcast_to(s, shape + (2,)).reshape(n, 2).astype(r.dtype)
    if processes > 1 and n >= SHARED_MIN_POINTS * processes:
        flat = _analyze_shared(flat_d0, flat_r0, flat_s0, options, processes)
    else:
        flat = analyze_host(flat_d0, flat_r0, flat_s0, options)
    if given:
        bad = np.flatnonzero(np.asarray(flat.closing_status) == ClosingStatus.INVALID_START)
        if bad.size:
            x0, y0 = flat_s0[bad[0]]
            raise ValueError(
                f"invalid start: the disc at ({x0:g}, {y0:g}) must clear the palm (y0 >= O_r) and the open fingers (distance >= O_r + t)"
            )
    return to_device(jax.tree_util.tree_map(lambda a: a.reshape(shape + a.shape[1:]), flat))


#: The form of a shared batch's answer per (options, dtype), from the last one: a later batch's
#: parts write their rows straight into the whole answer (:func:`analyze_host_into`).
_ANSWER_LAYOUTS: dict = {}


def _analyze_shared(flat_d0, flat_r0, flat_s0, options, processes):
    """:func:`analyze_host` of n points shared by ``processes`` processes: part p takes points p,
    p + processes, ... (neighbours in a grid cost alike). Up to one process per CPU every part runs
    in a helper pinned to a CPU of its own, this one waiting (:func:`gripdesign._workers.pinned`);
    beyond, this process takes part 0.

    Once the answer's form is known (from an earlier batch of the same options and dtype), each
    part writes its rows into files that all the processes map (:func:`analyze_host_into`), and
    those mappings are the answer: receiving and gathering the two halves of the full grid's answer
    (84 MB) here after the helpers had ended, and copying it to the device, took 0.08-0.19 s of a
    1.93-2.20 s call."""
    n = flat_r0.shape[0]
    parts = [(Design(*(f[p::processes] for f in flat_d0)), flat_r0[p::processes], flat_s0[p::processes], options) for p in range(processes)]
    local = None if pinned(processes) else 0
    key = (options, flat_r0.dtype.str)
    layout = _ANSWER_LAYOUTS.get(key)
    if layout is not None and can_share_buffers(len(layout.leaves)):
        buffers = shared_buffers(layout.nbytes(n))
        try:
            results = run_shared(analyze_host_into, [(layout, p, processes, n) + part for p, part in enumerate(parts)], local, buffers)
        finally:
            buffers.close()
        if all(r is None for r in results):
            return layout.arrays(n, buffers.maps)
        _ANSWER_LAYOUTS.pop(key)  # a part did not fit the form (never seen): the batch again, as below
    results = run_shared(analyze_host, parts, local)
    layout = _ANSWER_LAYOUTS[key] = RowLayout.of(results[0])
    out = layout.arrays(n)
    for p, answer in enumerate(results):
        _put_part(out, answer, p, processes)
    return out


def _put_part(out, answer, part: int, parts: int) -> None:
    """Write part ``part`` of ``parts`` (the rows ``part``, ``part + parts``, ...) into ``out``, leaf by leaf."""
    for full, leaf in zip(jax.tree_util.tree_leaves(out), jax.tree_util.tree_leaves(answer)):
        full[part::parts] = leaf


def analyze_host_into(out, layout: RowLayout, part: int, parts: int, n: int, *args) -> CompleteAnalysis | None:
    """:func:`analyze_host` (of ``args``) of part ``part`` of a shared batch of n points (its points
    ``part``, ``part + parts``, ...), written into ``out``: the buffers of ``layout``'s arrays of all n
    points. None, or the answer itself where it does not have that form."""
    answer = analyze_host(*args)
    if not layout.fits(answer, len(range(part, n, parts))):
        return answer
    populate(out)
    _put_part(layout.arrays(n, out), answer, part, parts)
    return None


@functools.lru_cache(maxsize=None)
def _closing_state_shape(options: CompleteOptions, dtype) -> ClosingState:
    """The shapes of a ClosingState of one lane, from closing_init alone (tracing the init kernel
    for them would cost 0.2-0.5 s)."""
    return jax.eval_shape(jax.vmap(lambda q0: closing_init(q0, options)), jax.ShapeDtypeStruct((1, 6), dtype))


def prepare_kernels(design: Design, radius, start, options: CompleteOptions) -> None:
    """Ask :func:`gripdesign._aot.prepare` to compile, in the background, the kernels that
    :func:`analyze_host` of these n flat points will call, in the order it calls them: they compile
    while this thread runs the study's search (its own compile, cold) and the closing pool.

    Only shapes sure to come: the closing init (in each of n's chunks, :func:`gripdesign._batching.chunk_sizes`
    with its tail), the rest check, every closing pool size at or
    below the first, in the hold stage for n closings (:func:`_stage_lanes`) and in the free one
    for n/4 (:func:`closings`; its largest pool a queue, :func:`queue_advance`, from
    QUEUE_MIN_LANES lanes on, as the solves'), the solve pool's size for 2n slots (:func:`solve_lanes`; the seeded
    slots outnumber the points, 2.2 to 1 on the study grid), and the evaluation where n fills its
    largest chunk (:func:`analyze_host` asks for the chunks the study's candidates make sure of:
    :func:`_evaluation_chunks`; the rest of them once the slots are counted). The seeds take the
    study's shapes: :func:`analyze_host` asks for them after its search. The assembly compiles
    when called.
    """
    if not _aot.preparing():
        return
    n = int(radius.shape[0])
    for rows in _chunk_plan(n):
        first = np.zeros(rows, int)
        _aot.prepare(_closing_init_kernel(options), _take(design, first), radius[first], start[first])
    chunk = np.zeros(bucket_size(n, cap=MAX_BATCH), int)
    batch = _take(design, chunk), radius[chunk], start[chunk]
    state = _closing_state_shape(options, np.dtype(radius.dtype))
    stages, held, tasks = len(_stages(options)), [], n
    if stages == 2:  # the hold stage first, to its tail; then a quarter of the closings sure to go
        # on past phase 0 (on the study grid 61%, with stops more)
        hold_lanes, spread = _stage_lanes(POOL_LANES, 0, stages)
        held = [k for k in hold_lanes if k <= _pool_size(n, hold_lanes, spread)]
        tasks = max(1, n // 4)

    def program(k, state, burst_kernel, queue_kernel):
        """(kernel, input shapes) of :func:`run_pool`'s program for a pool of k lanes: from
        QUEUE_MIN_LANES lanes on, ``queue_kernel(k)`` on a block of QUEUE_BLOCK x k tasks."""
        if k < QUEUE_MIN_LANES:
            return burst_kernel, _lanes(k, state, batch[0], batch[1])
        scalars = tuple(jax.ShapeDtypeStruct((), t) for t in (np.int32, np.bool_, np.int32))
        return queue_kernel(k), _lanes(QUEUE_BLOCK * k, state, batch[0], batch[1]) + scalars

    def closing_pool(k, stage):
        return program(k, state, _closing_burst_kernel(options, BURST, stage), lambda k: _closing_queue_kernel(options, stage, k))

    sizes = [k for k in POOL_LANES if k <= _pool_size(tasks)]
    jobs = [closing_pool(k, 0) for k in held] + [closing_pool(sizes[0], stages - 1)]
    jobs += [(_rest_check_kernel(options), _lanes(CHECK_LANES, state, batch[0], batch[1]))] + [closing_pool(k, stages - 1) for k in sizes[1:]]
    m = _n_constraints(options)
    k = solve_lanes(2 * n)[0]  # the seeded slots (study candidates, closings at rest): 2.2 per point on the study grid
    seeds = solve_init(np.zeros((1, 6), radius.dtype), np.zeros((1, m), radius.dtype), np.zeros((1, m), bool))
    jobs += [program(k, seeds, _solve_burst_kernel(options, SOLVE_BURST), lambda k: _solve_queue_kernel(options, k))]
    for kernel, args in jobs:
        _aot.prepare(kernel, *args)
    if n >= MAX_BATCH:  # the seeded slots are at least the points on the study grid (2.2 to 1)
        _prepare_evaluation(design, radius, MAX_BATCH, options)


def _prepare_evaluation(design: Design, radius, chunk: int, options: CompleteOptions) -> None:
    """:func:`gripdesign._aot.prepare` the evaluation of solved slots in chunks of ``chunk``."""
    m = _n_constraints(options)
    rows = np.zeros(chunk, int)
    _aot.prepare(_evaluate_kernel(options), np.zeros((chunk, 6 + m), radius.dtype), np.zeros((chunk, m), bool), _take(design, rows), radius[rows])


def _prepare_seeds(design: Design, radius, study, options: CompleteOptions) -> None:
    """:func:`gripdesign._aot.prepare` the seeds (:func:`slot_seeds`) of n points in their chunks,
    once the study's search has given its candidates' shapes: they compile during the closings."""
    state = _closing_state_shape(options, np.dtype(radius.dtype))
    for rows in _chunk_plan(int(radius.shape[0])):
        # shapes, not rows: taking the study's rows cost 14 ms a call once the kernels are compiled
        ended = _lanes(rows, state.q, state.lam, state.k) + (jax.ShapeDtypeStruct((rows,), np.int32),)
        _aot.prepare(_seed_kernel(options), *_lanes(rows, design, radius), ended, *_lanes(rows, study))


def _chunk_plan(n: int) -> list[int]:
    """The distinct chunk sizes, largest first, that ``chunked_map(..., tail=True)`` cuts n rows
    into at :func:`_analyze_flat`'s chunk (``bucket_size(n, cap=MAX_BATCH)``): what to prepare."""
    return sorted(set(chunk_sizes(n, bucket_size(n, cap=MAX_BATCH), tail=True)), reverse=True)


def _lanes(k: int, *trees):
    """``trees`` as shapes with a leading axis of k (the inputs of a kernel of k lanes or rows)."""
    return jax.tree_util.tree_map(lambda a: jax.ShapeDtypeStruct((k,) + a.shape[1:], a.dtype), trees)


def _evaluation_chunks(n: int, study) -> set[int]:
    """The chunks :func:`_analyze_flat` surely evaluates the seeded slots of n points in, as far
    as the study's candidates decide them: the seeded slots are the study's solved candidates
    (``study_seeds``) plus the closings that come to rest (0 to n)."""
    lo = int(np.sum(solved_candidates(study)))
    return sure_chunk_sizes(max(lo, 1), lo + n, lambda k: bucket_size(k, cap=MAX_BATCH), tail=True)


def analyze_host(flat_d0, flat_r0, flat_s0, options) -> CompleteAnalysis:
    """:func:`analyze_complete` of n flat points (numpy design fields (n,), radius (n,), start
    (n, 2), NaN rows for the default start) as numpy arrays of leading axis n."""
    n = flat_r0.shape[0]
    prepare_kernels(flat_d0, flat_r0, flat_s0, options)
    # the study's equilibria seed the search; up to 1024 points its search compiles at -O0
    # (``analyze_for_seeds``): a third of the CPU time, for a run of a few tens of milliseconds
    study = analyze_for_seeds(flat_d0, flat_r0, options=options.study, dtype=flat_r0.dtype)
    # ``analyze`` compiles fewer candidate slots for designs without stops: pad to a fixed
    # count (empty slots), so that every kind of design shares one compilation here
    k = study.position.shape[1]
    k_pad = max(k, slot_count(options.study._replace(stop_search=True, asymmetric=False)))
    study = jax.tree_util.tree_map(lambda a: np.concatenate([a, np.zeros((a.shape[0], k_pad - k) + a.shape[2:], a.dtype)], axis=1), study)
    study = study._replace(status=np.where(np.arange(k_pad) < k, study.status, CandidateStatus.EMPTY).astype(study.status.dtype))
    if _aot.preparing():
        _prepare_seeds(flat_d0, flat_r0, study, options)
        for chunk in sorted(_evaluation_chunks(n, study), reverse=True):
            _prepare_evaluation(flat_d0, flat_r0, chunk, options)  # (a chunk prepare_kernels asked for is not queued twice)
    flat = _analyze_flat(flat_d0, flat_r0, flat_s0, study, options)
    return jax.tree_util.tree_map(lambda a: np.asarray(a)[:n], flat)


# ----------------------------------------------------------------------------- naming


def contact_mode(active, ends) -> str:
    """Readable contact set, in ``gripdesign validate``'s notation: e.g. ``"link2 + link4(tip) + palm"``.

    ``active``: constraint flags (7 or 11), ``ends``: (4,) end codes. Empty string: no contact.
    """
    active = np.asarray(active, dtype=bool)
    ends = np.asarray(ends)
    names = []
    for i in range(4):
        if active[i]:
            e = int(ends[i])
            names.append(LINK_NAMES[i] + ("" if e == ContactEnd.INSIDE else f"({END_NAMES[i][e - 1]})"))
    names += [CONSTRAINT_NAMES[j] for j in range(4, len(active)) if active[j]]
    return " + ".join(names)


def study_contact_mode(active_set: int) -> str:
    """The contact mode of a study-model equilibrium of ``active_set`` (index into ``ACTIVE_SET_NAMES``)."""
    flags = np.concatenate([np.ones(4, bool), ACTIVE_CONSTRAINTS[int(active_set)]])
    return contact_mode(flags, np.zeros(4, int))


# ----------------------------------------------------------------------------- acquisition region


@functools.partial(jax.jit, static_argnames=("options",))
def _acquisition_flat(design, radius, starts, options):
    def one(s):
        eq, steps, status = grasp_from_start(design, radius, s, options)
        return eq, steps, status

    return jax.vmap(one)(starts)


def acquisition_region(design: Design, radius, xs, ys, *, options: CompleteOptions | None = None):
    """Closing from every start (x0, y0) of the grid ``xs`` x ``ys`` for one design and radius.

    Returns a dict of numpy arrays of shape (len(ys), len(xs)): ``outcome`` (index into
    ``COMPLETE_OUTCOMES``, -1 for an infeasible start), ``held``, ``mode`` (contact-mode
    strings), ``x``, ``y`` (end position), ``closing_status``, and ``xs``, ``ys``.
    """
    options = CompleteOptions() if options is None else options
    _check_options(options)
    validate(design, radius)
    d = normalize(design)
    r = jnp.asarray(radius, d.base.dtype)
    xs, ys = np.asarray(xs, float), np.asarray(ys, float)
    gx, gy = np.meshgrid(xs, ys)
    starts = jnp.asarray(np.stack([gx.ravel(), gy.ravel()], axis=1), r.dtype)
    eq, _, status = _acquisition_flat(d, r, starts, options)
    eq = jax.tree_util.tree_map(np.asarray, eq)
    status = np.asarray(status)
    outcome = np.where(status == ClosingStatus.INVALID_START, -1, np.where(eq.stable, eq.outcome, Outcome.FAILED))
    modes = np.array([contact_mode(a, e) if s else "" for a, e, s in zip(eq.active, eq.ends, eq.stable)], dtype=object)
    shape = gy.shape
    return dict(
        xs=xs, ys=ys, outcome=outcome.reshape(shape), held=(eq.stable & (status != ClosingStatus.INVALID_START)).reshape(shape),
        mode=modes.reshape(shape), x=eq.position[:, 0].reshape(shape), y=eq.position[:, 1].reshape(shape),
        closing_status=status.reshape(shape),
    )
