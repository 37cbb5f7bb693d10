"""The friction model's batched route (task pools, the complete model's batched polish, the holding LPs
of held points) against its reference route, the pure kernel vmapped in one program per batch."""

import numpy as np
import pytest

import gripdesign as gd

# 16 designs of the study grid's range, each without and with stops 0.40/0.35, at mu 0 and 0.5: 64 points, one batch
CASES = [(r, b, rho) for r in (5.0, 7.0, 8.2, 11.0) for b in (4.0, 9.0) for rho in (0.8, 1.4)]


def _design(parts):
    """The CASES at each (mu, stops) of ``parts``, one after the other."""
    cols = [(b, rho, 0.40 if stops else -np.inf, 0.35 if stops else -np.inf, mu) for mu, stops in parts for _, b, rho in CASES]
    base, rho, left, right, mu = (np.array(c) for c in zip(*cols))
    return gd.Design(base=base, rho=rho, stop_left=left, stop_right=right, mu=mu)


@pytest.fixture(scope="module")
def routes():
    import jax

    parts = [(mu, stops) for mu in (0.0, 0.5) for stops in (False, True)]
    design = _design(parts)
    radius = np.tile([c[0] for c in CASES], len(parts))
    fast = gd.analyze_friction(design, radius)
    ref = gd.analyze_friction(design, radius, batched=False)
    mu = np.repeat([p[0] for p in parts], len(CASES))
    return jax.tree_util.tree_map(np.asarray, fast), jax.tree_util.tree_map(np.asarray, ref), mu


def _gap(fast, ref):
    return np.max(np.abs(fast.position - ref.position), axis=-1)


@pytest.mark.deep
def test_batched_route_reaches_the_reference_routes_grasps(routes):
    fast, ref, mu = routes
    for field in ("outcome", "status", "closing_status", "immobilized"):
        assert np.array_equal(getattr(fast, field), getattr(ref, field)), field
    held = fast.outcome != gd.Outcome.FAILED
    assert 0 < held.sum() < held.size
    gap = _gap(fast, ref)[held]
    assert np.all(gap[mu[held] == 0] < 1e-9)  # polished: the KKT point, to rounding
    # frictional rest states: where the closing stops (steps below 1e-8) in a region of equilibria,
    # so rounding moves some (the reference route against itself compiled with XLA's default
    # emitters moved one of 64 by 6e-5; the suite compiles at -O0, which rounds differently again)
    frictional = gap[mu[held] > 0]
    assert np.all(frictional < 1e-4) and np.mean(frictional < 1e-9) >= 0.9
    same = held & (_gap(fast, ref) < 1e-9)
    for field in ("active", "contact_states"):
        assert np.array_equal(getattr(fast, field)[same], getattr(ref, field)[same]), field
    # the same steps, but where rounding flips a step at a threshold (the rest test, a contact switch)
    assert np.mean(fast.closing_steps == ref.closing_steps) >= 0.9


@pytest.mark.deep
def test_batched_route_solves_the_holding_lps_of_held_grasps_only(routes):
    fast, ref, _ = routes
    held = fast.outcome != gd.Outcome.FAILED
    assert np.all(fast.friction_holding[~held] == 0) and np.all(ref.friction_holding[~held] == 0)
    same = held & (_gap(fast, ref) < 1e-9)  # the same rest state: the same LPs, to rounding
    a, b = fast.friction_holding[same], ref.friction_holding[same]
    both = np.isfinite(a) & np.isfinite(b) & (a != 0) & (b != 0)
    assert np.all(np.abs(a - b)[both] <= 1e-4 * np.maximum(1.0, np.abs(b[both])))
    # an LP's answer is read as 0, inf or NaN (not converged) from thresholds; rounding moves a few
    kinds = lambda h: np.select([np.isnan(h), np.isinf(h), h == 0], [1, 2, 3], 0)  # noqa: E731
    assert np.mean(kinds(a) != kinds(b)) < 0.05
