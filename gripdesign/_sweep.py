"""Design-space sweeps: Cartesian grids or tables of (design, radius), analysed in chunks.

Each chunk is padded to ``chunk_size`` (one compilation for the whole sweep), sharded
across every visible JAX device along the batch axis, and reduced to one table row per
point. pandas is imported here, never in the kernels.

Distributed (issue #17, ``pip install -e ".[distributed]"``): ``sweep(workers=N)`` starts a local
``dask.distributed`` cluster of N worker processes, ``scheduler="tcp://host:port"`` uses a running
one and ``client=`` a ``distributed.Client`` (:mod:`gripdesign._distributed`). Chunks are the tasks
(:func:`run_chunk`); each worker writes its parts into ``<out>.parts/`` (``out`` is required, on a
filesystem every worker sees), a task lost with its worker is run again, and the rows equal the
in-process sweep's.

``sweep(assemble=False)`` (needs ``out``) keeps the table as the Parquet dataset ``<out>.parts/``
(one checked file per chunk, read by ``pd.read_parquet(folder)``) and writes no single file, so
that memory stays at one chunk however large the sweep; it returns a summary dict (points, parts,
folder, outcome counts) instead of the table.

Parts survive faults (issue #18): see :class:`PartStore`.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ._analyze import specialize
from ._batching import bucket_size
from ._metrics import contiguous_top
from ._parts import PartStore, StorageError, outcome_counts
from ._design import NO_STOP, RIGHT_FIELDS, Design, validate
from ._equilibrium import SolverOptions
from ._model import get_model
from .codes import STATUSES

#: Input columns of a sweep table (the design fields and the object radius).
#: The right-finger columns (issue #8) are NaN (an empty cell) where that finger equals the left.
INPUT_COLUMNS = ("radius", "base", "rho", "stop_left", "stop_right", "l1", "l2", "thickness", "k_a", "k_b", "rho_slope") + RIGHT_FIELDS
_DEFAULTS = dict(stop_left=NO_STOP, stop_right=NO_STOP, l1=12.0, l2=12.0, thickness=0.5, k_a=0.0, k_b=0.0, rho_slope=0.0, **{k: np.nan for k in RIGHT_FIELDS})


#: Most values one range may have (80 MB of float64): a grid is the product of its ranges, so a
#: sweep of 10^9 points or more needs none longer.
MAX_RANGE_VALUES = 10_000_000


def parse_range(spec, name: str) -> np.ndarray:
    """``"start:stop:step"`` (inclusive of stop) or a single value, as a float array.

    Raises ValueError naming ``name`` for a step <= 0, stop < start, more than
    :data:`MAX_RANGE_VALUES` values, or a malformed spec.
    """
    if isinstance(spec, (int, float, np.floating, np.integer)):
        return np.asarray([float(spec)])
    parts = str(spec).split(":")
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        raise ValueError(f"invalid {name}: expected a number or start:stop:step (got {spec!r})") from None
    if any(not math.isfinite(v) for v in vals):
        raise ValueError(f"invalid {name}: values must be finite (got {spec!r})")
    if len(vals) == 1:
        return np.asarray(vals)
    if len(vals) != 3:
        raise ValueError(f"invalid {name}: expected start:stop:step (got {spec!r})")
    return inclusive_range(*vals, name)


def inclusive_range(start: float, stop: float, step: float, name: str) -> np.ndarray:
    """``start, start + step, ..., <= stop`` (rounded to 12 decimals); ``ValueError`` naming ``name`` unless
    step > 0, stop >= start and at most :data:`MAX_RANGE_VALUES` values."""
    if step <= 0:
        raise ValueError(f"invalid {name}: step must be > 0 (got {step:g})")
    if stop < start:
        raise ValueError(f"invalid {name}: stop must be >= start (got {start:g}:{stop:g})")
    n = int(math.floor((stop - start) / step + 1e-9)) + 1
    if n > MAX_RANGE_VALUES:
        raise ValueError(f"invalid {name}: {start:g}:{stop:g}:{step:g} has {n:.3g} values, at most {MAX_RANGE_VALUES:,} per range")
    return np.round(start + step * np.arange(n), 12)


def _given_axes(radius, base, rho, stops, fixed) -> dict:
    """The axes a grid is given (``stops=(left, right)`` sets both stops), every name checked."""
    axes = {"radius": radius, "base": base, "rho": rho}
    if stops is not None:
        fixed = dict(fixed, stop_left=stops[0], stop_right=stops[1])
    for k in fixed:
        if k not in INPUT_COLUMNS:
            raise ValueError(f"invalid column {k!r}: allowed columns are {', '.join(INPUT_COLUMNS)}")
    axes.update(fixed)
    return axes


def _axis(k: str, v) -> np.ndarray:
    """1-D values of axis ``k`` from a scalar, a sequence or a range spec; None: no stop / the left finger's value."""
    if v is None:
        v = np.nan if k in RIGHT_FIELDS else NO_STOP
    a = parse_range(v, k) if isinstance(v, str) else np.atleast_1d(np.asarray(v, dtype=float))
    if a.ndim != 1 or a.size == 0:
        raise ValueError(f"invalid {k}: empty range")
    return a


