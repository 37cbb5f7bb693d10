r"""Equilibria of the object under the constraints of MODEL.md section 4.

For every active set (free, palm, left stop, right stop and the four pairs) the
KKT conditions $F(p) + \sum_j \lambda_j \nabla g_j(p) = 0$ reduce to two equations
$r_A(p) = 0$ in the object centre $p$:

============  =========================================
active set     residual $r_A(p)$
============  =========================================
free           $F(p)$
palm           $(F_x,\; y - O_r)$
left stop      $(\theta_1 - \theta_{L},\; F\cdot u_1)$  (F normal to the stopped link)
right stop     $(\theta_3 - \theta_{R},\; F\cdot u_3)$
two of them    the two constraint functions (a vertex)
============  =========================================

Candidates come from sign changes of the one-dimensional reductions (the free
set along $x = 0$, the palm along $y = O_r$, each stop along its stopped link),
refined by Illinois regula falsi (the bracket is kept), plus the closed-form vertices; every
other candidate is then polished by safeguarded Newton iterations on $r_A$ (a step is kept
only if it lowers $|r_A|$ inside the domain of the tangent construction). Everything is
batched with ``vmap`` by the caller (``_analyze`` also compacts the slots that hold a seed);
nothing here branches in Python on traced values.

The polished position is differentiated implicitly: with $r_A(p^*, \xi) = 0$ for
design parameters $\xi$, $\mathrm{d}p^*/\mathrm{d}\xi = -(\partial r_A/\partial p)^{-1}
\partial r_A/\partial\xi$ (one 2x2 solve in a ``custom_jvp``; the Newton iterations
are never unrolled by autodiff).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ._design import Design, finger, has_stop, safe_stop
from ._geometry import HandGeometry, distal_link, dot, finger_domain, left_finger, mirror, contacts_on_links, fingers_collide, hand_geometry
from ._numerics import det2, implicit_root, perp, safe_norm, solve2
from ._statics import finger_forces, potential_of_angles, resultant, tendon_forces
from .codes import ACTIVE_CONSTRAINTS, FIRST_ACTIVE, N_ACTIVE, OUTCOME_OF_SET, SECOND_ACTIVE, ActiveSet, CandidateStatus


class SolverOptions(NamedTuple):
    """Static settings of the equilibrium search (hashable: used as a ``jit`` static argument).

    n_scan          samples along each scan curve (free x = 0 by proximal contact length,
                    palm y = O_r (half of them on the half x > 0 for mirror-image fingers),
                    each stopped link; the stopped links also refine their domain edges).
                    The default 32 gives the same outcomes and statuses as 1024 (with 24
                    refinement steps and 6 Newton iterations) on both study grids and on
                    24,576 random designs (benchmarks/README.md); 24 already misses grasps
    max_roots       candidate slots kept per scan (its first sign changes)
    bisect_iters    bracket refinement steps (Illinois regula falsi) per root before Newton
    newton_iters    safeguarded Newton iterations per candidate
    reject_collisions   treat positions where the two fingers' links overlap as invalid
    stop_search     search the stop active sets (stopped links, vertices); ``False`` is only
                    right for designs without stops (``analyze`` and ``sweep`` turn it off
                    when no point of the batch has a stop; fewer candidate slots)
    asymmetric      the fingers may differ (right-finger fields): also seed free equilibria
                    off the axis x = 0 by following the curve F_x = 0 (``_asymmetric``);
                    ``analyze`` turns it on for a concrete design that is not symmetric
    """

    n_scan: int = 32
    max_roots: int = 3
    bisect_iters: int = 8
    newton_iters: int = 4
    reject_collisions: bool = False
    stop_search: bool = True
    asymmetric: bool = False


def tolerances(dtype):
    """(residual tolerance, constraint tolerance): 1.8e-11 and 1.8e-10 in float64, 6e-5 and 6e-4 in float32."""
    eps = jnp.finfo(dtype).eps
    residual_tol = 10 * eps**0.75
    return residual_tol, 10 * residual_tol


def _left_dir(theta):
    return jnp.stack([-jnp.cos(theta), jnp.sin(theta)]), jnp.stack([jnp.sin(theta), jnp.cos(theta)])


def _right_dir(theta):
    return jnp.stack([jnp.cos(theta), jnp.sin(theta)]), jnp.stack([-jnp.sin(theta), jnp.cos(theta)])


def residual(position, design: Design, radius, active_set):
    """r_A(p) of the table above and whether p is inside the tangent construction's domain."""
    r, geom = residual_and_geometry(position, design, radius, active_set)
    return r, geom.domain_ok


def residual_and_geometry(position, design: Design, radius, active_set):
    """r_A(p) and the hand geometry at p it was built from."""
    geom = hand_geometry(position, design, radius)
    force = resultant(tendon_forces(geom, design), geom.normal)
    th1, th3 = geom.theta[0], geom.theta[2]
    u1, _ = _left_dir(th1)
    u3, _ = _right_dir(th3)
    g_palm = position[1] - radius
    g_left = th1 - safe_stop(design.stop_left)
    g_right = th3 - safe_stop(design.stop_right)
    rows = jnp.stack(
        [
            force,
            jnp.stack([force[0], g_palm]),
            jnp.stack([g_left, dot(force, u1)]),
            jnp.stack([g_right, dot(force, u3)]),
            jnp.stack([g_left, g_right]),
            jnp.stack([g_palm, g_left]),
            jnp.stack([g_palm, g_right]),
        ]
    )
    return rows[active_set], geom


