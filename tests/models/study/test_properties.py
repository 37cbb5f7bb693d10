"""Property-based tests: identities of docs/model.md checked on designs drawn at random.

What the fixed-case tests already cover is not repeated: test_kernels.py checks F = -grad V
against autodiff and K_g against finite differences on four fixed designs; test_equilibrium.py
checks mirror symmetry by swapping the stops of symmetric hands, batch == point on four points
and one float32 point. Here every property runs on random designs from the valid ranges,
including asymmetric fingers, torque-ratio profiles, springs and stops:

* mirror symmetry: swapping the fingers (every right field and stop with its left twin) mirrors
  every distinct stable equilibrium in x, and the grasp with it;
* scale invariance: all lengths (base, links, thickness, radius) times s moves the grasp to
  s * position with the same angles, forces / s, stop torques and potential x 1 (docs/model.md
  sections 1 and 3: the tendon tension is constant and torques are 1 and rho(th2), so a contact
  force is a torque over a lever arm), K_g / s^2, Q_k / s^4 and holding forces / s;
* batch == point (one design alone gives what it gives inside a batch of others) and
  jit == eager for the kernels;
* F = -grad V and K_g = -dF/dp against central finite differences (not autodiff);
* the selected grasp is a KKT point: stationarity with multipliers computed independently
  (stop gradients by finite differences), non-negative multipliers, complementarity, real
  contact forces > 0 on the links, and second-order stability where K_g decides it;
* float32 and float64 give the same outcome at every point that is away from a boundary
  (the float64 outcome is the same at radius * (1 -+ 1e-3), no contact force, multiplier or
  link-end distance is small), hence the same outcome counts.

Every example is one batched ``analyze`` of at most 16 lanes (the smallest compiled bucket;
one asymmetric kernel with the stop search on, shared by every test here), so a property costs
milliseconds per design once the kernel is loaded. Example counts come from a hypothesis profile:
``gripdesign-suite`` (small, derandomized: the suite's budget) or, with
``GRIPDESIGN_HYPOTHESIS_PROFILE=gripdesign-nightly``, the large one that
``benchmarks/properties_nightly.py`` runs.
"""

from __future__ import annotations

import math
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st

import gripdesign as gd
from gripdesign.design import normalize

settings.register_profile("gripdesign-suite", max_examples=4, deadline=None, derandomize=True, database=None, print_blob=True, suppress_health_check=[HealthCheck.too_slow])
settings.register_profile(
    "gripdesign-nightly", max_examples=int(os.environ.get("GRIPDESIGN_HYPOTHESIS_EXAMPLES", "200")), deadline=None, print_blob=True, suppress_health_check=[HealthCheck.too_slow]
)
PROFILE = settings.get_profile(os.environ.get("GRIPDESIGN_HYPOTHESIS_PROFILE", "gripdesign-suite"))

#: One static configuration for every batch: the asymmetric search (right fingers may differ)
#: with the stop search on (each batch carries a stopped anchor lane, see ``_batch``).
OPTIONS = gd.SolverOptions(asymmetric=True)
LANES = 16
PERM = np.array([2, 3, 0, 1])  # left <-> right finger: th1 th2 th3 th4 -> th3 th4 th1 th2
LENGTHS = ("base", "l1", "l2", "thickness", "l1_right", "l2_right")
HELD = [gd.OUTCOMES.index(o) for o in ("four_point", "five_point", "on_stop", "immobilized")]
FAILED = gd.OUTCOMES.index("failed")