def grid(radius, base, rho, stops=None, **fixed) -> dict:
    """Cartesian product of the given values as a column dict (radius varies fastest).

    ``radius``, ``base``, ``rho`` and every keyword of ``fixed`` (l1, l2, thickness,
    k_a, k_b, stop_left, stop_right, rho_slope and the right-finger fields l1_right,
    l2_right, rho_right, rho_slope_right, k_a_right, k_b_right) are scalars, sequences or
    range specs; ``stops=(left, right)`` sets both stops.
    """
    axes = _given_axes(radius, base, rho, stops, fixed)
    vals = {k: _axis(k, v) for k, v in axes.items()}
    order = [k for k in INPUT_COLUMNS if k in vals][::-1]  # radius last = fastest
    mesh = np.meshgrid(*[vals[k] for k in order], indexing="ij")
    return {k: m.ravel() for k, m in zip(order, mesh)}


def _table_columns(table) -> dict:
    cols = {k: np.asarray(table[k], dtype=float) for k in (table.columns if hasattr(table, "columns") else table)}
    unknown = [k for k in cols if k not in INPUT_COLUMNS]
    if unknown:
        raise ValueError(f"invalid column {unknown[0]!r}: allowed columns are {', '.join(INPUT_COLUMNS)}")
    for need in ("radius", "base", "rho"):
        if need not in cols:
            raise ValueError(f"invalid table: column {need!r} is required")
    n = len(cols["radius"])
    if n == 0:
        raise ValueError("invalid table: no rows")
    out = {}
    for k in INPUT_COLUMNS:
        v = cols.get(k, np.full(n, _DEFAULTS.get(k, np.nan)))
        if k.startswith("stop"):
            v = np.where(np.isnan(v), NO_STOP, v)  # an empty cell means no stop
        out[k] = np.broadcast_to(v, (n,)).astype(float)
    return out


def _validate_columns(cols: dict) -> None:
    validate(Design(**{k: cols[k] for k in INPUT_COLUMNS if k != "radius"}), cols["radius"])


# ----------------------------------------------------------------------------- row sources

#: The only design fields that :func:`gripdesign._design.validate` checks jointly (the
#: torque-ratio profile rho + rho_slope*th2 > 0 of each finger); every other rule is per field.
_COUPLED = ("rho", "rho_slope", "rho_right", "rho_slope_right")


