"""gd.simulate_closing: dynamic closings in MuJoCo, batched with mujoco.rollout."""

import numpy as np
import pytest

pytest.importorskip("mujoco")

import gripdesign as gd  # noqa: E402
from gripdesign.dynamics import QUASI_STATIC, ClosingOutcome, RestCriteria, simulate_closing  # noqa: E402
from gripdesign.dynamics.closing import tension_ramp  # noqa: E402

# (O_r, b_r, rho): held on the palm by the quasi-static complete model
ISSUE = np.array([(8.4, 12.0, 1.2), (5.6, 9.0, 1.9), (4.4, 10.0, 1.8)])


@pytest.fixture(scope="module")
def heavy():
    """A handful of designs closed by the validation's heavily damped hand (quasi-static)."""
    radius = np.r_[10.0, 7.0, 7.6, ISSUE[:, 0]]
    base = np.r_[6.0, 4.0, 8.0, ISSUE[:, 1]]
    rho = np.r_[1.0, 1.6, 1.3, ISSUE[:, 2]]
    return simulate_closing(gd.Design(base=base, rho=rho), radius, dynamics=QUASI_STATIC)


def test_heavy_damping_ends_where_the_complete_model_ends(heavy):
    assert heavy.outcome.shape == (6,) and heavy.position.shape == (6, 2) and heavy.theta.shape == (6, 4)
    assert np.all(heavy.outcome == ClosingOutcome.HELD)
    assert np.all(heavy.matches_complete), (heavy.contact_mode, heavy.complete_outcome)
    assert heavy.grasp[0] == "four_point" and heavy.contact_mode[0] == "link1 + link2 + link3 + link4"
    np.testing.assert_allclose(heavy.theta[0], [0.39, 1.61, 0.39, 1.61], atol=5e-3)  # MODEL.md section 8
    assert list(heavy.complete_outcome[3:]) == ["other_grasp", "other_grasp", "five_point"]
    assert np.all(np.isfinite(heavy.rest_time)) and np.all(heavy.rest_time > 0) and np.all(heavy.peak_speed > 0)


def test_heavy_damping_ends_where_validate_ends(heavy):
    import gripdesign.validation  # noqa: F401
    import sys

    simulate = sys.modules["gripdesign.validation.simulate"].simulate
    from gripdesign.validation.mjcf import SimSettings

    sim = simulate(gd.Design(base=6.0, rho=1.0), 10.0, SimSettings(closing="free"))
    assert sim["outcome"] == heavy.grasp[0]
    np.testing.assert_allclose(heavy.position[0], sim["position"], atol=2e-3)
    np.testing.assert_allclose(heavy.theta[0], sim["theta"], atol=2e-3)


@pytest.mark.deep
def test_light_damping_throws_the_discs_out_or_ends_elsewhere():
    light = QUASI_STATIC.scaled_damping(0.1)
    res = simulate_closing(gd.Design(base=ISSUE[:, 1], rho=ISSUE[:, 2]), ISSUE[:, 0], dynamics=light)
    held_as_complete = (res.outcome == ClosingOutcome.HELD) & res.matches_complete
    assert not np.any(held_as_complete)
    # what this simulation finds: the fingers close so fast that each one swings its distal link past
    # the disc and around through its proximal link (wrapped), or the disc is lost (ejected)
    assert set(res.outcome.tolist()) <= {ClosingOutcome.EJECTED, ClosingOutcome.WRAPPED}
    assert np.all(res.peak_speed > 5.0)
    assert list(res.complete_outcome) == ["other_grasp", "other_grasp", "five_point"]  # the quasi-static closing holds all three


def test_broadcasting_a_start_and_a_ramp():
    design = gd.Design(base=6.0, rho=1.0)
    res = simulate_closing(design, np.array([[10.0], [9.0]]), start=(0.0, 10.5), dynamics=QUASI_STATIC._replace(rise_time=5.0), compare=False)
    assert res.outcome.shape == (2, 1) and res.start.shape == (2, 1, 2)
    assert np.all(res.start == [0.0, 10.5])
    assert np.all(res.outcome == ClosingOutcome.HELD) and np.all(res.rest_time > 5.0)  # at rest only once the tension has risen
    assert np.all(res.complete_outcome == None)  # noqa: E711


def test_tension_ramp():
    np.testing.assert_array_equal(tension_ramp(np.array([0.0, 1.0, 2.0, 3.0]), 2.0), [0.0, 0.5, 1.0, 1.0])
    np.testing.assert_array_equal(tension_ramp(np.array([0.0, 1.0]), 0.0), [1.0, 1.0])


def test_not_at_rest_by_t_max():
    res = simulate_closing(gd.Design(base=6.0, rho=1.0), 10.0, limits=RestCriteria(t_max=1.0), compare=False)
    assert int(res.outcome) == ClosingOutcome.NOT_AT_REST and np.isnan(res.rest_time)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(start=(0.0, 1.0)), "invalid start"),
        (dict(open_angle=-0.1), "invalid open_angle"),
        (dict(open_angle=float("nan")), "invalid open_angle"),
        (dict(engine="euler"), "invalid engine"),
        (dict(limits=RestCriteria(t_max=0.0)), "invalid limits"),
    ],
)
def test_bad_input(kwargs, message):
    with pytest.raises(ValueError, match=message):
        simulate_closing(gd.Design(base=6.0, rho=1.0), 10.0, compare=False, **kwargs)


def test_bad_design():
    with pytest.raises(ValueError):
        simulate_closing(gd.Design(base=-1.0, rho=1.0), 10.0, compare=False)


def test_mjx_engine_agrees_with_rollout():
    pytest.importorskip("mujoco.mjx")
    design, radius = gd.Design(base=np.array([6.0, 9.0]), rho=np.array([1.0, 1.9])), np.array([10.0, 5.6])
    limits = RestCriteria(t_max=1.0, chunk_steps=250)
    a = simulate_closing(design, radius, limits=limits, compare=False, engine="rollout")
    b = simulate_closing(design, radius, limits=limits, compare=False, engine="mjx")
    np.testing.assert_allclose(b.position, a.position, atol=1e-6)
    np.testing.assert_allclose(b.theta, a.theta, atol=1e-6)


@pytest.mark.deep
def test_mjx_engine_takes_a_ramp_per_case():
    """Both engines with a tension ramp per case (rise times 0.5 and 1 in one batch) end within 1e-6 of each other."""
    pytest.importorskip("mujoco.mjx")
    from gripdesign.dynamics.closing import close_cases, default_starts

    designs, radii = [gd.Design(base=6.0, rho=1.0), gd.Design(base=9.0, rho=1.9)], np.array([10.0, 5.6])
    starts = default_starts(designs, radii, 0.05)
    limits = RestCriteria(t_max=1.0, chunk_steps=250)
    ends = [close_cases(designs, radii, starts, QUASI_STATIC, np.ones(2), 0.05, limits, engine, None, np.r_[0.5, 1.0]) for engine in ("rollout", "mjx")]
    np.testing.assert_allclose(ends[1].position, ends[0].position, atol=1e-6)
    np.testing.assert_allclose(ends[1].theta, ends[0].theta, atol=1e-6)
