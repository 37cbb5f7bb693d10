"""Command line: ``gripdesign analyze ...``."""

from __future__ import annotations

import argparse
import math
import sys


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit status 2
        self.exit(2, f"{self.prog}: error: {message}\n")


def _add_design_args(p: argparse.ArgumentParser, radius=True) -> None:
    if radius:
        from ._units import radius_arg

        p.add_argument("--radius", type=radius_arg, help="object radius O_r (units of r1), > 0; with --design also a length with a unit, e.g. 50mm")
        p.add_argument("--radius-mm", type=float, help="with --design: object radius in mm")
    p.add_argument("--design", metavar="FILE", help="design file (TOML) with units: r1, tension, base, rho, l1, l2, thickness, ... (docs/units.md); replaces the design flags")
    p.add_argument("--base", type=float, help="palm width b_r (units of r1), > 0 (required unless --design)")
    p.add_argument("--rho", type=float, help="torque ratio r2/r1, > 0 (required unless --design)")
    p.add_argument("--stops", type=float, nargs=2, metavar=("LEFT", "RIGHT"), help="proximal joint stops [rad], in [0, pi/2)")
    p.add_argument("--l1", type=float, default=12.0, help="proximal link length (default 12)")
    p.add_argument("--l2", type=float, default=12.0, help="distal link length (default 12)")
    p.add_argument("--thickness", type=float, default=0.5, help="link thickness t (default 0.5)")
    p.add_argument("--ka", type=float, default=0.0, help="proximal spring stiffness (units of T r1 / rad, default 0)")
    p.add_argument("--kb", type=float, default=0.0, help="distal spring stiffness (default 0)")
    _add_finger_args(p, float)


#: Issue #8 flags: (flag, Design field, help). The plain flags are the left finger's, and both
#: fingers' unless the matching --*-right flag is given.
_FINGER_FLAGS = (
    ("--rho-slope", "rho_slope", "torque-ratio profile slope [1/rad]: rho(th2) = rho + rho_slope*th2 (default 0 = constant rho); rho(th2) > 0 on [0, pi] required"),
    ("--l1-right", "l1_right", "right finger's proximal link length (default: --l1)"),
    ("--l2-right", "l2_right", "right finger's distal link length (default: --l2)"),
    ("--rho-right", "rho_right", "right finger's torque ratio (default: --rho)"),
    ("--rho-slope-right", "rho_slope_right", "right finger's profile slope (default: --rho-slope)"),
    ("--ka-right", "k_a_right", "right finger's proximal spring stiffness (default: --ka)"),
    ("--kb-right", "k_b_right", "right finger's distal spring stiffness (default: --kb)"),
)


def _add_finger_args(p: argparse.ArgumentParser, kind) -> None:
    for flag, field, text in _FINGER_FLAGS:
        default = (0.0 if kind is float else "0") if field == "rho_slope" else None
        p.add_argument(flag, dest=field, type=kind, default=default, help=text + ("" if kind is float else "; value or range"))


def finger_fields(args) -> dict:
    """The issue #8 design fields given on the command line (right-finger ones only where set).

    A NaN given explicitly is refused: the API reads a NaN right field as "the left finger's
    value", and a command line never means that silently (leave the flag out instead)."""
    fields = {field: getattr(args, field) for _, field, _ in _FINGER_FLAGS if getattr(args, field) is not None}
    for flag, field, _ in _FINGER_FLAGS:
        if isinstance(fields.get(field), float) and math.isnan(fields[field]):
            raise ValueError(f"invalid {flag}: must be a finite number (leave {flag} out for the left finger's value) (got nan)")
    return fields


def design_from_args(args):
    """The Design of analyze/draw arguments; also sets ``args.radius`` (units of r1) and ``args.units``
    (:class:`gripdesign._units.Units` with ``--design``, else None)."""
    from ._design import Design
    from ._units import design_args

    design, args.radius, args.units = design_args(args)
    if design is not None:
        return design
    left, right = (args.stops if args.stops else (None, None))
    return Design(
        base=args.base, rho=args.rho, l1=args.l1, l2=args.l2, thickness=args.thickness, k_a=args.ka, k_b=args.kb, stop_left=left, stop_right=right,
        **finger_fields(args),
    )


