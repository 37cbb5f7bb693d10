"""``gripdesign validate``: the model against a MuJoCo simulation of sampled designs."""

from __future__ import annotations

import math
import sys

from .._json import dumps
from .._validate import MAX_CASES, MISSING_MUJOCO, SimSettings, Tolerances, format_report
from ._args import model_choices


def check_args(args) -> None:
    """``ValueError`` naming the first bad parameter, before any work (MuJoCo installed included)."""
    if not isinstance(args.n, int) or not 1 <= args.n <= MAX_CASES:
        raise ValueError(f"invalid --n: must be an integer in [1, {MAX_CASES}] (got {args.n!r})")
    if not isinstance(args.seed, int) or args.seed < 0:
        raise ValueError(f"invalid --seed: must be an integer >= 0 (got {args.seed!r})")
    for name in ("tol_position", "tol_angle", "t_max"):
        v = getattr(args, name)
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ValueError(f"invalid --{name.replace('_', '-')}: must be a finite number > 0 (got {v!r})")
    try:
        __import__("mujoco")  # is the extra installed?
    except ImportError:
        raise ValueError(MISSING_MUJOCO) from None


def run(args) -> int:
    """``gripdesign validate``: print the per-case table and agreement rate (or ``--json``)."""
    from .. import _validate

    check_args(args)
    settings = SimSettings(t_max=float(args.t_max), closing=args.closing)
    tol = Tolerances(position=float(args.tol_position), angle=float(args.tol_angle))
    progress = None
    if not args.json and not args.quiet:
        progress = lambda i, r: print(f"  case {i + 1}/{args.n}: {r['model_outcome']} / {r['simulated_outcome']}", file=sys.stderr, flush=True)  # noqa: E731
    report = _validate.run_validation(args.n, args.seed, settings, tol, progress=progress, model=getattr(args, "model", "study"))
    if args.json:
        print(dumps(report))
    else:
        print(format_report(report))
    return 0


def register(subparsers) -> None:
    """Register ``validate`` on an argparse subparsers object; its ``func`` is :func:`run`."""
    p = subparsers.add_parser(
        "validate",
        help="check the model against a MuJoCo simulation of sampled designs",
        description="Simulate sampled designs in MuJoCo (fingers closing from the open pose) and compare with the model.",
    )
    p.add_argument("--n", type=int, default=50, help="number of sampled cases (>= 1, default 50)")
    p.add_argument("--seed", type=int, default=0, help="seed of numpy.random.default_rng (>= 0, default 0)")
    p.add_argument("--json", action="store_true", help="print one JSON object: n, agreement, cases, ...")
    p.add_argument("--tol-position", type=float, default=Tolerances.position, help="position tolerance, units of r1 (default 0.02)")
    p.add_argument("--tol-angle", type=float, default=Tolerances.angle, help="joint angle tolerance, rad (default 0.01)")
    p.add_argument("--t-max", type=float, default=SimSettings.t_max, help="simulated time limit of a closing (default 400)")
    p.add_argument(
        "--closing",
        choices=("conform", "free"),
        default=SimSettings.closing,
        help="conform (default): the disc is held while the fingers close onto it, then let go; free: the disc is free from the start",
    )
    p.add_argument("--model", choices=model_choices(), default="study", help="study (default): the four-contact model; complete: MODEL.md section 9")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.set_defaults(func=run)
