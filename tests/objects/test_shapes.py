"""The shape types (gripdesign/objects/shapes.py): validation with one line naming the field,
a plain number as a disc, pytrees that broadcast and vmap."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gripdesign as gd
from gripdesign.objects import as_object, object_extent, rounded_core, validate_object

SQUARE = [[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]]


@pytest.mark.parametrize(
    "obj, message",
    [
        (gd.Disc(-1.0), "invalid radius: must be a finite number > 0 (got -1.0)"),
        (gd.Disc(float("nan")), "invalid radius: must be a finite number"),
        (gd.Ellipse(2.0, 0.0), "invalid b: must be a finite number > 0 (got 0.0)"),
        (gd.Box(-4.0, 2.0), "invalid width: must be a finite number > 0"),
        (gd.Box(4.0, 2.0, 1.5), "invalid corner_radius: must be in [0, min(width, height)/2] (got 1.5)"),
        (gd.Box(4.0, 2.0, -0.1), "invalid corner_radius: must be in [0, min(width, height)/2]"),
        (gd.Box(np.array([4.0, -1.0]), 2.0), "invalid width: must be a finite number > 0 (got array of shape (2,))"),
        (gd.Polygon([[0.0, 0.0], [2.0, 0.0], [1.0, 0.3], [1.0, 2.0]]), "invalid vertices: must be a convex polygon, counter-clockwise (these are not convex)"),
        (gd.Polygon(SQUARE[::-1]), "invalid vertices: must be a convex polygon, counter-clockwise (these are clockwise: list them counter-clockwise)"),
        (gd.Polygon([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]), "invalid vertices: must enclose a positive area"),
        (gd.Polygon([[0.0, 0.0], [1.0, 0.0]]), "invalid vertices: must be an (N, 2) array of points with N >= 3"),
        (gd.Polygon(SQUARE, -0.5), "invalid corner_radius: must be a finite number >= 0 (got -0.5)"),
        (gd.Polygon([[0.0, 0.0], [2.0, 0.0], [2.0, 0.0], [0.0, 2.0]]), "invalid vertices: must be distinct consecutive points"),
        (gd.Polygon([[1, 0], [0, 1], [-1, 0], [0, -1]] * 2), "invalid vertices: must be a convex polygon, counter-clockwise (it winds more than once)"),
    ],
)
def test_bad_sizes_raise_one_line_naming_the_field(obj, message):
    with pytest.raises(ValueError) as err:
        validate_object(obj)
    assert str(err.value).startswith(message), str(err.value)
    assert "\n" not in str(err.value)


def test_good_shapes_validate_and_a_number_is_a_disc():
    for obj in (gd.Disc(3.0), gd.Ellipse(2.0, 5.0), gd.Box(4.0, 2.0, 1.0), gd.Box(4.0, 4.0, 2.0), gd.Polygon(SQUARE, 0.3)):
        validate_object(obj)
    assert as_object(3.5) == gd.Disc(3.5)
    box = gd.Box(4.0, 2.0)
    assert as_object(box) is box
    r = np.array([4.0, 5.0])
    assert isinstance(as_object(r), gd.Disc) and as_object(r).radius is r
    for bad in ("box", None, (1.0, 2.0)):
        with pytest.raises(ValueError, match="invalid object"):
            as_object(bad)
    with pytest.raises(ValueError, match="invalid object: must be one of"):
        validate_object(3.0)


def test_shapes_are_pytrees_that_broadcast_and_vmap():
    """Sizes broadcast (a batch of widths with one height), vmap over a batch of shapes gives the
    one-by-one answers, and a round box's core is one point."""
    box = gd.Box(jnp.array([2.0, 3.0, 4.0]), 2.0, 0.5)
    core, r = rounded_core(box)
    assert core.shape == (3, 4, 2) and r.shape == (3,)
    np.testing.assert_allclose(np.asarray(core[2]), [[1.5, 0.5], [-1.5, 0.5], [-1.5, -0.5], [1.5, -0.5]])
    np.testing.assert_allclose(np.asarray(rounded_core(gd.Box(4.0, 4.0, 2.0))[0]), np.zeros((4, 2)))
    leaves, tree = jax.tree_util.tree_flatten(gd.Box(4.0, 2.0, 0.5))
    assert len(leaves) == 3 and jax.tree_util.tree_unflatten(tree, leaves) == gd.Box(4.0, 2.0, 0.5)
    polys = gd.Polygon(jnp.stack([jnp.asarray(SQUARE) * s for s in (1.0, 2.0)]), jnp.array([0.0, 0.5]))
    batched = jax.vmap(object_extent)(polys)
    one = [float(object_extent(gd.Polygon(jnp.asarray(SQUARE) * s, r))) for s, r in ((1.0, 0.0), (2.0, 0.5))]
    np.testing.assert_allclose(np.asarray(batched), one)
    np.testing.assert_allclose(one, [np.sqrt(8.0), np.sqrt(32.0) + 0.5])
    np.testing.assert_allclose(float(object_extent(gd.Ellipse(2.0, 5.0))), 5.0)
    np.testing.assert_allclose(float(object_extent(gd.Box(4.0, 2.0, 1.0))), np.hypot(1.0, 0.0) + 1.0)


def test_outline_points_lie_on_the_boundary():
    """Every outline point is at signed distance 0 from the object (a zero-length, zero-thickness
    link there touches it), counter-clockwise; a sharp polygon's outline is its vertices."""
    from gripdesign.objects import capsule_contact, outline

    tri = jnp.array([[0.0, 0.0], [3.0, 0.0], [1.0, 2.0]])
    pose = jnp.array([0.5, 6.0, 0.7])
    sd = jax.jit(jax.vmap(lambda o, q: capsule_contact(o, pose, q, q, 0.0).gap, in_axes=(None, 0)))
    for obj in (gd.Ellipse(3.0, 1.2), gd.Box(4.0, 2.0, 0.5), gd.Polygon(tri, 0.4)):
        pts = gd.object_outline(obj, pose, 8)
        np.testing.assert_allclose(np.asarray(sd(obj, pts)), 0.0, atol=1e-9)
        local = np.asarray(outline(obj, None, 8))
        assert float(np.sum(local[:, 0] * np.roll(local[:, 1], -1) - np.roll(local[:, 0], -1) * local[:, 1])) > 0
    np.testing.assert_allclose(np.unique(np.asarray(outline(gd.Polygon(tri), None, 3)), axis=0), np.unique(np.asarray(tri), axis=0))


@pytest.mark.parametrize("shape", [gd.Box(2.0, 1.0), gd.Ellipse(1.0, 0.5), gd.Disc(1.0)])
def test_the_disc_models_refuse_a_shape_with_one_line_naming_the_complete_model(shape):
    # the study's four-contact model (and the friction model, so far) take a disc radius only
    for analyze in (gd.analyze, gd.FRICTION.analyze):
        with pytest.raises(ValueError, match=r"^invalid radius: .*gd\.analyze_complete") as err:
            analyze(gd.Design(), shape)
        assert "\n" not in str(err.value)