class _NewtonState(NamedTuple):
    p: jnp.ndarray  # iterate
    r: jnp.ndarray  # its residual
    jac: jnp.ndarray  # and Jacobian
    m: jnp.ndarray  # |r|^2 (inf outside the domain)
    alpha: jnp.ndarray  # step length


def _newton(fun, p0, iters):
    """Safeguarded Newton on fun(p) -> (r, domain_ok), never leaving the domain.

    Each iteration evaluates the residual and its Jacobian once (one forward-mode pass), at
    the trial point $q = p - \alpha J(p)^{-1} r(p)$: the trial is accepted if it lowers
    $|r|^2$ (its Jacobian then serves the next step, and $\alpha$ returns to 1); otherwise the
    iterate stays and $\alpha$ is quartered. So an iterate never gets worse, and a full step
    costs one evaluation instead of one per tried step length.
    """
    dtype = p0.dtype

    def with_residual(q):
        r, ok = fun(q)
        return r, (r, ok)

    def linearize(q):
        jac, (r, ok) = jax.jacfwd(with_residual, has_aux=True)(q)
        m = dot(r, r)
        return r, jac, jnp.where(ok & jnp.isfinite(m), m, jnp.inf)

    def body(i, st: _NewtonState) -> _NewtonState:
        # iteration 0 evaluates p0 itself and takes it unconditionally: ``linearize`` is traced
        # once (in this body) instead of once more for the initial point
        first = i == 0
        step, solvable = solve2(st.jac, st.r)
        q = st.p - st.alpha * jnp.where(first, 0.0, step)
        r_q, jac_q, m_q = linearize(q)
        better = first | (solvable & (m_q < st.m))
        pick = lambda new, old: jnp.where(better, new, old)  # noqa: E731
        return _NewtonState(pick(q, st.p), pick(r_q, st.r), pick(jac_q, st.jac), pick(m_q, st.m), jnp.where(better, 1.0, 0.25 * st.alpha).astype(dtype))

    n = p0.shape[0]  # a square system: r and p have the same length
    st0 = _NewtonState(p0, jnp.zeros_like(p0), jnp.zeros((n, n), dtype), jnp.full((), jnp.inf, dtype), jnp.ones((), dtype))
    return jax.lax.fori_loop(0, iters + 1, body, st0).p


def _sample_fractions(n, geometric, dtype):
    """Sample positions in [0, 1]: uniform, or a quarter geometric towards 0 (1e-6 .. 1/16).

    Next to the joint a grasp's valid window can be far thinner than a uniform step
    (forces grow like 1/c1 there), so the free scan crowds samples towards that end.
    """
    if not geometric:
        return jnp.linspace(0.0, 1.0, n, dtype=dtype)
    n_geo = n // 4
    frac = jnp.concatenate([jnp.geomspace(1e-6, 1.0 / 16, n_geo, endpoint=False), jnp.linspace(1.0 / 16, 1.0, n - n_geo)])
    return jnp.concatenate([jnp.zeros(1), frac[1:]]).astype(dtype)


def _brackets(s, h, ok):
    """Sign-change brackets of samples (h, ok) at ``s`` (m,): mask (m-1,) of the intervals [s_i, s_i+1].

    A bracket counts only where both ends are in the tangent construction's domain and it
    is not a force pole. Contact lengths are >= 0 by construction, so a pole (some c -> 0)
    shows up as a sign change through infinity: |h| grows towards the bracket from both sides.
    """
    h = jnp.where(ok, h, 1.0)
    mag = jnp.abs(h)
    rising_left = jnp.concatenate([jnp.array([False]), mag[1:-1] > mag[:-2]])
    rising_right = jnp.concatenate([mag[1:-1] > mag[2:], jnp.array([False])])
    no_pole = ~(rising_left & rising_right)
    sign_change = (h[:-1] == 0) | (h[:-1] * h[1:] < 0)
    return sign_change & ok[:-1] & ok[1:] & no_pole & (s[1:] > s[:-1])


