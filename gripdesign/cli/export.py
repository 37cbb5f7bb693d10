"""``gripdesign export``: a design as a MuJoCo model (MJCF), and the dynamics flags it shares with ``analyze --dynamic``."""

from __future__ import annotations

import argparse

from gripdesign.cli._args import add_design_args, check_out, design_from_args

#: (flag, Dynamics field, help) of the dynamic parameters on the command line.
DYNAMICS_FLAGS = (
    ("--link-mass", "link_mass", "mass of each link (m0; with --design g), > 0 (default 0.001)"),
    ("--object-mass", "object_mass", "mass of the disc (m0; with --design g), > 0 (default 0.001)"),
    ("--joint-damping", "joint_damping", "damping of each finger joint (T r1 t0 per rad; with --design N mm ms/rad), >= 0 (default 1)"),
    ("--object-damping", "object_damping", "damping of the disc's x, y motion (T t0 / r1; with --design N ms/mm), >= 0 (default 0.05)"),
    ("--rise-time", "rise_time", "time of the tension's ramp from 0 to T (t0; with --design ms), finite, >= 0 (default 0: a step)"),
    ("--timestep", "timestep", "MuJoCo's time step (t0; with --design ms), > 0 (default 0.002 t0)"),
)


def add_dynamics_args(p: argparse.ArgumentParser) -> None:
    """The ``--link-mass ... --timestep`` flags (defaults: the validation's heavily damped hand)."""
    for flag, field, text in DYNAMICS_FLAGS:
        p.add_argument(flag, dest=field, type=float, default=None, help=text)


def dynamics_from_args(args, units=None):
    """The :class:`gripdesign.Dynamics` (model units) of the flags, in the design file's units where
    ``units`` is given, over the values of the file's ``[dynamics]`` table; unset ones from
    ``QUASI_STATIC``. ``ValueError`` naming the flag (or the file's key)."""
    from gripdesign.dynamics.params import QUASI_STATIC, from_physical

    given = {field: getattr(args, field) for _, field, _ in DYNAMICS_FLAGS if getattr(args, field, None) is not None}
    if units is not None and getattr(args, "design", None) is not None:  # the file's [dynamics] table; the flags override it
        from gripdesign.io.units import dynamics_values

        given = {**dynamics_values(args.design), **given}
    try:
        return QUASI_STATIC._replace(**given) if units is None else from_physical(units, QUASI_STATIC, **given)
    except ValueError as exc:
        field = str(exc).split(":")[0].removeprefix("invalid ")
        flag = next((f for f, name, _ in DYNAMICS_FLAGS if name == field), field)
        raise ValueError(str(exc).replace(f"invalid {field}", f"invalid {flag}", 1)) from None


def check_dynamic_flags(args) -> None:
    """``ValueError`` for a dynamics flag of ``analyze`` without ``--dynamic``."""
    if getattr(args, "dynamic", False):
        return
    for flag, field, _ in DYNAMICS_FLAGS:
        if getattr(args, field, None) is not None:
            raise ValueError(f"invalid {flag}: only with --dynamic")
    if getattr(args, "engine", "rollout") != "rollout":
        raise ValueError("invalid --engine: only with --dynamic")


def check_mjcf_path(path) -> None:
    """``ValueError`` naming ``--mjcf`` unless ``path`` can be written (checked before any work)."""
    try:
        check_out(path)
    except ValueError as exc:
        raise ValueError(str(exc).replace("invalid --out", "invalid --mjcf", 1)) from None


def _design(args):
    """(Design, radius or None, Units or None) of the flags; the radius is optional here."""
    from gripdesign.design import validate

    no_radius = args.radius is None and args.radius_mm is None
    if no_radius:
        args.radius = 1.0  # the design's own checks need a radius; the hand is written without a disc
    design = design_from_args(args)
    radius = None if no_radius else args.radius
    validate(design, radius)
    return design, radius, args.units