class GridSource(NamedTuple):
    """A Cartesian grid, kept as its axes: row i is computed on demand (``np.unravel_index``).

    ``axes`` maps every column of :data:`INPUT_COLUMNS` to its 1-D values (a fixed field has one);
    rows run in C order over ``reversed(INPUT_COLUMNS)``, so radius varies fastest, then base,
    rho, stop_left, ... as in :func:`grid`. A grid of 10^9 rows costs its axes only, so that
    chunk tasks can be shipped to remote workers and validated without materializing it.
    """

    axes: dict

    @property
    def order(self) -> tuple:
        return tuple(reversed(INPUT_COLUMNS))

    @property
    def shape(self) -> tuple:
        return tuple(len(self.axes[k]) for k in self.order)

    @property
    def n(self) -> int:
        return int(np.prod(self.shape, dtype=np.int64))

    def rows(self, start: int, stop: int) -> dict:
        """Columns of rows ``start:stop`` (float arrays of length stop - start)."""
        idx = np.unravel_index(np.arange(start, stop, dtype=np.int64), self.shape)
        return {k: self.axes[k][i] for k, i in zip(self.order, idx)}

    def column(self, name: str) -> np.ndarray:
        """Every value the column takes (the axis)."""
        return self.axes[name]

    def digest(self, h) -> None:
        for k in INPUT_COLUMNS:
            h.update(k.encode() + np.ascontiguousarray(self.axes[k], dtype=float).tobytes())

    def check(self) -> None:
        """Validate every row without building the grid: each field's axis on its own, and the
        product of the jointly checked axes (:data:`_COUPLED`); exact, as every other rule of
        ``validate`` concerns one field."""
        first = {k: v[:1] for k, v in self.axes.items()}
        blocks = [dict(zip(_COUPLED, (m.ravel() for m in np.meshgrid(*[self.axes[k] for k in _COUPLED], indexing="ij"))))]
        blocks += [{k: self.axes[k]} for k in INPUT_COLUMNS if k not in _COUPLED]
        for b in blocks:
            m = len(next(iter(b.values())))
            cols = {k: np.broadcast_to(b.get(k, first[k]), (m,)) for k in INPUT_COLUMNS}
            try:
                _validate_columns(cols)
            except ValueError:
                for i in range(m):  # name the first bad value, not the block's shape
                    _validate_columns({k: v[i] for k, v in cols.items()})
                raise


class TableSource(NamedTuple):
    """Rows given as full columns (a table sweep): ``cols`` maps :data:`INPUT_COLUMNS` to arrays."""

    cols: dict

    @property
    def n(self) -> int:
        return len(self.cols["radius"])

    def rows(self, start: int, stop: int) -> dict:
        return {k: v[start:stop] for k, v in self.cols.items()}

    def column(self, name: str) -> np.ndarray:
        return self.cols[name]

    def digest(self, h) -> None:
        for k in INPUT_COLUMNS:
            h.update(np.ascontiguousarray(self.cols[k]).tobytes())

    def check(self) -> None:
        _validate_columns(self.cols)

    def part(self, start: int, stop: int) -> "TableSource":
        """The rows ``start:stop`` alone (what a remote chunk task needs)."""
        return TableSource(self.rows(start, stop))


def grid_source(radius, base, rho, stops=None, **fixed) -> GridSource:
    """:class:`GridSource` of the arguments of :func:`grid` (same rows, same order)."""
    axes = _given_axes(radius, base, rho, stops, fixed)
    vals = {k: _axis(k, axes[k] if k in axes else _DEFAULTS[k]).astype(float) for k in INPUT_COLUMNS}
    return GridSource(vals)


def _source(radius, base, rho, stops, table, fixed):
    if table is not None:
        if radius is not None or base is not None or rho is not None or stops is not None or fixed:
            raise ValueError("invalid arguments: give either a table or grid values, not both")
        src = TableSource(_table_columns(table))
    else:
        if radius is None or base is None or rho is None:
            raise ValueError("invalid arguments: radius, base and rho are required for a grid")
        src = grid_source(radius, base, rho, stops, **fixed)
    src.check()
    return src


# ----------------------------------------------------------------------------- one chunk



def _frame(rows, cols: dict, model):
    """The DataFrame of one chunk: its input rows, then the model's result columns (codes as categories)."""
    import pandas as pd

    data = {k: rows[k] for k in INPUT_COLUMNS}
    for k in ("stop_left", "stop_right"):
        data[k] = np.where(np.isfinite(data[k]), data[k], np.nan)  # no stop -> empty cell
    categories = {"outcome": model.outcomes, "status": STATUSES}
    for k, v in cols.items():
        data[k] = pd.Categorical.from_codes(v, categories[k]) if k in categories else v
    return pd.DataFrame(data)


