r"""The complete contact model (docs/model.md section 9): its public entry points.

Capsule links, lift-off, fingertips and the closing process. The grasp of a design for a disc
start is where the quasi-static closing from the open pose comes to rest, polished into a KKT
point of $\min V$ s.t. $g \ge 0$ and evaluated. The model is a folder, one stage per module:

==================  ================================================================================
``options``         :class:`CompleteOptions`, the static settings
``constraints``     $g(q)$, its derivatives, $V(q)$
``lcp``             the closing step's LCP (exact on the last support, else projected Gauss-Seidel)
``proximal``        one proximal step's direction and length
``closing``         the closing process: state, step, stages, rest check, the whole descent
``kkt``             the active-set Newton polish of the KKT system
``stiffness``       the stability margin, grasp stiffness $K_g$ and holding forces
``evaluate``        a solved slot as a :class:`CompleteEquilibria` (implicit derivatives)
``seeds``           the candidate slots: the closing's end and the study's candidates
``assemble``        one configuration's :class:`CompleteAnalysis`
``pipeline``        the story of one configuration: :func:`analyze_complete_point`
``batched``         the same stages over a flat batch, in the task pools of :mod:`gripdesign.runtime`
``analysis``        :func:`analyze_complete` (host batches, shared by processes), :func:`acquisition_region`
``shape_*``         the same stages for an object shape in (th1..th4, x, y, phi) (docs/objects.md)
==================  ================================================================================

The names other modules import from here stay importable from here.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from gripdesign.codes import ClosingStatus, Outcome, contact_mode
from gripdesign.design import Design, normalize, validate
from gripdesign.models.complete.batched import analyze_host, analyze_host_into, put_part
from gripdesign.models.complete.options import CompleteOptions, check_options
from gripdesign.models.complete.pipeline import grasp_from_start
from gripdesign.models.complete.shape_analysis import analyze_shape, round_radius_of
from gripdesign.objects.shapes import SHAPES, validate_object
from gripdesign.models.study.analysis import broadcast_inputs
from gripdesign.runtime.batching import RowLayout, to_device
from gripdesign.runtime.workers import can_share_buffers, check_processes, default_processes, pinned, run_shared, shared_buffers

# the model's names, importable from its public module
from gripdesign.codes import CONSTRAINT_NAMES, END_NAMES, LINK_NAMES, study_contact_mode  # noqa: F401
from gripdesign.models.complete.assemble import CompleteAnalysis, assemble  # noqa: F401
from gripdesign.models.complete.batched import (  # noqa: F401
    BURST, CHECK_LANES, HOLD_SPREAD, SOLVE_BURST, closing_advance, closings, prepare_kernels, solve_advance, solve_lanes, solves,
)
from gripdesign.models.complete.closing import (  # noqa: F401
    AT_NUDGE, H_MAX, REFINE_LEVELS, REFINED_H_MAX, RUNNING, STRICT_FORCE, STRICT_MARGIN, ClosingState, after_rest_check, closing,
    closing_init, closing_start, default_start, open_angles, rest_is_strict_minimum, start_is_feasible,
)
from gripdesign.models.complete.constraints import (  # noqa: F401
    ConstraintDerivatives, constraint_derivatives, constraints, forward_constraint_derivatives, link_segments, potential_q, weighted_hessian,
)
from gripdesign.models.complete.evaluate import CompleteEquilibria, solve_from  # noqa: F401
from gripdesign.models.complete.kkt import SolveState, active_set_solve, kkt_residual, solve_init, solve_tick  # noqa: F401
from gripdesign.models.complete.pipeline import analysis_from_closing, analyze_complete_point  # noqa: F401
from gripdesign.models.complete.proximal import FREE_FLIGHT_STEP  # noqa: F401
from gripdesign.models.complete.seeds import slot_seeds, solved_candidates, study_seeds  # noqa: F401
from gripdesign.models.complete.stiffness import grasp_stiffness, holding_forces, reduced_hessian_margin  # noqa: F401
from gripdesign.runtime.pools import DRAIN_ROUNDS, POOL_LANES, QUEUE_BLOCK, QUEUE_MAX_TICKS, QUEUE_MIN_LANES, QueueState, queue_advance, run_pool  # noqa: F401


#: Fewest points per process for :func:`analyze_complete` to share a batch with helper processes:
#: a helper's first task loads the kernels (a few seconds), worth it only on a large batch.
SHARED_MIN_POINTS = 1024


def analyze_complete(design: Design, radius, start=None, *, options: CompleteOptions | None = None, dtype=None,
                     processes: int | None = None) -> CompleteAnalysis:
    """Grasp of the complete contact model (docs/model.md section 9): the closing process from ``start``.

    ``start`` (..., 2) is the disc's start position (x0, y0) in units of r1; ``None`` takes
    :func:`default_start` (x = 0 just above the palm, clear of the open fingers, as
    ``gripdesign validate``). ``radius`` may be an object shape (``gd.Box``, ``gd.Ellipse``,
    ``gd.Polygon``): its grasp is then a :class:`~gripdesign.models.complete.shape_analysis.ShapeAnalysis`
    (pose (x, y, phi), ``start`` (..., 3); docs/objects.md), and a round shape is its disc. Design fields, ``radius`` and ``start`` broadcast; every leaf has
    the broadcast shape as its leading axes. A concrete start that overlaps the palm or the
    open fingers is a ``ValueError``. Takes concrete inputs (it batches on the host); for
    ``jit``/``vmap``/``grad`` use the kernel :func:`analyze_complete_point`, whose gradients come
    from implicit differentiation of the KKT system.

    ``processes``: the processes the batch is shared by, this one included (default
    ``GRIPDESIGN_PROCESSES``, else 1; :mod:`gripdesign.runtime.workers`). A batch of fewer than
    ``SHARED_MIN_POINTS`` points per process runs here alone. The answers do not depend on it.
    """
    if isinstance(radius, SHAPES):  # an object shape (docs/objects.md); a round one is its disc
        validate_object(radius)
        if round_radius_of(radius) is None:
            return analyze_shape(design, radius, start, options=options, dtype=dtype)
        radius = round_radius_of(radius)
    options = CompleteOptions() if options is None else options
    check_options(options)
    processes = default_processes() if processes is None else check_processes(processes)
    validate(design, radius)
    if dtype is None and hasattr(radius, "dtype") and jnp.issubdtype(radius.dtype, jnp.floating):
        dtype = radius.dtype
    d, r, shape = broadcast_inputs(design, radius, dtype)
    given = start is not None
    if given:
        s = np.asarray(start, dtype=float)
        if s.shape[-1:] != (2,):
            raise ValueError(f"invalid start: must have a last axis of length 2 (x0, y0) (got shape {s.shape})")
        if not np.all(np.isfinite(s)):
            raise ValueError("invalid start: must be finite numbers (x0, y0)")
        shape = jnp.broadcast_shapes(shape, s.shape[:-1])
    else:
        s = np.full(shape + (2,), np.nan)
    n = int(np.prod(shape))
    flat_d0 = Design(*(np.broadcast_to(np.asarray(f), shape).reshape(n) for f in d))
    flat_r0 = np.broadcast_to(np.asarray(r), shape).reshape(n)
    flat_s0 = np.broadcast_to(s, shape + (2,)).reshape(n, 2).astype(r.dtype)
    if processes > 1 and n >= SHARED_MIN_POINTS * processes:
        flat = _analyze_shared(flat_d0, flat_r0, flat_s0, options, processes)
    else:
        flat = analyze_host(flat_d0, flat_r0, flat_s0, options)
    if given:
        bad = np.flatnonzero(np.asarray(flat.closing_status) == ClosingStatus.INVALID_START)
        if bad.size:
            x0, y0 = flat_s0[bad[0]]
            raise ValueError(
                f"invalid start: the disc at ({x0:g}, {y0:g}) must clear the palm (y0 >= O_r) and the open fingers (distance >= O_r + t)"
            )
    return to_device(jax.tree_util.tree_map(lambda a: a.reshape(shape + a.shape[1:]), flat))


#: The form of a shared batch's answer per (options, dtype), from the last one: a later batch's
#: parts write their rows straight into the whole answer (:func:`analyze_host_into`).
_ANSWER_LAYOUTS: dict = {}


def _analyze_shared(flat_d0, flat_r0, flat_s0, options, processes):
    """:func:`analyze_host` of n points shared by ``processes`` processes: part p takes points p,
    p + processes, ... (neighbours in a grid cost alike). Up to one process per CPU every part runs
    in a helper pinned to a CPU of its own, this one waiting (:func:`gripdesign.runtime.workers.pinned`);
    beyond, this process takes part 0.

    Once the answer's form is known (from an earlier batch of the same options and dtype), each
    part writes its rows into files that all the processes map (:func:`analyze_host_into`), and
    those mappings are the answer: receiving and gathering the two halves of the full grid's answer
    (84 MB) here after the helpers had ended, and copying it to the device, took 0.08-0.19 s of a
    1.93-2.20 s call."""
    n = flat_r0.shape[0]
    parts = [(Design(*(f[p::processes] for f in flat_d0)), flat_r0[p::processes], flat_s0[p::processes], options) for p in range(processes)]
    local = None if pinned(processes) else 0
    key = (options, flat_r0.dtype.str)
    layout = _ANSWER_LAYOUTS.get(key)
    if layout is not None and can_share_buffers(len(layout.leaves)):
        buffers = shared_buffers(layout.nbytes(n))
        try:
            results = run_shared(analyze_host_into, [(layout, p, processes, n) + part for p, part in enumerate(parts)], local, buffers)
        finally:
            buffers.close()
        if all(r is None for r in results):
            return layout.arrays(n, buffers.maps)
        _ANSWER_LAYOUTS.pop(key)  # a part did not fit the form (never seen): the batch again, as below
    results = run_shared(analyze_host, parts, local)
    layout = _ANSWER_LAYOUTS[key] = RowLayout.of(results[0])
    out = layout.arrays(n)
    for p, answer in enumerate(results):
        put_part(out, answer, p, processes)
    return out


@functools.partial(jax.jit, static_argnames=("options",))
def _acquisition_flat(design, radius, starts, options):
    def one(s):
        eq, steps, status = grasp_from_start(design, radius, s, options)
        return eq, steps, status

    return jax.vmap(one)(starts)


def acquisition_region(design: Design, radius, xs, ys, *, options: CompleteOptions | None = None):
    """Closing from every start (x0, y0) of the grid ``xs`` x ``ys`` for one design and radius.

    Returns a dict of numpy arrays of shape (len(ys), len(xs)): ``outcome`` (index into
    ``COMPLETE_OUTCOMES``, -1 for an infeasible start), ``held``, ``mode`` (contact-mode
    strings), ``x``, ``y`` (end position), ``closing_status``, and ``xs``, ``ys``.
    """
    options = CompleteOptions() if options is None else options
    check_options(options)
    validate(design, radius)
    d = normalize(design)
    r = jnp.asarray(radius, d.base.dtype)
    xs, ys = np.asarray(xs, float), np.asarray(ys, float)
    gx, gy = np.meshgrid(xs, ys)
    starts = jnp.asarray(np.stack([gx.ravel(), gy.ravel()], axis=1), r.dtype)
    eq, _, status = _acquisition_flat(d, r, starts, options)
    eq = jax.tree_util.tree_map(np.asarray, eq)
    status = np.asarray(status)
    outcome = np.where(status == ClosingStatus.INVALID_START, -1, np.where(eq.stable, eq.outcome, Outcome.FAILED))
    modes = np.array([contact_mode(a, e) if s else "" for a, e, s in zip(eq.active, eq.ends, eq.stable)], dtype=object)
    shape = gy.shape
    return dict(
        xs=xs, ys=ys, outcome=outcome.reshape(shape), held=(eq.stable & (status != ClosingStatus.INVALID_START)).reshape(shape),
        mode=modes.reshape(shape), x=eq.position[:, 0].reshape(shape), y=eq.position[:, 1].reshape(shape),
        closing_status=status.reshape(shape),
    )
