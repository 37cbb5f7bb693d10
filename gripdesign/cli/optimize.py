"""``gripdesign optimize``: gradient-based design optimization from the command line."""

from __future__ import annotations

import math
import sys
import time

from gripdesign.design import Design, validate
from gripdesign.io.json import dumps, jsonable
from gripdesign.drivers.optimize import (
    MAX_SAMPLES, MAX_SCAN_RADII, MAX_STARTS, MAX_VERIFY_RADII, OBJECTIVES, VARIABLES, VERIFY_STEP, OptimizeResult, RadiusSearch,
    check_dist, check_model, check_positive_int, check_profile_box, is_search_objective, make_optimizer, parse_bounds, parse_objective, parse_vary,
)
from gripdesign.drivers.robust import parse_tolerance
from gripdesign.cli._args import model_choices


def register(subparsers) -> None:
    """Register ``gripdesign optimize`` on an argparse subparsers object."""
    p = subparsers.add_parser("optimize", help="gradient-based design optimization")
    p.add_argument("--objective", required=True, help=f"one of {', '.join(OBJECTIVES)}, or a weighted sum NAME:W,NAME:W; or safe-closing "
                   "(the fastest safe dynamic closing at one --radius, a derivative-free search: docs/dynamics.md); or min-mu (--model friction: "
                   "the smallest friction coefficient holding every --radius, a derivative-free search: docs/friction_findings.md)")
    p.add_argument("--factor-range", type=float, nargs=2, default=None, metavar=("LO", "HI"),
                   help="safe-closing: the knob's range: damping factors on the validation hand's damping (default 0.01 1), or rise times in t0 (default 0.1 100)")
    p.add_argument("--knob", default=None, help="safe-closing: damping (default: the lightest safe damping) or rise-time (the shortest safe tension ramp)")
    p.add_argument("--vary", required=True, help=f"comma-separated variables from {', '.join(VARIABLES)}")
    p.add_argument("--bounds", nargs="*", default=[], metavar="NAME=LO:HI", help="box bounds (defaults: the study's box)")
    p.add_argument("--starts", type=int, default=16, help="number of starts (default 16)")
    p.add_argument("--steps", type=int, default=40, help="step limit (default 40)")
    p.add_argument("--lr", type=float, default=0.03, help="learning rate in box-normalized units (default 0.03)")
    p.add_argument("--optimizer", default="adam", help="optax optimizer: adam (default), sgd, adamw, rmsprop, adabelief")
    p.add_argument("--radius", type=float, nargs="+", default=[8.0], help="object radius/radii for stiffness and holding (default 8)")
    p.add_argument("--log", action="store_true", help="stiffness as log Q_k")
    p.add_argument("--base", type=float, default=6.0, help="fixed base where not varied (default 6)")
    p.add_argument("--rho", type=float, default=1.0, help="fixed rho where not varied (default 1)")
    p.add_argument("--rho-slope", type=float, default=0.0, help="fixed torque-ratio slope where not varied: rho(th2) = rho + rho_slope*th2 (default 0)")
    p.add_argument("--stops", type=float, nargs=2, metavar=("LEFT", "RIGHT"), help="fixed proximal joint stops [rad]")
    p.add_argument("--l1", type=float, default=12.0)
    p.add_argument("--l2", type=float, default=12.0)
    p.add_argument("--thickness", type=float, default=0.5)
    p.add_argument("--ka", type=float, default=0.0)
    p.add_argument("--kb", type=float, default=0.0)
    p.add_argument("--seed", type=int, default=0, help="seed of the random starts")
    p.add_argument("--r-range", type=float, nargs=2, default=[4.0, 17.0], metavar=("MIN", "MAX"), help="radius window of max-radius, max-radius-any and grasp-range, and of the dense check; max-radius is the top of the range held from MIN (default 4 17)")
    p.add_argument("--r-step", type=float, default=0.25, help="radius scan step of max-radius and grasp-range (default 0.25)")
    p.add_argument("--r-dist", type=float, nargs=3, default=[6.0, 10.0, 8], metavar=("LO", "HI", "N"), help="mean-log-qk: radius uniform on [LO, HI], N midpoint nodes (default 6 10 8)")
    p.add_argument("--log-floor", type=float, default=math.log(1e-4), help="mean-log-qk: floor of log Q_k, the score of a failed radius (default log 1e-4)")
    p.add_argument("--tol", default="radius=0.2", help="robust-*: standard deviations NAME=STD,... of radius, base, l1, l2, rho, rho_slope, stop (default radius=0.2)")
    p.add_argument("--samples", type=int, default=16, help="robust-*: Monte-Carlo samples per radius (default 16)")
    p.add_argument("--robust-seed", type=int, default=0, help="robust-*: seed of the Monte-Carlo draws (default 0)")
    p.add_argument("--same-errors", action="store_true", help="robust-*: both fingers get the same errors (default: independent per finger)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--include-fragile", action="store_true", help="count fragile grasps (a contact within FRAGILE_MARGIN of a link end) as grasped")
    p.add_argument("--verify-step", type=float, default=VERIFY_STEP, help="radius step of the dense check of every start's best design over --r-range (default 0.01; 0: off)")
    p.add_argument("--model", choices=model_choices(), default="study", help="study (default) or complete (docs/model.md section 9: the grasp the closing reaches; objectives max-radius, stiffness, holding, immobilized-range)")
    p.set_defaults(func=run)