class ChunkJob(NamedTuple):
    """Everything one chunk needs, picklable (the task of a distributed sweep).

    ``source`` holds the rows (a :class:`GridSource`, or the chunk's own rows of a table),
    ``offset`` is the index in ``source`` of the chunk's first row (``start`` in a grid, 0 for a
    table part), ``start``/``stop`` the chunk's rows in the whole sweep, ``robust`` = (samples,
    tolerance, seed) or None, ``parts`` the folder of finished parts (or None), ``spec`` its
    sweep's fingerprint.
    """

    source: object
    index: int
    start: int
    stop: int
    offset: int
    chunk_size: int
    options: SolverOptions
    dtype: str
    robust: tuple | None
    model: object
    parts: str | None
    spec: str

    def rows(self) -> dict:
        return self.source.rows(self.offset, self.offset + self.stop - self.start)


def compute_chunk(job: ChunkJob):
    """The table rows of one chunk (a pandas DataFrame of ``stop - start`` rows)."""
    rows = job.rows()
    dtype = jnp.dtype(job.dtype)
    design = Design(**{k: rows[k] for k in INPUT_COLUMNS if k != "radius"})
    model = job.model.for_solver(job.options)
    frame = _frame(rows, model.table_columns(design, rows["radius"], job.chunk_size, dtype), model)
    if job.robust is not None:
        from ._robust import robust_columns

        samples, tol, seed = job.robust
        extra = robust_columns(design, rows["radius"], samples, tol, seed, offset=job.start, options=job.options, model=job.model)
        for k, v in extra.items():
            frame[k] = v
    return frame


def run_chunk(job: ChunkJob) -> dict:
    """Task of a distributed sweep: reuse the chunk's valid part or compute and store it.

    Returns a small summary (index, rows, the part's file name, whether it was computed) instead
    of the rows: the rows travel through the shared ``parts`` folder, not through the scheduler.
    """
    store = PartStore(Path(job.parts), job.spec)
    expect = job.rows()
    frame = store.load(job.index, expect)
    computed = frame is None
    if computed:
        frame = compute_chunk(job)
    path = store.save(job.index, frame) if computed else store.find(job.index)
    return dict(index=job.index, rows=len(frame), part=Path(path).name, computed=computed, pid=os.getpid(), outcomes=outcome_counts(frame))


# ----------------------------------------------------------------------------- the sweep


def _spec_hash(source, chunk_size, options, dtype, robust=None) -> str:
    h = hashlib.sha256()
    source.digest(h)
    h.update(json.dumps([chunk_size, list(options), str(np.dtype(dtype))]).encode())
    if robust is not None:  # the Monte-Carlo settings of robust columns (issue #8)
        h.update(json.dumps(robust).encode())
    return h.hexdigest()[:16]


class SweepPlan(NamedTuple):
    """A validated sweep: its rows, chunking, solver settings and fingerprint (see :func:`plan_sweep`)."""

    source: object
    n: int
    chunk_size: int
    n_chunks: int
    options: SolverOptions
    dtype: str
    robust: tuple | None
    model: object
    spec: str

    def job(self, index: int, parts=None) -> ChunkJob:
        """The task of chunk ``index`` (rows ``index*chunk_size`` up to the next chunk)."""
        start, stop = index * self.chunk_size, min((index + 1) * self.chunk_size, self.n)
        src, offset = self.source, start
        if isinstance(src, TableSource):
            src, offset = src.part(start, stop), 0
        return ChunkJob(src, index, start, stop, offset, self.chunk_size, self.options, self.dtype, self.robust, self.model, parts and str(parts), self.spec)


def _robust_spec(robust, tol, robust_seed, model):
    if not robust:
        return None
    if not model.monte_carlo:
        raise ValueError(f"invalid robust: the {model.name} model has no Monte-Carlo columns (use model='study')")
    from ._robust import parse_tolerance

    if isinstance(robust, bool) or not isinstance(robust, (int, np.integer)) or robust < 0:
        raise ValueError(f"invalid robust: must be an integer >= 0 samples (got {robust!r})")
    return int(robust), parse_tolerance(tol), int(robust_seed)


