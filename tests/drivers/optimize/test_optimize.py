"""Design optimization (gripdesign/drivers/optimize/): gradients of every objective against finite
differences, the optimizers against brute force, bad input, the notebook.

Kept fast: every batched evaluation runs in chunks of ``CHUNK`` designs so each objective
compiles once, and the notebook repeats the test's problem (same shapes), so its kernel reuses
these compilations through the persistent cache that conftest.py sets up.
"""

import json

import jax.numpy as jnp
import numpy as np
import pytest

import gripdesign as gd
from gripdesign.drivers import optimize as opt
from gripdesign.design import normalize
from cli_run import run
from notebook_run import output_text, run_notebook

# radius scan step 0.5 on [4, 17], then 5 refinement rounds: r* to ~1.5e-8
SEARCH = opt.RadiusSearch(r_min=4.0, r_max=17.0, n_scan=27, rounds=5)
FAILED = gd.OUTCOMES.index("failed")
S1 = dict(stop_left=0.40, stop_right=0.35)


def _batch(designs):
    """Stack normalized designs into one Design of (S,) arrays."""
    ds = [normalize(d) for d in designs]
    return gd.Design(*[jnp.stack([getattr(d, f) for d in ds]) for f in gd.Design._fields])


def _fd_check(objective, designs, names, h, rtol=1e-3):
    """Analytic gradient of ``objective`` at each design vs central differences, one batch."""
    batch = []
    for d in designs:
        batch.append(d)
        for n in names:
            v = getattr(d, n)
            batch += [d._replace(**{n: v + h}), d._replace(**{n: v - h})]
    val, grad = opt.evaluate(_batch(batch), objective)
    step = 1 + 2 * len(names)
    worst = 0.0
    for i in range(len(designs)):
        k = i * step
        an = np.array([np.asarray(getattr(grad, n))[k] for n in names])
        fd = np.array([(val[k + 1 + 2 * j] - val[k + 2 + 2 * j]) / (2 * h) for j in range(len(names))])
        scale = np.abs(fd).max() + 1e-12
        err = np.abs(an - fd).max() / scale
        worst = max(worst, err)
        assert err < rtol, f"design {i}: analytic {an} vs FD {fd} (rel {err:.2e})"
    return worst


@pytest.mark.parametrize("name,fragile", [("max-radius", False), ("max-radius", True), ("max-radius-any", True)])
def test_max_radius_gradient_matches_finite_differences(name, fragile):
    # one fold / contact-force crossing each; these terminate by a margin that crosses smoothly
    designs = [gd.Design(base=9.0, rho=1.0), gd.Design(base=6.0, rho=1.5), gd.Design(base=12.0, rho=0.55, l1=11.5)]
    obj = opt.Objective(terms=((name, 1.0),), search=SEARCH, include_fragile=fragile)
    _fd_check(obj, designs, ("base", "rho", "l1"), h=1e-4)


def _dense_contiguous_top(design, radii, include_fragile=False):
    """Brute force: analyze every radius, the last one before the first failure (fragile = failure unless included)."""
    a = gd.analyze(design, radii)
    ok = np.asarray(a.outcome) != FAILED
    if not include_fragile:
        ok &= ~np.asarray(a.fragile)
    fails = np.flatnonzero(~ok)
    return radii[fails[0] - 1] if fails.size else radii[-1], ok


@pytest.mark.parametrize("include_fragile", [False, True])
def test_max_radius_is_the_top_of_the_range_held_from_r_min(include_fragile):
    # b_r = 7.81, rho = 0.777 holds [4, 13.58] and an island [14.75, 14.93] (fragile contacts, 0.4 from a joint):
    # max-radius is the contiguous top, max-radius-any the island's top
    d = gd.Design(base=7.81, rho=0.777)
    radii = np.round(np.arange(4.0, 15.5001, 0.01), 6)
    top, ok = _dense_contiguous_top(d, radii, include_fragile)
    obj = opt.Objective(terms=(("max-radius", 1.0),), search=SEARCH, include_fragile=include_fragile)
    v, _ = opt.evaluate(_batch([d]), obj)
    assert top <= float(v[0]) <= top + 0.01 + 1e-6, (float(v[0]), top)
    # the island is 0.18 wide: a scan of step 0.5 from 4 jumps over it, one of step 0.515 (r_max 17.4,
    # the same compiled shape) lands in it -- the blindness that the dense check of optimize guards against
    blind, _ = opt.evaluate(_batch([d]), obj._replace(terms=(("max-radius-any", 1.0),), include_fragile=True))
    assert float(blind[0]) < 14.0
    v_any, _ = opt.evaluate(_batch([d]), obj._replace(terms=(("max-radius-any", 1.0),), include_fragile=True, search=SEARCH._replace(r_max=17.4)))
    held = np.asarray(gd.analyze(d, radii).outcome) != FAILED
    assert radii[held][-1] <= float(v_any[0]) <= radii[held][-1] + 0.01 + 1e-6
    assert float(v_any[0]) > float(v[0]) + 1.0  # the island is above a gap of more than one r1


