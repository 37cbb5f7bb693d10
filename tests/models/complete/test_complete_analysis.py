"""The complete model's public entry points: analyze_complete and acquisition_region (gripdesign/models/complete/analysis.py)."""

import jax.numpy as jnp
import numpy as np
import pytest

import gripdesign as gd
from gripdesign.models.complete import analysis as C


def test_acquisition_region_consistent_with_single_starts_and_mirror_symmetric():
    """The region's closing (one start per cell) ends where ``analyze_complete`` from that start
    ends; mirror-image starts end in mirror-image grasps; starts inside the palm are flagged."""
    d, r = gd.Design(base=8.0, rho=1.3), 7.6
    xs, ys = np.array([-3.0, 0.0, 3.0]), np.array([7.0, 8.5, 10.0])
    reg = C.acquisition_region(d, r, xs, ys)
    assert reg["outcome"].shape == (3, 3) and reg["mode"].shape == (3, 3)
    assert np.all(reg["outcome"][0] == -1) and not reg["held"][0].any()  # y0 < O_r: overlaps the palm
    starts = np.array([(x, y) for y in ys[1:] for x in xs])
    single = C.analyze_complete(gd.Design(base=np.full(6, 8.0), rho=1.3), np.full(6, r), starts)
    np.testing.assert_array_equal(reg["outcome"][1:].ravel(), np.asarray(single.outcome))
    held = reg["held"][1:].ravel()
    assert held.any()
    np.testing.assert_allclose(reg["x"][1:].ravel()[held], np.asarray(single.position)[held, 0], atol=1e-9)
    np.testing.assert_allclose(reg["y"][1:].ravel()[held], np.asarray(single.position)[held, 1], atol=1e-9)
    np.testing.assert_array_equal(reg["outcome"][:, 0], reg["outcome"][:, 2])
    ok = reg["held"][:, 0]
    np.testing.assert_allclose(reg["x"][ok, 0], -reg["x"][ok, 2], atol=1e-7)
    np.testing.assert_allclose(reg["y"][ok, 0], reg["y"][ok, 2], atol=1e-7)


@pytest.mark.deep
def test_float32_option():
    """float32 on request: the same grasps as float64 (calibration and lift-off cases), positions to 1e-4."""
    design, radius = gd.Design(base=np.array([6.0, 8.0]), rho=np.array([1.0, 1.3])), np.array([10.0, 7.6])
    a64 = C.analyze_complete(design, radius)
    a32 = C.analyze_complete(design, radius, dtype=jnp.float32)
    assert a32.position.dtype == jnp.float32
    np.testing.assert_array_equal(a32.outcome, a64.outcome)
    assert [gd.COMPLETE_OUTCOMES[int(o)] for o in a32.outcome] == ["four_point", "other_grasp"]
    np.testing.assert_allclose(a32.position, a64.position, atol=1e-4)
    np.testing.assert_allclose(a32.link_forces, a64.link_forces, atol=1e-4)