def _cmd_analyze(args) -> int:
    from ._analyze import analyze
    from ._design import validate
    from ._equilibrium import SolverOptions
    from ._report import format_table, to_dict
    from ._units import render

    design = design_from_args(args)
    validate(design, args.radius)
    if args.model == "complete":
        from ._complete import CompleteOptions, analyze_complete
        from ._report import complete_to_dict, format_complete_table

        start = None if args.start is None else tuple(args.start)
        result = analyze_complete(design, args.radius, start, options=CompleteOptions(reject_collisions=args.reject_collisions))
        print(render(args, complete_to_dict(result), format_complete_table(result), design, args.radius, args.units))
        return 0
    if args.start is not None:
        raise ValueError("invalid --start: the closing process is part of --model complete only")
    result = analyze(design, args.radius, options=SolverOptions(reject_collisions=args.reject_collisions))
    print(render(args, to_dict(result), format_table(result), design, args.radius, args.units))
    return 0


def check_out(path, directory: bool = False) -> None:
    """``ValueError`` naming ``out`` unless ``path`` can be written: its folder exists or is made here, and takes a file.

    Checked before any work starts, so that a sweep or a drawing never ends in a traceback after
    computing. The folder (``path`` itself with ``directory``) is created if missing, and a probe
    file is written and removed: the only test that holds for root and on read-only mounts alike.
    """
    import tempfile
    from pathlib import Path

    if "\0" in str(path):
        raise ValueError(f"invalid --out: a path cannot contain a NUL character (got {str(path)!r})")
    target = Path(path).expanduser()
    folder = target if directory else target.parent
    if not directory and target.is_dir():
        raise ValueError(f"invalid --out: {str(path)!r} is a folder, not a file")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            pass
    except (OSError, ValueError) as exc:  # ValueError: a name the OS cannot take (an embedded NUL)
        raise ValueError(f"invalid --out: cannot write into folder {str(folder)!r} ({getattr(exc, 'strerror', None) or exc})") from None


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
    from ._distributed import check_target, connect

    if args.workers is not None and args.workers < 1:
        raise ValueError(f"invalid --workers: must be an integer >= 1 (got {args.workers})")
    try:
        check_target(args.workers, args.scheduler)
        if args.scheduler is not None:
            connect(scheduler=args.scheduler)[0].close()
    except ValueError as exc:
        raise ValueError(str(exc).replace("invalid workers", "invalid --workers").replace("invalid scheduler", "invalid --scheduler")) from None
    return {"workers": args.workers} if args.workers is not None else {"scheduler": args.scheduler}


def _cmd_sweep(args) -> int:
    from ._equilibrium import SolverOptions
    from ._sweep import sweep

    out = args.out
    if not str(out).endswith(".parquet"):
        raise ValueError(f"invalid --out: must end in .parquet (got {out!r})")
    check_out(out)
    if args.chunk_size < 1:
        raise ValueError(f"invalid --chunk-size: must be an integer >= 1 (got {args.chunk_size})")
    from ._robust import parse_tolerance

    parse_tolerance(args.tol)  # checked even without --robust: a malformed --tol is never accepted silently
    fixed = dict(l1=args.l1, l2=args.l2, thickness=args.thickness, k_a=args.ka, k_b=args.kb, **finger_fields(args))
    stops = tuple(args.stops) if args.stops else None
    fixed.update(_stop_ranges(args))
    target = _distributed_target(args)
    if args.parts_only and (args.design is not None or args.csv):
        raise ValueError("invalid --parts-only: the parts are the table; --design's physical columns and --csv need the assembled file")
    from ._units import sweep_args, write_physical

    radius, base, rho, stops, fixed, units = sweep_args(args, fixed, stops)
    from ._sweep import StorageError

    try:
        df = sweep(
            radius, base, rho, stops, out=out, csv=args.csv, chunk_size=args.chunk_size,
            options=SolverOptions(reject_collisions=args.reject_collisions), progress=None if not args.quiet else False,
            robust=args.robust, tol=args.tol, robust_seed=args.robust_seed, model=args.model, assemble=not args.parts_only, **target, **fixed,
        )
    except StorageError as exc:  # a full disk: one line, exit 1, the finished parts kept for a resume
        print(f"gripdesign: error: {exc.strerror or exc}", file=sys.stderr)
        return 1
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