def run(args) -> int:
    """Write the MJCF of the design (and disc) to ``--mjcf``; print its path."""
    from pathlib import Path

    from gripdesign.dynamics.export import to_mjcf

    check_mjcf_path(args.mjcf)
    design, radius, units = _design(args)
    dynamics = dynamics_from_args(args, units)
    text = to_mjcf(design, radius, units=units, dynamics=dynamics)
    try:
        Path(args.mjcf).expanduser().write_text(text)
    except OSError as exc:
        raise ValueError(f"invalid --mjcf: cannot write {str(args.mjcf)!r} ({exc.strerror or exc})") from None
    unit = "mm, N, g, ms" if units is not None else "model units (r1, T, m0, sqrt(m0 r1 / T))"
    print(f"wrote {args.mjcf} ({unit}; the motor's ctrl is the tendon tension: {units.tension_N if units else 1.0:g})")
    return 0


def register(sub) -> None:
    """Register ``export`` on an argparse subparsers object; its ``func`` is :func:`run`."""
    p = sub.add_parser(
        "export",
        help="write a design as a MuJoCo model (MJCF)",
        description="Write the hand (and, with --radius, the disc) as a MuJoCo MJCF file: a fixed tendon over the four joints with the "
        "pulley radii as coefficients, a motor on it, capsule links, joint ranges for stops. Model units without --design; mm, N, g "
        "and ms with it.",
    )
    p.add_argument("--mjcf", required=True, metavar="FILE", help="the MJCF file to write")
    add_design_args(p)
    add_dynamics_args(p)
    p.set_defaults(func=run)


def run_dynamic(args, design) -> int:
    """``gripdesign analyze --dynamic``: the dynamic closing of one design and radius (``args.radius`` in r1)."""
    from gripdesign.dynamics.closing import simulate_closing
    from gripdesign.dynamics.report import closing_records, format_closing
    from gripdesign.io.json import dumps

    dynamics = dynamics_from_args(args, getattr(args, "units", None))
    try:
        __import__("mujoco")
    except ImportError:
        raise ValueError("invalid --dynamic: needs the optional extra: pip install 'gripdesign[validate]'") from None
    start = None if getattr(args, "start", None) is None else tuple(args.start)
    result = simulate_closing(design, args.radius, start=start, dynamics=dynamics, engine=getattr(args, "engine", "rollout"))
    record = closing_records(result)[0]
    if args.json:
        print(dumps(dict(dynamics=dynamics._asdict(), **record)))
    else:
        print(format_closing(record, dynamics))
    return 0


#: Most points one ``sweep --dynamic`` simulates (each is a MuJoCo closing of about 0.1 s).
MAX_DYNAMIC_POINTS = 100000


def _grid_values(spec, name: str):
    from gripdesign.io.ranges import parse_range

    return parse_range(spec, name) if not isinstance(spec, (int, float)) else [float(spec)]


def dynamic_grid(radius, base, rho, stops, fixed):
    """(Design of every grid point, radii) of ``sweep`` arguments: the Cartesian grid of radius x base x rho
    (with one value of each other field)."""
    import numpy as np

    from gripdesign.design import NO_STOP, Design

    one = {}
    for key, spec in fixed.items():
        vals = np.ravel(_grid_values(spec, f"--{key.replace('_', '-')}"))
        if vals.size != 1:
            raise ValueError(f"invalid --{key.replace('_', '-')}: sweep --dynamic takes one value of it (got {spec!r}); grids are over radius, base and rho")
        one[key] = float(vals[0])
    if stops is not None:
        one["stop_left"], one["stop_right"] = (NO_STOP if s is None else float(s) for s in stops)
    r, b, p = (np.ravel(_grid_values(v, n)) for v, n in ((radius, "--radius"), (base, "--base"), (rho, "--rho")))
    if r.size * b.size * p.size > MAX_DYNAMIC_POINTS:
        raise ValueError(f"invalid --radius/--base/--rho: sweep --dynamic simulates at most {MAX_DYNAMIC_POINTS} points (got {r.size * b.size * p.size})")
    R, B, P = np.meshgrid(r, b, p, indexing="ij")
    return Design(base=B.ravel(), rho=P.ravel(), **{k: np.full(R.size, v) for k, v in one.items()}), R.ravel()


