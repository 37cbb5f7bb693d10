"""Command line: ``gripdesign analyze ...``."""

from __future__ import annotations

import argparse
import json
import sys


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit status 2
        self.exit(2, f"{self.prog}: error: {message}\n")


def _add_design_args(p: argparse.ArgumentParser, radius=True) -> None:
    if radius:
        p.add_argument("--radius", type=float, required=True, help="object radius O_r (units of r1), > 0")
    p.add_argument("--base", type=float, required=True, help="palm width b_r (units of r1), > 0")
    p.add_argument("--rho", type=float, required=True, help="torque ratio r2/r1, > 0")
    p.add_argument("--stops", type=float, nargs=2, metavar=("LEFT", "RIGHT"), help="proximal joint stops [rad], in [0, pi/2)")
    p.add_argument("--l1", type=float, default=12.0, help="proximal link length (default 12)")
    p.add_argument("--l2", type=float, default=12.0, help="distal link length (default 12)")
    p.add_argument("--thickness", type=float, default=0.5, help="link thickness t (default 0.5)")
    p.add_argument("--ka", type=float, default=0.0, help="proximal spring stiffness (units of T r1 / rad, default 0)")
    p.add_argument("--kb", type=float, default=0.0, help="distal spring stiffness (default 0)")


def design_from_args(args):
    from ._design import Design

    left, right = (args.stops if args.stops else (None, None))
    return Design(
        base=args.base, rho=args.rho, l1=args.l1, l2=args.l2, thickness=args.thickness, k_a=args.ka, k_b=args.kb, stop_left=left, stop_right=right
    )


def _cmd_analyze(args) -> int:
    from ._analyze import analyze
    from ._design import validate
    from ._equilibrium import SolverOptions
    from ._report import format_table, to_dict

    design = design_from_args(args)
    validate(design, args.radius)
    result = analyze(design, args.radius, options=SolverOptions(reject_collisions=args.reject_collisions))
    if args.json:
        print(json.dumps(to_dict(result), allow_nan=False))
    else:
        print(format_table(result))
    return 0


def _cmd_sweep(args) -> int:
    from ._equilibrium import SolverOptions
    from ._sweep import sweep

    out = args.out
    if not str(out).endswith(".parquet"):
        raise ValueError(f"invalid --out: must end in .parquet (got {out!r})")
    if args.chunk_size < 1:
        raise ValueError(f"invalid --chunk-size: must be an integer >= 1 (got {args.chunk_size})")
    fixed = dict(l1=args.l1, l2=args.l2, thickness=args.thickness, k_a=args.ka, k_b=args.kb)
    stops = tuple(args.stops) if args.stops else None
    df = sweep(
        args.radius, args.base, args.rho, stops, out=out, csv=args.csv, chunk_size=args.chunk_size,
        options=SolverOptions(reject_collisions=args.reject_collisions), progress=None if not args.quiet else False, **fixed,
    )
    counts = df["outcome"].value_counts().reindex(df["outcome"].cat.categories, fill_value=0)
    print(f"{len(df)} points -> {out}" + (f" and {str(out)[:-8]}.csv" if args.csv else ""))
    print("  " + ", ".join(f"{k} {v}" for k, v in counts.items()))
    if not df["converged"].all():
        print(f"  not converged: {int((~df['converged']).sum())} points (status column)")
    return 0


def _cmd_reproduce(args) -> int:
    from ._reproduce import reproduce

    reproduce(args.out, progress=None if not args.quiet else False)
    print(f"all figures and tables are in {args.out}")
    return 0


def _cmd_draw(args) -> int:
    from ._design import validate
    from ._plots import draw_figure

    if not str(args.out).lower().endswith(".png"):
        raise ValueError(f"invalid --out: must end in .png (got {args.out!r})")
    design = design_from_args(args)
    validate(design, args.radius)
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
    p.set_defaults(func=_cmd_analyze)

    s = sub.add_parser("sweep", help="analyse a Cartesian grid of designs and radii, write Parquet")
    s.add_argument("--radius", required=True, help="start:stop:step (inclusive) or one value")
    s.add_argument("--base", required=True, help="start:stop:step (inclusive) or one value")
    s.add_argument("--rho", required=True, help="start:stop:step (inclusive) or one value")
    s.add_argument("--stops", type=float, nargs=2, metavar=("LEFT", "RIGHT"), help="proximal joint stops [rad]")
    s.add_argument("--l1", default="12", help="proximal link length(s), value or range")
    s.add_argument("--l2", default="12", help="distal link length(s)")
    s.add_argument("--thickness", default="0.5", help="link thickness(es)")
    s.add_argument("--ka", default="0", help="proximal spring stiffness(es)")
    s.add_argument("--kb", default="0", help="distal spring stiffness(es)")
    s.add_argument("--out", required=True, help="output .parquet file")
    s.add_argument("--csv", action="store_true", help="also write a .csv beside it")
    s.add_argument("--chunk-size", type=int, default=4096, help="points per compiled chunk (bounds memory)")
    s.add_argument("--reject-collisions", action="store_true")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.set_defaults(func=_cmd_sweep)

    r = sub.add_parser("reproduce", help="run the study's five figures (MODEL.md section 7)")
    r.add_argument("--out", required=True, help="output directory")
    r.add_argument("--quiet", action="store_true", help="no progress bars")
    r.set_defaults(func=_cmd_reproduce)

    d = sub.add_parser("draw", help="draw one equilibrium to scale (PNG)")
    _add_design_args(d)
    d.add_argument("--out", required=True, help="output .png file")
    d.set_defaults(func=_cmd_draw)
    from ._optimize import add_optimize_command
    from ._validate import add_validate_command

    add_optimize_command(sub)
    add_validate_command(sub)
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
