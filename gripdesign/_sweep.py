"""Design-space sweeps: Cartesian grids or tables of (design, radius), analysed in chunks.

Each chunk is padded to ``chunk_size`` (one compilation for the whole sweep), sharded
across every visible JAX device along the batch axis, and reduced to one table row per
point. pandas is imported here, never in the kernels.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from ._analyze import analyze_flat, bucket_size, specialize
from ._metrics import contiguous_top
from ._design import NO_STOP, RIGHT_FIELDS, Design, is_symmetric, normalize, validate
from ._equilibrium import ACTIVE_SET_NAMES, OUTCOMES, STATUSES, SolverOptions

#: Input columns of a sweep table (the design fields and the object radius).
#: The right-finger columns (issue #8) are NaN (an empty cell) where that finger equals the left.
INPUT_COLUMNS = ("radius", "base", "rho", "stop_left", "stop_right", "l1", "l2", "thickness", "k_a", "k_b", "rho_slope") + RIGHT_FIELDS
_DEFAULTS = dict(stop_left=NO_STOP, stop_right=NO_STOP, l1=12.0, l2=12.0, thickness=0.5, k_a=0.0, k_b=0.0, rho_slope=0.0, **{k: np.nan for k in RIGHT_FIELDS})


def parse_range(spec, name: str) -> np.ndarray:
    """``"start:stop:step"`` (inclusive of stop) or a single value, as a float array.

    Raises ValueError naming ``name`` for a step <= 0, stop < start, or a malformed spec.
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
    start, stop, step = vals
    if step <= 0:
        raise ValueError(f"invalid {name}: step must be > 0 (got {step:g})")
    if stop < start:
        raise ValueError(f"invalid {name}: stop must be >= start (got {start:g}:{stop:g})")
    n = int(math.floor((stop - start) / step + 1e-9)) + 1
    return np.round(start + step * np.arange(n), 12)


def grid(radius, base, rho, stops=None, **fixed) -> dict:
    """Cartesian product of the given values as a column dict (radius varies fastest).

    ``radius``, ``base``, ``rho`` and every keyword of ``fixed`` (l1, l2, thickness,
    k_a, k_b, stop_left, stop_right, rho_slope and the right-finger fields l1_right,
    l2_right, rho_right, rho_slope_right, k_a_right, k_b_right) are scalars, sequences or
    range specs; ``stops=(left, right)`` sets both stops.
    """
    axes = {"radius": radius, "base": base, "rho": rho}
    if stops is not None:
        fixed = dict(fixed, stop_left=stops[0], stop_right=stops[1])
    for k in fixed:
        if k not in INPUT_COLUMNS:
            raise ValueError(f"invalid column {k!r}: allowed columns are {', '.join(INPUT_COLUMNS)}")
    axes.update(fixed)
    vals = {}
    for k, v in axes.items():
        if v is None:
            v = np.nan if k in RIGHT_FIELDS else NO_STOP
        a = parse_range(v, k) if isinstance(v, str) else np.atleast_1d(np.asarray(v, dtype=float))
        if a.ndim != 1 or a.size == 0:
            raise ValueError(f"invalid {k}: empty range")
        vals[k] = a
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


def _columns(radius, base, rho, stops, table, fixed) -> dict:
    if table is not None:
        if radius is not None or base is not None or rho is not None or stops is not None or fixed:
            raise ValueError("invalid arguments: give either a table or grid values, not both")
        cols = _table_columns(table)
    else:
        if radius is None or base is None or rho is None:
            raise ValueError("invalid arguments: radius, base and rho are required for a grid")
        cols = grid(radius, base, rho, stops, **fixed)
        n = len(cols["radius"])
        cols = {k: np.asarray(cols.get(k, np.full(n, _DEFAULTS.get(k, 0.0))), dtype=float) for k in INPUT_COLUMNS}
    d = Design(**{k: cols[k] for k in INPUT_COLUMNS if k != "radius"})
    validate(d, cols["radius"])
    return cols


#: Result columns of a sweep table, in order (after the inputs).
RESULT_COLUMNS = (
    ("outcome", "status", "converged", "active_set", "x", "y")
    + tuple(f"theta{i}" for i in range(1, 5))
    + tuple(f"f{i}" for i in range(1, 5))
    + tuple(f"c{i}" for i in range(1, 5))
    + ("stop_torque_left", "stop_torque_right", "palm_force", "K_xx", "K_xy", "K_yy", "Q_k")
    + ("H_+x", "H_-x", "H_+y", "H_min", "potential", "fingers_collide", "n_stable")
    + ("contact_margin", "fragile")
)