def search_from_args(args) -> RadiusSearch:
    """The radius window and scan of ``--r-range``/``--r-step`` (and a valid ``--verify-step``); ValueError naming the flag."""
    if not (math.isfinite(args.verify_step) and args.verify_step >= 0):
        raise ValueError(f"invalid verify-step: must be a finite number >= 0 (got {args.verify_step})")
    r_lo, r_hi = args.r_range
    if not (math.isfinite(r_lo) and math.isfinite(r_hi) and 0 < r_lo < r_hi):
        raise ValueError(f"invalid r-range: need 0 < MIN < MAX (got {r_lo} {r_hi})")
    if not (math.isfinite(args.r_step) and 0 < args.r_step <= r_hi - r_lo):
        raise ValueError(f"invalid r-step: must be > 0 and at most MAX - MIN (got {args.r_step})")
    n_scan = int(math.ceil((r_hi - r_lo) / args.r_step - 1e-9)) + 1
    if n_scan > MAX_SCAN_RADII:
        raise ValueError(f"invalid r-step: at most {MAX_SCAN_RADII} scan radii, so >= (MAX - MIN) / {MAX_SCAN_RADII - 1} = {(r_hi - r_lo) / (MAX_SCAN_RADII - 1):.4g} (got {args.r_step})")
    if args.verify_step > 0 and (r_hi - r_lo) / args.verify_step + 1 > MAX_VERIFY_RADII:
        raise ValueError(
            f"invalid verify-step: at most {MAX_VERIFY_RADII} checked radii, so 0 (off) or >= (MAX - MIN) / {MAX_VERIFY_RADII - 1} = {(r_hi - r_lo) / (MAX_VERIFY_RADII - 1):.4g} (got {args.verify_step})"
        )
    return RadiusSearch(r_min=r_lo, r_max=r_hi, n_scan=n_scan)


def run(args) -> int:
    """Run ``gripdesign optimize`` (a bad input is a ``ValueError`` naming the flag, before any work)."""
    from gripdesign.drivers import optimize as _optimize

    model = getattr(args, "model", "study")
    for flag, value in (("--factor-range", args.factor_range), ("--knob", args.knob)):
        if args.objective != "safe-closing" and value is not None:
            raise ValueError(f"invalid {flag}: only with --objective safe-closing")
    left, right = args.stops if args.stops else (None, None)
    design = Design(base=args.base, rho=args.rho, l1=args.l1, l2=args.l2, thickness=args.thickness, k_a=args.ka, k_b=args.kb,
                    stop_left=left, stop_right=right, rho_slope=args.rho_slope)
    if args.objective == "safe-closing":
        from gripdesign.cli.export import run_safe_optimize

        return run_safe_optimize(args, design)
    if is_search_objective(args.objective):
        return run_search_optimize(args, design, model)
    terms = parse_objective(args.objective)
    check_model(model, terms)  # before the progress line (optimize checks it too)
    vary = parse_vary(args.vary)
    check_profile_box(design, parse_bounds(args.bounds, vary))
    check_positive_int("starts", args.starts, maximum=MAX_STARTS)
    check_positive_int("steps", args.steps, 0)
    check_positive_int("seed", args.seed, 0)
    validate(design)
    tol = parse_tolerance(args.tol)
    check_positive_int("samples", args.samples, maximum=MAX_SAMPLES)
    dist = check_dist((args.r_dist[0], args.r_dist[1], args.r_dist[2]))
    if not math.isfinite(args.log_floor):
        raise ValueError(f"invalid log-floor: must be a finite number (got {args.log_floor})")
    for r in args.radius:  # checked whether or not the objective uses it: a NaN is never accepted silently
        if not (math.isfinite(r) and r > 0):
            raise ValueError(f"invalid radius: must be finite numbers > 0 (got {r!r})")
    make_optimizer(args.optimizer, 1.0)
    if not (math.isfinite(args.lr) and args.lr > 0):
        raise ValueError(f"invalid lr: must be a finite number > 0 (got {args.lr})")
    search = search_from_args(args)
    t0 = time.time()

    def progress(k, best, g):
        print(f"step {k:4d}/{args.steps}  best {best:.6g}  |grad| {g:.3g}  ({time.time() - t0:.0f} s)", file=sys.stderr, flush=True)

    print(f"optimizing {args.objective} over {','.join(vary)} with {args.starts} starts (first step compiles)...", file=sys.stderr, flush=True)
    res = _optimize.optimize(
        terms,
        vary,
        args.bounds,
        design=design,
        starts=args.starts,
        steps=args.steps,
        learning_rate=args.lr,
        optimizer=args.optimizer,
        radii=tuple(args.radius),
        log=args.log,
        seed=args.seed,
        search=search,
        progress=progress,
        dist=dist,
        log_floor=args.log_floor,
        tol=tol,
        samples=args.samples,
        robust_seed=args.robust_seed,
        per_finger=not args.same_errors,
        model=model,
        include_fragile=args.include_fragile,
        verify_step=args.verify_step,
    )
    if args.json:
        print(dumps(result_to_dict(res)))
    else:
        print(format_result(res))
    return 0