def _bracket_scan(sample, s, k, iters, edges=0, edge_iters=20, n_edge=12, domain=None):
    r"""First ``k`` sign changes of a scalar $h(s)$ over the samples ``s`` (n,), refined.

    ``sample(s) -> (h, ok)``. Brackets as in :func:`_brackets`. With ``edges`` > 0 the
    first ``edges`` boundaries of the domain (an ``ok`` change between two samples) are
    bisected, and ``n_edge`` samples spaced geometrically from the boundary to the first
    sample inside are scanned too: a root between the boundary and that sample (where the
    other finger's construction just becomes defined, within 1e-3 of it) has no bracket
    among the regular samples. Each bracket is refined by ``iters`` Illinois (modified
    regula falsi) steps, which keep the bracket and converge superlinearly; Newton
    polishes afterwards. ``domain(s) -> ok`` (default: ``sample``'s ``ok``) is what the
    edge bisection evaluates; a cheaper one that gives the same ``ok`` saves most of its cost.
    Returns (roots (k,), found (k,)).
    """
    domain = (lambda m: sample(m)[1]) if domain is None else domain
    h, ok = jax.vmap(sample)(s)
    lo, hi, h_lo, h_hi = s[:-1], s[1:], h[:-1], h[1:]
    bracket = _brackets(s, h, ok) & (s[-1] > s[0])
    if edges:
        change = ok[:-1] != ok[1:]
        tidx = jnp.nonzero(change, size=edges, fill_value=0)[0]
        tfound = change[tidx] & (jnp.arange(edges) < jnp.sum(change))
        frac = jnp.concatenate([jnp.zeros(1), jnp.geomspace(1e-6, 1.0, n_edge - 1)]).astype(s.dtype)

        def edge_samples(i):
            inside, outside = jnp.where(ok[i + 1], s[i + 1], s[i]), jnp.where(ok[i + 1], s[i], s[i + 1])

            def body(_, st):
                good, bad = st
                m = 0.5 * (good + bad)
                ok_m = domain(m)
                return jnp.where(ok_m, m, good), jnp.where(ok_m, bad, m)

            edge = jax.lax.fori_loop(0, edge_iters, body, (inside, outside))[0]
            # ascending in s either way
            pts = edge + (inside - edge) * frac
            return jnp.where(ok[i + 1], pts, pts[::-1])

        es = jax.vmap(edge_samples)(tidx)  # (edges, n_edge)
        eh, eok = jax.vmap(jax.vmap(sample))(es)
        eb = jax.vmap(_brackets)(es, eh, eok) & tfound[:, None]
        lo = jnp.concatenate([lo, es[:, :-1].ravel()])
        hi = jnp.concatenate([hi, es[:, 1:].ravel()])
        h_lo = jnp.concatenate([h_lo, eh[:, :-1].ravel()])
        h_hi = jnp.concatenate([h_hi, eh[:, 1:].ravel()])
        bracket = jnp.concatenate([bracket, eb.ravel()])
    idx = jnp.nonzero(bracket, size=k, fill_value=0)[0]
    found = bracket[idx] & (jnp.arange(k) < jnp.sum(bracket))

    def refine(a, b, ha, hb):
        # invariant: ha * hb <= 0; ``side`` remembers which end was kept last (Illinois halving)
        def body(_, st):
            a, b, ha, hb, side = st
            den = hb - ha
            m = jnp.where(den != 0, (a * hb - b * ha) / jnp.where(den != 0, den, 1.0), 0.5 * (a + b))
            m = jnp.clip(m, jnp.minimum(a, b), jnp.maximum(a, b))
            hm = sample(m)[0]
            keep_a = hm * hb > 0  # root between a and m: m replaces b
            a_new = jnp.where(keep_a, a, m)
            b_new = jnp.where(keep_a, m, b)
            ha_new = jnp.where(keep_a, jnp.where(side == 1, 0.5 * ha, ha), hm)
            hb_new = jnp.where(keep_a, hm, jnp.where(side == -1, 0.5 * hb, hb))
            return a_new, b_new, ha_new, hb_new, jnp.where(keep_a, 1, -1).astype(jnp.int32)

        a, b, ha, hb, _ = jax.lax.fori_loop(0, iters, body, (a, b, ha, hb, jnp.int32(0)))
        return jnp.where(jnp.abs(ha) < jnp.abs(hb), a, b)

    h_lo, h_hi = h_lo[idx], h_hi[idx]
    roots = jax.vmap(refine)(lo[idx], hi[idx], h_lo, h_hi)
    # a pole that slipped through ends with |h| larger than at either end of its bracket
    h_root = jax.vmap(lambda si: sample(si)[0])(roots)
    found = found & (jnp.abs(h_root) <= jnp.minimum(jnp.abs(h_lo), jnp.abs(h_hi)))
    return roots, found


def _line_scan(o, u, e, lo, hi, design, radius, n, k, iters):
    """Roots of F(o + s u).e for s in [lo, hi] (the palm): positions (k, 2), found (k,)."""

    def sample(si):
        geom = hand_geometry(o + si * u, design, radius)
        h = dot(resultant(tendon_forces(geom, design), geom.normal), e)
        return h, geom.domain_ok & jnp.isfinite(h)

    s = lo + (hi - lo) * _sample_fractions(n, False, radius.dtype)
    roots, found = _bracket_scan(sample, s, k, iters)
    return o[None, :] + roots[:, None] * u[None, :], found