# Known grasps of every kind (test_equilibrium.py), perturbed by the strategy: most draws stay held.
S1 = dict(stop_left=0.40, stop_right=0.35)
ANCHORS = [
    (10.0, dict(base=6.0, rho=1.0)),
    (10.0, dict(base=6.0, rho=1.0, k_a=0.02, k_b=0.01)),
    (7.4, dict(base=6.0, rho=1.4)),
    (8.0, dict(base=9.0, rho=1.0, **S1)),
    (5.4, dict(base=2.0, rho=2.0, **S1)),
    (7.0, dict(base=4.0, rho=1.6, **S1)),
    (7.0, dict(base=6.0, rho=1.4, stop_left=0.6, stop_right=0.55)),
    (9.0, dict(base=7.0, rho=1.1, rho_slope=0.1)),
]
STOPPED_ANCHOR = (7.0, dict(base=4.0, rho=1.6, **S1))


# --------------------------------------------------------------------------- strategies


def _u(lo, hi):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


@st.composite
def case(draw):
    """(radius, Design fields as a dict of floats / None): a perturbed anchor or a random design."""
    if draw(st.booleans()):
        radius, fields = draw(st.sampled_from(ANCHORS))
        fields = dict(fields)
        jiggle = lambda v: v * draw(_u(0.97, 1.03))  # noqa: E731
        radius = jiggle(radius)
        for k in ("base", "rho"):
            fields[k] = jiggle(fields[k])
    else:
        base = draw(_u(2.0, 14.0))
        radius = draw(_u(max(4.0, 0.3 * base), 12.0))
        fields = dict(base=base, rho=draw(_u(0.5, 2.0)), l1=draw(_u(9.0, 15.0)), l2=draw(_u(9.0, 15.0)), thickness=draw(_u(0.0, 1.0)))
        if draw(st.booleans()):
            fields.update(k_a=draw(_u(0.0, 0.05)), k_b=draw(_u(0.0, 0.05)))
        if draw(st.booleans()):
            fields["rho_slope"] = draw(_u(-0.1, 0.2))
        if draw(st.booleans()):
            fields.update(stop_left=draw(_u(0.2, 0.7)), stop_right=draw(_u(0.2, 0.7)))
    if draw(st.booleans()):  # a right finger of its own
        for k, lo, hi in (("l1", 0.9, 1.1), ("l2", 0.9, 1.1), ("rho", 0.85, 1.15)):
            if draw(st.booleans()):
                fields[f"{k}_right"] = gd.Design(**fields)._asdict()[k] * draw(_u(lo, hi))
        if draw(st.booleans()):
            fields["k_b_right"] = draw(_u(0.0, 0.03))
    return radius, fields


def cases(n):
    return st.lists(case(), min_size=n, max_size=n)


# --------------------------------------------------------------------------- helpers


def _batch(points):
    """``analyze`` of [(radius, fields), ...] (at most LANES - 1) in one call, plus a stopped anchor lane.

    Returns (Analysis as numpy, the designs as normalized numpy fields). The anchor keeps the
    compiled configuration the same for every batch (the stop search on).
    """
    points = list(points) + [STOPPED_ANCHOR]
    assert len(points) <= LANES
    cols, radius = _columns(points)
    a = gd.analyze(gd.Design(**cols), radius, options=OPTIONS)
    a = jax.tree_util.tree_map(np.asarray, a)
    return jax.tree_util.tree_map(lambda x: x[:-1], a), {k: v[:-1] for k, v in cols.items()}, radius[:-1]


def _mirror(fields):
    out = dict(fields)
    for k in ("l1", "l2", "rho", "rho_slope", "k_a", "k_b"):
        d = gd.Design(**fields)._asdict()
        left, right = d[k], d[f"{k}_right"]
        if right is not None:
            out[k], out[f"{k}_right"] = right, left
    out["stop_left"], out["stop_right"] = fields.get("stop_right"), fields.get("stop_left")
    return out


def _field(a, name, i):
    return np.asarray(getattr(a, name))[i]


# --------------------------------------------------------------------------- mirror symmetry


def _stable_set(a, i):
    """(active_set, x, y, V) of the distinct stable equilibria of point i."""
    eq = a.equilibria
    keep = np.asarray(eq.unique)[i]
    return np.asarray(eq.active_set)[i][keep], np.asarray(eq.position)[i][keep], np.asarray(eq.potential)[i][keep]


