"""Drawings of a shape as it lies (gripdesign/plots.py ``draw_object``, ``draw_shape_grasp``).

On hand-made poses: the drawn outline against the closed-form boundary at p + R(phi) v, and a
whole grasp figure (a hand-made ``gd.ShapeAnalysis``) free of overlapping or cut-off text.
"""

import numpy as np
import pytest

import gripdesign as gd
from figcheck import assert_clean, saved_overlaps
from gripdesign.plots import draw_object, draw_shape_figure, pyplot


def _rot(phi):
    return np.array([[np.cos(phi), -np.sin(phi)], [np.sin(phi), np.cos(phi)]])


def test_box_outline_is_its_turned_corners():
    """A sharp 4 x 2 box at (1, 3, 0.4): every drawn vertex is a corner p + R(phi)(+-2, +-1), each corner drawn."""
    plt = pyplot()
    fig, ax = plt.subplots()
    p, phi = np.array([1.0, 3.0]), 0.4
    patch = draw_object(ax, gd.Box(4.0, 2.0), p, phi)
    corners = np.array([p + _rot(phi) @ np.array([sx * 2.0, sy * 1.0]) for sx, sy in ((1, 1), (-1, 1), (-1, -1), (1, -1))])
    xy = patch.get_xy()
    dist = np.linalg.norm(xy[:, None, :] - corners[None, :, :], axis=-1)
    assert np.all(dist.min(axis=1) < 1e-12) and np.all(dist.min(axis=0) < 1e-12)
    tick = ax.lines[0].get_xydata()  # the object's x axis from its centre
    assert np.allclose(tick[0], p, atol=1e-12)
    assert np.allclose(np.diff(tick, axis=0)[0] / np.linalg.norm(np.diff(tick, axis=0)), [np.cos(phi), np.sin(phi)], atol=1e-12)
    plt.close(fig)


@pytest.mark.parametrize("obj", [gd.Ellipse(3.0, 1.5), gd.Box(5.0, 3.0, 0.8)])
def test_outline_lies_on_the_turned_boundary(obj):
    """Each drawn vertex, taken back to the object frame v = R(-phi)(q - p), is on the closed-form boundary:
    (v_x/a)^2 + (v_y/b)^2 = 1 for the ellipse; for the rounded box, its distance to the core rectangle is r."""
    plt = pyplot()
    fig, ax = plt.subplots()
    p, phi = np.array([-2.0, 5.0]), -0.7
    v = (draw_object(ax, obj, p, phi).get_xy() - p) @ _rot(phi)  # rows: R(phi)^T (q - p)
    if isinstance(obj, gd.Ellipse):
        assert np.allclose((v[:, 0] / obj.a) ** 2 + (v[:, 1] / obj.b) ** 2, 1.0, atol=1e-12)
    else:
        half = np.array([obj.width, obj.height]) / 2 - obj.corner_radius
        outside = np.maximum(np.abs(v) - half, 0.0)
        assert np.allclose(np.linalg.norm(outside, axis=1), obj.corner_radius, atol=1e-12)
    plt.close(fig)


def _hand_made(outcome="five_point"):
    """A ShapeAnalysis of a 6 x 3 box near flat on the palm between closed fingers, every link and the palm touching."""
    fields = {f: np.nan for f in gd.ShapeAnalysis._fields}
    fields.update(
        outcome=gd.COMPLETE_OUTCOMES.index(outcome), position=np.array([0.1, 1.6]), rotation=0.05, theta=np.array([1.7, 0.0, 1.68, 0.02]),
        start=np.array([0.0, 8.0, 0.0]), features=np.array([1, 1, 2, 1, 1]), link_forces=np.array([0.31, 0.22, 0.30, 0.25]), palm_force=0.4,
    )
    return gd.ShapeAnalysis(**fields)


@pytest.mark.parametrize("outcome", ["five_point", "failed"])
def test_shape_figure_text_is_clean(tmp_path, monkeypatch, outcome):
    found = saved_overlaps(monkeypatch)
    out = draw_shape_figure(gd.Design(base=8.0, rho=0.8), gd.Box(6.0, 3.0, 0.3), _hand_made(outcome), tmp_path / "box.png")
    assert out.stat().st_size > 0 and "box.png" in found
    assert_clean(found)