def _stop_line_scan(stop, f_s, f_o, half, reach, n, k, iters):
    r"""Roots of $F\cdot u$ along a stopped proximal link, in that finger's frame (mirrored for the right).

    The stopped finger's proximal link is fixed ($\theta = $ ``stop``), so the disc centre
    $p = J_1 + (O_r + t) n + c\,u$ is parametrized by the contact length $c \in (0, l_1)$ on it;
    only the stopped finger's distal link and the other finger are constructed per sample.
    ``f_s``, ``f_o`` are the stopped and the other finger's parameters. The domain edges are
    refined (``_bracket_scan``'s ``edges``; a root can sit within 1e-3 of where the other
    finger's construction becomes defined, closer than any regular sample) with a domain test
    that builds no angles. Returns positions (k, 2) in this frame and found (k,).
    """
    dtype = reach.dtype
    u, nrm = _left_dir(stop)
    j1 = jnp.stack([-half, jnp.zeros_like(half)])
    o = j1 + reach * nrm
    j2 = j1 + f_s.l1 * u

    def sample(c):
        p = o + c * u
        th2, c2, n2, _, _, ok2 = distal_link(p, j1, nrm, u, f_s.l1, f_s.l2, reach)
        th3, th4, c3, c4, n3, n4, _, _, _, ok_o = left_finger(mirror(p), half, f_o.l1, f_o.l2, reach)
        ok = ok2 & ok_o
        fa, fb = finger_forces(stop, th2, c, c2, ok, f_s)
        fc, fd = finger_forces(th3, th4, c3, c4, ok, f_o)
        force = fa * nrm + fb * n2 + fc * mirror(n3) + fd * mirror(n4)
        h = dot(force, u)
        return h, ok & jnp.isfinite(h)

    def domain(c):
        p = o + c * u
        d2 = p - j2
        return (dot(d2, d2) - reach**2 > 0) & finger_domain(mirror(p), half, f_o.l1, reach)

    c_lo = jnp.maximum(1e-6 * f_s.l1, 4 * jnp.sqrt(jnp.finfo(dtype).eps) * reach)
    c_hi = f_s.l1 * (1 - 1e-6)
    s = c_lo + (c_hi - c_lo) * _sample_fractions(n, False, dtype)
    roots, found = _bracket_scan(sample, s, k, iters, edges=2, domain=domain)
    return o[None, :] + roots[:, None] * u[None, :], found


def _free_axis_scan(design: Design, radius, options: SolverOptions):
    r"""Free equilibria on the symmetry axis x = 0, parametrized by the proximal contact length c1.

    On x = 0, $|p - J_1|^2 = (b_r/2)^2 + y^2 = c_1^2 + (O_r + t)^2$, so
    $y(c_1) = \sqrt{c_1^2 + (O_r+t)^2 - (b_r/2)^2}$ covers exactly the valid range 0 < c1 < l1,
    uniformly also next to the joint where the valid window can be a sliver. For mirror-image
    fingers $F_x(0, y) = 0$ identically and $F_y = 2 F_{y,\mathrm{left}}$, so only the left
    finger is computed; otherwise (``options.asymmetric``) the whole hand.
    """
    dtype = radius.dtype
    reach = radius + design.thickness
    half = design.base / 2
    fl = finger(design, 0)
    c_lo = jnp.maximum(1e-6 * fl.l1, 4 * jnp.sqrt(jnp.finfo(dtype).eps) * reach)
    c_hi = fl.l1 - 1e-6 * fl.l1
    lo = jnp.maximum(jnp.sqrt(jnp.maximum(radius**2 + half**2 - reach**2, 0.0)), c_lo)

    def point(c1):
        return jnp.stack([jnp.zeros_like(c1), jnp.sqrt(jnp.maximum(c1**2 + reach**2 - half**2, 0.0))])

    def sample(c1):
        p = point(c1)
        if options.asymmetric:
            geom = hand_geometry(p, design, radius)
            h = resultant(tendon_forces(geom, design), geom.normal)[1]
            return h, geom.domain_ok & jnp.isfinite(h)
        th1, th2, c1_, c2, n1, n2, j1, j2, tip, ok = left_finger(p, half, fl.l1, fl.l2, reach)
        # the right finger is the mirror image: same angles and contact lengths
        geom = HandGeometry(
            theta=jnp.stack([th1, th2, th1, th2]),
            contact_length=jnp.stack([c1_, c2, c1_, c2]),
            normal=jnp.stack([n1, n2, n1, n2]),
            joint=jnp.stack([j1, j2, j1, j2]),
            tip=jnp.stack([tip, tip]),
            domain_ok=ok,
        )
        f = tendon_forces(geom, design)
        h = 2.0 * (f[0] * n1[1] + f[1] * n2[1])
        return h, ok & jnp.isfinite(h)

    s = lo + (c_hi - lo) * _sample_fractions(options.n_scan, True, dtype)
    roots, found = _bracket_scan(sample, s, options.max_roots, options.bisect_iters)
    return jax.vmap(point)(roots), found & (c_hi > lo)


def slot_count(options: SolverOptions) -> int:
    """Number of candidate slots :func:`equilibria` returns for ``options`` (static)."""
    k = options.max_roots
    palm = k if options.asymmetric else 2 * (k - 1)
    return k + palm + 1 + (2 * k + 3 if options.stop_search else 0) + (k if options.asymmetric else 0)