def _row_fields(a) -> dict:
    """The scalar columns of a batch of Analysis results (arrays of the batch length; numpy or jax)."""
    a = jax.tree_util.tree_map(np.asarray, a)
    eq = a.equilibria
    sel = np.maximum(a.selected, 0)
    active = np.take_along_axis(eq.active_set, sel[:, None], axis=1)[:, 0]
    out = {
        "outcome_code": a.outcome,
        "status_code": a.status,
        "active_set_code": np.where(a.selected >= 0, active, -1),
        "x": a.position[:, 0],
        "y": a.position[:, 1],
        "potential": a.potential,
        "palm_force": a.palm_force,
        "stop_torque_left": a.stop_torques[:, 0],
        "stop_torque_right": a.stop_torques[:, 1],
        "K_xx": a.stiffness[:, 0, 0],
        "K_xy": a.stiffness[:, 0, 1],
        "K_yy": a.stiffness[:, 1, 1],
        "Q_k": a.Q_k,
        "H_+x": a.holding_force[:, 0],
        "H_-x": a.holding_force[:, 1],
        "H_+y": a.holding_force[:, 2],
        "H_min": a.holding_force[:, 3],
        "fingers_collide": a.fingers_collide,
        "n_stable": np.sum(eq.unique, axis=1),
        "contact_margin": a.contact_margin,
        "fragile": a.fragile,
    }
    for i in range(4):
        out[f"theta{i + 1}"] = a.theta[:, i]
        out[f"f{i + 1}"] = a.contact_forces[:, i]
        out[f"c{i + 1}"] = a.contact_lengths[:, i]
    return out


def _analyze_chunk(cols, start, stop, chunk_size, options, dtype):
    size = chunk_size
    idx = np.minimum(np.arange(start, start + size), stop - 1)  # pad with the last row
    fields = {k: cols[k][idx] for k in INPUT_COLUMNS}
    d = normalize(Design(**{k: fields[k] for k in INPUT_COLUMNS if k != "radius"}), dtype)
    r = jnp.asarray(fields["radius"], dtype=d.base.dtype)
    # the same compiled function as ``analyze`` for this batch size; rows are cut on the host
    res = _row_fields(analyze_flat(d, r, options, True))
    n = stop - start
    return {k: np.asarray(v)[:n] for k, v in res.items()}


def _frame(cols, start, stop, fields):
    import pandas as pd

    data = {k: cols[k][start:stop] for k in INPUT_COLUMNS}
    for k in ("stop_left", "stop_right"):
        data[k] = np.where(np.isfinite(data[k]), data[k], np.nan)  # no stop -> empty cell
    data["outcome"] = pd.Categorical.from_codes(fields["outcome_code"], OUTCOMES)
    data["status"] = pd.Categorical.from_codes(fields["status_code"], STATUSES)
    data["converged"] = fields["status_code"] == 0
    names = np.asarray(("none",) + ACTIVE_SET_NAMES)
    data["active_set"] = names[fields["active_set_code"] + 1]
    for k in RESULT_COLUMNS:
        if k in fields:
            data[k] = fields[k]
    return pd.DataFrame(data)


