r"""Gradient-based design optimization (``gripdesign optimize``).

Objectives (all maximized, all differentiable through the implicit differentiation
of the equilibria in :mod:`gripdesign._equilibrium`):

``max-radius``
    the top $r^*(\xi)$ of the contiguous range of object radii held from the smallest radius of
    interest $r_{min}$ (``--r-range MIN MAX``, default 4 17): every radius in $[r_{min}, r^*]$ is
    grasped, so an island of grasps above a gap does not count. A grasp margin
    $m(r;\xi)$ (:func:`grasp_margin`) is positive exactly where a stable equilibrium
    exists: per candidate equilibrium it is the smallest of the real contact forces,
    the contact-length slacks $(c_i - e)/l_i$ and $(l_i - c_i - e)/l_i$, the multipliers of the
    active constraints, the slacks of the inactive ones and the stability margin
    (smallest curvature of the Lagrangian on the free directions; it vanishes at the
    fold of the equilibrium branch), and $m$ is the largest over the candidates. $e$ is the
    end margin: ``FRAGILE_MARGIN`` by default, so that a *fragile* grasp (a contact within
    $e$ of a link end, the pole window of MODEL.md section 10) counts as a failure; 0 with
    ``include_fragile``. $r^*$ is the first sign change of $m$ above $r_{min}$ on a radius scan,
    refined by bracketing, and differentiated implicitly, $\mathrm{d}r^*/\mathrm{d}\xi = -m_\xi/m_r$,
    with the candidate that defines $r^*$ held fixed. At a fold $m \sim \sqrt{r^* - r}$, so the
    ratio is evaluated at $r^*-\delta$ and $r^*-4\delta$ and extrapolated in
    $\sqrt\delta$ (exact to first order for both folds and linear crossings). A gap narrower
    than the scan step is invisible to the scan: :func:`optimize` checks every start's best
    design on a 0.01 radius grid and reports the verified value.
``max-radius-any``
    the largest radius grasped anywhere in the window (islands above gaps included; the
    ``max-radius`` of gripdesign before issue #13), same margin, scan and derivative.
``stiffness``
    $Q_k = \det K_g$ of the selected grasp, averaged over one or more radii
    (``log=True``: $\log Q_k$).
``holding``
    the minimum holding force $H_{min}$ of an immobilized grasp, averaged over radii.
``immobilized-range``
    a smooth surrogate of the length of the range of radii that are immobilized:
    $\sum_i \Delta r\,\sigma(m_{imm}(r_i)/\tau)$ over a radius grid, $m_{imm}$ the
    grasp margin restricted to the vertex (two-constraint) candidates.
``grasp-range``
    the length $r_{hi} - r_{lo}$ of the longest interval of object radii *all* of which are
    grasped, inside the search window $[r_{min}, r_{max}]$ of ``search`` (an end that reaches
    the window's edge stays there, so with a design that grasps at $r_{min}$ this is
    "maximize $r_{hi}$ with $r_{lo} = r_{min}$ fixed"). Both ends are roots of the grasp
    margin, located like $r^*$ (scan, then bracket refinement next to the interval) and
    differentiated the same way: $\mathrm{d}r_{hi}/\mathrm{d}\xi - \mathrm{d}r_{lo}/\mathrm{d}\xi$,
    each $-m_\xi/m_r$ at its root (:func:`grasp_interval`).
``mean-log-qk``
    the mean of $\log Q_k$ over a radius distribution, uniform on $[a, b]$ (``dist = (a, b, n)``,
    midpoint rule with n nodes). A failed radius scores ``log_floor + penalty * m`` (m < 0)
    and a grasped one $\max(\log Q_k, \text{log\_floor})$ (det K_g -> 0 at a fold, so the
    floor keeps the value finite and continuous there); the gradient is the mean of the
    pointwise gradients (no boundary term where a node changes outcome: the value jumps there).
``robust-success``, ``robust-immobilized``
    the probability that a grasp succeeds (is immobilized) under the Gaussian tolerances
    ``tol`` (:mod:`gripdesign._robust`), at the radii ``radii`` (mean over them): the
    Monte-Carlo mean of $\sigma(m(\tilde\xi_j, \tilde r_j)/\tau)$ over ``samples`` fixed draws
    (common random numbers, ``seed``), a smooth estimate of the fraction of samples
    grasped that :func:`gripdesign._robust.robustness` counts exactly.

A weighted sum of objectives is accepted everywhere an objective is (``"max-radius:1,
stiffness:10"``). Where a design does not grasp, ``stiffness`` and ``holding`` are
replaced by ``penalty * m`` (negative, with the margin's gradient pointing back to the
feasible set). Every objective treats a fragile grasp as a failure unless ``include_fragile``
(``--include-fragile``): without that, ``stiffness`` would climb into the pole windows, where
Q_k is 10^2-10^5 times the ordinary value.

The optimizer (:func:`optimize`) works on the box-normalized variables
$u = (x - lo)/(hi - lo) \in [0, 1]$, runs an optax optimizer (Adam by default) on
many starts at once (``vmap`` over the starts), projects back onto the box after every
step, logs the objective and the projected-gradient norm per step, stops when every
start has converged, and reports the best design seen (objectives with cliffs make the
last iterate not always the best).
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import _aot
from ._batching import chunked_map
from ._analyze import FRAGILE_MARGIN, analyze_point, is_fragile, specialize
from ._design import PROFILE_RANGE, RIGHT_FIELDS, Design, has_stop, normalize, safe_stop, validate
from ._equilibrium import SolverOptions, tolerances, equilibria
from .codes import ACTIVE_CONSTRAINTS, CandidateStatus, N_ACTIVE, Outcome
from ._geometry import link_lengths
from ._model import get_model
from ._numerics import value_and_jacfwd
from ._metrics import VERIFY_STEP, longest_run_length, verification_to_dict, verify_many
from ._robust import Tolerance, draws, parse_tolerance, perturb

#: Design fields that may be varied.
VARIABLES = ("base", "rho", "stop_left", "stop_right", "l1", "l2", "thickness", "k_a", "k_b", "rho_slope") + RIGHT_FIELDS
#: Objective names.
OBJECTIVES = ("max-radius", "max-radius-any", "stiffness", "holding", "immobilized-range", "grasp-range", "mean-log-qk", "robust-success", "robust-immobilized")

#: Default box of each variable (the study's box for base and rho).
DEFAULT_BOUNDS = {
    "base": (2.0, 14.0),
    "rho": (0.5, 2.0),
    "stop_left": (0.0, 1.2),
    "stop_right": (0.0, 1.2),
    "l1": (4.0, 20.0),
    "l2": (4.0, 20.0),
    "thickness": (0.0, 2.0),
    "k_a": (0.0, 0.1),
    "k_b": (0.0, 0.1),
    # rho + rho_slope * pi > 0 for every rho of the default box (rho >= 0.5)
    "rho_slope": (-0.15, 1.0),
}
DEFAULT_BOUNDS.update({f"{k}_right": DEFAULT_BOUNDS[k] for k in ("l1", "l2", "rho", "rho_slope", "k_a", "k_b")})

_NO_GRASP = -1.0  # margin where no candidate converged at all

#: Every batched evaluation runs in chunks of this many designs (padded), so that any
#: number of starts shares one compilation per function (XLA compiles are slow here).
CHUNK = 4


def _chunked(fn, designs: Design, *args):
    """Apply a jitted ``fn(designs (CHUNK,), *args)`` to designs of any batch size; ``args`` are per-design arrays."""
    return chunked_map(fn, int(designs.base.shape[0]), CHUNK, designs, *(np.asarray(a) for a in args))


# ----------------------------------------------------------------------------- margins


def candidate_margins(eq, design: Design, radius, end_margin=0.0):
    """Grasp margin of every candidate (n,): > 0 exactly where the candidate is a stable equilibrium.

    The smallest of: real contact forces, (c_i - e) / l_i, (l_i - c_i - e) / l_i, the multipliers
    of the active constraints, the slacks of the inactive (existing) constraints, the stability
    margin. ``e = end_margin`` (units of r1): 0 counts every grasp; ``FRAGILE_MARGIN`` makes the
    margin positive only where the grasp is also not ``fragile`` (every contact at least ``e`` from
    both ends of its link). Candidates that did not converge get ``-1`` (no gradient).
    """
    residual_tol, _ = tolerances(radius.dtype)
    # a converged, feasible candidate of the search (status ok) counts as converged even where its residual sits
    # on the rounding floor next to a joint (c1 -> 0), so that m > 0 exactly where analyze grasps
    conv = (eq.status == CandidateStatus.OK) | (
        (eq.status != CandidateStatus.EMPTY) & (eq.residual < residual_tol * (1 + radius)) & jnp.isfinite(eq.residual)
    )
    lengths = link_lengths(design)
    c = (eq.contact_lengths - end_margin) / lengths
    c_far = (lengths - eq.contact_lengths - end_margin) / lengths
    active = jnp.asarray(ACTIVE_CONSTRAINTS)[eq.active_set]  # (n, 3): palm, left, right
    lam = jnp.concatenate([eq.palm_force[:, None], eq.stop_torques], axis=1)
    g = jnp.stack(
        [
            eq.position[:, 1] - radius,
            eq.theta[:, 0] - jnp.where(jnp.isfinite(design.stop_left), design.stop_left, 0.0),
            eq.theta[:, 2] - jnp.where(jnp.isfinite(design.stop_right), design.stop_right, 0.0),
        ],
        axis=1,
    )
    has = jnp.stack([jnp.array(True), jnp.isfinite(design.stop_left), jnp.isfinite(design.stop_right)])
    big = jnp.asarray(1e3, radius.dtype)
    con = jnp.where(active, lam, jnp.where(has[None, :], g, big))
    parts = jnp.concatenate(
        [eq.contact_forces, c, c_far, con, eq.stability_margin[:, None]],
        axis=1,
    )
    parts = jnp.where(jnp.isfinite(parts), parts, -big)
    m = jnp.min(parts, axis=1)
    return jnp.where(conv, m, _NO_GRASP)


def grasp_margin(design: Design, radius, options: SolverOptions = SolverOptions(), vertex_only=False, end_margin=0.0):
    """(m, index): the largest candidate margin and the candidate that attains it (one point); see :func:`candidate_margins`."""
    eq = equilibria(design, radius, options)
    m = candidate_margins(eq, design, radius, end_margin)
    if vertex_only:
        m = jnp.where(jnp.asarray(N_ACTIVE)[eq.active_set] == 2, m, _NO_GRASP)
    k = jnp.argmax(jax.lax.stop_gradient(m))
    return m[k], k


# ----------------------------------------------------------------------------- max radius


class RadiusSearch(NamedTuple):
    """Static settings of the max-radius search (hashable).

    The scan evaluates ``n_scan`` radii on [r_min, r_max]; each refinement round evaluates
    ``n_scan`` radii inside the current bracket (one compiled batch shape for both), so
    ``rounds`` rounds shrink it by ``(n_scan + 1) ** rounds``.
    """

    r_min: float = 4.0  # the smallest radius of interest (the study's): max-radius is the top of the range held from here
    r_max: float = 17.0
    n_scan: int = 53  # step 0.25 on [4, 17]
    rounds: int = 4  # 0.25 / 62**4: r* to ~2e-8
    delta: float = 1e-6  # relative offset below r* at which the implicit derivative is taken
    end_margin: float = 0.0  # contact margin a grasp must keep (FRAGILE_MARGIN: fragile grasps count as failed)


@_aot.kernel_factory
def _margin_batch_fn(options: SolverOptions):
    """jit: margins (S, n) of designs (S,) at radii (S, n), end margins (S,) (traced: one compilation for every value)."""
    one = lambda d, r, e: grasp_margin(d, r, options, end_margin=e)[0]  # noqa: E731
    return jax.jit(jax.vmap(jax.vmap(one, in_axes=(None, 0, None)), in_axes=(0, 0, 0)))


@_aot.kernel_factory
def _margin_ratio_fn(options: SolverOptions):
    """jit: for designs (S,), radii (S, 2) and end margins (S,): margins (S, 2) and -dm/d(design) / (dm/dr) (Design of (S, 2))."""

    def one(d, r, e):
        def f(d_, r_):
            eq = equilibria(d_, r_, options)
            return candidate_margins(eq, d_, r_, e)

        # forward mode over every candidate's margin (one jvp per design field and one for the
        # radius, vmapped): one trace of the solver gives the margins, the best one's index k
        # (no derivative flows through the choice) and its tangents
        leaves, tree = jax.tree_util.tree_flatten(d)
        zeros = [jnp.zeros_like(x) for x in leaves]
        basis = []
        for i in range(len(leaves)):
            t = list(zeros)
            t[i] = jnp.ones_like(leaves[i])
            basis.append((jax.tree_util.tree_unflatten(tree, t), jnp.zeros_like(r)))
        basis.append((jax.tree_util.tree_unflatten(tree, zeros), jnp.ones_like(r)))
        dirs_d = jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *[b[0] for b in basis])
        dirs_r = jnp.stack([b[1] for b in basis])
        m_all, tang_all = jax.vmap(lambda td, tr: jax.jvp(f, (d, r), (td, tr)), out_axes=(None, 0))(dirs_d, dirs_r)
        k = jnp.argmax(jax.lax.stop_gradient(m_all))
        m, tang = m_all[k], tang_all[:, k]
        gr = tang[-1]
        good = (m > 0) & (gr != 0) & jnp.isfinite(gr)
        ratio = jnp.where(good, -tang[:-1] / jnp.where(good, gr, 1.0), 0.0)
        ratio = jnp.where(jnp.isfinite(ratio), ratio, 0.0)
        return m, jax.tree_util.tree_unflatten(tree, list(ratio)), good

    return jax.jit(jax.vmap(jax.vmap(one, in_axes=(None, 0, None)), in_axes=(0, 0, 0)))


def max_radius_any(designs: Design, search: RadiusSearch = RadiusSearch(), options: SolverOptions = SolverOptions()):
    """Largest radius r* grasped anywhere in the window (``max-radius-any``), and d r*/d design.

    The graspable set need not be an interval: this is its supremum, islands above a gap
    included. Returns (r* (S,), gradient (a Design of (S,) arrays), found (S,)) for a batch of
    normalized designs (fields of shape (S,)). Where no scanned radius is grasped, r* = r_min
    and the gradient is 0; where the largest scanned radius grasps, r* = r_max (gradient 0).
    """
    designs = jax.tree_util.tree_map(lambda x: jnp.atleast_1d(jnp.asarray(x, jnp.float64)), designs)
    s = int(designs.base.shape[0])
    n = search.n_scan
    options = specialize(options, designs.stop_left, designs.stop_right)  # no stops anywhere: no stop search
    margins = _margin_batch_fn(options)
    ends = np.full(s, float(search.end_margin))
    radii = np.linspace(search.r_min, search.r_max, n)
    m = _chunked(margins, designs, np.ascontiguousarray(np.broadcast_to(radii, (s, n))), ends)
    ok = m > 0
    found = ok.any(axis=1)
    last = np.where(found, np.max(np.where(ok, np.arange(n), -1), axis=1), 0)
    at_top = last == n - 1
    i = np.clip(last, 0, n - 2)
    lo, hi = radii[i], radii[i + 1]
    frac = np.arange(1, n + 1) / (n + 1)
    for _ in range(search.rounds):
        pts = lo[:, None] + (hi - lo)[:, None] * frac[None, :]
        good = _chunked(margins, designs, pts, ends) > 0
        # the largest grasped point in the bracket; the bracket's upper end does not grasp
        j = np.max(np.where(good, np.arange(n), -1), axis=1)
        new_lo = np.where(j >= 0, pts[np.arange(s), np.maximum(j, 0)], lo)
        new_hi = np.where(j < n - 1, pts[np.arange(s), np.minimum(j + 1, n - 1)], hi)
        lo, hi = new_lo, new_hi
    root = 0.5 * (lo + hi)
    scale = np.maximum(root, 1.0)
    r12 = np.stack([root - search.delta * scale, root - 4 * search.delta * scale], axis=1)
    # reuse the (S, n) compiled shape of nothing else: a separate (S, 2) function
    _, ratio, good = _chunked(_margin_ratio_fn(options), designs, r12, ends)
    good = np.asarray(good)
    use = found & ~at_top

    def combine(g):
        g = np.asarray(g)
        # g(delta) = g0 + c sqrt(delta)  ->  g0 = 2 g(delta) - g(4 delta)
        # (one of the two points may be missed by the equilibrium search next to a joint, c1 -> 0)
        out = np.where(good[:, 0] & good[:, 1], 2 * g[:, 0] - g[:, 1], np.where(good[:, 0], g[:, 0], np.where(good[:, 1], g[:, 1], 0.0)))
        return jnp.asarray(np.where(use, out, 0.0))

    grad = jax.tree_util.tree_map(combine, ratio)
    value = np.where(found, np.where(at_top, radii[-1], root), radii[0])
    return jnp.asarray(value), grad, found


def _extrapolated(ratio, good):
    """d root / d design from the ratios at delta and 4 delta: g0 = 2 g(delta) - g(4 delta) (see :func:`max_radius`)."""
    good = np.asarray(good)

    def combine(g):
        g = np.asarray(g)
        return np.where(good[:, 0] & good[:, 1], 2 * g[:, 0] - g[:, 1], np.where(good[:, 0], g[:, 0], np.where(good[:, 1], g[:, 1], 0.0)))

    return jax.tree_util.tree_map(combine, ratio)


def _longest_run(ok, run: str = "longest"):
    """Per row of ``ok`` (S, n): first and last index of a run of True; -1 where none.

    ``run="longest"``: the longest run (the first such run); ``run="first"``: the run that starts
    at index 0 (none where ``ok[:, 0]`` is False).
    """
    s, n = ok.shape
    first, last = np.full(s, -1), np.full(s, -1)
    if run == "first":
        for k in range(s):
            if ok[k, 0]:
                fails = np.flatnonzero(~ok[k])
                first[k], last[k] = 0, (fails[0] - 1 if fails.size else n - 1)
        return first, last
    for k in range(s):
        best, start = 0, None
        for i in range(n + 1):
            if i < n and ok[k, i]:
                start = i if start is None else start
            elif start is not None:
                if i - start > best:
                    best, first[k], last[k] = i - start, start, i - 1
                start = None
    return first, last


class GraspInterval(NamedTuple):
    """Result of :func:`grasp_interval` for a batch of designs (arrays of shape (S,)).

    length      r_hi - r_lo (0 where nothing in the window is grasped)
    r_lo, r_hi  ends of the longest interval of grasped radii (NaN where none)
    gradient    d length / d design (a Design of (S,) arrays); an end at the window's edge contributes 0
    found       some scanned radius is grasped
    """

    length: np.ndarray
    r_lo: np.ndarray
    r_hi: np.ndarray
    gradient: Design
    found: np.ndarray


def _refine_brackets(margins, designs: Design, ends, a, b, upper, n: int, rounds: int):
    """Shrink each bracket [a, b] around a grasp/failure transition ``rounds`` times, ``n`` radii a round.

    Row k's bracket has its grasped end at a (``upper[k]``: an upper end of a run) or at b (a lower
    end); each round keeps the sub-bracket next to the grasped end's run: the first failure going
    up from a, or the last failure going down from b. One batch of every row per round.
    """
    frac = np.arange(1, n + 1) / (n + 1)
    idx = np.arange(n)
    rows = np.arange(a.shape[0])
    for _ in range(rounds):
        pts = a[:, None] + (b - a)[:, None] * frac[None, :]
        bad = ~(_chunked(margins, designs, pts, ends) > 0)
        any_bad = bad.any(axis=1)
        j_up = np.where(any_bad, np.argmax(bad, axis=1), n)
        up_a = np.where(j_up > 0, pts[rows, np.clip(j_up - 1, 0, n - 1)], a)
        up_b = np.where(j_up < n, pts[rows, np.minimum(j_up, n - 1)], b)
        j_lo = np.where(any_bad, np.max(np.where(bad, idx, -1), axis=1), -1)
        lo_a = np.where(j_lo >= 0, pts[rows, np.maximum(j_lo, 0)], a)
        lo_b = np.where(j_lo < n - 1, pts[rows, np.minimum(j_lo + 1, n - 1)], b)
        a, b = np.where(upper, up_a, lo_a), np.where(upper, up_b, lo_b)
    return a, b


def grasp_interval(designs: Design, search: RadiusSearch = RadiusSearch(), options: SolverOptions = SolverOptions(), run: str = "longest") -> GraspInterval:
    r"""Longest interval $[r_{lo}, r_{hi}]$ of grasped radii in $[r_{min}, r_{max}]$ and d(r_hi - r_lo)/d design.

    The radius scan of :func:`max_radius` marks the grasped scan points; the longest run of
    consecutive grasped points is the interval (the first one on a tie). Each end that lies
    inside the window is refined in the bracket between the run's end point and its failed
    neighbour, keeping the transition adjacent to the run, in ``search.rounds`` rounds (one
    batch for both ends of every design, in the compiled shape of the scan). Its derivative
    is $-m_\xi/m_r$ on the grasped side of the root, extrapolated in $\sqrt\delta$ like $r^*$.
    Radii in units of r1. ``designs`` may be one design (scalar fields, None allowed) or a batch.
    ``run="first"``: the interval that starts at r_min instead of the longest (see :func:`max_radius`).
    """
    designs = jax.tree_util.tree_map(lambda x: jnp.atleast_1d(jnp.asarray(x, jnp.float64)), normalize(designs, jnp.float64))
    s = int(designs.base.shape[0])
    n = search.n_scan
    # designs without stops anywhere skip the stop search: the same values, ~40% less work a scan
    options = specialize(options, designs.stop_left, designs.stop_right)
    margins = _margin_batch_fn(options)
    radii = np.linspace(search.r_min, search.r_max, n)
    ends = np.full(s, float(search.end_margin))
    ok = _chunked(margins, designs, np.ascontiguousarray(np.broadcast_to(radii, (s, n))), ends) > 0
    first, last = _longest_run(ok, run)
    found = first >= 0
    lower_in = found & (first > 0)  # the run starts inside the window: r_lo is a root
    upper_in = found & (last < n - 1)
    i_lo, i_hi = np.clip(first - 1, 0, n - 2), np.clip(last, 0, n - 2)
    # rows 0..S-1: lower ends (a fails, b grasps); rows S..2S-1: upper ends (a grasps, b fails). With
    # run="first" the run starts at r_min, so no lower end is ever a root: only the upper rows are refined
    # (the same compiled chunk shape, half the batches)
    rows = np.arange(s, 2 * s) if run == "first" else np.arange(2 * s)
    a = np.concatenate([radii[i_lo], radii[i_hi]])[rows]
    b = np.concatenate([radii[i_lo + 1], radii[i_hi + 1]])[rows]
    upper = rows >= s
    sub = jax.tree_util.tree_map(lambda x: jnp.concatenate([x, x])[rows], designs)
    sub_ends = np.concatenate([ends, ends])[rows]
    a, b = _refine_brackets(margins, sub, sub_ends, a, b, upper, n, search.rounds)
    root = np.full(2 * s, np.nan)
    root[rows] = 0.5 * (a + b)
    step = search.delta * np.maximum(root[rows], 1.0)
    sign = np.where(upper, -1.0, 1.0)  # the derivative is taken on the grasped side of each root
    r12 = np.stack([root[rows] + sign * step, root[rows] + 4 * sign * step], axis=1)
    _, ratio, good = _chunked(_margin_ratio_fn(options), sub, r12, sub_ends)
    use = np.concatenate([lower_in, upper_in])[rows]
    g_rows = jax.tree_util.tree_map(lambda x: np.where(use, x, 0.0), _extrapolated(ratio, good))
    g = jax.tree_util.tree_map(lambda x: np.zeros((2 * s,) + x.shape[1:], x.dtype), g_rows)
    for full, part in zip(g, g_rows):
        full[rows] = part
    grad = jax.tree_util.tree_map(lambda x: jnp.asarray(x[s:] - x[:s]), g)
    r_lo = np.where(found, np.where(lower_in, root[:s], radii[0]), np.nan)
    r_hi = np.where(found, np.where(upper_in, root[s:], radii[-1]), np.nan)
    length = np.where(found, r_hi - r_lo, 0.0)
    return GraspInterval(length=length, r_lo=r_lo, r_hi=r_hi, gradient=grad, found=found)


def max_radius(designs: Design, search: RadiusSearch = RadiusSearch(), options: SolverOptions = SolverOptions()):
    r"""Top r* of the contiguous graspable range that starts at ``search.r_min`` (``max-radius``), and d r*/d design.

    Every radius in [r_min, r*] is grasped on the scan, and r* is the first failure above r_min,
    refined and differentiated like the upper end of :func:`grasp_interval` (``run="first"``):
    an island above a gap does not count (that is :func:`max_radius_any`). With
    ``search.end_margin = FRAGILE_MARGIN`` (the default of the objectives) fragile grasps count as
    failures. Returns (r* (S,), gradient (a Design of (S,) arrays), found (S,)); where r_min
    itself is not grasped, r* = r_min, gradient 0, found False.
    """
    res = grasp_interval(designs, search, options, run="first")
    value = np.where(res.found, res.r_hi, search.r_min)
    return jnp.asarray(value), res.gradient, res.found


# ----------------------------------------------------------------------------- point objectives


def _point_values(design, radius, options, penalty, log, log_floor, end_margin=0.0):
    """(stiffness, holding, log-Q_k) scores of one design at one radius, from one analysis.

    With ``end_margin`` > 0 a grasp whose contact margin is below it counts as failed (the
    margin penalty of the end-margin-shifted :func:`candidate_margins` points back to it).
    """
    a = analyze_point(design, radius, options)
    held = a.outcome != Outcome.FAILED
    found = held & ~is_fragile(a.contact_margin, held, end_margin)
    m0 = jnp.max(candidate_margins(a.equilibria, design, radius, end_margin))
    q = a.Q_k
    pos = found & (q > 0)
    log_q = jnp.log(jnp.where(pos, q, 1.0))
    # stiffness
    qs = log_q if log else q
    good = found & jnp.isfinite(qs) & (pos | (not log))
    stiff = jnp.where(good, jnp.where(good, qs, 0.0), penalty * jnp.minimum(m0, 0.0))
    # holding
    h = a.holding_force[3]
    good_h = found & (a.outcome == Outcome.IMMOBILIZED) & jnp.isfinite(h)
    m_h = jnp.where(found & (a.outcome != Outcome.IMMOBILIZED), jnp.minimum(m0, 0.0) - 1e-3, m0)
    hold = jnp.where(good_h, jnp.where(good_h, h, 0.0), penalty * jnp.minimum(m_h, 0.0))
    # log Q_k, floored; a failure scores the floor plus the margin penalty
    good_l = pos & jnp.isfinite(log_q)
    logq = jnp.where(good_l, jnp.maximum(log_q, log_floor), jnp.where(found, log_floor, log_floor + penalty * jnp.minimum(m0, 0.0)))
    return jnp.stack([stiff, hold, logq])


def _range_value(design, radii, options, tau, end_margin=0.0):
    def one(r):
        m, _ = grasp_margin(design, r, options, vertex_only=True, end_margin=end_margin)
        return jax.nn.sigmoid(m / tau)

    s = jax.vmap(one)(radii)
    dr = (radii[-1] - radii[0]) / max(radii.shape[0] - 1, 1)
    return jnp.sum(s) * dr


def _robust_value(design, radii, z, tol, per_finger, options, tau, vertex_only, end_margin=0.0):
    r"""Mean over radii and fixed draws z (M, k) of sigma(m(perturbed design, perturbed radius) / tau)."""

    def one(r, zi):
        d, rr = perturb(design, r, tol, zi, per_finger)
        m, _ = grasp_margin(d, rr, options, vertex_only=vertex_only, end_margin=end_margin)
        return jax.nn.sigmoid(m / tau)

    return jnp.mean(jax.vmap(lambda r: jax.vmap(lambda zi: one(r, zi))(z))(radii))


@_aot.kernel_factory
def _robust_objective_fn(options: SolverOptions, tol: Tolerance, per_finger: bool, tau: float, vertex_only: bool, end_margin: float = 0.0):
    """jit: robust-success (robust-immobilized) value (S,) and gradient for designs (S,), radii (n,), draws (M, k)."""
    f = lambda d, rr, z: _robust_value(d, rr, z, tol, per_finger, options, tau, vertex_only, end_margin)  # noqa: E731
    return jax.jit(jax.vmap(jax.value_and_grad(f), in_axes=(0, None, None)))


def dist_nodes(dist) -> np.ndarray:
    """Midpoint nodes of the uniform radius distribution ``dist = (a, b, n)`` of ``mean-log-qk``."""
    a, b, n = dist
    return a + (b - a) * (np.arange(int(n)) + 0.5) / int(n)


class Objective(NamedTuple):
    """A weighted sum of objective terms (hashable: a static argument of the jitted step).

    terms     tuple of (name, weight)
    radii     radii for stiffness / holding (the mean over them is taken)
    log       stiffness as log Q_k
    penalty   weight of the margin penalty where a design does not grasp
    range_radii   (start, stop, n) radius grid of ``immobilized-range``
    tau       temperature of its sigmoid (and of the robust objectives')
    search    :class:`RadiusSearch` of ``max-radius`` and ``grasp-range``
    options   :class:`SolverOptions` of the equilibrium search
    dist      (a, b, n): uniform radius distribution on [a, b] of ``mean-log-qk``, n midpoint nodes
    log_floor floor of log Q_k in ``mean-log-qk`` (a failed radius scores it, minus the margin penalty)
    tol       :class:`~gripdesign._robust.Tolerance` of the robust objectives
    samples   Monte-Carlo samples of the robust objectives (fixed draws from ``seed``)
    seed      their seed
    per_finger  independent errors per finger (see :func:`gripdesign._robust.perturb`)
    model       the grasp model (a :class:`gripdesign.GraspModel` or its name): "study" (MODEL.md sections 2-6) or "complete" (section 9: the end of
                the closing from :func:`gripdesign._complete.default_start`; ``max-radius``, ``stiffness``, ``holding``, ``immobilized-range``)
    include_fragile  count ``fragile`` grasps (a contact within ``FRAGILE_MARGIN`` of a link end)
                as grasped; default False: every objective treats them as failures
    vary        the varied design fields (``optimize`` sets them): an objective whose gradient falls
                back to finite differences (the complete model's ``max-radius``) differences these only
    """

    terms: tuple = (("max-radius", 1.0),)
    radii: tuple = (8.0,)
    log: bool = False
    penalty: float = 1.0
    range_radii: tuple = (4.0, 12.0, 41)
    tau: float = 0.01
    search: RadiusSearch = RadiusSearch()
    options: SolverOptions = SolverOptions()
    dist: tuple = (6.0, 10.0, 8)
    log_floor: float = math.log(1e-4)
    tol: Tolerance = Tolerance(radius=0.2)
    samples: int = 16
    seed: int = 0
    per_finger: bool = True
    model: object = "study"
    include_fragile: bool = False
    vary: tuple = ()

    @property
    def end_margin(self) -> float:
        """Contact margin a grasp must keep to count (0 with ``include_fragile``)."""
        return 0.0 if self.include_fragile else float(FRAGILE_MARGIN)


def parse_objective(spec: str) -> tuple:
    """``"max-radius"`` or ``"max-radius:1,stiffness:10"`` -> ((name, weight), ...); ValueError naming ``objective``."""
    if not isinstance(spec, str) or not spec.strip():
        raise ValueError(f"invalid objective: must be one of {', '.join(OBJECTIVES)} (got {spec!r})")
    terms = []
    for part in spec.split(","):
        name, _, w = part.strip().partition(":")
        name = name.strip()
        if name not in OBJECTIVES:
            raise ValueError(f"invalid objective: {name!r} is not one of {', '.join(OBJECTIVES)}")
        try:
            weight = float(w) if w.strip() else 1.0
        except ValueError:
            raise ValueError(f"invalid objective: weight of {name!r} must be a number (got {w!r})") from None
        if not math.isfinite(weight):
            raise ValueError(f"invalid objective: weight of {name!r} must be finite (got {w!r})")
        terms.append((name, weight))
    return tuple(terms)


@_aot.kernel_factory
def _point_objective_fn(options: SolverOptions, penalty: float, log: bool, log_floor: float, end_margin: float = 0.0):
    """jit: (stiffness, holding, mean-log-qk) values (S, 3) and gradients (Design of (S, 3)) for designs (S,) and radii (n,).

    The point objectives come out of one compiled function (XLA compiles of the equilibrium
    are slow); the radii are a traced argument, so every radius list of one length shares it.
    """

    def f(d, rr):
        return jnp.mean(jax.vmap(lambda r: _point_values(d, r, options, penalty, log, log_floor, end_margin))(rr), axis=0)

    def value_and_jac(d, rr):
        # forward mode (one tangent per design field, vmapped): its program compiles in ~25% less
        # CPU than jacrev's for the three outputs (33 s against 44 s at -O0, 16 designs); the
        # value is the forward pass's primal, not a second trace of the solver
        return value_and_jacfwd(lambda d_: f(d_, rr), d)

    return jax.jit(jax.vmap(value_and_jac, in_axes=(0, None)))


@_aot.kernel_factory
def _range_objective_fn(options: SolverOptions, tau: float, end_margin: float = 0.0):
    """jit: ``immobilized-range`` value (S,) and gradient for designs (S,) and a radius grid (n,)."""
    return jax.jit(jax.vmap(jax.value_and_grad(lambda d, rr: _range_value(d, rr, options, tau, end_margin)), in_axes=(0, None)))


def _model_point_values(design, radius, model, options: SolverOptions, log: bool, log_floor: float, k=0):
    r"""(stiffness, holding, immobilization margin, margins[k]) of a model other than the study's at one radius.

    For the complete model the grasp is the end of the closing from
    :func:`~gripdesign._complete.default_start` (as ``gripdesign validate``); everything below is
    differentiated implicitly through its KKT point (the closing itself only picks the point).

    - stiffness: Q_k = det K_g (:func:`~gripdesign._complete.grasp_stiffness`); a radius the model
      does not hold, or where K_g is not defined, scores 0 (``log``: the floor), with no gradient:
      such a model has no smooth grasp margin across changes of the contact mode.
    - holding: $H_{min}$ of an immobilized grasp (:func:`~gripdesign._complete.holding_forces`,
      units of T), 0 where the grasp is not immobilized.
    - margin $m_{imm}$: $H_{min}$ where immobilized (it reaches 0 as the first contact force or
      stop torque does, where the grasp stops being immobilized); where held but not immobilized,
      $-(s + 10^{-3})$ with $s$ the largest slack $\theta_1 - \theta_L$, $\theta_3 - \theta_R$ of
      the stops that are set (the gradient points to closing the gap to the stop that is not
      reached); where not held, -1 (no gradient).
    - ``margins[k]``: the grasp's sign margin ``k`` (:class:`gripdesign.CompleteAnalysis`), whose
      derivatives give max-radius's implicit gradient (:func:`model_max_radius`).
    """
    a = model.point(design, radius, options)
    held = a.outcome != Outcome.FAILED
    q = a.Q_k
    ok_q = held & jnp.isfinite(q)
    if log:
        pos = ok_q & (q > 0)
        stiff = jnp.where(pos, jnp.maximum(jnp.log(jnp.where(pos, q, 1.0)), log_floor), log_floor)
    else:
        stiff = jnp.where(ok_q, jnp.where(ok_q, q, 0.0), 0.0)
    # the complete model flags immobilization itself (lifted links included); the study's is an outcome
    imm = held & getattr(a, "immobilized", a.outcome == Outcome.IMMOBILIZED)
    h = a.holding_force[3]
    ok_h = imm & jnp.isfinite(h)
    hold = jnp.where(ok_h, jnp.where(ok_h, h, 0.0), 0.0)
    d = normalize(design)
    theta = jnp.where(held, a.theta, 0.0)
    slacks = jnp.stack([jnp.where(has_stop(d.stop_left), theta[0] - safe_stop(d.stop_left), -jnp.inf),
                        jnp.where(has_stop(d.stop_right), theta[2] - safe_stop(d.stop_right), -jnp.inf)])
    slack = jnp.max(slacks)
    slack = jnp.where(jnp.isfinite(slack), slack, 0.0)
    margin = jnp.where(ok_h, hold, jnp.where(held, -slack - 1e-3, -1.0))
    return jnp.stack([stiff, hold, margin, a.margins[k]])


#: Columns of :func:`_model_point_fn`.
MODEL_POINT_COLUMNS = ("stiffness", "holding", "immobilized-margin", "margin-k")


@_aot.kernel_factory
def _model_point_fn(model, options: SolverOptions, log: bool, log_floor: float):
    """jit: per-radius values (S, n, 4) of :func:`_model_point_values`, their gradients in the design
    (a Design of (S, n, 4)) and in the radius (S, n, 4), for designs (S,), radii (S, n) and margin
    indices (S,): ``stiffness``, ``holding``, ``immobilized-range`` and ``max-radius`` of ``model``
    all come out of this one program (the radii are traced: one compile per length).

    Forward mode (one tangent per design field and one for the radii): reverse mode cannot
    transpose the complete model's closing loops, although no derivative flows through them.
    """

    def value_and_jac(d, rr, k):
        def f(args):
            d_, rr_ = args
            return jax.vmap(lambda r: _model_point_values(d_, r, model, options, log, log_floor, k))(rr_)

        v, (g_d, g_r) = value_and_jacfwd(f, (d, rr))
        return v, g_d, jnp.diagonal(g_r, axis1=0, axis2=2).T  # d v_i / d r_i

    return jax.jit(jax.vmap(value_and_jac, in_axes=(0, 0, 0)))


def model_max_radius(designs: Design, search: RadiusSearch, model, options: SolverOptions = SolverOptions(), refine_points: int = 8, fd_fields=(),
                     objective=None):
    r"""``max-radius`` of a model other than the study's (the complete one): the top r* of the
    contiguous range of radii held from ``search.r_min``, and d r*/d design.

    Held means the batch analysis (``model.analyze``; for the complete model the closing from the
    default start) reports a converged grasp. r* is bracketed on the scan of ``search.n_scan``
    radii and refined by ``search.rounds + 2`` rounds of ``refine_points`` radii each. Its derivative
    is implicit, $dr^*/d\xi = -m_\xi / m_r$, where m is the grasp's sign margin that reaches zero
    at r* (a contact force or stop torque that vanishes, a constraint that closes, the stability
    margin at a fold): the entry of ``margins`` closest to zero at $r^* - \delta$, held fixed,
    evaluated at $r^* - \delta$ and $r^* - 4\delta$ and extrapolated in $\sqrt\delta$ as in
    :func:`max_radius`. Where that entry does not tend to zero (m at $4\delta$ less than 1.5 times
    m at $\delta$: the closing stops reaching the grasp while its branch goes on, e.g. a finger
    slides over the disc and wraps) r* is set by the closing's path, not by an equilibrium:
    ``smooth`` is False and the gradient of the fields ``fd_fields`` is a central difference of
    r* (:func:`_bracket_differences`), the others 0.

    Returns (r* (S,), gradient (a Design of (S,)), found (S,), smooth (S,)).
    """
    model = get_model(model)
    s = int(np.size(designs.base))
    designs = jax.tree_util.tree_map(lambda x: np.ascontiguousarray(np.broadcast_to(np.asarray(x, np.float64), (s,))), designs)
    n = search.n_scan
    radii = np.linspace(search.r_min, search.r_max, n)

    def held(pts, designs=designs):
        flat = jax.tree_util.tree_map(lambda x: np.repeat(x, pts.shape[1]), designs)
        a = model.analyze(flat, np.ascontiguousarray(pts).reshape(-1), options=options)
        ok = (np.asarray(a.outcome) != Outcome.FAILED) & np.asarray(a.converged)
        return ok.reshape(pts.shape), a

    ok, _ = held(np.broadcast_to(radii, (s, n)))
    found = ok[:, 0]
    first_fail = np.where(ok.all(axis=1), n, np.argmin(ok, axis=1))
    at_top = first_fail == n
    i = np.clip(first_fail, 1, n - 1)
    root, _ = _refine_first_failure(radii[i - 1], radii[i], held, search.rounds + 2, refine_points)
    scale = np.maximum(root, 1.0)
    r12 = np.stack([root - search.delta * scale, root - 4 * search.delta * scale], axis=1)
    _, a = held(r12)
    margins = np.asarray(a.margins).reshape(s, 2, -1)[:, 0]
    k = np.argmin(np.where(np.isfinite(margins), np.abs(margins), np.inf), axis=1)
    # the margin's derivatives at r* - delta and r* - 4 delta (the objectives' shared program; its
    # radii are per design here, so one call per (radius, design chunk) column)
    o = (objective or Objective())._replace(model=model, options=options)
    parts = [_model_points(designs, o, r12[:, c], k, per_design=True) for c in (0, 1)]
    m = np.concatenate([np.asarray(p[0][..., 3]) for p in parts], axis=1)
    g_r = np.concatenate([np.asarray(p[2][..., 3]) for p in parts], axis=1)
    good = (m > 0) & np.isfinite(m) & (g_r != 0) & np.isfinite(g_r)
    safe = np.where(good, g_r, 1.0)
    ratio = jax.tree_util.tree_map(lambda *x: np.where(good, -np.concatenate([np.asarray(v[..., 3]) for v in x], axis=1) / safe, 0.0), *[p[1] for p in parts])
    ratio = jax.tree_util.tree_map(lambda x: np.where(np.isfinite(x), x, 0.0), ratio)
    smooth = found & ~at_top & good.all(axis=1) & (m[:, 1] > 1.5 * m[:, 0])
    grad = jax.tree_util.tree_map(lambda g: np.where(smooth, 2 * g[:, 0] - g[:, 1], 0.0), ratio)
    value = np.where(found, np.where(at_top, radii[-1], root), radii[0])
    rough = found & ~at_top & ~smooth
    if fd_fields and rough.any():
        fd = _bracket_differences(designs, root, rough, fd_fields, held, refine_points)
        grad = grad._replace(**{k: np.where(rough, fd[k], getattr(grad, k)) for k in fd_fields})
    return jnp.asarray(value), jax.tree_util.tree_map(jnp.asarray, grad), found, smooth


def _refine_first_failure(lo, hi, held, rounds: int, points: int):
    """Shrink brackets [lo, hi] (held at lo, not at hi; arrays (S,)) around the first failure:
    ``rounds`` rounds of ``points`` radii inside each, ``held(pts (S, points)) -> (bool (S, points), _)``.
    Returns the last held and the first failing radius of each bracket."""
    frac = np.arange(1, points + 1) / (points + 1)
    rows = np.arange(len(lo))
    for _ in range(rounds):
        pts = lo[:, None] + (hi - lo)[:, None] * frac[None, :]
        good, _ = held(pts)
        # the first failure inside the bracket ends the contiguous run
        j = np.where(good.all(axis=1), points, np.argmin(good, axis=1))
        lo, hi = np.where(j > 0, pts[rows, np.maximum(j - 1, 0)], lo), np.where(j < points, pts[rows, np.minimum(j, points - 1)], hi)
    return lo, hi


#: Step of the finite differences of r* where it has no implicit derivative, half-width of the
#: bracket around r* that the perturbed searches refine, and their refinement rounds.
FD_STEP, FD_BRACKET, FD_ROUNDS = 2e-3, 0.05, 6


def _bracket_differences(designs, root, rows, fields, held, refine_points):
    """Central differences dr*/dxi (fields -> (S,)) of the first failure above r*, for the designs ``rows``.

    Each perturbed design's r* is refined inside [r* - FD_BRACKET, r* + FD_BRACKET] (FD_ROUNDS
    rounds of ``refine_points`` radii: 0.1 / 9^6 = 2e-7 wide, against FD_STEP = 2e-3); every
    perturbation (field, sign, design) of a round is one batch. A design whose bracket does not
    hold at its lower end and fail at its upper end gets 0 (its r* jumped).
    """
    s = root.shape[0]
    idx = np.flatnonzero(rows)
    pert = []
    for k in fields:
        for sign in (1.0, -1.0):
            d = jax.tree_util.tree_map(lambda x: x[idx].copy(), designs)
            pert.append(d._replace(**{k: getattr(d, k) + sign * FD_STEP}))
    d = jax.tree_util.tree_map(lambda *x: np.concatenate(x), *pert)  # (2 * len(fields) * len(idx),)
    r0 = np.tile(root[idx], 2 * len(fields))
    lo, hi = r0 - FD_BRACKET, r0 + FD_BRACKET
    ends, _ = held(np.stack([lo, hi], axis=1), d)
    ok = ends[:, 0] & ~ends[:, 1]
    lo, _ = _refine_first_failure(lo, hi, lambda pts: held(pts, d), FD_ROUNDS, refine_points)
    top = np.where(ok, lo, np.nan).reshape(len(fields), 2, len(idx))
    out = {}
    for i, k in enumerate(fields):
        diff = (top[i, 0] - top[i, 1]) / (2 * FD_STEP)
        out[k] = np.zeros(s)
        out[k][idx] = np.where(np.isfinite(diff), diff, 0.0)
    return out


def _eval_model_max_radius(designs, o):
    v, g, _, _ = model_max_radius(designs, o.search, o.model, o.options, fd_fields=o.vary, objective=o)
    return v, g


def check_model(model, terms):
    """The model object of ``model`` (name or object) if it supports every objective term; else ``ValueError`` naming ``model``."""
    model = get_model(model)
    bad = [n for n, _ in terms if n not in model.objectives or (model.name, n) not in _EVALUATORS]
    if bad:
        raise ValueError(f"invalid model: {model.name} supports the objectives {', '.join(model.objectives)} (got {', '.join(bad)})")
    return model


def _radii(objective):
    return jnp.asarray(objective.radii, jnp.float64)


def _eval_search(search_fn):
    """``max-radius`` / ``max-radius-any``: the radius search ``search_fn`` with the objective's end margin."""

    def run(designs, objective):
        v, g, _ = search_fn(designs, objective.search._replace(end_margin=objective.end_margin), objective.options)
        return v, g

    return run


def _eval_grasp_range(designs, objective):
    res = grasp_interval(designs, objective.search._replace(end_margin=objective.end_margin), objective.options)
    return jnp.asarray(res.length), res.gradient


def _eval_robust(name):
    def run(designs, o):
        z = draws(jax.random.PRNGKey(int(o.seed)), (int(o.samples),), o.per_finger)
        fn = _robust_objective_fn(o.options, o.tol, bool(o.per_finger), float(o.tau), name == "robust-immobilized", o.end_margin)
        return _chunked(lambda d, rr=_radii(o): fn(d, rr, z), designs)

    return run


def _eval_immobilized_range(designs, o):
    a, b, n = o.range_radii
    fn = _range_objective_fn(o.options, o.tau, o.end_margin)
    return _chunked(lambda d, rr=jnp.linspace(a, b, int(n)): fn(d, rr), designs)


def _eval_point(name):
    """``stiffness``, ``holding`` or ``mean-log-qk`` of the study model: one column of the shared point program."""
    col = ("stiffness", "holding", "mean-log-qk").index(name)

    def run(designs, o):
        rr = jnp.asarray(dist_nodes(o.dist) if name == "mean-log-qk" else o.radii, jnp.float64)
        fn = _point_objective_fn(o.options, o.penalty, o.log, float(o.log_floor), o.end_margin)
        v, g = _chunked(lambda d: fn(d, rr), designs)
        return v[:, col], jax.tree_util.tree_map(lambda x: x[:, col], g)

    return run


def _model_points(designs, o, radii, k=None, per_design=False):
    """Values (S, n, 4), design gradients (a Design of (S, n, 4)) and radius gradients (S, n, 4) of
    :func:`_model_point_fn`: at the radii (n,) shared by every design, or with ``per_design`` at one
    radius (S,) per design (n = 1). ``k``: the margin index of each design (default 0).

    One compiled program (4 designs x 1 radius) serves every radius list, called once per radius.
    A program vmapped over 4 designs x 9 radii (648 candidate solves, with their LAPACK calls)
    hung XLA:CPU here: every thread idle, the result never ready (jaxlib 0.10.2, 2 cores; see
    ``_complete._gauss_solve``).
    """
    fn = _model_point_fn(get_model(o.model), o.options, bool(o.log), float(o.log_floor))
    s = int(np.size(designs.base))
    k = np.zeros(s, np.int32) if k is None else np.asarray(k, np.int32)
    radii = np.asarray(radii, float)
    columns = [radii.reshape(s, 1)] if per_design else [np.full((s, 1), r) for r in radii]
    parts = [_chunked(fn, designs, rr, k) for rr in columns]
    return jax.tree_util.tree_map(lambda *x: jnp.concatenate(x, axis=1), *parts)


def _eval_model_point(name):
    """``stiffness`` or ``holding`` of a model other than the study's: the mean over ``radii`` of one column of :func:`_model_point_fn`."""
    col = MODEL_POINT_COLUMNS.index(name)

    def run(designs, o):
        v, g, _ = _model_points(designs, o, o.radii)
        return jnp.mean(v[..., col], axis=1), jax.tree_util.tree_map(lambda x: jnp.mean(x[..., col], axis=1), g)

    return run


def _eval_model_range(designs, o):
    r"""``immobilized-range`` of a model other than the study's: $\sum_i \Delta r\,\sigma(m_{imm}(r_i)/\tau)$
    over the grid ``range_radii`` (:func:`_model_point_values`), its gradient by the chain rule."""
    a, b, n = o.range_radii
    v, g, _ = _model_points(designs, o, np.linspace(a, b, int(n)))
    dr = (b - a) / max(int(n) - 1, 1)
    m = v[..., 2]
    s = jax.nn.sigmoid(m / o.tau)
    w = dr * s * (1 - s) / o.tau
    return dr * jnp.sum(s, axis=1), jax.tree_util.tree_map(lambda x: jnp.sum(w * x[..., 2], axis=1), g)


_eval_model_stiffness = _eval_model_point("stiffness")


#: (model name, objective name) -> evaluator(designs, objective) -> (values (S,), gradient Design of (S,)).
_EVALUATORS = {
    ("study", "max-radius"): _eval_search(max_radius),
    ("study", "max-radius-any"): _eval_search(max_radius_any),
    ("study", "grasp-range"): _eval_grasp_range,
    ("study", "robust-success"): _eval_robust("robust-success"),
    ("study", "robust-immobilized"): _eval_robust("robust-immobilized"),
    ("study", "immobilized-range"): _eval_immobilized_range,
    **{("study", n): _eval_point(n) for n in ("stiffness", "holding", "mean-log-qk")},
    ("complete", "stiffness"): _eval_model_stiffness,
    ("complete", "holding"): _eval_model_point("holding"),
    ("complete", "immobilized-range"): _eval_model_range,
    ("complete", "max-radius"): _eval_model_max_radius,
}


def register_objective(model_name: str, objective: str, evaluator=None):
    """Make ``optimize`` evaluate ``objective`` for the model registered as ``model_name``.

    ``evaluator(designs, objective) -> (values, gradient)`` takes normalized designs (fields (S,))
    and the :class:`Objective`; the default is the generic point stiffness (mean Q_k of
    ``model.point`` over ``objective.radii``, forward-mode gradient). The model must also list
    ``objective`` in its ``objectives``.
    """
    if objective not in OBJECTIVES:
        raise ValueError(f"invalid objective: {objective!r} is not one of {', '.join(OBJECTIVES)}")
    _EVALUATORS[(model_name, objective)] = _eval_model_stiffness if evaluator is None else evaluator


def evaluate(designs: Design, objective: Objective):
    """Objective (S,) and its gradient (a Design of (S,) arrays) at a batch of normalized designs (fields (S,))."""
    designs = jax.tree_util.tree_map(lambda x: jnp.atleast_1d(jnp.asarray(x, jnp.float64)), designs)
    total = jnp.zeros_like(designs.base)
    grad = jax.tree_util.tree_map(jnp.zeros_like, designs)
    model = get_model(objective.model)
    for name, w in objective.terms:
        v, g = _EVALUATORS[(model.name, name)](designs, objective)
        total = total + w * v
        grad = jax.tree_util.tree_map(lambda a, b: a + w * b, grad, g)
    return total, grad


# ----------------------------------------------------------------------------- optimizer


class OptimizeResult(NamedTuple):
    """Outcome of :func:`optimize`.

    design      the best design found (all parameters; plain floats, None for absent stops)
    value       its objective
    gradient    d objective / d variable at it (dict over the varied variables)
    history     best objective over the starts, per step
    grad_norm   projected-gradient norm (box-normalized units) of the best start, per step
    values      (steps, starts) objective of every start at every step
    starts      (starts, n_vars) initial points; ``final`` the last iterates
    converged   every start met the convergence test before the step limit
    steps       number of steps taken
    model       the grasp model ("study" or "complete")
    verification  dense radius check of the design (:func:`gripdesign._metrics.verification_to_dict`,
                plus ``verified_value`` for the radius objectives), None if not run
    """

    objective: str
    design: dict
    value: float
    gradient: dict
    history: list
    grad_norm: list
    values: np.ndarray
    starts: np.ndarray
    final: np.ndarray
    converged: bool
    steps: int
    model: str = "study"
    verification: dict | None = None


def parse_bounds(items, vary) -> dict:
    """``["base=2:14", "rho=0.5:2"]`` -> {name: (lo, hi)}; defaults for unlisted varied variables."""
    bounds = {}
    for item in items or []:
        if not isinstance(item, str) or "=" not in item:
            raise ValueError(f"invalid bounds: {item!r} must be NAME=LO:HI")
        name, _, rng = item.partition("=")
        name = name.strip()
        if name not in VARIABLES:
            raise ValueError(f"invalid bounds: unknown variable {name!r} (allowed: {', '.join(VARIABLES)})")
        if name not in vary:
            raise ValueError(f"invalid bounds: {name!r} is not a varied variable (--vary {','.join(vary)})")
        parts = rng.split(":")
        if len(parts) != 2:
            raise ValueError(f"invalid bounds of {name}: {rng!r} must be LO:HI")
        try:
            lo, hi = float(parts[0]), float(parts[1])
        except ValueError:
            raise ValueError(f"invalid bounds of {name}: {rng!r} must be two numbers LO:HI") from None
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise ValueError(f"invalid bounds of {name}: {rng!r} must be finite")
        if not lo < hi:
            raise ValueError(f"invalid bounds of {name}: empty or inverted interval {lo}:{hi} (need LO < HI)")
        bounds[name] = (lo, hi)
    for name in vary:
        bounds.setdefault(name, DEFAULT_BOUNDS[name])
    for name, (lo, hi) in bounds.items():
        kind = name[: -len("_right")] if name.endswith("_right") else name
        if kind in ("base", "rho", "l1", "l2") and lo <= 0:
            raise ValueError(f"invalid bounds of {name}: must be > 0 (got {lo}:{hi})")
        if kind in ("thickness", "k_a", "k_b") and lo < 0:
            raise ValueError(f"invalid bounds of {name}: must be >= 0 (got {lo}:{hi})")
        if name in ("stop_left", "stop_right") and (lo < 0 or hi >= math.pi / 2):
            raise ValueError(f"invalid bounds of {name}: must lie in [0, pi/2) (got {lo}:{hi})")
    return bounds


def parse_vary(vary) -> tuple:
    names = tuple(v.strip() for v in (vary.split(",") if isinstance(vary, str) else vary))
    if not names or any(not n for n in names):
        raise ValueError(f"invalid vary: must be a comma-separated list of {', '.join(VARIABLES)} (got {vary!r})")
    for n in names:
        if n not in VARIABLES:
            raise ValueError(f"invalid vary: unknown variable {n!r} (allowed: {', '.join(VARIABLES)})")
    if len(set(names)) != len(names):
        raise ValueError(f"invalid vary: repeated variable in {vary!r}")
    return names


@functools.lru_cache(maxsize=None)
def _update_fn(optimizer_name: str, learning_rate: float, steps: int, decay: float):
    import optax

    lr = learning_rate if decay >= 1 else optax.cosine_decay_schedule(learning_rate, max(steps, 1), alpha=decay)
    opt = make_optimizer(optimizer_name, lr)

    def update(u, state, gu, scale):
        updates, state = opt.update(-gu, state, u)  # maximize
        return jnp.clip(u + scale * updates, 0.0, 1.0), state

    return opt, jax.jit(jax.vmap(update))


def _evaluate_u(u, lo, hi, template, vary, objective):
    """Objective (S,) and gradient in box-normalized units (S, n_vars) at u (S, n_vars)."""
    x = lo[None, :] + np.asarray(u) * (hi - lo)[None, :]
    s = x.shape[0]
    fields = {k: jnp.broadcast_to(v, (s,)) for k, v in template._asdict().items()}
    fields.update({n: jnp.asarray(x[:, i]) for i, n in enumerate(vary)})
    v, g = evaluate(Design(**fields), objective)
    gu = np.stack([np.asarray(getattr(g, n)) for n in vary], axis=1) * (hi - lo)[None, :]
    return np.asarray(v), np.where(np.isfinite(gu), gu, 0.0)


def make_optimizer(name: str, learning_rate: float):
    import optax

    makers = {"adam": optax.adam, "sgd": optax.sgd, "adamw": optax.adamw, "rmsprop": optax.rmsprop, "adabelief": optax.adabelief}
    if name not in makers:
        raise ValueError(f"invalid optimizer: {name!r} is not one of {', '.join(makers)}")
    return makers[name](learning_rate)


def check_profile_box(design: Design, box: dict) -> None:
    """Refuse a box in which some finger's torque ratio rho + rho_slope * th2 reaches 0 on [0, pi]."""

    def low(name):
        if name in box:
            return box[name][0]
        v = getattr(design, name)
        if name.endswith("_right") and (v is None or math.isnan(float(v))):
            return low(name[: -len("_right")])  # the right finger follows the left one
        return float(v)

    for suffix in ("", "_right"):
        rho_lo, slope_lo = low("rho" + suffix), low("rho_slope" + suffix)
        if rho_lo + min(slope_lo, 0.0) * PROFILE_RANGE[1] <= 0:
            raise ValueError(
                f"invalid bounds of rho_slope{suffix}: rho{suffix} + rho_slope{suffix} * th2 must stay > 0 for th2 in [0, pi] "
                f"over the whole box (lowest rho{suffix} {rho_lo:g}, lowest rho_slope{suffix} {slope_lo:g})"
            )


#: Upper limits of the counts that size the optimizer's batches (a larger value would exhaust memory
#: before the first step; the command line refuses it with one line naming the flag).
MAX_STARTS = 1024
MAX_SAMPLES = 4096
MAX_DIST_NODES = 4096
MAX_SCAN_RADII = 2001
MAX_VERIFY_RADII = 100001


def check_dist(dist) -> tuple:
    try:
        a, b, n = dist
        a, b = float(a), float(b)
    except (TypeError, ValueError):
        raise ValueError(f"invalid dist: must be (LO, HI, N) (got {dist!r})") from None
    if not (math.isfinite(a) and math.isfinite(b) and 0 < a < b):
        raise ValueError(f"invalid dist: need 0 < LO < HI (got {a:g} {b:g})")
    try:  # NaN and inf are not integers (int() raises ValueError / OverflowError on them)
        whole = not isinstance(n, bool) and int(n) == n
    except (TypeError, ValueError, OverflowError):
        whole = False
    if not whole or not 1 <= int(n) <= MAX_DIST_NODES:
        raise ValueError(f"invalid dist: N must be an integer in [1, {MAX_DIST_NODES}] (got {n!r})")
    return (a, b, int(n))


def check_positive_int(name, v, minimum=1, maximum=None):
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < minimum:
        raise ValueError(f"invalid {name}: must be an integer >= {minimum} (got {v!r})")
    if maximum is not None and v > maximum:
        raise ValueError(f"invalid {name}: must be an integer in [{minimum}, {maximum}] (got {v!r})")


def optimize(
    objective="max-radius", vary=("base", "rho"), bounds=None, *, design: Design | None = None, starts: int = 16, steps: int = 40,
    learning_rate: float = 0.03, decay: float = 0.1, optimizer: str = "adam", radii=(8.0,), log: bool = False, penalty: float = 1.0,
    search: RadiusSearch = RadiusSearch(), options: SolverOptions = SolverOptions(), range_radii=(4.0, 12.0, 41), dist=(6.0, 10.0, 8),
    log_floor: float = math.log(1e-4), tol=Tolerance(radius=0.2), samples: int = 16, robust_seed: int = 0, per_finger: bool = True,
    model="study", include_fragile: bool = False, verify_step: float = VERIFY_STEP, seed: int = 0, init=None, gtol: float = 1e-4,
    ftol: float = 1e-6, patience: int = 5, backtrack: bool = True, drop: float = 0.01, progress=None,
) -> OptimizeResult:
    """Maximize ``objective`` over the variables ``vary`` in the box ``bounds``.

    objective   name or weighted sum (``"max-radius"``, ``"stiffness:1,holding:2"``)
    vary        variables (subset of :data:`VARIABLES`), tuple or comma-separated string
    bounds      {name: (lo, hi)} or a list of ``"name=lo:hi"`` strings; missing -> :data:`DEFAULT_BOUNDS`
    design      the fixed parameters (default :class:`Design`\\ ()); varying a stop needs no stop set here
    starts      number of starts (uniform random in the box, ``seed``), or pass ``init`` (starts, n_vars)
    steps       step limit; convergence: every start's projected gradient norm < ``gtol`` or its
                objective changed by < ``ftol`` (relative) for ``patience`` steps
    learning_rate   optax step size in box-normalized units; ``decay`` < 1: cosine decay to
                ``decay * learning_rate`` over ``steps`` (settles at kinks and cliff edges)
    backtrack   undo a step whose objective drops by more than ``drop`` (relative) and halve
                that start's step (cliffs of max-radius); the step recovers by 1.25x per good step
    progress    callable(step, best, grad_norm) called after every step (the CLI prints to stderr)
    include_fragile  count grasps within ``FRAGILE_MARGIN`` of a link end (default: they fail)
    verify_step every start's best design is checked on a dense radius grid of this step over the
                search window (:func:`gripdesign._metrics.verify_many`; 0: no check). For the radius
                objectives (``max-radius``, ``max-radius-any``, ``grasp-range`` alone) the design
                reported is the start whose *verified* value is best, so a gap narrower than the
                scan step cannot make an optimum
    model       a :class:`gripdesign.GraspModel` or its name, "study" or "complete" (MODEL.md section 9; objectives ``max-radius``
                (:func:`model_max_radius`), ``stiffness``, ``holding`` and ``immobilized-range`` (:func:`_model_point_values`))
    dist, log_floor     radius distribution (a, b, n) and log Q_k floor of ``mean-log-qk``
    tol, samples, robust_seed, per_finger   tolerances (:class:`~gripdesign._robust.Tolerance` or
                ``"radius=0.2,base=0.05"``), Monte-Carlo samples, their seed and per-finger errors
                of ``robust-success`` / ``robust-immobilized`` (at the radii ``radii``)

    Varying a right-finger field (``*_right``) turns on ``options.asymmetric`` (the fingers
    are then no mirror images, so free equilibria are searched off the x = 0 axis too), as
    does ``per_finger`` with a robust objective. A box in which the torque-ratio profile
    rho + rho_slope * th2 could reach 0 on th2 in [0, pi] is refused (``ValueError`` naming rho_slope).
    """
    terms = parse_objective(objective) if isinstance(objective, str) else tuple(objective)
    vary = parse_vary(vary)
    model = check_model(model, terms)
    box = parse_bounds([f"{k}={lo}:{hi}" for k, (lo, hi) in bounds.items()] if isinstance(bounds, dict) else bounds, vary)
    if init is None:
        check_positive_int("starts", starts)
    check_positive_int("steps", steps, 0)
    if not (isinstance(learning_rate, (int, float)) and math.isfinite(learning_rate) and learning_rate > 0):
        raise ValueError(f"invalid learning_rate: must be a finite number > 0 (got {learning_rate!r})")
    radii = _check_radii(radii, terms)
    design = Design() if design is None else design
    validate(design)
    check_profile_box(design, box)
    tol = parse_tolerance(tol)
    check_positive_int("samples", samples)
    dist = check_dist(dist) if any(n == "mean-log-qk" for n, _ in terms) else tuple(dist)
    robust = any(n.startswith("robust-") for n, _ in terms)
    if (any(n in RIGHT_FIELDS for n in vary) or (robust and per_finger)):
        options = options._replace(asymmetric=True)
    # a varied stop must exist in the template
    template = normalize(design._replace(**{n: 0.5 * (box[n][0] + box[n][1]) for n in vary}))
    lo = np.asarray([box[n][0] for n in vary], dtype=float)
    hi = np.asarray([box[n][1] for n in vary], dtype=float)
    u0 = _initial_points(init, starts, seed, vary, lo, hi)
    obj = Objective(
        terms=terms, radii=radii, log=bool(log), penalty=float(penalty), range_radii=tuple(range_radii), search=search, options=options,
        dist=dist, log_floor=float(log_floor), tol=tol, samples=int(samples), seed=int(robust_seed), per_finger=bool(per_finger),
        model=model, include_fragile=bool(include_fragile), vary=tuple(vary),
    )
    if not (isinstance(verify_step, (int, float)) and math.isfinite(verify_step) and verify_step >= 0):
        raise ValueError(f"invalid verify-step: must be a finite number >= 0 (got {verify_step!r})")
    opt, update = _update_fn(optimizer, float(learning_rate), int(steps), float(decay))
    run = _ascend(u0, lo, hi, template, vary, obj, opt, update, _Stopping(int(steps), gtol, ftol, patience, backtrack, drop), progress)
    best = (run.best_v, run.best_u, run.best_g)
    verification = None
    if verify_step > 0 and model.verifiable:
        *best, verification = _verified_best(obj, design, vary, lo, hi, run.start_v, run.start_u, run.start_g, best, float(verify_step))
    return _result(model, terms, design, vary, lo, hi, u0, run, best, verification)


def _check_radii(radii, terms) -> tuple:
    """The radii of the point objectives as floats; ValueError naming ``radius`` where one is needed and not > 0."""
    radii = tuple(float(r) for r in np.atleast_1d(np.asarray(radii, dtype=float)))
    if any(n in ("stiffness", "holding", "robust-success", "robust-immobilized") for n, _ in terms):
        if not radii or not all(math.isfinite(r) and r > 0 for r in radii):
            raise ValueError(f"invalid radius: must be finite numbers > 0 (got {radii!r})")
    return radii


def _initial_points(init, starts, seed, vary, lo, hi):
    """Start points in box-normalized units (starts, n_vars): ``init`` checked, or a Latin hypercube from ``seed``."""
    if init is not None:
        x0 = np.atleast_2d(np.asarray(init, dtype=float))
        if x0.shape[1] != len(vary):
            raise ValueError(f"invalid init: must have {len(vary)} columns (got shape {x0.shape})")
        if np.any(x0 < np.asarray(lo)) or np.any(x0 > np.asarray(hi)):
            raise ValueError("invalid init: start points must lie inside the bounds")
        return (x0 - np.asarray(lo)) / np.asarray(hi - lo)
    rng = np.random.default_rng(seed)
    # stratified (Latin hypercube) starts
    return np.stack([(rng.permutation(starts) + rng.uniform(size=starts)) / starts for _ in vary], axis=1)


class _Stopping(NamedTuple):
    """Step limit, convergence test and cliff backtracking of :func:`_ascend` (see :func:`optimize`)."""

    steps: int
    gtol: float
    ftol: float
    patience: int
    backtrack: bool
    drop: float


class _Ascent(NamedTuple):
    """What :func:`_ascend` found: the best point over all starts and steps, each start's best, the traces."""

    best_v: float
    best_u: np.ndarray
    best_g: np.ndarray
    start_v: np.ndarray
    start_u: np.ndarray
    start_g: np.ndarray
    history: list
    grad_norm: list
    values: list
    converged: bool
    done: int
    u: np.ndarray


def _ascend(u0, lo, hi, template, vary, obj, opt, update, stop: _Stopping, progress) -> _Ascent:
    """Projected gradient ascent of every start at once (box-normalized units), with cliff backtracking."""
    u = jnp.asarray(u0, dtype=jnp.float64)
    state = jax.vmap(opt.init)(u)
    n = u.shape[0]
    best_v, best_u, best_g = -np.inf, np.asarray(u[0]), np.zeros(len(vary))
    start_v, start_u, start_g = np.full(n, -np.inf), np.asarray(u).copy(), np.zeros((n, len(vary)))
    history, grad_norm, values = [], [], []
    calm, scale, prev, converged, done = np.zeros(n, dtype=int), np.ones(n), None, False, 0
    keep_u, keep_state, keep_v, keep_g = None, None, None, None
    for k in range(stop.steps + 1):
        u_now = np.asarray(u)
        v, gu = _evaluate_u(u_now, lo, hi, template, vary, obj)
        v = np.where(np.isfinite(v), v, -np.inf)
        if keep_u is not None and stop.backtrack:
            # a step that falls off a cliff (the objective drops by more than ``drop``) is
            # undone and that start's step size halved: iterates settle on the cliff edge
            fell = v < keep_v - stop.drop * (1 + np.abs(keep_v))
            scale = np.where(fell, 0.5 * scale, np.minimum(1.0, 1.25 * scale))
            u_now, v, gu = np.where(fell[:, None], keep_u, u_now), np.where(fell, keep_v, v), np.where(fell[:, None], keep_g, gu)
            state = jax.tree_util.tree_map(lambda a, b: jnp.where(fell.reshape((-1,) + (1,) * (a.ndim - 1)), a, b), keep_state, state)
            u = jnp.asarray(u_now)
        # projected gradient: components pushing out of the box at an active bound vanish
        pg = np.where(((u_now <= 0) & (gu < 0)) | ((u_now >= 1) & (gu > 0)), 0.0, gu)
        pgn = np.linalg.norm(pg, axis=1)
        i = int(np.argmax(v))
        if v[i] > best_v:
            best_v, best_u, best_g = float(v[i]), u_now[i], gu[i]
        better = v > start_v
        start_v, start_u, start_g = np.where(better, v, start_v), np.where(better[:, None], u_now, start_u), np.where(better[:, None], gu, start_g)
        if k == stop.steps:  # the last iterate is scored, not updated
            break
        values.append(v)
        history.append(float(np.max(v)))
        grad_norm.append(float(pgn[i]))
        done = k + 1
        if progress is not None:
            progress(k + 1, float(best_v), float(pgn[i]))
        if prev is not None:
            calm = np.where(np.abs(v - prev) <= stop.ftol * (1 + np.abs(v)), calm + 1, 0)
        prev = v
        if np.all((pgn < stop.gtol) | (calm >= stop.patience) | (scale < 1e-3)):
            converged = True
            break
        keep_u, keep_state, keep_v, keep_g = u_now, state, v, gu
        u, state = update(u, state, jnp.asarray(gu), jnp.asarray(scale)[:, None])
    return _Ascent(best_v, best_u, best_g, start_v, start_u, start_g, history, grad_norm, values, converged, done, np.asarray(u))


def _result(model, terms, design, vary, lo, hi, u0, run: _Ascent, best, verification) -> OptimizeResult:
    """The :class:`OptimizeResult` of the best point ``best`` = (value, u, gradient in u)."""
    v_best, best_u, best_g = best
    x_best = np.asarray(lo) + best_u * np.asarray(hi - lo)
    g_x = np.asarray(best_g) / np.asarray(hi - lo)
    final_design = design._replace(**{nm: float(x_best[j]) for j, nm in enumerate(vary)})
    out = {name: None if val is None else float(val) for name, val in final_design._asdict().items()}
    name = ",".join(f"{a}:{b:g}" if len(terms) > 1 or b != 1 else a for a, b in terms)
    return OptimizeResult(
        model=model.name, objective=name, design=out, value=float(v_best), gradient={nm: float(g_x[j]) for j, nm in enumerate(vary)},
        history=run.history, grad_norm=run.grad_norm, values=np.asarray(run.values).reshape(len(run.values), len(u0)),
        starts=np.asarray(lo) + u0 * np.asarray(hi - lo), final=np.asarray(lo) + run.u * np.asarray(hi - lo),
        converged=run.converged, steps=run.done, verification=verification,
    )


#: Objectives whose value a dense radius check measures directly: (verified value of a Verification).
_VERIFIED = {
    "max-radius": lambda v, frag: v.contiguous_max_radius if frag else v.contiguous_max_radius_robust,
    "max-radius-any": lambda v, frag: v.max_radius_any if frag else float(np.max(v.radii[v.held & ~v.fragile], initial=np.nan)),
    "grasp-range": lambda v, frag: longest_run_length(v, frag),
}


def _verified_best(obj: Objective, design, vary, lo, hi, start_v, start_u, start_g, best, step):
    """Dense-check every start's best design; for a radius objective keep the one whose checked value is best.

    Returns (value, u, gradient, verification dict of the kept design).
    """
    keep = np.flatnonzero(np.isfinite(start_v))
    if keep.size == 0:
        return (*best, None)
    xs = lo + start_u[keep] * (hi - lo)
    designs = [design._replace(**{nm: float(x[j]) for j, nm in enumerate(vary)}) for x in xs]
    r_lo, r_hi = obj.search.r_min, obj.search.r_max
    checks = verify_many(designs, r_lo, r_hi, step, options=obj.options)
    name = obj.terms[0][0] if len(obj.terms) == 1 else None
    if name in _VERIFIED:
        scores = np.array([_VERIFIED[name](c, obj.include_fragile) for c in checks], dtype=float)
        scores = np.where(np.isfinite(scores), scores, -np.inf)
        k = int(np.argmax(scores))
        d = verification_to_dict(checks[k])
        d["verified_value"] = float(scores[k]) if np.isfinite(scores[k]) else None
        d["verified_values"] = [float(x) if np.isfinite(x) else None for x in scores]
        return float(start_v[keep[k]]), start_u[keep[k]], start_g[keep[k]], d
    k = int(np.argmax(start_v[keep]))
    return float(start_v[keep[k]]), start_u[keep[k]], start_g[keep[k]], verification_to_dict(checks[k])