def _palm_seeds(design: Design, radius, options: SolverOptions):
    """Roots of F_x along the palm line y = O_r, over the x for which both proximal contacts can lie on their links."""
    dtype = radius.dtype
    reach = radius + design.thickness
    half = design.base / 2
    fl, fr = finger(design, 0), finger(design, 1)
    n, k, iters = options.n_scan, options.max_roots, options.bisect_iters
    e_x = jnp.array([1.0, 0.0], dtype=dtype)
    e_y = jnp.array([0.0, 1.0], dtype=dtype)
    x_lo = half - jnp.sqrt(jnp.maximum(fr.l1**2 + reach**2 - radius**2, 0.0))
    x_hi = jnp.sqrt(jnp.maximum(fl.l1**2 + reach**2 - radius**2, 0.0)) - half
    if options.asymmetric:
        return _line_scan(radius * e_y, e_x, e_x, x_lo, x_hi, design, radius, n, k, iters)
    # mirror-image fingers: F_x(-x, O_r) = -F_x(x, O_r), so the half x > 0 is scanned at the
    # same spacing and each root also gives its mirror image (k - 1 pairs; x = 0 is p_mid)
    x0 = 1e-9 * x_hi
    half_p, half_ok = _line_scan(radius * e_y, e_x, e_x, x0, x_hi, design, radius, max(n // 2, 8), k - 1, iters)
    palm_p = jnp.stack([half_p * jnp.array([-1.0, 1.0], dtype), half_p], axis=1).reshape(-1, 2)
    return palm_p, jnp.stack([half_ok, half_ok], axis=1).reshape(-1)


def _stop_seeds(design: Design, radius, options: SolverOptions):
    """Candidates of the stop active sets: roots along each stopped link (F tangential to it) and
    the three closed-form vertices; (positions (2k + 3, 2), present (2k + 3,))."""
    dtype = radius.dtype
    reach = radius + design.thickness
    half = design.base / 2
    zero = jnp.zeros_like(half)
    fl, fr = finger(design, 0), finger(design, 1)
    n, k, iters = options.n_scan, options.max_roots, options.bisect_iters
    e_y = jnp.array([0.0, 1.0], dtype=dtype)
    L, R = safe_stop(design.stop_left), safe_stop(design.stop_right)
    has_l, has_r = has_stop(design.stop_left), has_stop(design.stop_right)
    j1, j3 = jnp.stack([-half, zero]), jnp.stack([half, zero])
    (u1, n1), (u3, n3) = _left_dir(L), _right_dir(R)
    # each stop along its stopped link (contact length c in (0, l1)), F tangential to it;
    # the right one in its mirrored frame (the roles of the fingers swapped)
    fingers = jax.tree_util.tree_map(lambda a, b: jnp.stack([a, b]), fl, fr)
    others = jax.tree_util.tree_map(lambda a, b: jnp.stack([b, a]), fl, fr)
    stop_p, stop_ok = jax.vmap(_stop_line_scan, in_axes=(0, 0, 0, None, None, None, None, None))(jnp.stack([L, R]), fingers, others, half, reach, n, k, iters)
    stop_p = stop_p * jnp.stack([jnp.ones(2, dtype), jnp.array([-1.0, 1.0], dtype)])[:, None, :]
    stop_ok = stop_ok & jnp.stack([has_l, has_r])[:, None]

    # vertices: the disc tangent to two fixed lines (stopped links offset by O_r + t, the palm
    # offset by O_r); the contact must lie on the stopped link itself, not on its extension
    def on_link(p, joint, u, l1):
        c = (p - joint) @ u
        return (c > 0) & (c < l1)

    p_lr, ok_lr = solve2(jnp.stack([n1, n3]), jnp.stack([j1 @ n1 + reach, j3 @ n3 + reach]))
    ok_lr = ok_lr & on_link(p_lr, j1, u1, fl.l1) & on_link(p_lr, j3, u3, fr.l1) & has_l & has_r
    p_pl, ok_pl = solve2(jnp.stack([e_y, n1]), jnp.stack([radius, j1 @ n1 + reach]))
    ok_pl = ok_pl & on_link(p_pl, j1, u1, fl.l1) & has_l
    p_pr, ok_pr = solve2(jnp.stack([e_y, n3]), jnp.stack([radius, j3 @ n3 + reach]))
    ok_pr = ok_pr & on_link(p_pr, j3, u3, fr.l1) & has_r
    return jnp.concatenate([stop_p.reshape(2 * k, 2), jnp.stack([p_lr, p_pl, p_pr])]), jnp.concatenate([stop_ok.reshape(2 * k), jnp.stack([ok_lr, ok_pl, ok_pr])])


def seeds(design: Design, radius, options: SolverOptions):
    """Candidate positions (n, 2), their active sets (n,) and whether each slot holds one (n,).

    Free set on x = 0 (:func:`_free_axis_scan`), palm line, the palm centre (with mirror-image
    fingers F_x(0, O_r) = 0 exactly and its valid window in x can be narrower than the scan's
    spacing; Newton polishes it otherwise), the stop sets, and for asymmetric fingers free
    equilibria off the axis (:mod:`gripdesign._asymmetric`).
    """
    k = options.max_roots
    free_p, free_ok = _free_axis_scan(design, radius, options)
    palm_p, palm_ok = _palm_seeds(design, radius, options)
    p_mid = jnp.stack([jnp.zeros_like(design.base), radius])
    positions = [free_p, palm_p, p_mid[None]]
    codes = [np.full(k, ActiveSet.FREE), np.full(palm_p.shape[0], ActiveSet.PALM), [ActiveSet.PALM]]
    present = [free_ok, palm_ok, jnp.ones(1, bool)]
    if options.stop_search:
        stop_p, stop_ok = _stop_seeds(design, radius, options)
        positions.append(stop_p)
        codes += [np.repeat([ActiveSet.LEFT_STOP, ActiveSet.RIGHT_STOP], k), [ActiveSet.LEFT_RIGHT, ActiveSet.PALM_LEFT, ActiveSet.PALM_RIGHT]]
        present.append(stop_ok)
    if options.asymmetric:
        from ._asymmetric import off_axis_free_seeds

        off_p, off_ok = off_axis_free_seeds(design, radius, options.n_scan, k, options.bisect_iters)
        positions.append(off_p)
        codes.append(np.full(k, ActiveSet.FREE))
        present.append(off_ok)
    return jnp.concatenate(positions), jnp.asarray(np.concatenate(codes), dtype=jnp.int32), jnp.concatenate(present)


def _position_residual(position, design, radius, active_set):
    """r_A(p): the residual whose root :func:`evaluate` differentiates implicitly (:func:`implicit_root`)."""
    return residual(position, design, radius, active_set)[0]


class Equilibria(NamedTuple):
    """Every candidate equilibrium of one configuration (leading axis: candidate slot).

    active_set        index into ``ACTIVE_SET_NAMES``
    status            index into ``CANDIDATE_STATUSES``
    stable            a stable KKT point (strict local minimum of V on the feasible set)
    unique            False for a repeat of an earlier slot (same active set and position)
    outcome           the outcome this equilibrium would be (index into ``OUTCOMES``)
    position          (2,) object centre
    theta             (4,) joint angles
    contact_forces    (4,) real contact forces f1..f4 (stop share included), units of T
    tendon_forces     (4,) f_a, f_b, f_c, f_d from the tendon alone
    contact_lengths   (4,) c1..c4
    stop_torques      (2,) lambda_L, lambda_R, units of T r1
    palm_force        lambda_P, units of T
    stiffness         (2, 2) K_g = Hessian of V
    Q_k               det K_g
    stability_margin  smallest curvature of the Lagrangian on the free directions (vertex: smallest multiplier)
    holding_force     (4,) H for +x, -x, +y and the minimum over directions (immobilized; 0 otherwise)
    potential         V, units of T r1
    fingers_collide   the two fingers' links overlap at this position
    residual          max |r_A| after Newton
    """

    active_set: jnp.ndarray
    status: jnp.ndarray
    stable: jnp.ndarray
    unique: jnp.ndarray
    outcome: jnp.ndarray
    position: jnp.ndarray
    theta: jnp.ndarray
    contact_forces: jnp.ndarray
    tendon_forces: jnp.ndarray
    contact_lengths: jnp.ndarray
    stop_torques: jnp.ndarray
    palm_force: jnp.ndarray
    stiffness: jnp.ndarray
    Q_k: jnp.ndarray
    stability_margin: jnp.ndarray
    holding_force: jnp.ndarray
    potential: jnp.ndarray
    fingers_collide: jnp.ndarray
    residual: jnp.ndarray


def _safe_div(num, den):
    ok = den != 0
    return jnp.where(ok, num / jnp.where(ok, den, 1.0), 0.0)


class _Multipliers(NamedTuple):
    """The active constraints' multipliers of one candidate and what their solve needs again."""

    lam: jnp.ndarray  # (3,) palm, left stop, right stop
    lam_a: jnp.ndarray  # first active constraint's multiplier
    lam_b: jnp.ndarray  # second's (vertices)
    pair_ok: jnp.ndarray  # the vertex's 2x2 system is regular
    ga: jnp.ndarray  # gradient of the first active constraint
    gb: jnp.ndarray  # of the second
    ia: jnp.ndarray
    ib: jnp.ndarray
    active: jnp.ndarray  # (3,) which constraints are active
    n_active: jnp.ndarray


def _converged(position, design: Design, radius, active_set, present):
    """Whether Newton converged: |r_A| below tolerance, or below its rounding floor next to a joint;
    max |r_A|; and the hand geometry at ``position`` (no gradient flows through any of them)."""
    dtype = radius.dtype
    residual_tol, _ = tolerances(dtype)
    position, design, radius = jax.lax.stop_gradient((position, design, radius))

    def with_geometry(q):
        r, geom = residual_and_geometry(q, design, radius, active_set)
        return r, (r, geom)

    # one forward-mode pass gives r, its Jacobian and the geometry (one trace of the construction)
    jac_r, (r, geom) = jax.jacfwd(with_geometry, has_aux=True)(position)
    # next to a joint the residual cannot drop below its rounding floor |dr/dp| ulp(p)
    floor = 8 * jnp.finfo(dtype).eps * (jnp.abs(jac_r) @ (jnp.abs(position) + 1))
    floor = jnp.where(jnp.isfinite(floor), floor, 0.0)
    ok = present & geom.domain_ok & jnp.all(jnp.abs(r) < residual_tol * (1 + radius) + floor)
    return ok, jnp.max(jnp.abs(r)), geom


def _statics_at(p, design: Design, radius):
    """Geometry, angle Jacobian (4, 2) and Hessians (4, 2, 2), K_g and the tendon forces at ``p``.

    K_g by the chain rule through the angles: K_g = sum_i dV/dth_i H(th_i) + J^T (d2V/dth2) J.
    """
    def theta_fn(q):
        geom = hand_geometry(q, design, radius)
        return geom.theta, geom

    def jac_fn(q):
        jac, geom = jax.jacfwd(theta_fn, has_aux=True)(q)
        return jac, (jac, geom)

    # nested forward mode: the geometry, its angle Jacobian and Hessians from one trace of the construction
    hess_th, (jac_th, geom) = jax.jacfwd(jac_fn, has_aux=True)(p)
    dv = jax.grad(potential_of_angles)(geom.theta, design)
    d2v = jax.hessian(potential_of_angles)(geom.theta, design)
    k_g = jnp.einsum("i,ijk->jk", dv, hess_th) + jnp.einsum("il,ij,lk->jk", d2v, jac_th, jac_th)
    return geom, jac_th, hess_th, 0.5 * (k_g + k_g.T), tendon_forces(geom, design)


def _multipliers(force, jac_th, active_set, dtype) -> _Multipliers:
    """Multipliers of the active constraints: F + sum_j lambda_j grad g_j = 0 (one or two of palm, left, right)."""
    grads = jnp.stack([jnp.array([0.0, 1.0], dtype=dtype), jac_th[0], jac_th[2]])  # palm, left, right
    active = jnp.asarray(ACTIVE_CONSTRAINTS)[active_set]
    n_active = jnp.asarray(N_ACTIVE)[active_set]
    ia, ib = jnp.asarray(FIRST_ACTIVE)[active_set], jnp.asarray(SECOND_ACTIVE)[active_set]
    ga, gb = grads[ia], grads[ib]
    lam_single = -_safe_div(force @ ga, ga @ ga)
    lam_pair, pair_ok = solve2(jnp.stack([ga, gb], axis=1), -force)
    lam_a = jnp.where(n_active == 2, lam_pair[0], lam_single)
    lam_b = jnp.where(n_active == 2, lam_pair[1], 0.0)
    lam = jnp.zeros(3, dtype).at[ia].add(jnp.where(n_active >= 1, lam_a, 0.0)).at[ib].add(lam_b)
    return _Multipliers(lam, lam_a, lam_b, pair_ok, ga, gb, ia, ib, active, n_active)


def _holding_force(m: _Multipliers, real, c, vertex, dtype):
    """Holding force of a vertex (MODEL.md section 6): (4,) for +x, -x, +y and the minimum.

    Under an external load w the multipliers change linearly, lambda(w) = -G^{-1} (F + w) with
    G = [g_a, g_b], and so do the stopped fingers' real forces f1 = f_a + lambda_L / c1. Each such
    q(w) = q0 + a_q.w must stay >= 0: H(d) = min over a_q.d < 0 of q0 / (-a_q.d), H_min = min_q q0 / |a_q|.
    """
    gmat = jnp.stack([m.ga, m.gb], axis=1)
    e0, e1 = jnp.eye(2, dtype=dtype)
    ginv = jnp.stack([solve2(gmat, e0)[0], solve2(gmat, e1)[0]], axis=1)  # G^{-1}
    sens = jnp.zeros((3, 2), dtype).at[m.ia].add(-ginv[0]).at[m.ib].add(-ginv[1])  # d lambda / d w
    q0 = jnp.concatenate([m.lam, real[jnp.array([0, 2])]])
    a_q = jnp.concatenate([sens, jnp.stack([_safe_div(1.0, c[0]) * sens[1], _safe_div(1.0, c[2]) * sens[2]])])
    q_mask = jnp.concatenate([m.active, m.active[1:]]) & (m.n_active == 2)
    dirs = jnp.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0]], dtype=dtype)
    rate = a_q @ dirs.T  # (5, 3): d q / d s along each direction
    binding = q_mask[:, None] & (rate < 0)
    h_dir = jnp.min(jnp.where(binding, _safe_div(q0[:, None], -jnp.where(binding, rate, -1.0)), jnp.inf), axis=0)
    a_norm = jax.vmap(safe_norm)(a_q)
    h_min = jnp.min(jnp.where(q_mask & (a_norm > 0), _safe_div(q0, a_norm), jnp.inf))
    return jnp.where(vertex, jnp.concatenate([h_dir, h_min[None]]), 0.0)


