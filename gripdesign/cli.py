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


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="gripdesign", description="Grasp analysis and design of underactuated two-fingered hands.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    p = sub.add_parser("analyze", help="grasp outcome of one design and object radius")
    _add_design_args(p)
    p.add_argument("--reject-collisions", action="store_true", help="treat positions where the fingers overlap as invalid")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_cmd_analyze)
    from ._validate import add_validate_command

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
