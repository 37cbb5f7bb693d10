"""``gripdesign analyze`` and ``gripdesign draw``: one design and one object (a radius or a shape)."""

from __future__ import annotations

from gripdesign.cli._args import add_design_args, check_out, design_from_args, model_choices
from gripdesign.cli.export import add_dynamics_args, check_dynamic_flags, run_dynamic


def register(sub) -> None:
    p = sub.add_parser("analyze", help="grasp outcome of one design and object radius")
    add_design_args(p)
    p.add_argument("--reject-collisions", action="store_true", help="treat positions where the fingers overlap as invalid")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--model", choices=model_choices(), default="study", help="study (default): four-contact model; complete: docs/model.md section 9")
    p.add_argument("--start", type=float, nargs=2, metavar=("X", "Y"), help="--model complete: disc start of the closing process (default: x = 0 above the palm)")
    p.add_argument("--object", metavar="SPEC", help="--model complete: an object shape instead of --radius: box:W:H[:R], ellipse:A:B, polygon:FILE (docs/objects.md)")
    p.add_argument("--dynamic", action="store_true", help="simulate the closing in MuJoCo with masses, damping and a tension ramp (docs/dynamics.md)")
    p.add_argument("--engine", choices=("rollout", "mjx"), default="rollout", help="--dynamic: mujoco.rollout (default) or MJX")
    add_dynamics_args(p)
    p.set_defaults(func=run_analyze)
    d = sub.add_parser("draw", help="draw one equilibrium to scale (PNG)")
    add_design_args(d)
    d.add_argument("--object", metavar="SPEC", help="an object shape instead of --radius (box:W:H[:R], ellipse:A:B, polygon:FILE; docs/objects.md): "
                   "a non-round one is drawn as it lies in the complete model's grasp (its first run compiles for minutes)")
    d.add_argument("--out", required=True, help="output .png file")
    d.set_defaults(func=run_draw)


def run_analyze(args) -> int:
    from gripdesign.design import validate

    check_dynamic_flags(args)
    if object_source(args) is not None:
        return run_object(args)
    design = design_from_args(args)
    validate(design, args.radius)
    return analyze_radius(args, design)


def analyze_radius(args, design) -> int:
    """``analyze`` of ``design`` at the disc radius ``args.radius`` (units of r1): any model, or ``--dynamic``."""
    from gripdesign.io.units import render
    from gripdesign.models.protocol import get_model

    if args.dynamic:
        return run_dynamic(args, design)
    model = get_model(args.model).rejecting_collisions(args.reject_collisions)
    start = None if args.start is None else tuple(args.start)
    result = model.analyze(design, args.radius, start=start)
    print(render(args, model.to_dict(result), model.format_table(result), design, args.radius, args.units))
    return 0


def object_source(args):
    """Where the object of ``analyze``/``draw`` comes from: ``"flag"`` (``--object``), ``"file"``
    (the design file's ``[object]``, read when neither ``--radius`` nor ``--object`` is given) or
    None (a radius). Flags override the file."""
    from gripdesign.io.units import read_toml

    given_radius = args.radius is not None or getattr(args, "radius_mm", None) is not None
    if getattr(args, "object", None) is not None:
        if given_radius:
            raise ValueError("invalid --object: give --object or --radius, not both")
        return "flag"
    if args.design is not None and not given_radius and read_toml(args.design).get("object") is not None:
        return "file"
    return None


def object_from_args(args):
    """(Design, shape, where the shape came from: ``--object`` or ``[object] of FILE``) of
    ``analyze``/``draw`` arguments with an object (:func:`object_source`); sets ``args.units``.
    The shape's sizes are in units of r1."""
    from gripdesign.io.objects import design_object, parse_object

    source = object_source(args)
    args.radius = "1"  # stands in for the radius that design_from_args reads; the shape replaces it
    design = design_from_args(args)
    obj = parse_object(args.object, args.units) if source == "flag" else design_object(args.design, args.units)
    return design, obj, ("--object" if source == "flag" else f"the [object] of {args.design}")


def run_object(args) -> int:
    """``analyze`` with ``--object SPEC`` or a design file's ``[object]`` (docs/objects.md).

    A round shape (a disc, a circular ellipse, a box with half its side as corner radius) is its
    disc radius to every model; any other shape takes ``--model complete``."""
    from gripdesign.design import validate
    from gripdesign.io.json import dumps
    from gripdesign.models.complete.analysis import analyze_complete
    from gripdesign.models.complete.shape_analysis import round_radius_of
    from gripdesign.models.complete.shape_report import format_shape_table, shape_to_dict

    design, obj, name = object_from_args(args)
    if round_radius_of(obj) is not None:  # a round shape is its disc: the disc model's answer and report
        args.radius = float(round_radius_of(obj))
        validate(design, args.radius)
        return analyze_radius(args, design)
    if args.model != "complete" or args.dynamic:
        raise ValueError(f"invalid --model: {name} takes --model complete (got {'--dynamic' if args.dynamic else args.model})")
    if args.reject_collisions:
        raise ValueError("invalid --reject-collisions: not available with a non-round object (the fingers pass through each other)")
    start = None if args.start is None else (args.start[0], args.start[1], 0.0)
    d = shape_to_dict(analyze_complete(design, obj, start), obj)
    print(dumps(d) if args.json else format_shape_table(d))
    return 0


#: Longest length ``draw`` accepts (units of r1): a figure that spans 1e300 r1 cannot hold a 12 r1 link.
DRAW_MAX_LENGTH = 1e6


def run_draw(args) -> int:
    """``draw``: the study model's equilibrium of a disc, or the complete model's grasp of a
    non-round ``--object`` (or design-file ``[object]``), to scale (PNG)."""
    from gripdesign.design import validate
    from gripdesign.plots import draw_figure, draw_shape_figure

    if not str(args.out).lower().endswith(".png"):
        raise ValueError(f"invalid --out: must end in .png (got {args.out!r})")
    check_out(args.out)
    obj = None
    if object_source(args) is not None:
        from gripdesign.models.complete.shape_analysis import round_radius_of

        design, obj, _ = object_from_args(args)
        args.radius = round_radius_of(obj)  # a round shape is drawn as its disc; None for any other
        if args.radius is not None:
            args.radius, obj = float(args.radius), None
    else:
        design = design_from_args(args)
    validate(design, args.radius)
    _check_drawable(design, args.radius, obj)
    if obj is None:
        draw_figure(design, args.radius, args.out)
    else:
        from gripdesign.models.complete.analysis import analyze_complete

        draw_shape_figure(design, obj, analyze_complete(design, obj), args.out)
    print(f"drawing -> {args.out}")
    return 0


def _check_drawable(design, radius, obj) -> None:
    """``ValueError`` naming the first length (or the object's extent) beyond :data:`DRAW_MAX_LENGTH`."""
    import numpy as np

    for name in ("radius", "base", "l1", "l2", "thickness", "l1_right", "l2_right"):
        v = radius if name == "radius" else getattr(design, name)
        if v is not None and float(v) > DRAW_MAX_LENGTH:  # beyond it matplotlib's transforms turn singular
            raise ValueError(f"invalid {name}: a drawing to scale needs every length <= {DRAW_MAX_LENGTH:g} (units of r1) (got {float(v):g})")
    if obj is not None:
        from gripdesign.plots import outline_points

        extent = float(np.max(np.ptp(outline_points(obj), axis=0)))
        if extent > DRAW_MAX_LENGTH:
            raise ValueError(f"invalid --object: a drawing to scale needs an object within {DRAW_MAX_LENGTH:g} (units of r1) (got {extent:g})")