_SWAP_SET = np.array([0, 1, 3, 2, 4, 6, 5])  # free, palm, left<->right stop, both, palm+left <-> palm+right


@pytest.mark.deep
@settings(PROFILE)
@given(cases(7))
def test_mirror_symmetry(points):
    """Swapping the fingers mirrors every distinct stable equilibrium (x -> -x) and the grasp."""
    mirrored = [(r, _mirror(f)) for r, f in points]
    a, _, _ = _batch(points + mirrored)
    n = len(points)
    for i in range(n):
        j = n + i
        assert a.outcome[i] == a.outcome[j], (points[i], gd.OUTCOMES[a.outcome[i]], gd.OUTCOMES[a.outcome[j]])
        sets_i, pos_i, v_i = _stable_set(a, i)
        sets_j, pos_j, v_j = _stable_set(a, j)
        assert len(sets_i) == len(sets_j), (points[i], sets_i, sets_j)
        # every equilibrium of i has its mirror image among those of j
        for s, p, v in zip(sets_i, pos_i, v_i):
            d = np.max(np.abs(pos_j - p * np.array([-1.0, 1.0])), axis=1)
            k = int(np.argmin(d))
            assert d[k] < 1e-8 * (1 + abs(points[i][0])) and sets_j[k] == _SWAP_SET[s], (points[i], p, pos_j)
            np.testing.assert_allclose(v_j[k], v, rtol=1e-10, atol=1e-12)
        if a.outcome[i] == FAILED:
            continue
        # the selected grasp: unambiguous unless two distinct minima share the lowest V (a mirror pair)
        ties = np.sum(np.abs(v_i - v_i.min()) <= 1e-9 * (1 + abs(v_i.min())))
        if ties > 1:
            continue
        np.testing.assert_allclose(a.position[j], a.position[i] * [-1.0, 1.0], atol=1e-9)
        np.testing.assert_allclose(a.theta[j], a.theta[i][PERM], atol=1e-9)
        np.testing.assert_allclose(a.contact_forces[j], a.contact_forces[i][PERM], rtol=1e-7, atol=1e-9)
        np.testing.assert_allclose(a.stop_torques[j], a.stop_torques[i][::-1], rtol=1e-7, atol=1e-9)
        np.testing.assert_allclose(a.holding_force[j], a.holding_force[i][[1, 0, 2, 3]], rtol=1e-7, atol=1e-9)
        np.testing.assert_allclose(a.Q_k[j], a.Q_k[i], rtol=1e-6, atol=1e-12)


# --------------------------------------------------------------------------- scale invariance


