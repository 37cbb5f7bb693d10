"""Torque-ratio profiles rho(th2) = rho + rho_slope*th2 and asymmetric fingers.

Independent truths: the study's constant-rho results (same code path without the new
fields, and docs/model.md section 8), F = -grad V and K_g = -dF/dp by finite differences,
the mirror image of a hand, a dense 2-D brute force for free equilibria, and finite
differences of the implicit gradients.
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gripdesign as gd
from gripdesign.design import finger, is_symmetric, normalize
from gripdesign.statics import distal_potential, torque_ratio

S1 = dict(stop_left=0.40, stop_right=0.35)
NO = gd.NO_STOP

# (radius, base, rho, stop_left, stop_right, k_a, k_b, expected outcome): the study's cases
STUDY = [
    (10.0, 6.0, 1.0, NO, NO, 0.0, 0.0, "four_point"),
    (7.4, 2.0, 1.6, NO, NO, 0.0, 0.0, "four_point"),
    (10.0, 6.0, 1.0, NO, NO, 0.02, 0.01, "four_point"),
    (7.4, 6.0, 1.4, NO, NO, 0.0, 0.0, "five_point"),
    (5.4, 2.0, 2.0, 0.40, 0.35, 0.0, 0.0, "on_stop"),
    (7.0, 4.0, 1.6, 0.40, 0.35, 0.0, 0.0, "immobilized"),
    (7.0, 6.0, 1.4, 0.60, 0.55, 0.0, 0.0, "immobilized"),
]

# asymmetric designs whose grasp is a free equilibrium off the axis x = 0
ASYM = [
    (6.0, gd.Design(base=4.0, rho=0.8, l1_right=9.0, l2_right=10.0, rho_right=1.1)),
    (6.0, gd.Design(base=4.0, rho=0.8, l1_right=9.0)),
    (5.0, gd.Design(base=6.0, rho=1.0, rho_right=0.7)),
    (7.0, gd.Design(base=5.0, rho=0.9, rho_slope=0.2, l1_right=10.5, rho_slope_right=-0.1)),
]

# a profiled, asymmetric, sprung hand for the kernel identities
KERNEL_DESIGN = gd.Design(
    base=5.0, rho=0.9, rho_slope=0.35, l1_right=10.5, l2_right=11.0, rho_right=1.2, rho_slope_right=-0.15,
    k_a=0.02, k_b=0.01, k_a_right=0.03, k_b_right=0.0,
)


def _study_batch():
    cols = np.array([c[:7] for c in STUDY], dtype=float).T
    r, base, rho, sl, sr, ka, kb = cols
    return r, dict(base=base, rho=rho, stop_left=sl, stop_right=sr, k_a=ka, k_b=kb)


def _assert_same(a, b):
    for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


@pytest.mark.deep  # the study kernel with a profile over a whole batch: 30-40 s of compile no core test shares
def test_constant_profile_reproduces_constant_rho_exactly():
    r, f = _study_batch()
    ref = gd.analyze(gd.Design(**f), r)
    assert [gd.OUTCOMES[int(o)] for o in ref.outcome] == [c[-1] for c in STUDY]
    explicit = gd.Design(
        **f, rho_slope=0.0, l1_right=12.0, l2_right=12.0, rho_right=f["rho"], rho_slope_right=0.0, k_a_right=f["k_a"], k_b_right=f["k_b"]
    )
    assert is_symmetric(explicit)
    _assert_same(ref, gd.analyze(explicit, r))
    # docs/model.md section 8: the published worked example
    np.testing.assert_allclose(np.asarray(ref.theta[0]), [0.39, 1.61, 0.39, 1.61], atol=5e-3)
    np.testing.assert_allclose(np.asarray(ref.contact_forces[0]), [0.0412, 0.0914, 0.0412, 0.0914], atol=1e-4)  # printed digits (truncated)
    # the asymmetric solver (off-axis seeds as well) finds the same grasps for mirror fingers
    both = gd.analyze(gd.Design(**f), r, options=gd.SolverOptions(asymmetric=True))
    np.testing.assert_array_equal(np.asarray(both.outcome), np.asarray(ref.outcome))
    np.testing.assert_allclose(np.asarray(both.position), np.asarray(ref.position), rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.asarray(both.Q_k), np.asarray(ref.Q_k), rtol=1e-7)


def test_profile_and_finger_helpers():
    d = normalize(gd.Design(rho=0.9, rho_slope=0.3, rho_right=1.3, l1_right=10.0))
    fl, fr = finger(d, 0), finger(d, 1)
    assert float(fl.l1) == 12.0 and float(fr.l1) == 10.0 and float(fr.l2) == 12.0
    assert float(fr.rho) == 1.3 and float(fr.rho_slope) == 0.3  # rho_slope_right None: the left's
    th = jnp.linspace(0.0, 3.0, 7)
    np.testing.assert_allclose(torque_ratio(th, fl), 0.9 + 0.3 * th)
    # R2' = rho(th2), by central differences
    h = 1e-6
    np.testing.assert_allclose((distal_potential(th + h, fr) - distal_potential(th - h, fr)) / (2 * h), torque_ratio(th, fr), rtol=1e-8)
    assert not is_symmetric(d) and is_symmetric(normalize(gd.Design(rho=1.2, rho_right=1.2)))
    # a normalized symmetric design keeps "right = left": replacing rho moves both fingers
    s = normalize(gd.Design(rho=1.0))._replace(rho=1.4)
    assert float(finger(s, 1).rho) == 1.4


@functools.lru_cache(maxsize=None)
def _kernel_fns():
    def force(p, d, r):
        return gd.net_force(p, d, r)

    def pot(p, d, r):
        return gd.potential(p, d, r)

    def valid(p, d, r):
        return gd.contacts_on_links(gd.hand_geometry(p, d, r), d)

    vm = functools.partial(jax.vmap, in_axes=(0, None, None))
    return (
        jax.jit(vm(force)),
        jax.jit(vm(pot)),
        jax.jit(vm(jax.grad(pot))),
        jax.jit(vm(lambda p, d, r: gd.stiffness(p, d, r))),
        jax.jit(vm(valid)),
    )


def test_profile_force_is_minus_grad_potential_and_stiffness_symmetric():
    force, pot, grad_pot, stiff, valid = _kernel_fns()
    d, r = normalize(KERNEL_DESIGN), jnp.asarray(7.0)
    rng = np.random.default_rng(3)
    pts = np.stack([rng.uniform(-4, 4, 400), rng.uniform(7.0, 20.0, 400)], -1)
    pts = pts[np.asarray(valid(jnp.asarray(pts), d, r))][:40]
    assert len(pts) >= 20
    p = jnp.asarray(pts)
    f = np.asarray(force(p, d, r))
    np.testing.assert_allclose(f, -np.asarray(grad_pot(p, d, r)), rtol=1e-9, atol=1e-11)
    # F = -grad V by central differences of V (independent of autodiff)
    h = 1e-5
    for k in range(2):
        e = np.zeros(2)
        e[k] = h
        fd = -(np.asarray(pot(p + e, d, r)) - np.asarray(pot(p - e, d, r))) / (2 * h)
        np.testing.assert_allclose(fd, f[:, k], rtol=1e-5, atol=1e-7 * np.abs(f).max())
    k_g = np.asarray(stiff(p, d, r))
    # symmetric to rounding, on the scale of the matrix: an off-diagonal entry is a difference of
    # terms of that size (at XLA's default -O2 it differs from its mirror by 3.7e-10 of itself)
    np.testing.assert_allclose(k_g, np.swapaxes(k_g, 1, 2), rtol=0, atol=1e-10 * np.abs(k_g).max())
    # K_g = -dF/dp by central differences of F
    for k in range(2):
        e = np.zeros(2)
        e[k] = h
        fd = -(np.asarray(force(p + e, d, r)) - np.asarray(force(p - e, d, r))) / (2 * h)
        np.testing.assert_allclose(k_g[:, :, k], fd, rtol=1e-4, atol=1e-6 * np.abs(k_g).max())


def _swap(design: gd.Design) -> gd.Design:
    """The mirror-image hand: left and right finger parameters and stops exchanged."""
    d = design._asdict()
    out = dict(d)
    for name in ("l1", "l2", "rho", "rho_slope", "k_a", "k_b"):
        left, right = d[name], d[name + "_right"]
        out[name], out[name + "_right"] = (left if right is None else right), left
    out["stop_left"], out["stop_right"] = d["stop_right"], d["stop_left"]
    return gd.Design(**out)


MIRROR = [
    (6.0, gd.Design(base=4.0, rho=0.8, l1_right=9.0, l2_right=10.0, rho_right=1.1)),
    (5.4, gd.Design(base=2.0, rho=2.0, rho_right=1.8, l2_right=11.0, **S1)),
    (7.0, gd.Design(base=4.0, rho=1.6, rho_slope_right=0.2, k_a_right=0.01, **S1)),
    (7.0, gd.Design(base=5.0, rho=0.9, rho_slope=0.2, l1_right=10.5, rho_slope_right=-0.1)),
]


def _stack(designs):
    ds = [normalize(d) for d in designs]
    return gd.Design(*[jnp.stack([getattr(d, f) for d in ds]) for f in gd.Design._fields])


@pytest.mark.deep
def test_mirror_symmetry_of_asymmetric_hands():
    radii = np.array([m[0] for m in MIRROR])
    a = gd.analyze(_stack([m[1] for m in MIRROR]), radii)
    b = gd.analyze(_stack([_swap(m[1]) for m in MIRROR]), radii)
    outcomes = [gd.OUTCOMES[int(o)] for o in a.outcome]
    assert "failed" not in outcomes and len(set(outcomes)) >= 3, outcomes
    np.testing.assert_array_equal(np.asarray(a.outcome), np.asarray(b.outcome))
    pa, pb = np.asarray(a.position), np.asarray(b.position)
    np.testing.assert_allclose(pb, pa * [-1.0, 1.0], atol=1e-9)
    perm = [2, 3, 0, 1]
    np.testing.assert_allclose(np.asarray(b.theta), np.asarray(a.theta)[:, perm], atol=1e-9)
    np.testing.assert_allclose(np.asarray(b.contact_forces), np.asarray(a.contact_forces)[:, perm], rtol=1e-7, atol=1e-10)
    np.testing.assert_allclose(np.asarray(b.stop_torques), np.asarray(a.stop_torques)[:, ::-1], rtol=1e-7, atol=1e-10)
    np.testing.assert_allclose(np.asarray(b.Q_k), np.asarray(a.Q_k), rtol=1e-7)
    np.testing.assert_allclose(np.asarray(b.potential), np.asarray(a.potential), rtol=1e-10)
    # the off-axis free grasp really is off the axis
    assert abs(pa[0, 0]) > 0.1


# --- brute force for free equilibria: a dense grid, every cell where both F components change
# sign, polished by plain damped Newton on F (no seeds or scans of the solver) ---


def _f_defined(p, d, r):
    g = gd.hand_geometry(p, d, r)
    # where a contact length is <= 0 the kernel's forces are 0: that is not a root
    return gd.tendon_forces(g, d) @ g.normal, g.domain_ok & jnp.all(g.contact_length > 0)


@jax.jit
def _grid_force(pts, d, r):
    return jax.vmap(lambda p: _f_defined(p, d, r))(pts)


@jax.jit
def _polish(p0, d, r):
    def one(p):
        def body(_, p):
            f, _ = _f_defined(p, d, r)
            jac = jax.jacfwd(lambda q: _f_defined(q, d, r)[0])(p)
            step = jnp.linalg.solve(jac, f)
            step = jnp.where(jnp.all(jnp.isfinite(step)), step, 0.0)

            def merit(a):
                fq, ok = _f_defined(p - a * step, d, r)
                return jnp.where(ok, fq @ fq, jnp.inf)

            alphas = 0.5 ** jnp.arange(8.0)
            m = jax.vmap(merit)(alphas)
            k = jnp.argmin(m)
            return jnp.where(m[k] < f @ f, p - alphas[k] * step, p)

        p = jax.lax.fori_loop(0, 40, body, p)
        f, _ = _f_defined(p, d, r)
        g = gd.hand_geometry(p, d, r)
        return p, jnp.max(jnp.abs(f)), gd.contacts_on_links(g, d), gd.tendon_forces(g, d), gd.stiffness(p, d, r)

    return jax.vmap(one)(p0)


N_CELLS = 512  # padded candidate count: one compilation for every design


def brute_free_equilibria(design, radius, n=161):
    d, r = normalize(design), float(radius)
    fl, fr = finger(d, 0), finger(d, 1)
    half = float(d.base) / 2
    span = max(float(fl.l1 + fl.l2), float(fr.l1 + fr.l2))
    xs = np.linspace(-half - span / 2, half + span / 2, n)
    ys = r + span * np.linspace(0, 1, n) ** 2  # finer next to the palm (domain edge, slivers)
    X, Y = np.meshgrid(xs, ys)
    f, ok = (np.asarray(v) for v in _grid_force(jnp.asarray(np.stack([X.ravel(), Y.ravel()], -1)), d, jnp.asarray(r)))
    fx, fy, ok = f[:, 0].reshape(n, n), f[:, 1].reshape(n, n), ok.reshape(n, n)

    def change(a):
        c = np.stack([a[:-1, :-1], a[1:, :-1], a[:-1, 1:], a[1:, 1:]])
        return (c.min(0) <= 0) & (c.max(0) >= 0)

    cell_ok = ok[:-1, :-1] & ok[1:, :-1] & ok[:-1, 1:] & ok[1:, 1:]
    j, i = np.nonzero(change(fx) & change(fy) & cell_ok)
    p0 = np.stack([(xs[i] + xs[i + 1]) / 2, (ys[j] + ys[j + 1]) / 2], -1)
    assert 0 < len(p0) <= N_CELLS
    p0 = np.concatenate([p0, np.repeat(p0[-1:], N_CELLS - len(p0), 0)])
    p, res, on, forces, k_g = (np.asarray(v) for v in _polish(jnp.asarray(p0), d, jnp.asarray(r)))
    stable = np.all(np.linalg.eigvalsh(0.5 * (k_g + np.swapaxes(k_g, 1, 2))) > 0, axis=1)
    keep = (res < 1e-10) & on & np.all(forces > 0, axis=1) & (p[:, 1] >= r) & stable
    found = []
    for q in p[keep]:
        if not any(np.max(np.abs(q - s)) < 1e-7 for s in found):
            found.append(q)
    return np.array(found).reshape(-1, 2)


@pytest.mark.deep  # the asymmetric search with a profile: 30-40 s of compile no core test shares
def test_asymmetric_free_equilibria_match_brute_force():
    radii = np.array([c[0] for c in ASYM])
    a = gd.analyze(_stack([c[1] for c in ASYM]), radii)
    eq = jax.tree_util.tree_map(np.asarray, a.equilibria)
    for k, (radius, design) in enumerate(ASYM):
        brute = brute_free_equilibria(design, radius)
        free = eq.unique[k] & (eq.active_set[k] == gd.ACTIVE_SET_NAMES.index("free"))
        found = eq.position[k][free]
        assert len(brute) >= 1 and np.all(np.abs(brute[:, 0]) > 0.1), brute  # off the axis
        assert len(found) == len(brute), (k, found, brute)
        for q in brute:
            assert np.min(np.max(np.abs(found - q), axis=1)) < 1e-7, (k, found, q)
        assert gd.OUTCOMES[int(a.outcome[k])] == "four_point"


def _outputs(a):
    return jnp.stack([a.position[0], a.position[1], a.theta[0], a.theta[3], a.Q_k])


GRAD_CASES = [
    # (radius, design with explicit right fields, expected outcome)
    (6.0, gd.Design(base=4.0, rho=0.8, rho_slope=0.0, l1_right=9.0, rho_right=0.8, rho_slope_right=0.0), "four_point"),
    (10.0, gd.Design(base=6.0, rho=1.0, rho_slope=0.05, l1_right=12.0, rho_right=1.0, rho_slope_right=0.05, k_a=0.02, k_b=0.01), "four_point"),
    (7.0, gd.Design(base=4.0, rho=1.6, rho_slope=-0.1, l1_right=11.5, rho_right=1.5, rho_slope_right=-0.1, **S1), "four_point"),
    (5.4, gd.Design(base=2.0, rho=2.0, rho_slope=0.1, l1_right=11.0, rho_right=1.9, rho_slope_right=0.1, **S1), "immobilized"),
]
GRAD_FIELDS = ("rho_slope", "l1_right")  # a profile field and a right-finger field (16 FD points: one compilation)


@functools.lru_cache(maxsize=None)
def _grad_fn():
    opts = gd.SolverOptions(asymmetric=True)

    def f(x, radius, template):
        d = template._replace(**dict(zip(GRAD_FIELDS, x)))
        return _outputs(gd.analyze_point(d, radius, opts))

    return jax.jit(jax.vmap(jax.jacfwd(f)))


@pytest.mark.deep  # jacfwd of the asymmetric solver: a program no core test needs
def test_implicit_gradients_of_profile_and_right_finger_match_finite_differences():
    radii = np.array([c[0] for c in GRAD_CASES])
    templates = _stack([c[1] for c in GRAD_CASES])
    x0 = np.stack([[float(getattr(c[1], n)) for n in GRAD_FIELDS] for c in GRAD_CASES])
    jac = np.asarray(_grad_fn()(jnp.asarray(x0), jnp.asarray(radii), templates))  # (case, output, field)
    h = 1e-5
    designs, rs = [], []
    for c, (radius, design, _) in enumerate(GRAD_CASES):
        for j, name in enumerate(GRAD_FIELDS):
            for sign in (1, -1):
                designs.append(design._replace(**{name: x0[c, j] + sign * h}))
                rs.append(radius)
    a = gd.analyze(_stack(designs), np.array(rs))
    outcomes = np.asarray(a.outcome).reshape(len(GRAD_CASES), len(GRAD_FIELDS), 2)
    for c, case in enumerate(GRAD_CASES):
        assert np.all(outcomes[c] == gd.OUTCOMES.index(case[2])), (c, outcomes[c])
    out = np.asarray(jax.vmap(_outputs)(a)).reshape(len(GRAD_CASES), len(GRAD_FIELDS), 2, 5)
    fd = np.moveaxis((out[:, :, 0] - out[:, :, 1]) / (2 * h), 1, 2)  # (case, output, field)
    for c in range(len(GRAD_CASES)):
        for i in range(5):
            atol = 1e-4 * np.abs(fd[c, i]).max() + 1e-9
            np.testing.assert_allclose(jac[c, i], fd[c, i], rtol=1e-4, atol=atol, err_msg=f"case {c} output {i}")
    assert np.all(np.isfinite(jac))


@pytest.mark.parametrize(
    "kwargs,name",
    [
        (dict(rho=1.0, rho_slope=-0.5), "rho_slope"),
        (dict(rho=1.0, rho_right=0.6, rho_slope_right=-0.2), "rho_slope_right"),
        (dict(rho=0.6, rho_slope=-0.2, rho_slope_right=0.1), "rho_slope"),
        (dict(l1_right=-1.0), "l1_right"),
        (dict(l2_right=0.0), "l2_right"),
        (dict(rho_right=-1.0), "rho_right"),
        (dict(k_a_right=-0.1), "k_a_right"),
        (dict(rho_slope=np.inf), "rho_slope"),
    ],
)
def test_bad_profile_or_right_finger_raises_naming_it(kwargs, name):
    with pytest.raises(ValueError, match=rf"invalid {name}\b"):
        gd.analyze(gd.Design(base=6.0, **kwargs), 8.0)


def test_cli_profile_and_right_finger(capsys):
    import json

    from gripdesign.cli import main

    assert main(["analyze", "--radius", "8", "--base", "6", "--rho", "1", "--rho-slope", "-1"]) == 2
    err = capsys.readouterr().err.strip()
    assert "rho_slope" in err and len(err.splitlines()) == 1
    assert main(["analyze", "--radius", "8", "--base", "6", "--rho", "1", "--l1-right", "-3"]) == 2
    err = capsys.readouterr().err.strip()
    assert "l1_right" in err and len(err.splitlines()) == 1
    radius, design = ASYM[0]
    argv = ["analyze", "--radius", str(radius), "--base", "4", "--rho", "0.8", "--l1-right", "9", "--l2-right", "10", "--rho-right", "1.1", "--json"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    a = gd.analyze(design, radius)
    assert out["outcome"] == "four_point"
    np.testing.assert_allclose(out["position"], np.asarray(a.position), rtol=1e-12)
