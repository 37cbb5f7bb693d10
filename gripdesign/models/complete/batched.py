"""The complete model over a flat batch on the host: its stages as compiled kernels, run in task pools.

:func:`analyze_host` is :func:`gripdesign.models.complete.pipeline.analyze_complete_point` for n
points, stage by stage: the study's search, the closings (:func:`closings`, in the pools of
:mod:`gripdesign.runtime.pools`), the seeded slots only, their active-set solves (:func:`solves`),
their evaluation and each point's assembly, each stage a kernel of :mod:`gripdesign.runtime.aot`
in chunks of :mod:`gripdesign.runtime.batching`. :func:`prepare_kernels` compiles them ahead.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from gripdesign.codes import CandidateStatus, ClosingStatus
from gripdesign.design import Design
from gripdesign.models.complete.assemble import CompleteAnalysis, assemble
from gripdesign.models.complete.closing import AT_NUDGE, RUNNING, ClosingState, after_rest_check, closing_init, closing_stages, closing_start, closing_step, default_start
from gripdesign.models.complete.evaluate import CompleteEquilibria, evaluate
from gripdesign.models.complete.kkt import SolveState, solve_init, solve_tick
from gripdesign.models.complete.options import CompleteOptions, n_constraints
from gripdesign.models.complete.seeds import slot_seeds, solved_candidates
from gripdesign.models.study.analysis import analyze_for_seeds
from gripdesign.models.study.equilibria import Equilibria, slot_count
from gripdesign.runtime import aot as _aot
from gripdesign.runtime.batching import MAX_BATCH, RowLayout, bucket_size, chunk_sizes, chunked_map, shard_batch, sure_chunk_sizes
from gripdesign.runtime.pools import POOL_LANES, QUEUE_BLOCK, QUEUE_MIN_LANES, burst_loop, pool_size, queue_advance, run_pool, take_rows
from gripdesign.runtime.workers import populate


# the exported kernels' inputs and outputs (gripdesign.runtime.aot serializes their structure)
_aot.register_pytrees(Design, Equilibria, CompleteEquilibria, CompleteAnalysis, ClosingState, SolveState)


#: Steps per burst between two refills of the closings' pools (BURST) and the solves' (SOLVE_BURST),
#: in pools of :data:`gripdesign.runtime.pools.POOL_LANES` lanes (a lane whose task ends mid-burst
#: idles to its end, a refill costs a host round trip: on the full study grid the closings took
#: 7.5-7.7 s in bursts of 16, 7.9-8.0 s in 8 and 8.3-9.1 s in 32).
BURST = 16
SOLVE_BURST = 8


@_aot.kernel_factory
def _closing_init_kernel(options: CompleteOptions):
    """jit: (start, ok, ClosingState) of a batch; a NaN start stands for :func:`default_start`."""

    def one(d, r, s):
        s = jnp.where(jnp.any(jnp.isnan(s)), default_start(d, r), s)
        q0, ok = closing_start(d, r, s, options)
        return s, ok, closing_init(q0, options)

    return jax.jit(jax.vmap(one))


@_aot.kernel_factory
def _closing_burst_kernel(options: CompleteOptions, burst: int, stage: int = 0):
    """jit: :func:`closing_advance` of a pool of lanes in ``stage`` (:func:`closing_stages`)."""
    return jax.jit(jax.vmap(lambda st, d, r: closing_advance(st, d, r, options, burst, stage)))


#: Lanes of the compiled :func:`after_rest_check` (one shape; a check costs a few of a closing's ~80 steps).
CHECK_LANES = 64


@_aot.kernel_factory
def _rest_check_kernel(options: CompleteOptions):
    """jit: :func:`after_rest_check` of CHECK_LANES closings."""
    return jax.jit(jax.vmap(lambda st, d, r: after_rest_check(st, d, r, options)))


@_aot.kernel_factory
def _seed_kernel(options: CompleteOptions):
    """jit: :func:`slot_seeds` of a batch."""
    return jax.jit(jax.vmap(lambda d, r, e, st: slot_seeds(d, r, e, st, options)))


@_aot.kernel_factory
def _solve_burst_kernel(options: CompleteOptions, burst: int):
    """jit: :func:`solve_advance` of a pool of lanes."""
    return jax.jit(jax.vmap(lambda st, d, r: solve_advance(st, d, r, options, burst)))


@_aot.kernel_factory
def _closing_queue_kernel(options: CompleteOptions, stage: int, lanes: int):
    """jit: :func:`queue_advance` of a block of closings in ``stage`` (:func:`closing_stages`), ``lanes`` at a time."""
    direction, outside = closing_stages(options)[stage]
    step = lambda st, d, r: closing_step(st, d, r, options, direction)  # noqa: E731
    return jax.jit(functools.partial(queue_advance, step, lambda st: (st.status != RUNNING) | outside(st), lanes))


@_aot.kernel_factory
def _solve_queue_kernel(options: CompleteOptions, lanes: int):
    """jit: :func:`queue_advance` of a block of solves (:func:`solve_tick`), ``lanes`` at a time."""
    return jax.jit(functools.partial(queue_advance, lambda st, d, r: solve_tick(st, d, r, options), lambda st: st.done, lanes))


@_aot.kernel_factory
def _evaluate_kernel(options: CompleteOptions):
    """jit: :func:`evaluate` of a batch of solved slots (each with its own design and radius)."""
    return jax.jit(jax.vmap(lambda z, act, d, r: evaluate(z, act, jnp.asarray(True), d, r, options)))


@_aot.kernel_factory
def _assemble_kernel(options: CompleteOptions):
    """jit: :func:`assemble` of a batch."""
    return jax.jit(jax.vmap(assemble))


def closing_advance(state: ClosingState, design: Design, radius, options: CompleteOptions, burst: int, stage: int = 0) -> ClosingState:
    """At most ``burst`` more steps of a running closing in its ``stage`` (:func:`closing_stages`; a
    finished one, or one outside the stage, is returned unchanged).

    Steps are :func:`closing_step`, so a closing advanced in bursts, each stage while it has
    lanes (with :func:`after_rest_check` applied where it stops AT_NUDGE), ends exactly where
    :func:`~gripdesign.models.complete.closing.closing` ends.
    """
    direction, outside = closing_stages(options)[stage]
    step = lambda st: closing_step(st, design, radius, options, direction)  # noqa: E731
    return burst_loop(step, lambda st: (st.status != RUNNING) | outside(st), state, burst)


def solve_advance(st: SolveState, design, radius, options, burst: int) -> SolveState:
    """At most ``burst`` more :func:`solve_tick` steps of an unfinished solve."""
    return burst_loop(lambda s: solve_tick(s, design, radius, options), lambda s: s.done, st, burst)


def closings(design: Design, radius, init: ClosingState, options: CompleteOptions, lanes=POOL_LANES, burst: int = BURST, rest_check: bool = True) -> ClosingState:
    """Every closing of a batch (numpy, leading axis n) run to its end by :func:`run_pool`: the
    same end states as :func:`~gripdesign.models.complete.closing.closing`, at the cost of the total number of steps.

    As in :func:`~gripdesign.models.complete.closing.closing`, a burst stops a closing at the rest state of phase 1; between
    bursts :func:`after_rest_check` (in chunks of CHECK_LANES) ends it there at a strict minimum,
    or sends it on to phase 2 in the same pool (on 1024 grid points, 11 of 606 rest states).

    Each stage of the closing (:func:`closing_stages`) runs in a pool of its own: where the fingers step
    apart on the held disc, phase 0's steps first, at a quarter of the cost of the later phases'
    steps, which follow; a closing rerun after a timeout goes back to the first (none of the
    study grid's 8528 closings, with or without stops: REFINE_LEVELS).
    A stage's largest pool, from QUEUE_MIN_LANES lanes on, runs as a queue (:func:`queue_advance`):
    a lane whose closing ends takes the next one at once; a closing at AT_NUDGE then waits for
    its check until the call ends. ``rest_check`` False: a closing stops at the rest state of
    phase 1 (status AT_NUDGE), unchecked."""
    def settle(cur, rows):
        wait = rows[cur.status[rows] == AT_NUDGE]
        if wait.size:
            cur.status[wait] = check_rests(take_rows(cur, wait), take_rows(design, wait), radius[wait], options)

    stages = [(_closing_burst_kernel(options, int(burst), i), outside) for i, (_, outside) in enumerate(closing_stages(options))]
    cur = init
    while (cur.status == RUNNING).any():
        for i, (kernel, outside) in enumerate(stages):
            if ((cur.status == RUNNING) & ~outside(cur)).any():
                pool, spread = stage_lanes(lanes, i, len(stages))
                queue = (_closing_queue_kernel(options, i, pool[0]), int(burst)) if pool[0] >= QUEUE_MIN_LANES else None
                last = i == len(stages) - 1
                cur = run_pool(kernel, cur, design, radius, lambda st, outside=outside: (st.status != RUNNING) | outside(st), pool,
                               settle if rest_check and last else None, spread, queue=queue)
    return cur


def check_rests(state: ClosingState, design: Design, radius, options: CompleteOptions):
    """The statuses after :func:`after_rest_check` of closings stopped AT_NUDGE (numpy, leading axis k), in chunks of CHECK_LANES."""
    return chunked_map(_rest_check_kernel(options), int(radius.shape[0]), CHECK_LANES, state, design, radius)


#: The hold stage's pools (:func:`stage_lanes`) take up to HOLD_SPREAD times their lanes in waiting closings.
HOLD_SPREAD = 8


def stage_lanes(lanes, stage: int, stages: int) -> tuple[tuple[int, ...], int]:
    """(pool sizes, spread) of a closing stage (:func:`run_pool`): ``lanes``, but for the hold stage
    of two (the first) no middle size, one program less to compile, and a pool that holds an eighth
    of the waiting closings (HOLD_SPREAD): up to 64 run in 8 lanes. Its steps are cheap, and on the
    study grid its 64-lane pool ran one burst.

    The free stage keeps its smallest pool in every batch. Without it, batches of more than 64
    closings without stops save a program (on the even half of the study grid it runs one burst,
    for 3.7-4.5 s of export and compile), but on the odd half a slow closing or two then drain in
    22 bursts of the 64-lane pool (5.2 ms each), and that half is the one a shared full grid waits
    for: with the 8 lanes it takes 1.59-1.65 s instead of 1.76-1.78 s (one pinned process), the
    even half unchanged, the same bits."""
    if stages == 1 or stage > 0 or len(lanes) < 3:
        return tuple(lanes), 1
    return (lanes[0], lanes[-1]), HOLD_SPREAD


def solves(design: Design, radius, init: SolveState, options: CompleteOptions, lanes=None, burst: int = SOLVE_BURST) -> SolveState:
    """Every active-set Newton solve of a batch of slots run to its end by :func:`run_pool`: the same
    end points as :func:`~gripdesign.models.complete.kkt.active_set_solve`, at the cost of the Newton steps each one takes.

    ``lanes`` default to one pool size, the one that holds the slots (:func:`solve_lanes`); from
    QUEUE_MIN_LANES lanes on it runs as a queue (:func:`queue_advance`)."""
    lanes = solve_lanes(int(radius.shape[0])) if lanes is None else lanes
    queue = (_solve_queue_kernel(options, lanes[0]), int(burst)) if lanes[0] >= QUEUE_MIN_LANES else None
    return run_pool(_solve_burst_kernel(options, int(burst)), init, design, radius, lambda st: st.done, lanes, queue=queue)


def solve_lanes(slots: int) -> tuple[int, ...]:
    """The solve pool's one size for ``slots`` slots (:func:`pool_size`). Solves end within a few
    bursts of each other, so a tail pool has little to do: on the full study grid, 49 bursts of 512
    lanes and one of 8 with 1 to 8 slots left, whose program cost 3.2 s of export and compile."""
    return (pool_size(slots),)


def _batch_kernels(options: CompleteOptions, *factories):
    """The kernels of ``factories``, each batch sharded over the devices where there are several."""
    kernels = [k(options) for k in factories]
    return [(lambda *a, k=k: k(*shard_batch(*a))) if jax.device_count() > 1 else k for k in kernels]


def _analyze_flat(design: Design, radius, start, study, options: CompleteOptions) -> CompleteAnalysis:
    """The batched analysis (numpy, leading axis n): start poses, the closings in a pool, then
    :func:`polish_ends`."""
    n = int(radius.shape[0])
    (init_k,) = _batch_kernels(options, _closing_init_kernel)
    start, ok, init = chunked_map(init_k, n, bucket_size(n, cap=MAX_BATCH), design, radius, start, tail=True)
    ended = closings(design, radius, init, options)
    ended = (ended.q, ended.lam, ended.k, np.where(ok, ended.status, ClosingStatus.INVALID_START).astype(np.int32))
    return polish_ends(design, radius, start, ended, study, options)


def polish_ends(design: Design, radius, start, ended, study, options: CompleteOptions) -> CompleteAnalysis:
    """Each point's analysis (numpy, leading axis n) from its closing's end ``ended`` = (q, lam,
    steps, status) and the study's candidates ``study`` (:func:`study_seeds`): the seeded slots
    only (most of the 1 + k slots of a point have no seed) solved in a pool, evaluated, assembled."""
    n = int(radius.shape[0])
    chunk = bucket_size(n, cap=MAX_BATCH)
    seed_k, eval_k, assemble_k = _batch_kernels(options, _seed_kernel, _evaluate_kernel, _assemble_kernel)
    q, lam, active, present = chunked_map(seed_k, n, chunk, design, radius, ended, study, tail=True)
    point, slot = np.nonzero(present)
    if point.size == 0:  # nothing to solve: one dummy slot gives the shapes (every slot reads as blank)
        point, slot = np.zeros(1, int), np.zeros(1, int)
    for rows in _chunk_plan(point.size) if _aot.preparing() else ():
        _prepare_evaluation(design, radius, rows, options)  # now sure: compiled during the solves
    d_t, r_t = take_rows(design, point), radius[point]
    st = solves(d_t, r_t, solve_init(q[point, slot], lam[point, slot], active[point, slot]), options)
    solved = chunked_map(eval_k, point.size, bucket_size(point.size, cap=MAX_BATCH), st.z, st.active, d_t, r_t, tail=True)
    eq = jax.tree_util.tree_map(lambda a: np.zeros((n, present.shape[1]) + a.shape[1:], a.dtype), solved)
    for full, part in zip(jax.tree_util.tree_leaves(eq), jax.tree_util.tree_leaves(solved)):
        full[point, slot] = part
    return chunked_map(assemble_k, n, chunk, eq, present, radius, start, ended, tail=True)


def put_part(out, answer, part: int, parts: int) -> None:
    """Write part ``part`` of ``parts`` (the rows ``part``, ``part + parts``, ...) into ``out``, leaf by leaf."""
    for full, leaf in zip(jax.tree_util.tree_leaves(out), jax.tree_util.tree_leaves(answer)):
        full[part::parts] = leaf


def analyze_host_into(out, layout: RowLayout, part: int, parts: int, n: int, *args) -> CompleteAnalysis | None:
    """:func:`analyze_host` (of ``args``) of part ``part`` of a shared batch of n points (its points
    ``part``, ``part + parts``, ...), written into ``out``: the buffers of ``layout``'s arrays of all n
    points. None, or the answer itself where it does not have that form."""
    answer = analyze_host(*args)
    if not layout.fits(answer, len(range(part, n, parts))):
        return answer
    populate(out)
    put_part(layout.arrays(n, out), answer, part, parts)
    return None


@functools.lru_cache(maxsize=None)
def _closing_state_shape(options: CompleteOptions, dtype) -> ClosingState:
    """The shapes of a ClosingState of one lane, from closing_init alone (tracing the init kernel
    for them would cost 0.2-0.5 s)."""
    return jax.eval_shape(jax.vmap(lambda q0: closing_init(q0, options)), jax.ShapeDtypeStruct((1, 6), dtype))


def prepare_kernels(design: Design, radius, start, options: CompleteOptions) -> None:
    """Ask :func:`gripdesign.runtime.aot.prepare` to compile, in the background, the kernels that
    :func:`analyze_host` of these n flat points will call, in the order it calls them: they compile
    while this thread runs the study's search (its own compile, cold) and the closing pool.

    Only shapes sure to come: the closing init (in each of n's chunks, :func:`gripdesign.runtime.batching.chunk_sizes`
    with its tail), the rest check, every closing pool size at or
    below the first, in the hold stage for n closings (:func:`stage_lanes`) and in the free one
    for n/4 (:func:`closings`; its largest pool a queue, :func:`queue_advance`, from
    QUEUE_MIN_LANES lanes on, as the solves'), the solve pool's size for 2n slots (:func:`solve_lanes`; the seeded
    slots outnumber the points, 2.2 to 1 on the study grid), and the evaluation where n fills its
    largest chunk (:func:`analyze_host` asks for the chunks the study's candidates make sure of:
    :func:`_evaluation_chunks`; the rest of them once the slots are counted). The seeds take the
    study's shapes: :func:`analyze_host` asks for them after its search. The assembly compiles
    when called.
    """
    if not _aot.preparing():
        return
    n = int(radius.shape[0])
    for rows in _chunk_plan(n):
        first = np.zeros(rows, int)
        _aot.prepare(_closing_init_kernel(options), take_rows(design, first), radius[first], start[first])
    chunk = np.zeros(bucket_size(n, cap=MAX_BATCH), int)
    batch = take_rows(design, chunk), radius[chunk], start[chunk]
    state = _closing_state_shape(options, np.dtype(radius.dtype))
    stages, held, tasks = len(closing_stages(options)), [], n
    if stages == 2:  # the hold stage first, to its tail; then a quarter of the closings sure to go
        # on past phase 0 (on the study grid 61%, with stops more)
        hold_lanes, spread = stage_lanes(POOL_LANES, 0, stages)
        held = [k for k in hold_lanes if k <= pool_size(n, hold_lanes, spread)]
        tasks = max(1, n // 4)

    def program(k, state, burst_kernel, queue_kernel):
        """(kernel, input shapes) of :func:`run_pool`'s program for a pool of k lanes: from
        QUEUE_MIN_LANES lanes on, ``queue_kernel(k)`` on a block of QUEUE_BLOCK x k tasks."""
        if k < QUEUE_MIN_LANES:
            return burst_kernel, _lanes(k, state, batch[0], batch[1])
        scalars = tuple(jax.ShapeDtypeStruct((), t) for t in (np.int32, np.bool_, np.int32))
        return queue_kernel(k), _lanes(QUEUE_BLOCK * k, state, batch[0], batch[1]) + scalars

    def closing_pool(k, stage):
        return program(k, state, _closing_burst_kernel(options, BURST, stage), lambda k: _closing_queue_kernel(options, stage, k))

    sizes = [k for k in POOL_LANES if k <= pool_size(tasks)]
    jobs = [closing_pool(k, 0) for k in held] + [closing_pool(sizes[0], stages - 1)]
    jobs += [(_rest_check_kernel(options), _lanes(CHECK_LANES, state, batch[0], batch[1]))] + [closing_pool(k, stages - 1) for k in sizes[1:]]
    m = n_constraints(options)
    k = solve_lanes(2 * n)[0]  # the seeded slots (study candidates, closings at rest): 2.2 per point on the study grid
    seeds = solve_init(np.zeros((1, 6), radius.dtype), np.zeros((1, m), radius.dtype), np.zeros((1, m), bool))
    jobs += [program(k, seeds, _solve_burst_kernel(options, SOLVE_BURST), lambda k: _solve_queue_kernel(options, k))]
    for kernel, args in jobs:
        _aot.prepare(kernel, *args)
    if n >= MAX_BATCH:  # the seeded slots are at least the points on the study grid (2.2 to 1)
        _prepare_evaluation(design, radius, MAX_BATCH, options)


def _prepare_evaluation(design: Design, radius, chunk: int, options: CompleteOptions) -> None:
    """:func:`gripdesign.runtime.aot.prepare` the evaluation of solved slots in chunks of ``chunk``."""
    m = n_constraints(options)
    rows = np.zeros(chunk, int)
    _aot.prepare(_evaluate_kernel(options), np.zeros((chunk, 6 + m), radius.dtype), np.zeros((chunk, m), bool), take_rows(design, rows), radius[rows])


def _prepare_seeds(design: Design, radius, study, options: CompleteOptions) -> None:
    """:func:`gripdesign.runtime.aot.prepare` the seeds (:func:`slot_seeds`) of n points in their chunks,
    once the study's search has given its candidates' shapes: they compile during the closings."""
    state = _closing_state_shape(options, np.dtype(radius.dtype))
    for rows in _chunk_plan(int(radius.shape[0])):
        # shapes, not rows: taking the study's rows cost 14 ms a call once the kernels are compiled
        ended = _lanes(rows, state.q, state.lam, state.k) + (jax.ShapeDtypeStruct((rows,), np.int32),)
        _aot.prepare(_seed_kernel(options), *_lanes(rows, design, radius), ended, *_lanes(rows, study))


def _chunk_plan(n: int) -> list[int]:
    """The distinct chunk sizes, largest first, that ``chunked_map(..., tail=True)`` cuts n rows
    into at :func:`_analyze_flat`'s chunk (``bucket_size(n, cap=MAX_BATCH)``): what to prepare."""
    return sorted(set(chunk_sizes(n, bucket_size(n, cap=MAX_BATCH), tail=True)), reverse=True)


def _lanes(k: int, *trees):
    """``trees`` as shapes with a leading axis of k (the inputs of a kernel of k lanes or rows)."""
    return jax.tree_util.tree_map(lambda a: jax.ShapeDtypeStruct((k,) + a.shape[1:], a.dtype), trees)


def _evaluation_chunks(n: int, study) -> set[int]:
    """The chunks :func:`_analyze_flat` surely evaluates the seeded slots of n points in, as far
    as the study's candidates decide them: the seeded slots are the study's solved candidates
    (``study_seeds``) plus the closings that come to rest (0 to n)."""
    lo = int(np.sum(solved_candidates(study)))
    return sure_chunk_sizes(max(lo, 1), lo + n, lambda k: bucket_size(k, cap=MAX_BATCH), tail=True)


def study_seeds(design: Design, radius, options: CompleteOptions):
    """The study's candidates of n flat points (numpy), the other seeds of the complete model's solves,
    padded to the stop search's slot count."""
    study = analyze_for_seeds(design, radius, options=options.study, dtype=radius.dtype)
    # ``analyze`` compiles fewer candidate slots for designs without stops: pad to a fixed
    # count (empty slots), so that every kind of design shares one compilation here
    k = study.position.shape[1]
    k_pad = max(k, slot_count(options.study._replace(stop_search=True, asymmetric=False)))
    study = jax.tree_util.tree_map(lambda a: np.concatenate([a, np.zeros((a.shape[0], k_pad - k) + a.shape[2:], a.dtype)], axis=1), study)
    return study._replace(status=np.where(np.arange(k_pad) < k, study.status, CandidateStatus.EMPTY).astype(study.status.dtype))


def analyze_host(flat_d0, flat_r0, flat_s0, options) -> CompleteAnalysis:
    """:func:`~gripdesign.models.complete.analysis.analyze_complete` of n flat points (numpy design fields (n,), radius (n,), start
    (n, 2), NaN rows for the default start) as numpy arrays of leading axis n."""
    n = flat_r0.shape[0]
    prepare_kernels(flat_d0, flat_r0, flat_s0, options)
    # the study's equilibria seed the search; up to 1024 points its search compiles at -O0
    # (``analyze_for_seeds``): a third of the CPU time, for a run of a few tens of milliseconds
    study = study_seeds(flat_d0, flat_r0, options)
    if _aot.preparing():
        _prepare_seeds(flat_d0, flat_r0, study, options)
        for chunk in sorted(_evaluation_chunks(n, study), reverse=True):
            _prepare_evaluation(flat_d0, flat_r0, chunk, options)  # (a chunk prepare_kernels asked for is not queued twice)
    flat = _analyze_flat(flat_d0, flat_r0, flat_s0, study, options)
    return jax.tree_util.tree_map(lambda a: np.asarray(a)[:n], flat)