def _stability_margin(k_g, hess_th, m: _Multipliers):
    """Second-order condition on the directions the active constraints leave free (> 0: strict minimum)."""
    h_lag = k_g - m.lam[1] * hess_th[0] - m.lam[2] * hess_th[2]
    half_tr = 0.5 * (k_g[0, 0] + k_g[1, 1])
    disc = half_tr**2 - det2(k_g)
    eig_min = half_tr - jnp.where(disc > 0, jnp.sqrt(jnp.where(disc > 0, disc, 1.0)), 0.0)
    tangent = perp(m.ga) * _safe_div(1.0, safe_norm(m.ga))
    return jnp.select([m.n_active == 0, m.n_active == 1], [eig_min, tangent @ h_lag @ tangent], jnp.minimum(m.lam_a, m.lam_b))


def evaluate(position, design: Design, radius, active_set, present, options: SolverOptions):
    """All properties of one polished candidate (the position differentiated implicitly: :func:`implicit_root`)."""
    dtype = radius.dtype
    _, feas_tol = tolerances(dtype)
    converged, res, geom_raw = _converged(position, design, radius, active_set, present)
    # positions that are not usable are replaced by one that is far from every joint,
    # so that nothing below produces NaN values or NaN gradients
    far = jnp.stack([jnp.zeros_like(radius), 2 * (radius + design.thickness) + design.l1 + design.l2 + design.base])
    p = jnp.where(converged, position, jax.lax.stop_gradient(far))
    p = implicit_root(_position_residual, solve2, p, converged, design, radius, active_set)
    geom, jac_th, hess_th, k_g, f_tendon = _statics_at(p, design, radius)
    th, c = geom.theta, geom.contact_length
    m = _multipliers(f_tendon @ geom.normal, jac_th, active_set, dtype)
    real = f_tendon + jnp.stack([_safe_div(m.lam[1], c[0]), 0.0, _safe_div(m.lam[2], c[2]), 0.0])

    # feasibility
    has = jnp.stack([jnp.array(True), has_stop(design.stop_left), has_stop(design.stop_right)])
    g = jnp.stack([p[1] - radius, th[0] - safe_stop(design.stop_left), th[2] - safe_stop(design.stop_right)])
    inactive_ok = jnp.all(jnp.where(m.active | ~has, True, g >= -feas_tol))
    active_ok = jnp.all(jnp.where(m.active, has & (m.lam > 0), True)) & jnp.where(m.n_active == 2, m.pair_ok, True)
    collide = fingers_collide(geom, design)
    feasible = contacts_on_links(geom, design) & inactive_ok & active_ok & jnp.all(real > 0)
    feasible = feasible & ~(options.reject_collisions & collide)
    margin = _stability_margin(k_g, hess_th, m)
    stable = converged & feasible & (margin > 0)

    # an unconverged iterate counts as a failure of the solver only where a grasp could be
    status = jnp.select(
        [~present, ~converged & contacts_on_links(geom_raw, design), ~feasible],
        [CandidateStatus.EMPTY, CandidateStatus.NOT_CONVERGED, CandidateStatus.INFEASIBLE],
        CandidateStatus.OK,
    )
    return Equilibria(
        active_set=active_set, status=status.astype(jnp.int32), stable=stable,
        unique=stable,  # refined across candidates by the caller
        outcome=jnp.asarray(OUTCOME_OF_SET)[active_set], position=jnp.where(converged, p, jax.lax.stop_gradient(position)),
        theta=th, contact_forces=real, tendon_forces=f_tendon, contact_lengths=c, stop_torques=m.lam[1:], palm_force=m.lam[0],
        stiffness=k_g, Q_k=det2(k_g), stability_margin=margin, holding_force=_holding_force(m, real, c, stable & (m.n_active == 2), dtype),
        potential=potential_of_angles(th, design), fingers_collide=collide, residual=res,
    )