@pytest.mark.deep
def test_point_objective_gradients_match_finite_differences():
    stiff = opt.Objective(terms=(("stiffness", 1.0),), radii=(8.0,))
    _fd_check(stiff, [gd.Design(base=9.0, rho=0.9), gd.Design(base=9.0, rho=0.6), gd.Design(base=6.0, rho=1.0, k_a=0.01)], ("base", "rho", "l2"), h=1e-5)
    hold = opt.Objective(terms=(("holding", 1.0),), radii=(7.0,))
    _fd_check(hold, [gd.Design(base=4.0, rho=1.6, **S1), gd.Design(base=6.0, rho=1.4, stop_left=0.6, stop_right=0.55)], ("base", "rho", "stop_left"), h=1e-5)


def test_failed_design_is_penalized_towards_the_feasible_set():
    # b_r = 9, O_r = 8 grasps only for rho <= 1.0: beyond, the value is the negative margin
    obj = opt.Objective(terms=(("stiffness", 1.0),), radii=(8.0,))
    val, grad = opt.evaluate(_batch([gd.Design(base=9.0, rho=1.05), gd.Design(base=9.0, rho=0.9)]), obj)
    assert val[0] < 0 < val[1]
    assert np.asarray(grad.rho)[0] < 0  # increasing the objective means lowering rho


def _brute_max_radius(bases, rhos, radii):
    """Contiguous top of the non-fragile range held from radii[0], per (base, rho), by brute force."""
    bb, pp, rr = np.meshgrid(bases, rhos, radii, indexing="ij")
    a = gd.analyze(gd.Design(base=bb, rho=pp), rr)
    ok = (np.asarray(a.outcome) != FAILED) & ~np.asarray(a.fragile)
    run = np.cumprod(ok, axis=-1).astype(bool)  # held at every radius from radii[0] up to here
    return np.where(run.any(-1), np.max(np.where(run, rr, -np.inf), axis=-1), -np.inf), ok


@pytest.mark.deep
def test_max_radius_optimizer_matches_brute_force_on_a_reduced_grid():
    box = {"base": (6.5, 9.0), "rho": (0.7, 0.9)}
    bases, rhos, radii = np.arange(6.5, 9.001, 0.25), np.arange(0.7, 0.901, 0.05), np.round(np.arange(4.0, 15.601, 0.05), 6)
    brute, ok = _brute_max_radius(bases, rhos, radii)
    assert not ok[..., -1].any()  # the scan's top radius is above every design's range
    i, j = np.unravel_index(np.argmax(brute), brute.shape)
    best_bf = brute[i, j]
    init = [[6.8, 0.72], [7.3, 0.85], [8.2, 0.75], [8.8, 0.71]]
    res = opt.optimize("max-radius", ("base", "rho"), box, init=init, steps=20, learning_rate=0.05, search=SEARCH, verify_step=0.05)
    # "within the grid's resolution": the optimum sits on a cliff edge (docs/model.md section 10), where
    # one grid step changes r* by up to `cell`; the optimizer's r* is continuous, the grid's is
    # rounded down to the radius step
    nb = [brute[a, b] for a, b in ((i - 1, j), (i + 1, j), (i, j - 1), (i, j + 1)) if 0 <= a < len(bases) and 0 <= b < len(rhos)]
    cell = best_bf - max(x for x in nb if np.isfinite(x))
    assert best_bf - cell <= res.value <= best_bf + cell + 0.05, (res.value, best_bf, cell, bases[i], rhos[j])
    # its design holds every radius from 4 to (the grid value below) its r*, none of them fragile
    top, _ = _dense_contiguous_top(gd.Design(base=res.design["base"], rho=res.design["rho"]), np.round(np.arange(4.0, res.value - 1e-3, 0.05), 6))
    assert top >= res.value - 0.05 - 1e-3
    v = res.verification
    assert v is not None and v["step"] == 0.05 and v["r_min"] == 4.0
    assert abs(v["verified_value"] - res.value) <= 0.05 + 1e-6 and v["verified_value"] == v["contiguous_max_radius_robust"]
    assert len(res.history) == res.steps and np.all(np.diff(np.maximum.accumulate(res.history)) >= 0)


