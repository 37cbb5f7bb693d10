"""The friction model over a flat batch on the host: its stages as compiled kernels, the closings in task pools.

:func:`analyze_friction_host` is :func:`gripdesign.models.friction.pipeline.analyze_friction_point`
for n points, stage by stage, as :mod:`gripdesign.models.complete.batched` runs the complete model:
the frictional closings in the pools of :mod:`gripdesign.runtime.pools` (a lane whose closing ends
takes the next one, so the cost follows the total number of steps, not n times the slowest), the
complete model's own batched polish of their ends (its seeds, solve pools, evaluation and
assembly), the rest state read and combined in one kernel, and the holding LPs of the held points
only, vmapped over points and directions. Each stage gives what the one-program kernel gives.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from gripdesign.codes import ClosingStatus, Outcome
from gripdesign.design import Design
from gripdesign.models.complete import batched as _complete
from gripdesign.models.complete.closing import RUNNING, closing_init, closing_start, default_start
from gripdesign.models.complete.options import CompleteOptions
from gripdesign.models.friction.closing import FrictionClosingState, friction_stages, friction_step
from gripdesign.models.friction.contacts import FRICTION_CONTACTS, contact_friction
from gripdesign.models.friction.gradients import with_rest_gradients
from gripdesign.models.friction.holding import friction_holding
from gripdesign.models.friction.result import FrictionAnalysis, combine
from gripdesign.models.friction.rest import rest_grasp
from gripdesign.runtime import aot as _aot
from gripdesign.runtime.batching import MAX_BATCH, bucket_size, chunked_map
from gripdesign.runtime.pools import POOL_LANES, QUEUE_MIN_LANES, burst_loop, queue_advance, run_pool, take_rows

_aot.register_pytrees(FrictionClosingState, FrictionAnalysis)

#: Steps per burst between two refills of the closings' pools (as the complete model's BURST).
BURST = _complete.BURST

#: Held points per call of the holding kernel: HOLD_DIRECTIONS + 2 LPs each, every one running all
#: of qpax's LP_ITERATIONS interior-point iterations (its own flag never holds: docs/friction.md).
#: On 531 held points of the study grid (stops 0.40/0.35, mu 0.5), chunks of 32 took 17.3 s
#: where chunks of 256 took 35.4 s: a third of that the padding of the last chunk, the rest the
#: working set of 8704 LPs at once.
HOLD_CHUNK = 32


def _finished(outside):
    return lambda st: (st.closing.status != RUNNING) | outside(st)


@_aot.kernel_factory
def _init_kernel(options: CompleteOptions):
    """jit: (start, ok, FrictionClosingState) of a batch; a NaN start stands for :func:`default_start`."""

    def one(d, r, s):
        s = jnp.where(jnp.any(jnp.isnan(s)), default_start(d, r), s)
        q0, ok = closing_start(d, r, s, options)
        return s, ok, FrictionClosingState(closing_init(q0, options), jnp.zeros(FRICTION_CONTACTS, q0.dtype), jnp.zeros((), q0.dtype))

    return jax.jit(jax.vmap(one))


@_aot.kernel_factory
def _burst_kernel(options: CompleteOptions, burst: int, stage: int):
    """jit: at most ``burst`` more :func:`friction_step` s of a pool of closings in ``stage`` (:func:`friction_stages`)."""
    held, outside = friction_stages(options)[stage]

    def one(st, d, r):
        return burst_loop(lambda s: friction_step(s, d, r, options, held), _finished(outside), st, burst)

    return jax.jit(jax.vmap(one))


@_aot.kernel_factory
def _queue_kernel(options: CompleteOptions, stage: int, lanes: int):
    """jit: :func:`queue_advance` of a block of closings in ``stage``, ``lanes`` at a time."""
    held, outside = friction_stages(options)[stage]
    step = lambda st, d, r: friction_step(st, d, r, options, held)  # noqa: E731
    return jax.jit(functools.partial(queue_advance, step, _finished(outside), lanes))


@_aot.kernel_factory
def _grasp_kernel(options: CompleteOptions):
    """jit: the rest state read (:func:`rest_grasp`), combined with the polished analysis (:func:`combine`),
    with its :class:`~gripdesign.models.friction.gradients.RestGradient` status (:func:`with_rest_gradients`:
    the values unchanged)."""

    def one(polished, q, lam, minus, phi, status, d, r):
        rest = rest_grasp(q, lam, minus, phi, status, d, r, options)
        return with_rest_gradients(combine(polished, rest, jnp.all(contact_friction(d) == 0), contact_friction(d), r), d, r, options)

    return jax.jit(jax.vmap(one))


@_aot.kernel_factory
def _holding_kernel(options: CompleteOptions):
    """jit: :func:`friction_holding` of a batch of held grasps (q (6,), active (7,)), vmapped over
    points and, inside, over the load directions."""
    return jax.jit(jax.vmap(lambda q, act, d, r: friction_holding(q, act, jnp.asarray(True), d, r, options)))


def friction_closings(design: Design, radius, init: FrictionClosingState, options: CompleteOptions) -> FrictionClosingState:
    """Every frictional closing of a batch (numpy, leading axis n) run to its end by :func:`run_pool`,
    stage by stage as the complete model's :func:`~gripdesign.models.complete.batched.closings`: the
    same steps as :func:`~gripdesign.models.friction.closing.friction_closing`, whose rounds end where a
    closing stops at the rest state of phase 1 (AT_NUDGE) for the complete model's rest check
    (applied between bursts, in chunks of CHECK_LANES, to the complete part of the state)."""

    def settle(cur, rows):
        wait = rows[cur.closing.status[rows] == _complete.AT_NUDGE]
        if wait.size:
            cur.closing.status[wait] = _complete.check_rests(take_rows(cur.closing, wait), take_rows(design, wait), radius[wait], options)

    stages = friction_stages(options)
    cur = init
    while (cur.closing.status == RUNNING).any():
        for i, (_, outside) in enumerate(stages):
            if ((cur.closing.status == RUNNING) & ~outside(cur)).any():
                pool, spread = _complete.stage_lanes(POOL_LANES, i, len(stages))
                queue = (_queue_kernel(options, i, pool[0]), BURST) if pool[0] >= QUEUE_MIN_LANES else None
                cur = run_pool(_burst_kernel(options, BURST, i), cur, design, radius, _finished(outside), pool,
                               settle if i == len(stages) - 1 else None, spread, queue=queue)
    return cur


def polish_ends(design: Design, radius, start, ended, options: CompleteOptions):
    """The complete model's analysis of n closing ends ``ended`` = (q, lam, steps, status): its
    batched polish (:func:`gripdesign.models.complete.batched.polish_ends`), with the study's
    candidates as the other seeds."""
    return _complete.polish_ends(design, radius, start, ended, _complete.study_seeds(design, radius, options), options)


def analyze_friction_host(design: Design, radius, start, options: CompleteOptions) -> FrictionAnalysis:
    """:func:`~gripdesign.models.friction.pipeline.analyze_friction_point` of n flat points (numpy
    design fields (n,), radius (n,), start (n, 2) with NaN rows for the default start), as numpy
    arrays of leading axis n."""
    n = int(radius.shape[0])
    chunk = bucket_size(n, cap=MAX_BATCH)
    start, ok, init = chunked_map(_init_kernel(options), n, chunk, design, radius, start, tail=True)
    end = friction_closings(design, radius, init, options)
    c = end.closing
    status = np.where(ok, c.status, ClosingStatus.INVALID_START).astype(np.int32)
    polished = polish_ends(design, radius, start, (c.q, c.lam, c.k, status), options)
    grasp = chunked_map(_grasp_kernel(options), n, chunk, polished, c.q, c.lam, end.minus, end.phi, status, design, radius, tail=True)
    held = np.flatnonzero(grasp.outcome != Outcome.FAILED)
    holding = np.zeros((n, 6), radius.dtype)
    if held.size:
        at = np.concatenate([grasp.theta[held], grasp.position[held]], axis=1)
        holding[held] = chunked_map(_holding_kernel(options), held.size, bucket_size(held.size, cap=HOLD_CHUNK),
                                    at, grasp.active[held], take_rows(design, held), radius[held])
    return grasp._replace(friction_holding=holding)
