"""The pad a hand needs (gd.smallest_mu): checked by re-analysing the friction model directly.

The facts are the friction model's own outcomes, re-run here through ``gd.analyze_friction``
(not through the bisection's evaluator): at the returned mu every radius is held, at the last
bracket's lower end (mu - tol) one is not; a design that holds frictionlessly needs 0; a radius no
mu holds is reported so. All designs x radii of a call are one batch of 16 points (one compiled
program, the friction model's), so these are deep.
"""

import numpy as np
import pytest

import gripdesign as gd
from gripdesign.drivers.pad import PadStatus, check_pad_args, smallest_mu

# (b_r, rho, radius): held at mu = 0 / failed at mu = 0 and held at mu = 0.5 / failed at both
# (the friction model on b_r 4..12, rho 0.8..2.0, O_r 4..11.5: docs/findings.md, study 8)
FRICTIONLESS, GAINED, NEVER = (6.0, 1.2, 8.0), (9.0, 2.0, 5.5), (4.0, 2.0, 11.5)


def _held(base, rho, radius, mu):
    a = gd.analyze_friction(gd.Design(base=np.full(16, base), rho=np.full(16, rho), mu=np.full(16, mu)), np.full(16, radius))
    return bool(np.asarray(a.outcome)[0] != gd.Outcome.FAILED)


@pytest.mark.deep
def test_smallest_mu_holds_and_just_below_does_not():
    res = [smallest_mu(gd.Design(base=b, rho=rho), [r], tol=0.02) for b, rho, r in (FRICTIONLESS, GAINED, NEVER)]
    assert res[0].status == PadStatus.HELD_FRICTIONLESS and res[0].mu == 0.0
    assert res[2].status == PadStatus.NOT_HELD_AT_MU_MAX and np.isnan(res[2].mu)
    g = res[1]
    assert g.status in (PadStatus.FOUND, PadStatus.NOT_MONOTONE)
    assert 0 < g.mu <= 0.5 and g.mu - g.lower <= 0.02 + 1e-12
    base, rho, radius = GAINED
    assert _held(base, rho, radius, float(g.mu))  # re-analysed: held at the returned mu
    assert not _held(base, rho, radius, float(g.lower))  # and not at mu - eps (the bracket's lower end)
    assert not _held(base, rho, radius, 0.0)


@pytest.mark.deep
def test_batched_equals_one_by_one():
    d = gd.Design(base=np.array([6.0, 9.0]), rho=np.array([1.2, 2.0]))
    both = smallest_mu(d, [5.5, 8.0], tol=0.05)
    one = [smallest_mu(gd.Design(base=b, rho=r), [5.5, 8.0], tol=0.05) for b, r in ((6.0, 1.2), (9.0, 2.0))]
    np.testing.assert_array_equal(both.status, [o.status for o in one])
    np.testing.assert_allclose(both.mu, [o.mu for o in one], equal_nan=True)


def test_bad_arguments_name_the_field():
    for kwargs, name in ((dict(radii=[]), "radii"), (dict(radii=[-1.0]), "radii"), (dict(radii=[8.0], mu_max=float("nan")), "mu_max"),
                         (dict(radii=[8.0], tol=0.0), "tol"), (dict(radii=[8.0], mu_max=1.0, tol=2.0), "tol")):
        with pytest.raises(ValueError, match=f"invalid {name}"):
            check_pad_args(kwargs.pop("radii"), kwargs.get("mu_max", 2.0), kwargs.get("tol", 0.01))
    with pytest.raises(ValueError, match="invalid tol"):
        smallest_mu(gd.Design(), [8.0], tol=-1.0)