def run_search_optimize(args, design, model) -> int:
    """``optimize --objective min-mu`` (a derivative-free objective): the compass search of :mod:`gripdesign.drivers.optimize.search`."""
    from gripdesign.drivers import optimize as _optimize
    from gripdesign.drivers.optimize.search import check_search_model

    check_search_model(model, args.objective)
    check_positive_int("starts", args.starts, maximum=MAX_STARTS)
    check_positive_int("steps", args.steps, 0)
    check_positive_int("seed", args.seed, 0)
    vary = parse_vary(args.vary)
    parse_bounds(args.bounds, vary)
    validate(design)
    for r in args.radius:
        if not (math.isfinite(r) and r > 0):
            raise ValueError(f"invalid radius: must be finite numbers > 0 (got {r!r})")
    t0 = time.time()
    progress = lambda k, best, g: print(f"step {k:4d}/{args.steps}  best {best:.6g}  ({time.time() - t0:.0f} s)", file=sys.stderr, flush=True)  # noqa: E731
    print(f"searching {args.objective} over {','.join(vary)} with {args.starts} starts (derivative-free)...", file=sys.stderr, flush=True)
    res = _optimize.optimize(args.objective, vary, args.bounds, design=design, model=model, starts=args.starts, steps=args.steps, seed=args.seed,
                             radii=tuple(args.radius), progress=progress)
    print(dumps(result_to_dict(res)) if args.json else format_result(res))
    return 0


def result_to_dict(res: OptimizeResult) -> dict:
    """The JSON object of ``optimize --json`` (non-finite numbers as null, by the one serializer)."""
    return jsonable({
        "objective": res.objective, "design": res.design, "value": res.value, "gradient": res.gradient,
        "history": res.history, "grad_norm": res.grad_norm, "converged": bool(res.converged), "steps": res.steps,
        "model": res.model, "verification": res.verification,
    })


def format_result(res: OptimizeResult) -> str:
    lines = [f"objective    {res.objective} ({res.model} model)", f"value        {res.value:.6g}"]
    lines.append("design       " + ", ".join(f"{k} = {'none' if v is None else f'{v:.4f}'}" for k, v in res.design.items()))
    if res.gradient:  # a derivative-free objective (min-mu) has none
        lines.append("gradient     " + ", ".join(f"d/d{k} = {v:.4g}" for k, v in res.gradient.items()))
    lines.append(f"steps        {res.steps} ({'converged' if res.converged else 'step limit reached'})")
    if res.history:
        lines.append(f"history      first {res.history[0]:.6g} -> last {res.history[-1]:.6g}")
    v = res.verification
    if v is not None:
        head = f"verified     radius {v['r_min']:g} .. {v['r_max']:g} step {v['step']:g}"
        if v.get("verified_value") is not None:
            head += f": verified value {v['verified_value']:.4g}"
        lines.append(head + f"; contiguous top {_fmt_r(v['contiguous_max_radius'])} (without fragile {_fmt_r(v['contiguous_max_radius_robust'])}), largest held {_fmt_r(v['max_radius_any'])}")
        for iv in v["intervals"]:
            m = "" if iv["min_margin"] is None else f"  min margin {iv['min_margin']:.3f}"
            lines.append(f"             [{iv['lo']:6.2f}, {iv['hi']:6.2f}]  {iv['kind']}{m}")
    return "\n".join(lines)


def _fmt_r(x):
    return "none" if x is None else f"{x:.2f}"
