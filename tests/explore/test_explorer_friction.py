"""The explorer's friction controls and tangential arrows (kernels, not a browser).

The arrows are checked against statics, not against the drawing code: at a frictional rest state
the forces the hand puts on the disc balance (no other load acts on it), so the drawn normal plus
tangential vectors must sum to zero, and their moments about the disc's centre too; the normal
arrows alone do not balance where friction carries load.
"""

import numpy as np
import pytest

import gripdesign as gd

pytest.importorskip("ipywidgets", reason="the explorer needs the explore extra: pip install -e '.[explore]'")

from gripdesign.explore.explorer import CONTACTS, Explorer, contact_vectors, finger_points, state_of  # noqa: E402


def _links(design, state):
    pts = finger_points(state["theta"], float(design.base), float(design.l1), float(design.l2))
    return [(pts[0], pts[1]), (pts[1], pts[2]), (pts[3], pts[4]), (pts[4], pts[5])]


def test_contact_vectors_of_a_synthetic_state():
    # a disc on the palm, touched by link 1 from the left: the tangent is t = (-n_y, n_x) (docs/friction.md)
    design = gd.Design(base=6.0)
    theta = (np.pi / 2, 0.0, np.pi / 2, 0.0)  # both fingers straight up from their joints at x = -3, +3
    state = dict(theta=theta, position=[-1.0, 2.0], forces=[0.5, 0.0, 0.0, 0.0], palm_force=0.25,
                 tangential_forces={"link1": 0.1, "link2": None, "link3": None, "link4": None, "palm": -0.05})
    tails, normal, tangential, palm = contact_vectors(np.array([-1.0, 2.0]), 2.0, _links(design, state), state)
    np.testing.assert_allclose(tails, [[-3.0, 2.0], [-1.0, 0.0]])  # link 1's axis at x = -3, the palm under the disc
    np.testing.assert_allclose(normal, [[0.5, 0.0], [0.0, 0.25]])
    np.testing.assert_allclose(tangential, [[0.0, 0.1], [0.05, 0.0]])  # n = (1, 0): t = (0, 1); palm n = (0, 1): t = (-1, 0)
    assert palm.tolist() == [False, True]
    # a frictionless state (no tangential_forces key) draws no tangential force
    _, _, none, _ = contact_vectors(np.array([-1.0, 2.0]), 2.0, _links(design, state), {k: v for k, v in state.items() if k != "tangential_forces"})
    assert not np.any(none)
    assert CONTACTS == ("link1", "link2", "link3", "link4", "palm")


@pytest.mark.deep
def test_arrows_balance_the_disc_at_a_frictional_rest():
    # b_r 12, rho 1.2, O_r 7, mu 0.5: held with friction (study 8's grid), with some tangential force
    design, radius = gd.Design(base=12.0, rho=1.2, mu=0.5), 7.0
    a = gd.analyze_friction(gd.Design(base=np.full(16, 12.0), rho=np.full(16, 1.2), mu=np.full(16, 0.5)), np.full(16, radius))
    one = gd.analyze_friction(design, radius)
    state = state_of(one, "friction")
    assert state["outcome"] != "failed" and np.asarray(a.outcome)[0] == one.outcome
    p = np.asarray(state["position"])
    tails, normal, tangential, _ = contact_vectors(p, radius, _links(design, state), state)
    total = normal + tangential
    scale = np.max(np.abs(normal))
    assert np.max(np.abs(tangential)) > 1e-3 * scale  # friction carries load here
    arm = tails - p
    np.testing.assert_allclose(total.sum(axis=0), 0.0, atol=1e-6 * scale)
    np.testing.assert_allclose(np.sum(arm[:, 0] * total[:, 1] - arm[:, 1] * total[:, 0]), 0.0, atol=1e-5 * scale * radius)


@pytest.mark.deep
def test_panel_has_mu_and_draws_friction():
    ex = Explorer(grid="test", warm=False)
    ex.model.value = "friction"
    ex.sliders["base"].value, ex.sliders["rho"].value, ex.sliders["radius"].value = 12.0, 1.2, 7.0
    ex.sliders["mu"].value = 0.5
    assert ex.design().mu == 0.5 and ex.design().mu_palm is None
    assert "friction model" in ex.outcome.value and "tangential" in ex.readout.value
    ex.palm_same.value = False
    ex.sliders["mu_palm"].value = 0.2
    assert ex.design().mu_palm == pytest.approx(0.2)
