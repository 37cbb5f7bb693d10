"""``gripdesign sweep`` (a grid or table of designs to Parquet) and ``gripdesign reproduce`` (the studies)."""

from __future__ import annotations

from gripdesign.cli._args import add_finger_args, add_processes_arg, check_out, finger_fields, model_choices
from gripdesign.cli.export import add_dynamics_args, check_dynamic_flags, run_dynamic_sweep


def register(sub) -> None:
    s = sub.add_parser("sweep", help="analyse a Cartesian grid of designs and radii, write Parquet")
    s.add_argument("--radius", required=True, help="start:stop:step (inclusive) or one value; with --design also with units, e.g. 20mm:60mm:1mm")
    s.add_argument("--design", metavar="FILE", help="design file (TOML) with units (docs/units.md); replaces the design flags, adds physical columns (radius_mm, f1_N, ...)")
    s.add_argument("--base", help="start:stop:step (inclusive) or one value (required unless --design)")
    s.add_argument("--rho", help="start:stop:step (inclusive) or one value (required unless --design)")
    s.add_argument("--stops", type=float, nargs=2, metavar=("LEFT", "RIGHT"), help="proximal joint stops [rad]")
    s.add_argument("--stop-left", help="left proximal stop(s) [rad], value or range in [0, pi/2), e.g. 0.30:0.50:0.10 (default: no stop)")
    s.add_argument("--stop-right", help="right proximal stop(s) [rad], value or range (default: no stop)")
    s.add_argument("--workers", type=int, metavar="N", help="run the chunks on a local Dask cluster of N worker processes (pip install -e \".[distributed]\")")
    s.add_argument("--scheduler", metavar="ADDRESS", help="run the chunks on a running Dask cluster, e.g. tcp://10.0.0.5:8786 (<out>.parts on a filesystem all workers share)")
    s.add_argument("--parts-only", action="store_true", help="keep the table as the Parquet dataset <out>.parts/ (one file per chunk), no single file: memory of one chunk for any sweep size")
    s.add_argument("--l1", default="12", help="proximal link length(s), value or range")
    s.add_argument("--l2", default="12", help="distal link length(s)")
    s.add_argument("--thickness", default="0.5", help="link thickness(es)")
    s.add_argument("--ka", default="0", help="proximal spring stiffness(es)")
    s.add_argument("--kb", default="0", help="distal spring stiffness(es)")
    add_finger_args(s, str)
    s.add_argument("--out", required=True, help="output .parquet file")
    s.add_argument("--csv", action="store_true", help="also write a .csv beside it")
    s.add_argument("--chunk-size", type=int, default=4096, help="points per compiled chunk (bounds memory)")
    s.add_argument("--reject-collisions", action="store_true")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.add_argument("--model", choices=model_choices(), default="study", help="study (default) or complete (docs/model.md section 9)")
    s.add_argument("--robust", type=int, default=0, metavar="N", help="add Monte-Carlo columns p_success, p_immobilized (+ se_*) from N samples per row")
    s.add_argument("--tol", default="radius=0.1", help="with --robust: standard deviations NAME=STD,... of radius, base, l1, l2, rho, rho_slope, stop (default radius=0.1)")
    s.add_argument("--robust-seed", type=int, default=0, help="with --robust: seed of the samples (default 0)")
    s.add_argument("--dynamic", action="store_true", help="dynamic closings in MuJoCo instead of the model (docs/dynamics.md): one row per point")
    add_dynamics_args(s)
    add_processes_arg(s)
    s.set_defaults(func=run_sweep)

    r = sub.add_parser("reproduce", help="run the study's five figures (docs/model.md section 7) and study 6, the stop-pair map")
    r.add_argument("--out", required=True, help="output directory")
    r.add_argument("--quiet", action="store_true", help="no progress bars")
    r.add_argument("--studies", help="studies to run, e.g. 1-5 or 1,3,6 (default: 1-6; 6 is the stop-pair map; 7 the safe closing speed, MuJoCo closings, and 8 what friction changes (the friction model, docs/friction_findings.md), only when asked for; with --model complete: 1-5)")
    r.add_argument("--model", choices=model_choices(), default="study",
                   help="study (default); complete: studies 1-5 in both models, each figure beside the study model's with a difference map")
    add_processes_arg(r)
    r.set_defaults(func=run_reproduce)


def _stop_ranges(args) -> dict:
    """``--stop-left`` / ``--stop-right`` ranges as sweep keywords (refused together with ``--stops``)."""
    given = {k: v for k, v in (("stop_left", args.stop_left), ("stop_right", args.stop_right)) if v is not None}
    if given and args.stops:
        raise ValueError("invalid --stops: give either --stops LEFT RIGHT or --stop-left/--stop-right ranges, not both")
    return given