def plan_sweep(radius=None, base=None, rho=None, stops=None, *, table=None, chunk_size=4096, options=None, dtype=None,
               exact_chunks=False, robust=0, tol=None, robust_seed=0, model="study", **fixed) -> SweepPlan:
    """Validate a sweep's arguments (those of :func:`sweep`) and fix its chunks; no work is done.

    Chunks hold ``chunk_size`` points, or for a smaller sweep the next compiled batch size
    (:func:`gripdesign._batching.bucket_size`) unless ``exact_chunks``, rounded up to a multiple
    of the JAX device count; the last chunk is padded with its last row.
    """
    model = get_model(model)
    options = model.solver_options if options is None else options
    if isinstance(chunk_size, bool) or int(chunk_size) < 1:
        raise ValueError(f"invalid chunk_size: must be an integer >= 1 (got {chunk_size})")
    source = _source(radius, base, rho, stops, table, fixed)
    if not options.asymmetric and not _symmetric(source):
        options = options._replace(asymmetric=True)  # off-axis free grasps (see analyze)
    options = specialize(options, source.column("stop_left"), source.column("stop_right"))
    robust_spec = _robust_spec(robust, tol, robust_seed, model)
    dtype = jnp.result_type(float) if dtype is None else jnp.dtype(dtype)
    n = source.n
    n_dev = len(jax.devices())
    # small sweeps use the next power of two, so that similar sizes share one compilation
    size = int(chunk_size) if exact_chunks else bucket_size(n, cap=int(chunk_size))
    size = -(-size // n_dev) * n_dev  # a multiple of the device count
    robust_key = None if robust_spec is None else [robust_spec[0], list(robust_spec[1]), robust_spec[2]]
    spec = _spec_hash(source, size, options, dtype, robust_key) + model.spec_tag
    return SweepPlan(source, n, size, -(-n // size), options, str(np.dtype(dtype)), robust_spec, model, spec)


def _symmetric(source) -> bool:
    """Every row's right finger equals its left (each right cell NaN or equal to the left one)."""
    for name in RIGHT_FIELDS:
        r, left = source.column(name), source.column(name[: -len("_right")])
        if isinstance(source, GridSource):  # rows pair every r with every left value
            same = (left.size == 1) & (r == left[0])
        else:
            same = r == left
        if not np.all(np.isnan(r) | same):
            return False
    return True


def sweep(
    radius=None,
    base=None,
    rho=None,
    stops=None,
    *,
    table=None,
    chunk_size: int = 4096,
    out=None,
    csv: bool = False,
    progress=None,
    options: SolverOptions | None = None,
    dtype=None,
    exact_chunks: bool = False,
    robust: int = 0,
    tol=None,
    robust_seed: int = 0,
    model: str = "study",
    workers: int | None = None,
    scheduler: str | None = None,
    client=None,
    assemble: bool = True,
    **fixed,
):
    """Analyse a design-space grid (or a table) and return one row per (design, radius).

    Grid: ``radius``, ``base``, ``rho`` and any of l1, l2, thickness, k_a, k_b,
    stop_left, stop_right, rho_slope, l1_right, l2_right, rho_right, rho_slope_right,
    k_a_right, k_b_right given as keywords (scalar, sequence, or ``"start:stop:step"``
    inclusive), Cartesian product, radius fastest; ``stops=(left, right)`` sets both.
    A right-finger column is NaN where that finger equals the left; a sweep with any
    asymmetric row runs with ``SolverOptions(asymmetric=True)``.
    Table: ``table=`` a DataFrame or dict with columns from :data:`INPUT_COLUMNS`
    (radius, base, rho required; the rest default to the study's values; an empty stop
    cell means no stop).

    The points are analysed in chunks of ``chunk_size`` (memory is bounded by it, one
    compilation serves every chunk), each sharded across all visible JAX devices.
    With ``out`` (``.parquet``) the table is also written there (``csv=True`` adds a
    ``.csv`` beside it); finished chunks are kept in ``<out>.parts/`` until the end, so
    an interrupted sweep called again with the same arguments resumes and writes the
    same file; damaged parts are computed again, a part that cannot be written raises
    :class:`StorageError` (an ``OSError``) and keeps the finished ones (:class:`PartStore`).
    ``progress`` shows a tqdm bar (default: when there is more than one chunk). A sweep smaller
    than ``chunk_size`` is compiled for the next bucket of its size, unless ``exact_chunks`` (then
    every chunk, padded, has exactly ``chunk_size`` points: sweeps of any size share one compilation).

    ``workers=N`` / ``scheduler="tcp://host:port"`` / ``client=``: the chunks run as Dask tasks
    (module docstring; needs ``out``); ``assemble=False``: the parts are the table (idem).

    Columns: the inputs, then the model's ``columns`` (``gd.STUDY.columns``; f1..f4 are the real contact forces); a
    column that is constant over the sweep is written too.

    ``robust=N`` (> 0) adds the Monte-Carlo robustness of every row under the Gaussian
    tolerances ``tol`` (:func:`gripdesign._robust.robustness`, N samples, ``robust_seed``;
    row i always draws the same samples): p_success, se_success, p_immobilized,
    se_immobilized (binomial standard errors) and robust_not_converged.

    ``model``: a :class:`gripdesign.GraspModel` or its name; ``"complete"`` (:data:`gripdesign.COMPLETE`)
    gives rows of the complete contact model (MODEL.md section 9, from the default start; columns of
    :meth:`gripdesign.CompleteModel.table_columns`). ``options=None``: the model's own search settings.
    """
    plan = plan_sweep(radius, base, rho, stops, table=table, chunk_size=chunk_size, options=options, dtype=dtype, exact_chunks=exact_chunks,
                      robust=robust, tol=tol, robust_seed=robust_seed, model=model, **fixed)
    distributed = workers is not None or scheduler is not None or client is not None
    store = _open_store(plan, out, assemble, distributed, (workers, scheduler, client))
    show = (plan.n_chunks > 1) if progress is None else bool(progress)
    if distributed:
        from . import _distributed

        frames = _distributed.run_sweep(plan, store, task=run_chunk, workers=workers, scheduler=scheduler, client=client, progress=show, load=assemble)
    else:
        frames = _run_local(plan, store, show, keep=assemble)
    if not assemble:
        return _parts_summary(plan, store, frames)
    df = assemble_frames(frames, plan.model)
    if out is not None:
        _write_outputs(df, Path(out), csv)
        shutil.rmtree(store.dir)
    return df


def _open_store(plan: SweepPlan, out, assemble: bool, distributed: bool, target: tuple):
    """The parts store of ``out`` (None without ``out``), after the checks that need none of the work."""
    if not assemble and out is None:
        raise ValueError("invalid assemble: assemble=False keeps the parts as the table, so it needs out=")
    if distributed:
        from . import _distributed

        _distributed.check_target(*target)
        if out is None:
            raise ValueError("invalid out: a distributed sweep needs out= (its workers write the parts into <out>.parts/)")
    if out is None:
        return None
    out = Path(out)
    return PartStore.open(out.with_name(out.name + ".parts"), plan.spec)


def _run_local(plan: SweepPlan, store, show: bool, keep: bool = True) -> list:
    """Every chunk's frame, in order: from its valid part, or computed here (and stored).
    With ``keep=False`` only each chunk's outcome counts are kept (memory of one chunk)."""
    bar = None
    if show:
        from tqdm.auto import tqdm

        bar = tqdm(total=plan.n, unit="pt", desc="sweep", leave=False)
    frames = []
    for c in range(plan.n_chunks):
        job = plan.job(c, None if store is None else store.dir)
        frame = None if store is None else store.load(c, job.rows())
        if frame is None:
            frame = compute_chunk(job)
            if store is not None:
                store.save(c, frame)
        frames.append(frame if keep else outcome_counts(frame))
        if bar is not None:
            bar.update(job.stop - job.start)
    if bar is not None:
        bar.close()
    return frames


def _parts_summary(plan: SweepPlan, store, counts: list) -> dict:
    """What ``sweep(assemble=False)`` returns: points, parts, folder and the outcome counts."""
    total = {}
    for c in counts:
        for k, v in c.items():
            total[k] = total.get(k, 0) + v
    return dict(points=plan.n, parts=plan.n_chunks, folder=str(store.dir), outcomes=total)


def assemble_frames(frames: list, model="study"):
    """One table of the chunks' frames, in order, with the outcome/status categories of ``model``."""
    import pandas as pd

    df = pd.concat(frames, ignore_index=True)
    outcomes = get_model(model).outcomes
    for k in ("outcome", "status"):
        df[k] = pd.Categorical(df[k], categories=outcomes if k == "outcome" else STATUSES)
    return df


def _write_outputs(df, out: Path, csv: bool) -> None:
    """Write the table (and its CSV) atomically: a file at ``out`` is always complete."""
    targets = [(out, lambda p: df.to_parquet(p, index=False))]
    if csv:
        targets.append((out.with_suffix(".csv"), lambda p: df.to_csv(p, index=False)))
    for path, write in targets:
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        try:
            write(tmp)
            os.replace(tmp, path)
        except OSError as exc:
            tmp.unlink(missing_ok=True)
            raise StorageError(exc.errno, f"cannot write {path} ({exc.strerror or exc}); the finished parts are kept, run the same sweep again") from None


DESIGN_COLUMNS = tuple(c for c in INPUT_COLUMNS if c != "radius")


def _design_groups(df):
    keys = [c for c in DESIGN_COLUMNS if c in df.columns]
    return df.groupby(keys, dropna=False, sort=True, observed=True), keys


def grasp_range(df, include_fragile: bool = True):
    """Per design: the largest graspable radius (NaN if none), and every graspable radius.

    Columns: ``max_radius`` (largest radius held anywhere), ``n_graspable``, ``graspable_radii``,
    ``contiguous_max_radius`` (top of the run of held radii that starts at the design's smallest
    swept radius: no failed radius of the sweep below it), ``n_fragile`` (held but ``fragile``).
    ``include_fragile=False`` counts fragile grasps as failed (a map without pole-window grasps).
    """
    import pandas as pd

    groups, keys = _design_groups(df)
    rows = []
    for key, g in groups:
        g = g.sort_values("radius")
        held = (g["outcome"].astype(str) != "failed").to_numpy()
        fragile = g["fragile"].to_numpy(bool) if "fragile" in g.columns else np.zeros(len(g), bool)
        ok = held & ~fragile if not include_fragile else held
        all_r = g["radius"].to_numpy()
        radii = all_r[ok]
        rows.append(
            dict(
                zip(keys, key if isinstance(key, tuple) else (key,)),
                max_radius=radii.max() if radii.size else np.nan,
                n_graspable=int(radii.size),
                graspable_radii=radii.tolist(),
                contiguous_max_radius=contiguous_top(all_r, ok),
                n_fragile=int(np.sum(held & fragile)),
            )
        )
    return pd.DataFrame(rows)


def immobilized_range(df):
    """Per design: smallest and largest immobilized radius and every immobilized radius.

    Immobilized: the ``immobilized`` column where the table has one (the complete model: also grasps
    with a lifted link or a fingertip contact), else the ``immobilized`` outcome (the study model).
    """
    import pandas as pd

    groups, keys = _design_groups(df)
    rows = []
    for key, g in groups:
        imm = g["immobilized"].astype(bool) if "immobilized" in g.columns else g["outcome"].astype(str) == "immobilized"
        radii = np.sort(g.loc[imm, "radius"].to_numpy())
        rows.append(
            dict(
                zip(keys, key if isinstance(key, tuple) else (key,)),
                min_radius=radii.min() if radii.size else np.nan,
                max_radius=radii.max() if radii.size else np.nan,
                n_immobilized=int(radii.size),
                immobilized_radii=radii.tolist(),
            )
        )
    return pd.DataFrame(rows)


def qk_curves(df):
    """Q_k against rho, one column per radius (NaN where the grasp fails)."""
    return df.pivot_table(index="rho", columns="radius", values="Q_k", aggfunc="first", dropna=False)
