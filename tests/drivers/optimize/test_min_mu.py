"""``optimize --objective min-mu``: the derivative-free search of the smallest friction coefficient."""

import numpy as np
import pytest

import gripdesign as gd
from cli_run import run
from gripdesign.drivers.optimize import SEARCH_OBJECTIVES, is_search_objective


def test_min_mu_is_registered_for_the_friction_model_only():
    assert ("friction", "min-mu") in SEARCH_OBJECTIVES and is_search_objective("min-mu") and not is_search_objective("max-radius")
    with pytest.raises(ValueError, match="invalid model: min-mu is served for the model friction"):
        gd.optimize("min-mu", vary="rho", model="study", radii=(8.0,))


def test_cli_rejects_bad_input_with_one_line():
    for argv, name in ((["--model", "study"], "model"), (["--model", "friction", "--radius", "-1"], "radius"), (["--model", "friction", "--starts", "0"], "starts")):
        rc, out, err = run(["optimize", "--objective", "min-mu", "--vary", "rho", *argv])
        assert rc == 2 and f"invalid {name}" in err and len(err.strip().splitlines()) == 1, (argv, err)


@pytest.mark.deep
def test_search_returns_a_design_no_worse_than_its_start():
    box = {"rho": (1.6, 2.0)}
    res = gd.optimize("min-mu", vary="rho", bounds=box, design=gd.Design(base=9.0), model="friction", starts=1, steps=1, radii=(5.5,))
    start = gd.smallest_mu(gd.Design(base=9.0, rho=float(res.starts[0, 0])), [5.5])
    best = gd.smallest_mu(gd.Design(base=9.0, rho=res.design["rho"]), [5.5])
    # the reported value is the re-computed need of the reported design, and never above the start's
    assert res.value == pytest.approx(float(best.mu))
    assert np.isnan(start.mu) or res.value <= float(start.mu) + 1e-12
    assert res.objective == "min-mu" and res.model == "friction" and res.gradient == {}
