r"""The complete model's constraints for an object shape (docs/objects.md, "The model with shapes").

Configuration $q = (\theta_1, \theta_2, \theta_3, \theta_4, x, y, \phi)$ (rad, r1, rad). For a
shape with K contact features per link (:func:`gripdesign.objects.capsule_features`: a disc 1,
an ellipse 1, a box 6, a polygon N + 2) and P on the palm (:func:`gripdesign.objects.palm_features`),
the constraints $g(q) \ge 0$ are, in this order:

==================  ======================================================  ======================
rows                $g_j(q)$                                                 multiplier
==================  ======================================================  ======================
i K .. (i+1) K - 1  feature k of link i + 1 (its gap, r1)                    contact force (T)
4 K .. 4 K + P - 1  palm feature k                                           palm force (T)
4 K + P, + 1        $\theta_1 - \theta_L$, $\theta_3 - \theta_R$ (where set)  stop torque (T r1)
==================  ======================================================  ======================

A disc's rows are the disc model's seven constraints (:mod:`.constraints`), in its order. The
potential is :func:`~gripdesign.models.complete.constraints.potential_q` of the angles: it does
not depend on the pose. Derivatives come from forward mode over the gaps, whose envelope
identities (docs/objects.md) the object layer tests.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from gripdesign.design import Design, has_stop, safe_stop
from gripdesign.models.complete.constraints import link_segments
from gripdesign.objects import capsule_features, feature_counts, palm_features
from gripdesign.objects.shapes import Box, Disc, Ellipse, outline

#: Coordinates of a shape's configuration: four angles and the pose (x, y, phi).
N_COORDS = 7


class Layout(NamedTuple):
    """The constraint rows of a shape (static): ``link`` features per link, ``palm`` features, the
    vertex rows among a link's (its first ``vertices``; the rest are the link's ends a, b)."""

    link: int
    palm: int
    vertices: int

    @property
    def m(self) -> int:
        return 4 * self.link + self.palm + 2

    def link_rows(self, i: int) -> slice:
        return slice(i * self.link, (i + 1) * self.link)

    @property
    def palm_rows(self) -> slice:
        return slice(4 * self.link, 4 * self.link + self.palm)

    def owner(self) -> np.ndarray:
        """(m,) what each row belongs to: link 0..3, 4 the palm, 5 and 6 the stops."""
        return np.concatenate([np.repeat(np.arange(4), self.link), np.full(self.palm, 4), [5, 6]])

    def end_row(self) -> np.ndarray:
        """(m,) 0 for a vertex (or smooth) row, 1 for a link's start a, 2 for its end b."""
        per = np.concatenate([np.zeros(self.vertices, int), np.arange(1, self.link - self.vertices + 1)])
        return np.concatenate([np.tile(per, 4), np.zeros(self.palm + 2, int)])


def layout(obj) -> Layout:
    """The :class:`Layout` of ``obj`` (static: a shape type and its vertex count)."""
    link, palm = feature_counts(obj)
    return Layout(link, palm, palm)  # one palm row per core vertex (one for a smooth shape)


def shape_constraints(q, design: Design, obj):
    """(g (m,), present (m,)) of the table above at q (7,); a stop that is not set is not present."""
    starts, ends = link_segments(q, design)
    pose = q[4:7]
    links = jax.vmap(lambda a, b: capsule_features(obj, pose, a, b, design.thickness).gap)(starts, ends)  # (4, K)
    palm = palm_features(obj, pose).gap
    stops = jnp.stack([q[0] - safe_stop(design.stop_left), q[2] - safe_stop(design.stop_right)])
    lay = layout(obj)
    present = jnp.concatenate([jnp.ones(4 * lay.link + lay.palm, bool), jnp.stack([has_stop(design.stop_left), has_stop(design.stop_right)])])
    return jnp.concatenate([links.reshape(-1), palm, stops]), present


def shape_contacts(q, design: Design, obj):
    """(points on the object (m - 2, 2), unit normals from the object (m - 2, 2)) of the link and palm
    rows: a force $\\lambda$ of row j acts on the object as $-\\lambda n_j$ at its point."""
    starts, ends = link_segments(q, design)
    pose = q[4:7]
    links = jax.vmap(lambda a, b: capsule_features(obj, pose, a, b, design.thickness))(starts, ends)
    palm = palm_features(obj, pose)
    pts = jnp.concatenate([links.point_object.reshape(-1, 2), palm.point_object])
    nrm = jnp.concatenate([links.normal.reshape(-1, 2), palm.normal])
    return pts, nrm


def shape_derivatives(q, lam, design: Design, obj):
    r"""(g, present, Jacobian (m, 7), $\nabla^2(\lambda \cdot g)$ (7, 7)) at q from one forward pass
    over $q \mapsto (g, \nabla(\lambda \cdot g))$ (a vjp inside a jacfwd), as the disc model's
    :func:`~gripdesign.models.complete.constraints.closing_derivatives` does with finger contact."""

    def g_and_grad(z):
        g, pullback, present = jax.vjp(lambda w: shape_constraints(w, design, obj), z, has_aux=True)
        return (g, pullback(jnp.where(present, lam, 0.0))[0]), (g, present)

    (jac, h_g), (g, present) = jax.jacfwd(g_and_grad, has_aux=True)(q)
    return g, present, jac, h_g


def is_round(obj) -> bool:
    """Whether no gap of ``obj`` depends on its rotation (concrete sizes): a disc, an ellipse with
    a = b, a box whose corner radius is half of equal sides. Such an object turns freely."""
    if isinstance(obj, Disc):
        return True
    if isinstance(obj, Ellipse):
        return bool(np.all(np.asarray(obj.a) == np.asarray(obj.b)))
    if isinstance(obj, Box):
        w, h, r = (np.asarray(v, float) for v in obj)
        return bool(np.all((w == h) & (2 * r == w)))
    return False


def disc_radius(obj):
    """The radius of a round ``obj`` (:func:`is_round`)."""
    if isinstance(obj, Disc):
        return obj.radius
    if isinstance(obj, Ellipse):
        return obj.a
    return obj.corner_radius


def gyration_squared(obj):
    r"""$\rho_g^2$ (r1^2): the polar second moment of the object's area about its frame's origin over
    its area (uniform density), from its outline (:func:`gripdesign.objects.outline`, a polygon of
    16 points per corner). The closing's rotational damping is $d\,\rho_g^2$: a turn of the
    object then moves its boundary about as fast as a translation under the same load."""
    pts = outline(obj)
    x, y = pts[:, 0], pts[:, 1]
    xn, yn = jnp.roll(x, -1), jnp.roll(y, -1)
    cross = x * yn - xn * y
    area = 0.5 * jnp.sum(cross)
    polar = jnp.sum(cross * (x * x + x * xn + xn * xn + y * y + y * yn + yn * yn)) / 12.0
    return polar / area
