"""Beyond the study: profile optimization (grasp-range, mean-log-qk), its CLI flags and
notebooks/beyond.ipynb (the robustness tests are in tests/drivers/test_robust.py).

Kept fast: the max-radius search shape of tests/drivers/optimize/test_optimize.py (``SEARCH``, chunks of 4
designs) is reused, so ``grasp-range`` shares its compilations; the notebook repeats these problems.
"""

import json
import math

import jax.numpy as jnp
import numpy as np
import pytest

import gripdesign as gd
from gripdesign.drivers import optimize as opt
from gripdesign.design import normalize
from cli_run import run
from notebook_run import output_text, run_notebook
from radius_bisect import bisect_end as _bisect_end, grasped as _grasped

# the search of tests/drivers/optimize/test_optimize.py: radius step 0.5 on [2, 17], 5 refinement rounds
SEARCH = opt.RadiusSearch(r_min=2.0, r_max=17.0, n_scan=31, rounds=5)
FAILED = gd.OUTCOMES.index("failed")


def _batch(designs):
    ds = [normalize(d) for d in designs]
    return gd.Design(*[jnp.stack([getattr(d, f) for d in ds]) for f in gd.Design._fields])


def _fd_check(objective, designs, names, h, rtol):
    """Analytic gradient of ``objective`` at each design vs central differences (one batch)."""
    batch = []
    for d in designs:
        batch.append(d)
        for n in names:
            v = getattr(d, n)
            batch += [d._replace(**{n: v + h}), d._replace(**{n: v - h})]
    val, grad = opt.evaluate(_batch(batch), objective)
    step = 1 + 2 * len(names)
    for i in range(len(designs)):
        k = i * step
        an = np.array([np.asarray(getattr(grad, n))[k] for n in names])
        fd = np.array([(val[k + 1 + 2 * j] - val[k + 2 + 2 * j]) / (2 * h) for j in range(len(names))])
        err = np.abs(an - fd).max() / (np.abs(fd).max() + 1e-12)
        assert err < rtol, f"design {i}: analytic {an} vs FD {fd} (rel {err:.2e})"
    return val[::step]




# ----------------------------------------------------------------------------- grasp-range


# (design, its grasp-range window check): one constant rho, two profiles
RANGE_DESIGNS = [gd.Design(base=9.0, rho=1.0), gd.Design(base=6.0, rho=0.8, rho_slope=0.2)]


def test_grasp_interval_ends_are_the_switch_points_of_analyze():
    res = opt.grasp_interval(_batch(RANGE_DESIGNS), SEARCH)
    for k, d in enumerate(RANGE_DESIGNS):
        lo, hi = res.r_lo[k], res.r_hi[k]
        assert res.found[k] and res.length[k] == pytest.approx(hi - lo)
        # every radius inside is grasped (a fine independent grid), the radius just above is not
        inside = np.linspace(lo, hi, 18)[1:-1]
        assert _grasped(d, inside).all()
        assert not _grasped(d, hi + 1e-4)
        if lo > SEARCH.r_min:
            assert not _grasped(d, lo - 1e-4)
        # the upper end equals an independent bisection on analyze's outcome
        assert _bisect_end(d, hi - 0.05, hi + 0.05) == pytest.approx(hi, abs=1e-6)


def test_grasp_range_gradient_matches_finite_differences():
    obj = opt.Objective(terms=(("grasp-range", 1.0),), search=SEARCH)
    _fd_check(obj, RANGE_DESIGNS, ("base", "rho", "rho_slope"), h=1e-4, rtol=2e-3)


def test_mean_log_qk_gradient_matches_finite_differences_and_floors_failures():
    # one node at O_r = 8 (the radius shape of test_optimize's stiffness test: one compilation)
    obj = opt.Objective(terms=(("mean-log-qk", 1.0),), dist=(7.5, 8.5, 1))
    designs = [gd.Design(base=9.0, rho=0.7, rho_slope=0.1), gd.Design(base=6.0, rho=1.0, rho_slope=-0.05)]
    vals = _fd_check(obj, designs, ("base", "rho", "rho_slope"), h=1e-5, rtol=1e-4)
    for d, v in zip(designs, vals):
        a = gd.analyze(d, 8.0)
        assert int(a.outcome) != FAILED and v == pytest.approx(math.log(float(a.Q_k)), rel=1e-12)
    # a design that fails at O_r = 8 scores below the floor, by its (negative) margin
    val, _ = opt.evaluate(_batch([gd.Design(base=9.0, rho=1.3)]), obj)
    assert not _grasped(gd.Design(base=9.0, rho=1.3), 8.0)
    assert val[0] < obj.log_floor


