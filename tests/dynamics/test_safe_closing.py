"""gd.safe_closing: the lightest damping that keeps the quasi-static grasp, its objective and its map."""

import math

import numpy as np
import pytest

pytest.importorskip("mujoco")

import gripdesign as gd  # noqa: E402
from cli_run import run  # noqa: E402
from gripdesign.dynamics import QUASI_STATIC, SafeStatus, safe_closing, simulate_closing  # noqa: E402

# (O_r, b_r, rho): the designs thrown out by light damping, and a design the complete model does not hold
CASES = np.array([(8.4, 12.0, 1.2), (5.6, 9.0, 1.9), (12.0, 3.0, 1.8)])
LO, HI, ITER = 0.05, 1.0, 2


@pytest.fixture(scope="module")
def found():
    design = gd.Design(base=CASES[:, 1], rho=CASES[:, 2])
    return design, safe_closing(design, CASES[:, 0], lo=LO, hi=HI, iterations=ITER)


@pytest.mark.deep
def test_the_bracket_holds_when_closed_again(found):
    """Closing again at the factor found keeps the complete model's grasp, and at the unsafe factor below it does not."""
    design, res = found
    assert list(res.status) == [SafeStatus.FOUND, SafeStatus.FOUND, SafeStatus.NO_GRASP]
    assert list(res.complete_outcome[:2]) == ["other_grasp", "other_grasp"] and res.complete_outcome[2] == "failed"
    f, u = res.factor[:2], res.unsafe_factor[:2]
    assert np.all((LO <= u) & (u < f) & (f <= HI))
    np.testing.assert_allclose(f / u, (HI / LO) ** (1 / 2**ITER), rtol=1e-12)  # ITER bisections of log f
    np.testing.assert_allclose(res.margin[:2], np.log10(HI / f), rtol=1e-12)
    assert math.isnan(res.margin[2]) and math.isnan(res.factor[2])
    twice = gd.Design(base=np.tile(CASES[:2, 1], 2), rho=np.tile(CASES[:2, 2], 2))
    again = simulate_closing(twice, np.tile(CASES[:2, 0], 2), damping_factor=np.r_[f, u])
    safe = again.matches_complete & (again.outcome == gd.ClosingOutcome.HELD)
    assert list(safe) == [True, True, False, False], (again.outcome, again.contact_mode)


def test_statuses_at_the_ends_of_the_range():
    """A four-point grasp (b_r 6, rho 1, O_r 10) is safe from f = 0.5 to 1; a range of one too-light factor saves nothing."""
    d = gd.Design(base=6.0, rho=1.0)
    every = safe_closing(d, 10.0, lo=0.5, hi=1.0, iterations=0)
    assert every.status == SafeStatus.EVERY_SPEED_SAFE and every.factor == 0.5 and math.isnan(every.unsafe_factor)
    assert every.margin == pytest.approx(math.log10(2.0))
    again = simulate_closing(d, 10.0, damping_factor=0.5)
    assert bool(again.matches_complete) and again.grasp == "four_point"


@pytest.mark.parametrize(
    "kw, message",
    [(dict(lo=0.0), "invalid lo"), (dict(hi=float("nan")), "invalid hi"), (dict(lo=1.0, hi=0.5), "invalid lo"),
     (dict(iterations=-1), "invalid iterations"), (dict(iterations=1.5), "invalid iterations")],
)
def test_bad_range_raises(kw, message):
    with pytest.raises(ValueError, match=message):
        safe_closing(gd.Design(base=6.0, rho=1.0), 10.0, **kw)


def test_bad_damping_factor_raises():
    for bad in (0.0, -1.0, float("inf"), [1.0, 2.0, 3.0]):
        with pytest.raises(ValueError, match="invalid damping_factor"):
            simulate_closing(gd.Design(base=np.r_[6.0, 6.0], rho=1.0), 10.0, damping_factor=bad)


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--radius", "8", "9"], "invalid radius: safe-closing takes one radius"),
        (["--factor-range", "1", "0.5"], "invalid --factor-range"),
        (["--factor-range", "0", "1"], "invalid --factor-range"),
        (["--vary", "rho_slope"], "invalid vary"),
        (["--vary", "base,nope"], "invalid vary"),
        (["--starts", "0"], "invalid starts"),
        (["--model", "complete"], "invalid model"),
        (["--knob", "speed"], "invalid --knob: must be damping or rise-time"),
        (["--knob", "rise-time", "--factor-range", "10", "1"], "invalid --factor-range"),
    ],
)
def test_optimize_bad_input_exits_2_with_one_line(extra, message):
    rc, out, err = run(["optimize", "--objective", "safe-closing", "--vary", "base,rho", "--radius", "10"] + extra)  # a later flag wins
    assert rc == 2 and out == "" and err.count("\n") == 1 and message in err, err


def test_factor_range_only_with_safe_closing():
    rc, out, err = run(["optimize", "--objective", "max-radius", "--vary", "base", "--factor-range", "0.1", "1"])
    assert rc == 2 and err.count("\n") == 1 and "invalid --factor-range: only with --objective safe-closing" in err, err
    rc, out, err = run(["optimize", "--objective", "max-radius", "--vary", "base", "--knob", "rise-time"])
    assert rc == 2 and err.count("\n") == 1 and "invalid --knob: only with --objective safe-closing" in err, err