def _spec_hash(cols, chunk_size, options, dtype, robust=None) -> str:
    h = hashlib.sha256()
    for k in INPUT_COLUMNS:
        h.update(np.ascontiguousarray(cols[k]).tobytes())
    h.update(json.dumps([chunk_size, list(options), str(np.dtype(dtype))]).encode())
    if robust is not None:  # the Monte-Carlo settings of robust columns (issue #8)
        h.update(json.dumps(robust).encode())
    return h.hexdigest()[:16]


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
    same file. ``progress`` shows a tqdm bar (default: when there is more than one chunk).
    A sweep smaller than ``chunk_size`` is compiled for the next power of two of its size,
    unless ``exact_chunks`` (then every chunk, padded, has exactly ``chunk_size`` points,
    so that sweeps of different sizes share one compilation).

    Columns: the inputs, outcome, status, converged, active_set, x, y, theta1..4,
    f1..f4 (real contact forces), c1..c4, stop_torque_left/right, palm_force, K_xx,
    K_xy, K_yy, Q_k, H_+x, H_-x, H_+y, H_min, potential, fingers_collide, n_stable.

    ``robust=N`` (> 0) adds the Monte-Carlo robustness of every row under the Gaussian
    tolerances ``tol`` (:func:`gripdesign._robust.robustness`, N samples, ``robust_seed``;
    row i always draws the same samples): p_success, se_success, p_immobilized,
    se_immobilized (binomial standard errors) and robust_not_converged.

    ``model="complete"``: rows of the complete contact model (MODEL.md section 9, closing from
    the default start; columns of :func:`gripdesign._complete.sweep_frame`).
    """
    import pandas as pd

    options = SolverOptions() if options is None else options
    if int(chunk_size) < 1:
        raise ValueError(f"invalid chunk_size: must be an integer >= 1 (got {chunk_size})")
    cols = _columns(radius, base, rho, stops, table, fixed)
    if not options.asymmetric and not is_symmetric(Design(**{k: cols[k] for k in INPUT_COLUMNS if k != "radius"})):
        options = options._replace(asymmetric=True)  # off-axis free grasps (see analyze)
    options = specialize(options, cols["stop_left"], cols["stop_right"])
    if model not in ("study", "complete"):
        raise ValueError(f"invalid model: must be 'study' or 'complete' (got {model!r})")
    if model == "complete" and robust:
        raise ValueError("invalid robust: Monte-Carlo columns need model='study'")
    robust_spec = None
    if robust:
        from ._robust import parse_tolerance

        if isinstance(robust, bool) or not isinstance(robust, (int, np.integer)) or robust < 0:
            raise ValueError(f"invalid robust: must be an integer >= 0 samples (got {robust!r})")
        tol = parse_tolerance(tol)
        robust_spec = [int(robust), list(tol), int(robust_seed)]
    dtype = jnp.result_type(float) if dtype is None else dtype
    n = len(cols["radius"])
    n_dev = len(jax.devices())
    # small sweeps use the next power of two, so that similar sizes share one compilation
    chunk_size = int(chunk_size) if exact_chunks else bucket_size(n, cap=int(chunk_size))
    chunk_size = -(-chunk_size // n_dev) * n_dev  # a multiple of the device count
    n_chunks = -(-n // chunk_size)

    parts_dir = None
    if out is not None:
        out = Path(out)
        parts_dir = out.with_name(out.name + ".parts")
        spec = _spec_hash(cols, chunk_size, options, dtype, robust_spec) + ("" if model == "study" else "-complete")
        manifest = parts_dir / "spec.txt"
        if parts_dir.exists() and (not manifest.exists() or manifest.read_text() != spec):
            shutil.rmtree(parts_dir)  # left over from a different sweep
        parts_dir.mkdir(parents=True, exist_ok=True)
        manifest.write_text(spec)

    show = (n_chunks > 1) if progress is None else bool(progress)
    bar = None
    if show:
        from tqdm.auto import tqdm

        bar = tqdm(total=n, unit="pt", desc="sweep", leave=False)
    frames = []
    for c in range(n_chunks):
        start, stop = c * chunk_size, min((c + 1) * chunk_size, n)
        part = parts_dir / f"chunk_{c:06d}.parquet" if parts_dir is not None else None
        if part is not None and part.exists():
            frame = pd.read_parquet(part)
        elif model == "complete":
            from ._complete import CompleteOptions, sweep_frame

            frame = sweep_frame(cols, start, stop, CompleteOptions(reject_collisions=options.reject_collisions, study=options), dtype)
        else:
            frame = _frame(cols, start, stop, _analyze_chunk(cols, start, stop, chunk_size, options, dtype))
            if robust_spec is not None:
                from ._robust import robust_columns

                rows = Design(**{k: cols[k][start:stop] for k in INPUT_COLUMNS if k != "radius"})
                extra = robust_columns(rows, cols["radius"][start:stop], int(robust), tol, int(robust_seed), offset=start, options=options)
                for k, v in extra.items():
                    frame[k] = v
            if part is not None:
                tmp = part.with_suffix(".tmp")
                frame.to_parquet(tmp, index=False)
                os.replace(tmp, part)  # a chunk file exists only once complete
        frames.append(frame)
        if bar is not None:
            bar.update(stop - start)
    if bar is not None:
        bar.close()
    df = pd.concat(frames, ignore_index=True)
    if model == "complete":
        from ._complete import COMPLETE_OUTCOMES

        outcomes = COMPLETE_OUTCOMES
    else:
        outcomes = OUTCOMES
    for k in ("outcome", "status"):
        df[k] = pd.Categorical(df[k], categories=outcomes if k == "outcome" else STATUSES)
    if out is not None:
        df.to_parquet(out, index=False)
        if csv:
            df.to_csv(out.with_suffix(".csv"), index=False)
        shutil.rmtree(parts_dir)
    return df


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
    """Per design: smallest and largest immobilized radius and every immobilized radius."""
    import pandas as pd

    groups, keys = _design_groups(df)
    rows = []
    for key, g in groups:
        imm = g["outcome"].astype(str) == "immobilized"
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