def _distributed_target(args) -> dict:
    """``workers`` / ``scheduler`` keywords of a distributed sweep, checked (and the scheduler reached) before any work."""
    if args.workers is not None and args.scheduler is not None:
        raise ValueError("invalid --scheduler: give either --workers N or --scheduler ADDRESS, not both")
    if args.workers is None and args.scheduler is None:
        return {}
    from gripdesign.drivers.distributed import check_target, connect

    if args.workers is not None and args.workers < 1:
        raise ValueError(f"invalid --workers: must be an integer >= 1 (got {args.workers})")
    try:
        check_target(args.workers, args.scheduler)
        if args.scheduler is not None:
            connect(scheduler=args.scheduler)[0].close()
    except ValueError as exc:
        raise ValueError(str(exc).replace("invalid workers", "invalid --workers").replace("invalid scheduler", "invalid --scheduler")) from None
    return {"workers": args.workers} if args.workers is not None else {"scheduler": args.scheduler}


def run_sweep(args) -> int:
    from gripdesign.models.study.equilibria import SolverOptions
    from gripdesign.drivers.sweep import sweep

    out = args.out
    if not str(out).endswith(".parquet"):
        raise ValueError(f"invalid --out: must end in .parquet (got {out!r})")
    check_out(out)
    if args.chunk_size < 1:
        raise ValueError(f"invalid --chunk-size: must be an integer >= 1 (got {args.chunk_size})")
    from gripdesign.drivers.robust import parse_tolerance

    parse_tolerance(args.tol)  # checked even without --robust: a malformed --tol is never accepted silently
    fixed = dict(l1=args.l1, l2=args.l2, thickness=args.thickness, k_a=args.ka, k_b=args.kb, **finger_fields(args))
    stops = tuple(args.stops) if args.stops else None
    fixed.update(_stop_ranges(args))
    target = _distributed_target(args)
    if args.parts_only and (args.design is not None or args.csv):
        raise ValueError("invalid --parts-only: the parts are the table; --design's physical columns and --csv need the assembled file")
    from gripdesign.io.units import sweep_args, write_physical

    check_dynamic_flags(args)
    radius, base, rho, stops, fixed, units = sweep_args(args, fixed, stops)
    if args.dynamic:
        args.units = units
        return run_dynamic_sweep(args, radius, base, rho, stops, fixed)
    # a full disk raises StorageError: main prints one line and exits 1, the finished parts kept for a resume
    df = sweep(
        radius, base, rho, stops, out=out, csv=args.csv, chunk_size=args.chunk_size,
        options=SolverOptions(reject_collisions=args.reject_collisions), progress=None if not args.quiet else False,
        robust=args.robust, tol=args.tol, robust_seed=args.robust_seed, model=args.model, assemble=not args.parts_only, **target, **fixed,
    )
    if args.parts_only:
        print(f"{df['points']} points -> {df['folder']}/ ({df['parts']} parts; pandas.read_parquet reads the folder)")
        print("  " + ", ".join(f"{k} {v}" for k, v in sorted(df["outcomes"].items())))
        return 0
    if units is not None:
        df = write_physical(df, units, out, args.csv)
        print(f"units: r1 = {units.r1_mm:g} mm, T = {units.tension_N:g} N ({args.design}); physical columns radius_mm, f1_N, ..., K_xx_N_per_mm, Q_k_N2_per_mm2")
    counts = df["outcome"].value_counts().reindex(df["outcome"].cat.categories, fill_value=0)
    print(f"{len(df)} points -> {out}" + (f" and {str(out)[:-8]}.csv" if args.csv else ""))
    print("  " + ", ".join(f"{k} {v}" for k, v in counts.items()))
    if args.robust:
        print(f"  robust ({args.robust} samples per row, tol {args.tol}): mean p_success {df['p_success'].mean():.3f}, mean p_immobilized {df['p_immobilized'].mean():.3f}")
    if not df["converged"].all():
        print(f"  not converged: {int((~df['converged']).sum())} points (status column)")
    return 0


def run_reproduce(args) -> int:
    from gripdesign.models.protocol import get_model
    from gripdesign.studies.reproduce import DEFAULT_STUDIES, parse_studies, reproduce

    if get_model(args.model).file_tag:  # another model than the study's: both, side by side
        from gripdesign.studies.compare import BOTH_STUDIES, parse_both_studies, reproduce_both

        studies = BOTH_STUDIES if args.studies is None else parse_both_studies(args.studies)
        check_out(args.out, directory=True)
        reproduce_both(args.out, progress=None if not args.quiet else False, studies=studies, model=args.model)
        print(f"all figures and tables of both models are in {args.out} (compare_summary.json: the numbers)")
        return 0
    studies = DEFAULT_STUDIES if args.studies is None else parse_studies(args.studies)
    check_out(args.out, directory=True)
    reproduce(args.out, progress=None if not args.quiet else False, studies=studies)
    print(f"all figures and tables are in {args.out}")
    return 0