@pytest.mark.deep
def test_search_reports_a_margin_that_closing_again_confirms():
    """The compass search's best design, closed again by safe_closing, has the margin it reports, and no start ends below its own start."""
    from gripdesign.dynamics.search import optimize_safe_closing

    res = optimize_safe_closing(10.0, "rho", ["rho=0.9:1.3"], design=gd.Design(base=6.0, rho=1.0), starts=1, steps=1, lo=0.1, hi=1.0, iterations=2)
    assert 0.9 <= res.design.rho <= 1.3 and res.design.base == 6.0 and res.evaluations == 3  # the start and its two neighbours
    again = safe_closing(res.design, 10.0, lo=0.1, hi=1.0, iterations=2)
    assert float(again.margin) == pytest.approx(res.margin) and gd.SAFE_STATUSES[int(again.status)] == res.status


@pytest.mark.deep
def test_optimize_cli_safe_closing_json(tmp_path):
    rc, out, err = run(["optimize", "--objective", "safe-closing", "--vary", "rho", "--bounds", "rho=0.9:1.1", "--base", "6", "--radius", "10",
                        "--starts", "1", "--steps", "0", "--factor-range", "0.5", "1", "--json"])
    assert rc == 0, err
    import json

    d = json.loads(out)
    assert d["objective"] == "safe-closing" and d["evaluations"] == 1 and d["factor_range"] == [0.5, 1.0]
    assert d["status"] in gd.SAFE_STATUSES and 0.9 <= d["design"]["rho"] <= 1.1


@pytest.mark.deep
def test_study7_on_a_small_grid(tmp_path):
    import pandas as pd

    from gripdesign.studies.dynamic import study7
    from gripdesign.studies.reproduce import Grids

    paths, df = study7(tmp_path, Grids(qk_radii=(10.0,), bases="6:6:1", rhos="1.0:1.0:0.1"), lo=0.5, hi=1.0, iterations=1)
    assert all(p.exists() for p in paths) and len(df) == 1
    table = pd.read_csv(tmp_path / "study7_safe_closing.csv")
    direct = safe_closing(gd.Design(base=6.0, rho=1.0), 10.0, lo=0.5, hi=1.0, iterations=1)
    assert table.status[0] == gd.SAFE_STATUSES[int(direct.status)] and table.factor[0] == pytest.approx(float(direct.factor))


@pytest.mark.parametrize("knob", ["rise-time", "speed", None, 1])
def test_bad_knob_raises(knob):
    with pytest.raises(ValueError, match="invalid knob: must be one of damping, rise_time"):
        safe_closing(gd.Design(base=6.0, rho=1.0), 10.0, knob=knob)


def test_bad_rise_time_range_names_the_rise_time():
    with pytest.raises(ValueError, match="invalid lo: must be a finite rise time > 0"):
        safe_closing(gd.Design(base=6.0, rho=1.0), 10.0, knob="rise_time", lo=0.0)


def test_a_ramp_per_case_is_the_ramp_of_each_case_alone():
    """close_cases with rise times (10, 30) in one batch ends bit for bit where two closings with a shared ramp end."""
    from gripdesign.dynamics.closing import close_cases, default_starts

    d = gd.Design(base=10.0, rho=1.8)
    dyn = QUASI_STATIC.scaled_damping(0.1)
    starts = default_starts([d, d], np.r_[4.4, 4.4], 0.05)
    lim = gd.RestCriteria(t_max=120.0)
    both = close_cases([d, d], np.r_[4.4, 4.4], starts, dyn, np.ones(2), 0.05, lim, "rollout", 1, np.r_[10.0, 30.0])
    for i, rt in enumerate((10.0, 30.0)):
        alone = simulate_closing(d, 4.4, dynamics=dyn._replace(rise_time=rt), limits=lim, threads=1, compare=False)
        assert int(both.status[i]) == int(alone.outcome) and np.array_equal(both.position[i], alone.position) and np.array_equal(both.theta[i], alone.theta)


def test_rise_time_bracket_holds_when_closed_again():
    """At a tenth of the validation's damping the step wraps (4.4, 10, 1.8); the shortest safe ramp found in 3 .. 10 t0
    keeps the complete model's grasp when closed again, and the unsafe ramp below it does not."""
    d, dyn = gd.Design(base=10.0, rho=1.8), QUASI_STATIC.scaled_damping(0.1)
    res = safe_closing(d, 4.4, dynamics=dyn, knob="rise_time", lo=3.0, hi=10.0, iterations=1, threads=1)
    assert res.status == SafeStatus.FOUND and res.complete_outcome == "five_point"
    f, u = float(res.factor), float(res.unsafe_factor)
    assert 3.0 <= u < f <= 10.0 and f / u == pytest.approx(math.sqrt(10.0 / 3.0), rel=1e-12)
    for rt, keeps in ((f, True), (u, False)):
        again = simulate_closing(d, 4.4, dynamics=dyn._replace(rise_time=rt), limits=gd.RestCriteria(t_max=200.0 + rt), threads=1)
        assert bool(again.matches_complete and again.outcome == gd.ClosingOutcome.HELD) == keeps, (rt, again.outcome, again.contact_mode)


@pytest.mark.deep
def test_optimize_cli_rise_time_knob_json():
    """--knob rise-time searches rise times: its answer is safe_closing's with knob="rise_time" at the design it reports."""
    import json

    rc, out, err = run(["optimize", "--objective", "safe-closing", "--knob", "rise-time", "--vary", "rho", "--bounds", "rho=1.7:1.9", "--base", "10",
                        "--radius", "4.4", "--starts", "1", "--steps", "0", "--factor-range", "3", "10", "--json"])
    assert rc == 0, err
    d = json.loads(out)
    assert d["knob"] == "rise_time" and d["factor_range"] == [3.0, 10.0] and d["evaluations"] == 1
    again = safe_closing(gd.Design(base=10.0, rho=d["design"]["rho"]), 4.4, knob="rise_time", lo=3.0, hi=10.0, iterations=4)
    assert gd.SAFE_STATUSES[int(again.status)] == d["status"] and float(again.margin) == pytest.approx(d["margin"])