@settings(PROFILE)
@given(cases(7), st.lists(_u(0.3, 3.0), min_size=7, max_size=7))
def test_scale_invariance(points, scales):
    """All lengths x s: position x s, angles and V x 1, forces / s, K_g / s^2, Q_k / s^4.

    Tolerances: the solver stops at a residual of 1.8e-11 (T) and a constraint error of 1.8e-10,
    fixed in absolute terms, so the two solutions agree to about 1e-10 of the scale; we allow
    1e-7 relative (positions, angles, forces; 1e-6 for Q_k, a product of four such numbers), far
    below any difference a wrong power of s would make (a factor 0.3 .. 3).
    """
    scaled = []
    for (r, f), s in zip(points, scales):
        g = dict(f)
        for k in LENGTHS:
            if g.get(k) is not None:
                g[k] = g[k] * s
        for k in ("l1", "l2", "thickness"):
            if k not in g:
                g[k] = gd.Design()._asdict()[k] * s
        g["base"] = f["base"] * s
        scaled.append((r * s, g))
    a, _, _ = _batch(points + scaled)
    n = len(points)
    for i, s in enumerate(scales):
        j = n + i
        assert a.outcome[i] == a.outcome[j], (points[i], s, gd.OUTCOMES[a.outcome[i]], gd.OUTCOMES[a.outcome[j]])
        assert (a.selected[i] >= 0) == (a.selected[j] >= 0)
        if a.outcome[i] == FAILED:
            continue
        rel = dict(rtol=1e-7, atol=1e-10)
        np.testing.assert_allclose(a.position[j], a.position[i] * s, **rel)
        np.testing.assert_allclose(a.theta[j], a.theta[i], **rel)
        np.testing.assert_allclose(a.contact_lengths[j], a.contact_lengths[i] * s, **rel)
        f_scale = np.max(a.contact_forces[i])
        np.testing.assert_allclose(a.contact_forces[j], a.contact_forces[i] / s, rtol=1e-7, atol=1e-10 * f_scale)
        np.testing.assert_allclose(a.palm_force[j], a.palm_force[i] / s, rtol=1e-7, atol=1e-10 * f_scale)
        np.testing.assert_allclose(a.stop_torques[j], a.stop_torques[i], rtol=1e-7, atol=1e-10)
        np.testing.assert_allclose(a.potential[j], a.potential[i], rtol=1e-9, atol=1e-10)
        k_scale = np.max(np.abs(a.stiffness[i]))
        np.testing.assert_allclose(a.stiffness[j], a.stiffness[i] / s**2, rtol=1e-6, atol=1e-9 * k_scale / s**2)
        np.testing.assert_allclose(a.Q_k[j], a.Q_k[i] / s**4, rtol=1e-6, atol=1e-9 * k_scale**2 / s**4)
        np.testing.assert_allclose(a.holding_force[j], a.holding_force[i] / s, rtol=1e-7, atol=1e-10 * f_scale)


# --------------------------------------------------------------------------- batch == point, jit == eager


@settings(PROFILE)
@given(cases(8))
def test_batch_equals_point(points):
    """A design analysed alone (padded to the same 16 lanes) gives what it gives in a batch of others."""
    a, _, _ = _batch(points)
    for i, p in enumerate(points):
        b, _, _ = _batch([p])
        assert a.outcome[i] == b.outcome[0] and a.status[i] == b.status[0] and a.selected[i] == b.selected[0]
        for name in ("position", "theta", "contact_forces", "stop_torques", "palm_force", "Q_k", "holding_force", "potential"):
            np.testing.assert_allclose(_field(a, name, i), _field(b, name, 0), rtol=1e-12, atol=1e-13, err_msg=name)
        np.testing.assert_array_equal(a.equilibria.unique[i], b.equilibria.unique[0])


def _kernels(p, d, r):
    g = gd.hand_geometry(p, d, r)
    return g.theta, g.contact_length, gd.net_force(p, d, r), gd.potential(p, d, r), gd.stiffness(p, d, r)


_KERNELS_JIT = jax.jit(jax.vmap(_kernels))


def _lanes(cols, radii, positions):
    """Columns, radii and positions padded to LANES (repeating lane 0), as jnp: one compiled shape."""
    n = len(radii)
    take = np.concatenate([np.arange(n), np.zeros(LANES - n, dtype=int)])
    d = normalize(gd.Design(**{k: np.asarray(v, dtype=float)[take] for k, v in cols.items()}))
    return d, jnp.asarray(np.asarray(radii, dtype=float)[take]), jnp.asarray(np.asarray(positions, dtype=float)[take])


def _columns(points):
    """[(radius, fields)] -> (normalized numpy columns, radii): the layout ``_batch`` gives ``analyze``."""
    cols = {}
    for k in gd.Design._fields:
        default = gd.Design()._asdict()[k]
        vals = [f.get(k, default) for _, f in points]
        vals = [(-math.inf if k.startswith("stop_") else math.nan) if v is None else v for v in vals]
        cols[k] = np.asarray(vals, dtype=float)
    return cols, np.asarray([r for r, _ in points], dtype=float)