@pytest.fixture(scope="module")
def stiffness_brute():
    rhos = np.round(np.arange(0.5, 2.0001, 0.01), 6)
    radii = np.array([6.0, 8.0, 10.0])
    a = gd.analyze(gd.Design(base=9.0, rho=rhos[None, :]), radii[:, None])
    # fragile grasps (a contact within FRAGILE_MARGIN of a link end) do not count, as in the objective
    q = np.where((np.asarray(a.outcome) != FAILED) & ~np.asarray(a.fragile), np.asarray(a.Q_k), -np.inf)
    return rhos, radii, q


@pytest.mark.parametrize("k", [0, 1, 2], ids=["O_r=6", "O_r=8", "O_r=10"])
def test_stiffness_optimum_rho_matches_brute_force(stiffness_brute, k):
    rhos, radii, q = stiffness_brute
    rho_bf = rhos[np.argmax(q[k])]
    res = opt.optimize(
        "stiffness", ("rho",), {"rho": (0.5, 2.0)}, design=gd.Design(base=9.0), radii=(radii[k],), init=[[0.55], [0.9], [1.2], [1.45]], steps=40, learning_rate=0.05
    )
    # within two brute-force grid steps (the optimum is a kink or a cliff edge, see docs/optimize.md)
    assert abs(res.design["rho"] - rho_bf) <= 0.021, (radii[k], res.design["rho"], rho_bf)
    assert res.value >= q[k].max() * (1 - 2e-3)


@pytest.mark.parametrize(
    "argv,name",
    [
        (["--objective", "max-size", "--vary", "base"], "objective"),
        (["--objective", "max-radius", "--vary", "base,width"], "vary"),
        (["--objective", "max-radius", "--vary", ""], "vary"),
        (["--objective", "max-radius", "--vary", "base", "--bounds", "base=14:2"], "base"),
        (["--objective", "max-radius", "--vary", "base", "--bounds", "base=3:3"], "base"),
        (["--objective", "max-radius", "--vary", "base", "--bounds", "base=2-14"], "base"),
        (["--objective", "max-radius", "--vary", "base", "--bounds", "base=a:b"], "base"),
        (["--objective", "max-radius", "--vary", "base", "--bounds", "rho=1:2"], "rho"),
        (["--objective", "max-radius", "--vary", "base", "--bounds", "base"], "bounds"),
        (["--objective", "max-radius", "--vary", "base", "--starts", "0"], "starts"),
        (["--objective", "max-radius", "--vary", "rho", "--bounds", "rho=-1:2"], "rho"),
        (["--objective", "stiffness", "--vary", "rho", "--radius", "-3"], "radius"),
        (["--objective", "max-radius", "--vary", "rho", "--verify-step", "-1"], "verify-step"),
        (["--objective", "max-radius", "--vary", "rho", "--verify-step", "nan"], "verify-step"),
    ],
)
def test_bad_input_is_one_line_naming_the_parameter(argv, name):
    rc, out, err = run(["optimize"] + argv)
    assert rc == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and name in lines[0], err


def test_bad_input_in_the_python_api():
    with pytest.raises(ValueError, match="objective"):
        opt.optimize("nonsense", ("base",))
    with pytest.raises(ValueError, match="rho"):
        opt.optimize("max-radius", ("rho",), {"rho": (2.0, 0.5)})
    with pytest.raises(ValueError, match="vary"):
        opt.optimize("max-radius", ("thumb",))


def test_cli_json():
    rc, out, err = run(["optimize", "--objective", "stiffness", "--vary", "rho", "--bounds", "rho=0.5:2", "--radius", "8", "--base", "9", "--starts", "4", "--steps", "3", "--json"])
    assert rc == 0, err
    d = json.loads(out)
    assert set(d) >= {"objective", "design", "value", "gradient", "history", "converged", "verification"}
    assert d["verification"]["step"] == 0.01 and d["verification"]["intervals"][0]["lo"] == 4.0
    assert set(d["design"]) == set(gd.Design._fields) and d["design"]["base"] == 9.0
    assert len(d["history"]) == 3 and set(d["gradient"]) == {"rho"}
    assert "step" in err  # progress on stderr
    rc, out, _ = run(["optimize", "--objective", "stiffness", "--vary", "rho", "--radius", "8", "--base", "9", "--starts", "4", "--steps", "1"])
    assert rc == 0 and "value" in out and "rho" in out


@pytest.mark.deep  # the notebook end to end, in a kernel process of its own (its programs come from this file's tests)
def test_notebook_executes(monkeypatch):
    text = output_text(run_notebook("optimize.ipynb", monkeypatch, timeout=300, small=True))
    assert "optimizer best" in text and "brute force best" in text