def needs_polish(position, active_set, design: Design, radius):
    """Whether a seed still needs Newton: its residual is above 1e-3 of the convergence tolerance.

    The scans' Illinois refinement leaves about 97% of the seeds that converged already (the
    constraint row of a line is exact, the scanned one refined; 1e-3 keeps their accuracy at
    Newton's), and the closed-form vertices need none.
    """
    residual_tol, _ = tolerances(radius.dtype)
    r, ok = residual(position, design, radius, active_set)
    done = ok & jnp.all(jnp.abs(r) < 1e-3 * residual_tol * (1 + radius))
    return ~done & (active_set < ActiveSet.LEFT_RIGHT)


def polish(position, active_set, design: Design, radius, options: SolverOptions):
    """Newton-polished seed (no gradient flows: the result is differentiated implicitly in ``evaluate``)."""
    sg = jax.lax.stop_gradient
    d0, r0 = jax.tree_util.tree_map(sg, design), sg(radius)
    return _newton(lambda q: residual(q, d0, r0, active_set), sg(position), options.newton_iters)


def polish_and_evaluate(position, active_set, present, design: Design, radius, options: SolverOptions) -> Equilibria:
    """One candidate slot: Newton-polish the seed where :func:`needs_polish`, then :func:`evaluate`."""
    sg = jax.lax.stop_gradient
    p0 = sg(position)
    need = needs_polish(p0, active_set, jax.tree_util.tree_map(sg, design), sg(radius))
    polished = jnp.where(need, polish(p0, active_set, design, radius, options), p0)
    return evaluate(polished, design, radius, active_set, present, options)


def mark_unique(eq: Equilibria, radius) -> Equilibria:
    """``eq`` (one configuration's slots) with ``unique`` cleared on repeats of an earlier stable slot."""
    sg = jax.lax.stop_gradient
    same = (eq.active_set[:, None] == eq.active_set[None, :]) & (
        jnp.max(jnp.abs(sg(eq.position)[:, None] - sg(eq.position)[None, :]), axis=-1) < 1e-6 * (1 + sg(radius))
    )
    earlier = jnp.tril(same & eq.stable[None, :], k=-1)
    return eq._replace(unique=eq.stable & ~jnp.any(earlier, axis=1))


def equilibria(design: Design, radius, options: SolverOptions = SolverOptions()) -> Equilibria:
    """Search, polish and evaluate every candidate equilibrium of one configuration."""
    sg = jax.lax.stop_gradient
    positions, codes, present = seeds(jax.tree_util.tree_map(sg, design), sg(radius), options)
    eq = jax.vmap(polish_and_evaluate, in_axes=(0, 0, 0, None, None, None))(positions, codes, present, design, radius, options)
    # a repeat of an earlier slot (same active set, same point) is not listed twice
    return mark_unique(eq, radius)