@settings(PROFILE)
@given(cases(4), st.lists(st.tuples(_u(-3.0, 3.0), _u(0.0, 8.0)), min_size=4, max_size=4))
def test_kernels_jit_equal_eager(points, offsets):
    """The closed-form kernels jitted and vmapped equal their eager per-point values.

    To rounding: jit fuses and reorders floating-point operations, so a value that is a sum of
    terms cancelling to ~0 (F_x on the axis) may differ by a few ulps of the terms; tolerance
    1e-10 of the kernel output's largest entry. (Eagerly, the Hessian costs about a second a
    point, so one point per example is compared in full, the others without K_g.)
    """
    cols, radii = _columns(points)
    pos = np.asarray([[dx, r + dy] for (dx, dy), r in zip(offsets, radii)])
    d, r, p = _lanes(cols, radii, pos)
    jitted = _KERNELS_JIT(p, d, r)
    for i in range(len(points)):
        di = jax.tree_util.tree_map(lambda x: x[i], d)
        if i == 0:
            eager = _kernels(p[i], di, r[i])
        else:
            g = gd.hand_geometry(p[i], di, r[i])
            eager = (g.theta, g.contact_length, gd.net_force(p[i], di, r[i]), gd.potential(p[i], di, r[i]))
        for e, j in zip(eager, jitted):
            e = np.asarray(e)
            np.testing.assert_allclose(e, np.asarray(j)[i], rtol=1e-10, atol=1e-10 * (1 + np.abs(e).max()))


# --------------------------------------------------------------------------- F = -grad V, K_g = -dF/dp

H = 1e-4  # finite-difference step (units of r1)
_E = jnp.eye(2)


def _fd_terms(p, d, r):
    """F, K_g (autodiff) and their central-difference counterparts -grad V, -dF/dp at one position."""
    v = lambda q: gd.potential(q, d, r)  # noqa: E731
    f = lambda q: gd.net_force(q, d, r)  # noqa: E731
    grad_v = jnp.stack([(v(p + H * e) - v(p - H * e)) / (2 * H) for e in _E])
    df = jnp.stack([(f(p + H * e) - f(p - H * e)) / (2 * H) for e in _E], axis=-1)
    return f(p), gd.stiffness(p, d, r), -grad_v, -df


_FD_TERMS = jax.jit(jax.vmap(_fd_terms))


def _inside(p, d, r):
    g = gd.hand_geometry(p, d, r)
    c = g.contact_length
    return g.domain_ok, jnp.minimum(jnp.min(c), jnp.min(gd.link_lengths(d) - c))


_INSIDE = jax.jit(jax.vmap(jax.vmap(_inside, in_axes=(0, None, None)), in_axes=(0, 0, 0)))
TRIES = 64  # candidate positions per design


@settings(PROFILE)
@given(cases(LANES), st.integers(0, 2**31 - 1))
def test_force_and_stiffness_match_finite_differences(points, seed):
    """F = -grad V and K_g = -dF/dp (docs/model.md section 3) by central differences, at random valid positions.

    One random position per design where the four-contact configuration exists with every contact
    at least 0.3 r1 inside its link. Step h = 1e-4 r1: truncation h^2 |d3V| / 6 and rounding
    eps |V| / h are both ~1e-9 for the O(1) derivatives there; tolerance 1e-6 (F) and 1e-5 (K_g,
    differences of F) of the quantity's scale.
    """
    cols, radii = _columns(points)
    d, r, _ = _lanes(cols, radii, np.zeros((len(points), 2)))
    rng = np.random.default_rng(seed)
    cand = np.stack([rng.uniform(-4, 4, (LANES, TRIES)), radii[:, None] + rng.uniform(0, 12, (LANES, TRIES))], axis=-1)
    ok, margin = (np.asarray(x) for x in _INSIDE(jnp.asarray(cand), d, r))
    good = ok & (margin > 0.3)
    lanes = [i for i in range(len(points)) if good[i].any()]
    assume(lanes)
    pos = np.asarray([cand[i, np.argmax(good[i])] for i in range(LANES)])
    force, k, minus_grad_v, minus_df = (np.asarray(x) for x in _FD_TERMS(jnp.asarray(pos), d, r))
    for i in lanes:
        np.testing.assert_allclose(force[i], minus_grad_v[i], rtol=1e-6, atol=1e-6 * (1 + np.abs(force[i]).max()), err_msg=str(points[i]))
        np.testing.assert_allclose(k[i], k[i].T, rtol=1e-10, atol=1e-12 * (1 + np.abs(k[i]).max()))
        np.testing.assert_allclose(k[i], minus_df[i], rtol=1e-5, atol=1e-5 * (1 + np.abs(k[i]).max()), err_msg=str(points[i]))


