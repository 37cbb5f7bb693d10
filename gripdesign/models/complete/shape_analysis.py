r"""The complete model's grasp of an object shape (docs/objects.md, "The model with shapes").

:func:`analyze_shape_point` is the pure kernel of one configuration: the closing from the open
pose with the object at a start pose (:mod:`.shape_closing`), its rest state polished into a KKT
point (:mod:`.shape_kkt`) and evaluated (:mod:`.shape_evaluate`). :func:`analyze_shape` batches it
over concrete inputs; :func:`gripdesign.analyze_complete` sends a shape here. A round object
(a disc, ``Ellipse(R, R)``, ``Box(2R, 2R, R)``) is the disc it is: :func:`analyze_complete` takes
it as that disc's radius, so its answers are the disc model's, bit for bit.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from gripdesign.codes import END_NAMES, LINK_NAMES, ClosingStatus, ContactEnd, Outcome, Status
from gripdesign.design import Design, normalize, validate
from gripdesign.models.complete.closing import open_angles
from gripdesign.models.complete.constraints import in_contact
from gripdesign.models.complete.options import CompleteOptions, check_options
from gripdesign.models.complete.shape_closing import shape_closing, shape_start, start_is_clear
from gripdesign.models.complete.shape_constraints import Layout, disc_radius, is_round, shape_constraints
from gripdesign.models.complete.shape_evaluate import ShapeEquilibrium, shape_evaluate
from gripdesign.models.complete.shape_kkt import shape_active_set_solve
from gripdesign.objects import object_extent
from gripdesign.objects.shapes import Polygon, as_object, validate_object


class ShapeAnalysis(NamedTuple):
    """The complete model's grasp of a shape for one start (or a batch: leading axes = the input shape).

    outcome          index into ``COMPLETE_OUTCOMES``; status (``STATUSES``), converged
    closing_status   index into ``CLOSING_STATUSES``; closing_steps
    start            (3,) the start pose (x0, y0, phi0)
    position         (2,) the object's centre (r1) and ``rotation`` its angle phi (rad) at the grasp (NaN when failed)
    theta            (4,) the joint angles (rad)
    active           (m,) constraint rows in contact (:mod:`.shape_constraints`); multipliers (m,)
    link_forces      (4,) each link's total contact force (T); palm_force (T); stop_torques (2,) (T r1)
    ends, features   (4,) ContactEnd per link; (5,) active rows per link and on the palm
    potential        V (T r1); stability_margin
    stiffness, Q_k   (3, 3) K_g in (x, y, phi) and the determinant of its translational block
    immobilized      every load (f_x, f_y, tau) below a threshold is held
    holding_force    (6,) H for +x, -x, +y (T), +tau, -tau (T r1), the minimum over force directions (T)
    residual         max |KKT residual| of the polished grasp
    """

    outcome: jnp.ndarray
    status: jnp.ndarray
    converged: jnp.ndarray
    closing_status: jnp.ndarray
    closing_steps: jnp.ndarray
    start: jnp.ndarray
    position: jnp.ndarray
    rotation: jnp.ndarray
    theta: jnp.ndarray
    active: jnp.ndarray
    multipliers: jnp.ndarray
    link_forces: jnp.ndarray
    palm_force: jnp.ndarray
    stop_torques: jnp.ndarray
    ends: jnp.ndarray
    features: jnp.ndarray
    potential: jnp.ndarray
    stability_margin: jnp.ndarray
    stiffness: jnp.ndarray
    Q_k: jnp.ndarray
    immobilized: jnp.ndarray
    holding_force: jnp.ndarray
    residual: jnp.ndarray


def _assemble(eq: ShapeEquilibrium, start, steps, cstatus) -> ShapeAnalysis:
    held = eq.stable & (cstatus == ClosingStatus.REST)

    def keep(x):
        return jnp.where(held, x, jnp.nan)

    status = jnp.select([cstatus == ClosingStatus.INVALID_START, (cstatus == ClosingStatus.NOT_AT_REST) | ((cstatus == ClosingStatus.REST) & ~eq.converged)],
                        [Status.INVALID, Status.NOT_CONVERGED], Status.CONVERGED).astype(jnp.int32)
    return ShapeAnalysis(
        outcome=jnp.where(held, eq.outcome, Outcome.FAILED).astype(jnp.int32), status=status, converged=status == Status.CONVERGED,
        closing_status=cstatus, closing_steps=steps, start=start, position=keep(eq.q[4:6]), rotation=keep(eq.q[6]), theta=keep(eq.q[:4]),
        active=held & eq.active, multipliers=keep(eq.multipliers), link_forces=keep(eq.link_forces), palm_force=keep(eq.palm_force),
        stop_torques=keep(eq.stop_torques), ends=jnp.where(held, eq.ends, ContactEnd.INSIDE), features=jnp.where(held, eq.features, 0),
        potential=keep(eq.potential), stability_margin=eq.stability_margin, stiffness=keep(eq.stiffness), Q_k=keep(eq.Q_k),
        immobilized=held & eq.immobilized, holding_force=jnp.where(held, eq.holding_force, 0.0), residual=eq.residual,
    )


def analyze_shape_point(design: Design, obj, start, options: CompleteOptions = CompleteOptions(), turn: bool = True) -> ShapeAnalysis:
    """Pure kernel: the grasp of ``obj`` (a shape of scalar sizes) by one normalized design from
    ``start`` (x0, y0, phi0). ``turn`` False keeps the rotation fixed (a round object, whose
    rotation no force changes). ``jit``, ``vmap`` and ``grad`` through it (implicit derivatives)."""
    sg = jax.lax.stop_gradient
    d0, o0 = jax.tree_util.tree_map(sg, design), jax.tree_util.tree_map(sg, obj)
    start = jnp.asarray(start, jnp.asarray(design.base).dtype)
    ok = start_is_clear(d0, o0, sg(start))
    q0 = jnp.concatenate([open_angles(d0), sg(start)])
    q, lam, steps, cstatus = shape_closing(d0, o0, q0, options, turn)
    cstatus = jnp.where(ok, cstatus, ClosingStatus.INVALID_START).astype(jnp.int32)
    g, present = shape_constraints(q, d0, o0)
    active = in_contact(g, present, object_extent(o0)) & (lam > 0)
    z, act = shape_active_set_solve(q, lam, active, d0, o0, options, turn)
    eq = shape_evaluate(z, act, cstatus == ClosingStatus.REST, design, obj, turn)
    return _assemble(eq, start, steps, cstatus)


@functools.partial(jax.jit, static_argnames=("options", "turn"))
def _shape_batch(design, obj, start, options, turn):
    def one(d, o, s):
        s = jnp.where(jnp.any(jnp.isnan(s)), shape_start(d, o), s)
        return analyze_shape_point(d, o, s, options, turn)

    return jax.vmap(one)(design, obj, start)


def _leaf_shapes(obj):
    """The batch shape each size of ``obj`` implies: a polygon's vertices (N, 2) carry no batch axis."""
    if isinstance(obj, Polygon):
        v = np.asarray(obj.vertices)
        if v.ndim != 2:
            raise ValueError(f"invalid vertices: a batch of polygons is not supported; pass one (N, 2) array (got shape {v.shape})")
        return [np.shape(obj.corner_radius)]
    return [np.shape(v) for v in obj]