def run_dynamic_sweep(args, radius, base, rho, stops, fixed) -> int:
    """``gripdesign sweep --dynamic``: the dynamic closing of every grid point, one row each, to ``--out`` (Parquet)."""
    import pandas as pd

    from gripdesign.design import validate
    from gripdesign.dynamics.closing import simulate_closing
    from gripdesign.dynamics.report import closing_records

    for flag, on in (("--robust", args.robust), ("--parts-only", args.parts_only), ("--workers", args.workers), ("--scheduler", args.scheduler)):
        if on:
            raise ValueError(f"invalid {flag}: not with --dynamic (its closings run on this machine's threads)")
    dynamics = dynamics_from_args(args, getattr(args, "units", None))
    design, radii = dynamic_grid(radius, base, rho, stops, fixed)
    validate(design, radii)
    res = simulate_closing(design, radii, dynamics=dynamics, engine=getattr(args, "engine", "rollout"))
    rows = []
    for i, rec in enumerate(closing_records(res)):
        (x, y), (x0, y0) = rec.pop("position"), rec.pop("start")
        th = rec.pop("theta")
        rows.append(dict(radius=float(radii[i]), base=float(design.base[i]), rho=float(design.rho[i]), **rec, x=x, y=y,
                         theta1=th[0], theta2=th[1], theta3=th[2], theta4=th[3], x0=x0, y0=y0))
    df = pd.DataFrame(rows)
    df.to_parquet(args.out)
    if args.csv:
        df.to_csv(str(args.out)[: -len(".parquet")] + ".csv", index=False)
    print(f"{len(df)} dynamic closings -> {args.out}")
    print("  " + ", ".join(f"{k} {v}" for k, v in df["outcome"].value_counts().items()) + f"; the complete model's grasp in {int(df['matches_complete'].sum())}")
    return 0


def run_safe_optimize(args, design) -> int:
    """``gripdesign optimize --objective safe-closing``: the compass search of :mod:`gripdesign.dynamics.search` at one radius."""
    import math
    import sys

    from gripdesign.dynamics.search import optimize_safe_closing
    from gripdesign.io.json import dumps, jsonable

    if len(args.radius) != 1:
        raise ValueError(f"invalid radius: safe-closing takes one radius (got {len(args.radius)})")
    from gripdesign.models import STUDY
    from gripdesign.models.protocol import get_model

    if get_model(args.model) is not STUDY:  # --model given: the objective has its own models (MuJoCo and the complete one)
        raise ValueError("invalid model: safe-closing compares with the complete model itself; leave --model out")
    from gripdesign.drivers.optimize import MAX_STARTS
    from gripdesign.drivers.optimize.checks import check_positive_int

    check_positive_int("starts", args.starts, maximum=MAX_STARTS)
    check_positive_int("seed", args.seed, 0)
    from gripdesign.dynamics.safe import KNOB_RANGES

    knob = {"damping": "damping", "rise-time": "rise_time", None: "damping"}.get(args.knob)
    if knob is None:
        raise ValueError(f"invalid --knob: must be damping or rise-time (got {args.knob!r})")
    lo, hi = args.factor_range if args.factor_range is not None else KNOB_RANGES[knob]
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
        raise ValueError(f"invalid --factor-range: need 0 < LO < HI, finite (got {lo:g} {hi:g})")
    try:
        __import__("mujoco")
    except ImportError:
        raise ValueError("invalid --objective: safe-closing needs the optional extra: pip install 'gripdesign[validate]'") from None
    progress = lambda k, m, n: print(f"step {k:3d}/{args.steps}  best margin {m:.4g}  ({n} designs closed)", file=sys.stderr, flush=True)  # noqa: E731
    res = optimize_safe_closing(float(args.radius[0]), args.vary, args.bounds, design=design, starts=args.starts, steps=args.steps, seed=args.seed,
                                knob=knob, lo=float(lo), hi=float(hi), progress=progress)
    out = dict(objective="safe-closing", radius=float(args.radius[0]), design=jsonable(res.design._asdict()), margin=res.margin, factor=res.factor,
               status=res.status, evaluations=res.evaluations, start_margins=res.start_margins, factor_range=[lo, hi], knob=knob)
    if args.json:
        print(dumps(out))
    else:
        fields = ", ".join(f"{k} {v:.4g}" for k, v in res.design._asdict().items() if k in args.vary.split(","))
        what = "lightest safe damping factor of the validation hand" if knob == "damping" else "shortest safe rise time (t0) at the validation hand's damping"
        print(f"objective    safe-closing at O_r = {args.radius[0]:g} ({what})\n"
              f"design       {fields}\nmargin       {res.margin:.4g} decades ({'factor' if knob == 'damping' else 'rise time'} {res.factor:.4g}, {res.status})\n"
              f"closed       {res.evaluations} designs")
    return 0