# --------------------------------------------------------------------------- KKT at the grasp

HT = 1e-6  # step of the stop-gradient differences (th is O(1), |grad th| = 1/c1 <~ 10)


def _kkt_terms(p, d, r):
    """At position p: angles, contact lengths, tendon forces f_a..f_d, link lengths, the net force F,
    and grad th1, grad th3 by central differences (independent of the solver's n1/c1)."""
    g = gd.hand_geometry(p, d, r)
    th = lambda q, k: gd.hand_geometry(q, d, r).theta[k]  # noqa: E731
    grads = [jnp.stack([(th(p + HT * e, k) - th(p - HT * e, k)) / (2 * HT) for e in _E]) for k in (0, 2)]
    return g.theta, g.contact_length, gd.tendon_forces(g, d), gd.link_lengths(d), gd.net_force(p, d, r), grads[0], grads[1]


_KKT_TERMS = jax.jit(jax.vmap(_kkt_terms))


@settings(PROFILE)
@given(cases(LANES - 1))
def test_selected_grasp_is_a_kkt_point(points):
    """docs/model.md section 4 at every held grasp, from the kernels and the reported multipliers only."""
    a, cols, radii = _batch(points)
    held = [i for i in range(len(points)) if a.outcome[i] != FAILED]
    for i in range(len(points)):
        if a.outcome[i] == FAILED:
            assert a.selected[i] == -1 and np.all(np.isnan(a.position[i]))
    assume(held)
    d, r, p = _lanes(cols, radii, np.nan_to_num(a.position))
    theta, c_all, tendon_all, lengths, force_all, grad_l, grad_r = (np.asarray(x) for x in _KKT_TERMS(p, d, r))
    for i in held:
        ctx = (points[i], gd.OUTCOMES[a.outcome[i]])
        y, radius = float(a.position[i][1]), radii[i]
        lam_p, (lam_l, lam_r) = float(a.palm_force[i]), a.stop_torques[i]
        scale = 1.0 + np.abs(a.contact_forces[i]).max()
        # multipliers >= 0, primal feasibility, complementarity
        assert lam_p >= -1e-12 and lam_l >= -1e-12 and lam_r >= -1e-12, (ctx, lam_p, lam_l, lam_r)
        th = theta[i]
        np.testing.assert_allclose(th, a.theta[i], atol=1e-12)
        stop_l, stop_r = cols["stop_left"][i], cols["stop_right"][i]
        assert y >= radius - 1e-9 and th[0] >= stop_l - 1e-9 and th[2] >= stop_r - 1e-9, ctx
        if lam_p > 1e-9:
            assert abs(y - radius) < 1e-9, ctx
        if lam_l > 1e-9:
            assert abs(th[0] - stop_l) < 1e-9, ctx
        if lam_r > 1e-9:
            assert abs(th[2] - stop_r) < 1e-9, ctx
        # stationarity: F + lam_P e_y + lam_L grad th1 + lam_R grad th3 = 0
        total = force_all[i] + lam_p * np.array([0.0, 1.0]) + lam_l * grad_l[i] + lam_r * grad_r[i]
        np.testing.assert_allclose(total, 0.0, atol=1e-7 * scale, err_msg=str(ctx))
        # real contact forces: tendon forces plus the stop share lam / c1 (docs/model.md section 4), > 0, on the links
        c = c_all[i]
        expected = tendon_all[i] + np.array([lam_l / c[0], 0.0, lam_r / c[2], 0.0])
        np.testing.assert_allclose(a.contact_forces[i], expected, rtol=1e-8, atol=1e-10 * scale, err_msg=str(ctx))
        assert np.all(a.contact_forces[i] > 0), ctx
        assert np.all(c > 0) and np.all(c < lengths[i]), ctx
        # the outcome names the active set; second order where K_g decides it
        active = int(lam_p > 1e-9) + int(lam_l > 1e-9) + int(lam_r > 1e-9)
        name = gd.OUTCOMES[a.outcome[i]]
        event(f"KKT checked at a {name} grasp")  # counts: --hypothesis-show-statistics
        assert active == {"four_point": 0, "five_point": 1, "on_stop": 1, "immobilized": 2}[name], (ctx, lam_p, lam_l, lam_r)
        k = a.stiffness[i]
        if name == "four_point":
            assert np.all(np.linalg.eigvalsh(k) > 0), ctx
        if name == "five_point":
            assert lam_p > 0 and k[0, 0] > 0, ctx
        # the grasp is the lowest V among the distinct stable equilibria
        _, _, v = _stable_set(a, i)
        assert a.potential[i] <= v.min() + 1e-12 * (1 + abs(v.min())), ctx