def test_a_falling_linear_profile_is_a_distal_spring():
    # rho(th2) = rho - k th2 gives f_b = (rho - k th2)/c2 and V's tendon term rho th2 - k th2^2/2:
    # exactly a distal spring k_b = k (docs/model.md section 3), an independent check of the profile
    radii = np.linspace(5.0, 13.0, 16)
    a = gd.analyze(gd.Design(base=9.0, rho=1.1, rho_slope=-0.06), radii)
    b = gd.analyze(gd.Design(base=9.0, rho=1.1, k_b=0.06), radii)
    np.testing.assert_array_equal(np.asarray(a.outcome), np.asarray(b.outcome))
    np.testing.assert_allclose(np.asarray(a.Q_k), np.asarray(b.Q_k), rtol=1e-9, equal_nan=True)
    np.testing.assert_allclose(np.asarray(a.position), np.asarray(b.position), atol=1e-9, equal_nan=True)
    assert (np.asarray(a.outcome) != FAILED).sum() >= 4


def test_profile_optimizer_beats_the_best_constant_rho():
    # mean log Q_k at O_r = 8, b_r = 9 (one node: the compiled shape of the tests above)
    obj = {"dist": (7.5, 8.5, 1), "design": gd.Design(base=9.0), "learning_rate": 0.05, "steps": 12}
    rhos = np.linspace(0.5, 2.0, 16)
    a = gd.analyze(gd.Design(base=9.0, rho=rhos), 8.0)
    q = np.asarray(a.Q_k)
    ok = (np.asarray(a.outcome) != FAILED) & (q > 0)
    brute = np.max(np.where(ok, np.log(np.where(ok, q, 1.0)), -np.inf))  # best constant rho on the grid
    const = opt.optimize("mean-log-qk", ("rho",), {"rho": (0.5, 2.0)}, init=[[0.55], [0.8], [1.1], [1.6]], **obj)
    prof = opt.optimize("mean-log-qk", ("rho", "rho_slope"), {"rho": (0.5, 2.0), "rho_slope": (-0.15, 1.0)},
                        init=[[0.55, 0.3], [0.8, 0.0], [1.1, -0.1], [1.6, 0.5]], **obj)
    assert const.value >= brute - 0.02  # the constant optimizer finds the grid's best (within a grid step)
    assert prof.value >= max(brute, const.value) - 1e-9
    # the optimized profile's value is real: analyze agrees
    d = gd.Design(base=9.0, rho=prof.design["rho"], rho_slope=prof.design["rho_slope"])
    assert math.log(float(gd.analyze(d, 8.0).Q_k)) == pytest.approx(prof.value, abs=1e-9)


# ----------------------------------------------------------------------------- CLI


@pytest.mark.parametrize(
    "argv,name",
    [
        (["--objective", "grasp-range", "--vary", "rho,rho_slope", "--bounds", "rho=0.3:2", "rho_slope=-0.5:1"], "rho_slope"),
        (["--objective", "robust-success", "--vary", "rho", "--tol", "radius=-1"], "tol"),
        (["--objective", "robust-success", "--vary", "rho", "--samples", "0"], "samples"),
        (["--objective", "mean-log-qk", "--vary", "rho", "--r-dist", "8", "6", "4"], "dist"),
        (["--objective", "grasp-range", "--vary", "rho", "--rho", "0.5", "--rho-slope", "-0.2"], "rho_slope"),
    ],
)
def test_bad_optimize_input_is_one_line_naming_the_parameter(argv, name):
    rc, out, err = run(["optimize"] + argv)
    assert rc == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and name in lines[0], err


def test_cli_optimize_grasp_range_json():
    rc, out, err = run(["optimize", "--objective", "grasp-range", "--vary", "rho,rho_slope", "--base", "9", "--starts", "4", "--steps", "1",
                         "--r-range", "2", "17", "--r-step", "0.5", "--json"])
    assert rc == 0, err
    d = json.loads(out)
    assert set(d["gradient"]) == {"rho", "rho_slope"} and d["design"]["base"] == 9.0
    # the reported value is the grasp range of the reported design (fragile grasps counted as failures, as in the objective)
    design = gd.Design(**{k: v for k, v in d["design"].items()})
    iv = opt.grasp_interval(design, SEARCH._replace(end_margin=gd.FRAGILE_MARGIN))
    assert d["value"] == pytest.approx(float(iv.length[0]), abs=1e-6)


@pytest.mark.slow
@pytest.mark.deep  # the notebook end to end, in a kernel process of its own (its programs come from this file's tests)
def test_notebook_executes(monkeypatch):
    text = output_text(run_notebook("beyond.ipynb", monkeypatch, small=True))
    assert "gain of the profile" in text and "p_success" in text