def _cmd_reproduce(args) -> int:
    from ._reproduce import DEFAULT_STUDIES, parse_studies, reproduce

    studies = DEFAULT_STUDIES if args.studies is None else parse_studies(args.studies)
    check_out(args.out, directory=True)
    reproduce(args.out, progress=None if not args.quiet else False, studies=studies)
    print(f"all figures and tables are in {args.out}")
    return 0


#: Longest length ``draw`` accepts (units of r1): a figure that spans 1e300 r1 cannot hold a 12 r1 link.
DRAW_MAX_LENGTH = 1e6


def _cmd_draw(args) -> int:
    from ._design import validate
    from ._plots import draw_figure

    if not str(args.out).lower().endswith(".png"):
        raise ValueError(f"invalid --out: must end in .png (got {args.out!r})")
    check_out(args.out)
    design = design_from_args(args)
    validate(design, args.radius)
    for name in ("radius", "base", "l1", "l2", "thickness", "l1_right", "l2_right"):
        v = args.radius if name == "radius" else getattr(design, name)
        if v is not None and float(v) > DRAW_MAX_LENGTH:  # beyond it matplotlib's transforms turn singular
            raise ValueError(f"invalid {name}: a drawing to scale needs every length <= {DRAW_MAX_LENGTH:g} (units of r1) (got {float(v):g})")
    draw_figure(design, args.radius, args.out)
    print(f"drawing -> {args.out}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="gripdesign", description="Grasp analysis and design of underactuated two-fingered hands.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    p = sub.add_parser("analyze", help="grasp outcome of one design and object radius")
    _add_design_args(p)
    p.add_argument("--reject-collisions", action="store_true", help="treat positions where the fingers overlap as invalid")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--model", choices=("study", "complete"), default="study", help="study (default): four-contact model; complete: MODEL.md section 9")
    p.add_argument("--start", type=float, nargs=2, metavar=("X", "Y"), help="--model complete: disc start of the closing process (default: x = 0 above the palm)")
    p.set_defaults(func=_cmd_analyze)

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
    _add_finger_args(s, str)
    s.add_argument("--out", required=True, help="output .parquet file")
    s.add_argument("--csv", action="store_true", help="also write a .csv beside it")
    s.add_argument("--chunk-size", type=int, default=4096, help="points per compiled chunk (bounds memory)")
    s.add_argument("--reject-collisions", action="store_true")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.add_argument("--model", choices=("study", "complete"), default="study", help="study (default) or complete (MODEL.md section 9)")
    s.add_argument("--robust", type=int, default=0, metavar="N", help="add Monte-Carlo columns p_success, p_immobilized (+ se_*) from N samples per row")
    s.add_argument("--tol", default="radius=0.1", help="with --robust: standard deviations NAME=STD,... of radius, base, l1, l2, rho, rho_slope, stop (default radius=0.1)")
    s.add_argument("--robust-seed", type=int, default=0, help="with --robust: seed of the samples (default 0)")
    s.set_defaults(func=_cmd_sweep)

    r = sub.add_parser("reproduce", help="run the study's five figures (MODEL.md section 7) and study 6, the stop-pair map")
    r.add_argument("--out", required=True, help="output directory")
    r.add_argument("--quiet", action="store_true", help="no progress bars")
    r.add_argument("--studies", help="studies to run, e.g. 1-5 or 1,3,6 (default: all six; 6 is the stop-pair map of issue #17)")
    r.set_defaults(func=_cmd_reproduce)

    d = sub.add_parser("draw", help="draw one equilibrium to scale (PNG)")
    _add_design_args(d)
    d.add_argument("--out", required=True, help="output .png file")
    d.set_defaults(func=_cmd_draw)
    from ._optimize import add_optimize_command
    from ._validate import add_validate_command

    add_optimize_command(sub)
    add_validate_command(sub)
    from ._explore import add_explore_command

    add_explore_command(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except ValueError as exc:
        print(f"gripdesign: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