def analyze_shape(design: Design, obj, start=None, *, options: CompleteOptions | None = None, dtype=None, turn: bool = True) -> ShapeAnalysis:
    """The complete model's grasp of the shape ``obj`` (concrete inputs; design fields and the
    shape's sizes broadcast; ``start`` (..., 3) the start pose, default :func:`shape_start`).

    Every leaf of the result has the broadcast shape as its leading axes. A start that overlaps
    the palm or the open fingers is a ``ValueError``. ``turn`` False: the rotation stays fixed."""
    options = CompleteOptions() if options is None else options
    check_options(options)
    if options.finger_contact:
        raise ValueError("invalid finger_contact: shapes take the complete model without finger contact (finger_contact=False)")
    obj = as_object(obj)
    validate_object(obj)
    validate(design)
    d = normalize(design, dtype)
    dtype = d.base.dtype
    shape = np.broadcast_shapes(*(np.shape(f) for f in d), *_leaf_shapes(obj))
    given = start is not None
    if given:
        s = np.asarray(start, float)
        if s.shape[-1:] != (3,) or not np.all(np.isfinite(s)):
            raise ValueError(f"invalid start: must be finite (x0, y0, phi0) with a last axis of length 3 (got shape {s.shape})")
        shape = np.broadcast_shapes(shape, s.shape[:-1])
    else:
        s = np.full(shape + (3,), np.nan)
    n = int(np.prod(shape))
    flat_d = Design(*(jnp.asarray(np.broadcast_to(np.asarray(f), shape).reshape(n), dtype) for f in d))
    if isinstance(obj, Polygon):
        flat_o = Polygon(jnp.broadcast_to(jnp.asarray(obj.vertices, dtype), (n,) + np.shape(obj.vertices)),
                         jnp.asarray(np.broadcast_to(np.asarray(obj.corner_radius, float), shape).reshape(n), dtype))
    else:
        flat_o = type(obj)(*(jnp.asarray(np.broadcast_to(np.asarray(v, float), shape).reshape(n), dtype) for v in obj))
    flat_s = jnp.asarray(np.broadcast_to(s, shape + (3,)).reshape(n, 3), dtype)
    out = _shape_batch(flat_d, flat_o, flat_s, options, bool(turn))
    if given:
        bad = np.flatnonzero(np.asarray(out.closing_status) == ClosingStatus.INVALID_START)
        if bad.size:
            x0, y0, p0 = np.asarray(flat_s[bad[0]])
            raise ValueError(f"invalid start: the object at ({x0:g}, {y0:g}, {p0:g}) must clear the palm and the open fingers")
    return jax.tree_util.tree_map(lambda a: a.reshape(shape + a.shape[1:]), out)


def shape_contact_mode(active, ends, features, lay: Layout) -> str:
    """Readable contact set of a shape's grasp, in the disc model's notation
    (:func:`gripdesign.contact_mode`), with ``(edge)`` where two or more rows of a link (or the
    palm) touch: an edge lying flat. E.g. ``"link2(edge) + link4(tip) + palm(edge)"``."""
    active = np.asarray(active, bool)
    names = []
    for i in range(4):
        if features[i] > 0:
            e = int(ends[i])
            tags = ([] if e == ContactEnd.INSIDE else [END_NAMES[i][e - 1]]) + (["edge"] if features[i] >= 2 else [])
            names.append(LINK_NAMES[i] + (f"({', '.join(tags)})" if tags else ""))
    if features[4] > 0:
        names.append("palm(edge)" if features[4] >= 2 else "palm")
    names += [name for name, on in zip(("stop_left", "stop_right"), active[-2:]) if on]
    return " + ".join(names)


def round_radius_of(obj):
    """The disc radius of a round shape (a Disc, Ellipse(R, R), Box(2R, 2R, R)), else None."""
    return disc_radius(obj) if is_round(obj) else None