# --------------------------------------------------------------------------- float32 vs float64

DELTA = 1e-3


@pytest.mark.deep  # the float32 asymmetric stop search: a program of its own (core keeps test_complete's float32 check)
@settings(PROFILE)
@given(cases(5))
def test_float32_outcomes_equal_float64_away_from_boundaries(points):
    """Same outcome in float32 and float64 wherever the float64 grasp is not near a boundary.

    Away from a boundary: the float64 outcome is the same at radius * (1 -+ 1e-3); a held grasp
    also has every contact force and nonzero multiplier > 1e-3 of the largest force and every
    contact > 0.05 r1 from a link end (float32 resolves 1e-7 relative; these margins are 10^3-10^4
    times that). Counts over those points are then equal too.
    """
    near = [(r * (1 - DELTA), f) for r, f in points] + [(r * (1 + DELTA), f) for r, f in points]
    a64, _, _ = _batch(points + near)
    n = len(points)
    cols, radius = _columns(list(points) + [STOPPED_ANCHOR])
    design32 = gd.Design(**{k: v.astype(np.float32) for k, v in cols.items()})
    a32 = jax.tree_util.tree_map(np.asarray, gd.analyze(design32, radius.astype(np.float32), options=OPTIONS, dtype=jnp.float32))
    assert a32.position.dtype == np.float32
    interior = []
    for i in range(n):
        o = a64.outcome[i]
        if a64.outcome[n + i] != o or a64.outcome[2 * n + i] != o:
            continue
        if o != FAILED:
            f = a64.contact_forces[i]
            lam = np.concatenate([[a64.palm_force[i]], a64.stop_torques[i]])
            big = f.max()
            if f.min() < 1e-3 * big or np.any((lam > 0) & (lam < 1e-3 * big)) or a64.contact_margin[i] < 0.05:
                continue
        interior.append(i)
    assume(interior)
    o64, o32 = a64.outcome[interior], a32.outcome[interior]
    assert list(o32) == list(o64), [(points[i], gd.OUTCOMES[a64.outcome[i]], gd.OUTCOMES[a32.outcome[i]]) for i in interior if a64.outcome[i] != a32.outcome[i]]
    assert np.bincount(o32, minlength=5).tolist() == np.bincount(o64, minlength=5).tolist()
