"""Designs in a designer's units: a TOML design file with units, and results in mm and N.

The model is non-dimensional (docs/model.md section 1): lengths in units of the proximal pulley
radius r1, forces in units of the tendon tension T, torques (stop torques, the potential V) in
T*r1, joint spring stiffnesses in T*r1/rad, the grasp stiffness K_g = Hessian of V in T/r1 and
Q_k = det K_g in (T/r1)^2. A physical hand is one choice of r1 and T, and every result scales
back by those factors:

    length [mm]      = value * r1[mm]          force [N]           = value * T[N]
    stiffness [N/mm] = value * T[N] / r1[mm]   Q_k [N^2/mm^2]      = value * (T[N] / r1[mm])^2
    torque [N*mm]    = value * T[N] * r1[mm]   spring [N*mm/rad]   = value * T[N] * r1[mm]

A design file (``gripdesign analyze --design hand.toml``) names every field of
:class:`gripdesign.Design` with its unit, parsed by pint::

    r1 = "8 mm"            # proximal pulley radius (the length unit of the model)
    tension = "5 N"        # tendon tension (the force unit)
    base = "48 mm"         # palm width b (b_r = b / r1)
    rho = 1.0              # torque ratio r2/r1 (or r2 = "8 mm")
    l1 = "96 mm"
    l2 = "96 mm"
    thickness = "4 mm"
    stop_left = "23 deg"   # optional; angles in deg or rad
    stop_right = "0.35 rad"
    k_a = "0 N*mm/rad"     # optional joint springs (torque per radian)

An ``[object]`` table may give the object (``shape = "box"``, ``width = "40 mm"``, ...:
:func:`gripdesign.io.objects.design_object`). A ``[dynamics]`` table may give the masses and damping of a dynamic closing (:data:`DYNAMICS_KEYS`:
link_mass, object_mass in g, joint_damping, object_damping, rise_time, timestep).

Required: r1, tension, base, rho (or r2), l1, l2, thickness. Optional: stop_left, stop_right
(both or neither), k_a, k_b, rho_slope (1/rad), the right-finger twins l1_right, l2_right,
rho_right (or r2_right), rho_slope_right, k_a_right, k_b_right, the friction coefficients mu and
mu_palm, and a free-text name.
Quantities with a dimension need their unit written out; a bare number is refused there.
Every problem (bad TOML, unknown key, missing field, bad unit, value out of range) raises one
``ValueError`` that names the field and the file.
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import NamedTuple

import numpy as np

#: key -> (kind, rule shown in error messages). Kinds: length (divided by r1), ratio (plain
#: number), angle (radians), spring (divided by T*r1), slope (per radian).
FIELDS = {
    "r1": ("length", 'a length > 0, e.g. "8 mm"'),
    "tension": ("force", 'a force > 0, e.g. "5 N"'),
    "base": ("length", 'a length, e.g. "48 mm"'),
    "rho": ("ratio", "a plain number (the torque ratio r2/r1), e.g. 1.0"),
    "r2": ("length", 'a length (the distal pulley radius), e.g. "8 mm"'),
    "l1": ("length", 'a length, e.g. "96 mm"'),
    "l2": ("length", 'a length, e.g. "96 mm"'),
    "thickness": ("length", 'a length, e.g. "4 mm"'),
    "k_a": ("spring", 'a torque per angle, e.g. "10 N*mm/rad"'),
    "k_b": ("spring", 'a torque per angle, e.g. "10 N*mm/rad"'),
    "stop_left": ("angle", 'an angle, e.g. "23 deg" or "0.40 rad"'),
    "stop_right": ("angle", 'an angle, e.g. "20 deg" or "0.35 rad"'),
    "rho_slope": ("slope", 'a number per radian, e.g. 0.1 or "0.1 / rad"'),
    "l1_right": ("length", 'a length, e.g. "96 mm"'),
    "l2_right": ("length", 'a length, e.g. "96 mm"'),
    "rho_right": ("ratio", "a plain number, e.g. 1.0"),
    "r2_right": ("length", 'a length, e.g. "8 mm"'),
    "rho_slope_right": ("slope", 'a number per radian, e.g. 0.1 or "0.1 / rad"'),
    "k_a_right": ("spring", 'a torque per angle, e.g. "10 N*mm/rad"'),
    "k_b_right": ("spring", 'a torque per angle, e.g. "10 N*mm/rad"'),
    "mu": ("ratio", "a plain number >= 0 (the fingers' friction coefficient), e.g. 0.5"),
    "mu_palm": ("ratio", "a plain number >= 0 (the palm's friction coefficient), e.g. 0.5"),
    "name": ("text", "a string"),
}
REQUIRED = ("r1", "tension", "base", "rho", "l1", "l2", "thickness")
#: The pint unit each kind is converted to before scaling, and its dimension check.
_TARGET = {"length": "mm", "force": "N", "angle": "rad", "spring": "N*mm/rad", "slope": "1/rad"}


class Units(NamedTuple):
    """The physical scale of a design: r1 in mm and the tendon tension T in N (``source``: file)."""

    r1_mm: float
    tension_N: float
    source: str = ""

    @property
    def stiffness_N_per_mm(self) -> float:
        """T / r1: the unit of K_g in N/mm."""
        return self.tension_N / self.r1_mm

    @property
    def torque_Nmm(self) -> float:
        """T * r1: the unit of torques, V and spring stiffnesses in N*mm."""
        return self.tension_N * self.r1_mm


@lru_cache(maxsize=1)
def registry():
    """One shared pint UnitRegistry (imported here only: pint is needed for --design alone)."""
    import pint

    try:  # parsed unit definitions cached on disk (pint's own cache folder): 0.06 s instead of 0.3 s
        return pint.UnitRegistry(cache_folder=":auto:")
    except Exception:  # pragma: no cover  (an unwritable cache folder)
        return pint.UnitRegistry()


def quantity(value, name: str, kind: str, where: str = ""):
    """``value`` (a TOML string or number) converted to the unit of ``kind`` (see ``_TARGET``), as a float.

    Raises ``ValueError`` naming ``name`` if it is not a number of that dimension. A ``ratio`` is
    a plain number; a ``slope`` may be a bare number (per radian); lengths, forces, springs and
    angles need their unit written out (an angle may be a bare 0).
    """
    rule = FIELDS.get(name, (kind, f"a {kind}"))[1]
    bad = ValueError(f"invalid {name}{where}: must be {rule} (got {value!r})")
    if isinstance(value, bool) or not isinstance(value, (str, int, float)):
        raise bad
    if kind == "ratio":
        try:
            out = float(registry().Quantity(value).to("dimensionless").magnitude) if isinstance(value, str) else float(value)
        except Exception:
            raise bad from None
        return _finite(out, bad)
    if isinstance(value, (int, float)):
        if kind == "slope" or (kind == "angle" and value == 0):
            return _finite(float(value), bad)  # per radian / zero: no unit needed
        raise ValueError(f"invalid {name}{where}: a bare number has no unit; must be {rule} (got {value!r})")
    try:
        q = registry().Quantity(value)
        if kind in ("length", "force", "spring", "angle") and q.unitless:  # "0.4" for an angle: deg or rad?
            raise ValueError
        out = float(q.to(_TARGET[kind]).magnitude)
    except Exception:
        raise bad from None
    return _finite(out, bad)


def _finite(x: float, error: ValueError) -> float:
    if not math.isfinite(x):
        raise error
    return x


def read_toml(path, name: str = "--design") -> dict:
    """The TOML table of a design file (or another TOML input), or ``ValueError`` naming ``name``."""
    import tomllib
    from pathlib import Path

    p = Path(path)
    try:
        text = p.read_bytes()
    except OSError as exc:
        raise ValueError(f"invalid {name}: cannot read {str(path)!r} ({exc.strerror or exc})") from None
    try:
        return tomllib.loads(text.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"invalid {name}: {str(path)!r} is not valid TOML ({str(exc).splitlines()[0]})") from None


def design_fields(table: dict, where: str = "") -> tuple[dict, Units]:
    """(non-dimensional :class:`Design` keywords, :class:`Units`) from a design file's table.

    Lengths are divided by r1, spring stiffnesses by T*r1 (both in the file's units after
    conversion to mm and N), angles are converted to radians; r2 becomes rho = r2 / r1.
    """
    for key in table:
        if key in ("dynamics", "object"):  # [dynamics]: :func:`dynamics_values`; [object]: io.objects.design_object
            continue
        if key not in FIELDS:
            raise ValueError(f"invalid key {key!r}{where}: allowed keys are {', '.join(FIELDS)}")
    for a, b in (("rho", "r2"), ("rho_right", "r2_right")):
        if a in table and b in table:
            raise ValueError(f"invalid {b}{where}: give {a} or {b}, not both")
    for key in REQUIRED:
        if key not in table and not (key == "rho" and "r2" in table):
            raise ValueError(f"missing {key}{where}: must be {FIELDS[key][1]}" + (" (or r2)" if key == "rho" else ""))
    if ("stop_left" in table) != ("stop_right" in table):
        raise ValueError(f"missing {'stop_right' if 'stop_left' in table else 'stop_left'}{where}: give both stops or neither")
    r1 = quantity(table["r1"], "r1", "length", where)
    tension = quantity(table["tension"], "tension", "force", where)
    for name, v in (("r1", r1), ("tension", tension)):
        if not v > 0:
            raise ValueError(f"invalid {name}{where}: must be {FIELDS[name][1]} (got {table[name]!r})")
    units = Units(r1, tension, where.removeprefix(" in "))
    fields = {}
    for key, value in table.items():
        if key in ("dynamics", "object"):
            continue
        kind = FIELDS[key][0]
        if key in ("r1", "tension", "name"):
            if key == "name" and not isinstance(value, str):
                raise ValueError(f"invalid name{where}: must be a string (got {value!r})")
            continue
        v = quantity(value, key, kind, where)
        if kind == "length":
            v = v / r1
        elif kind == "spring":
            v = v / units.torque_Nmm
        fields[{"r2": "rho", "r2_right": "rho_right"}.get(key, key)] = v
    return fields, units


def load_design(path):
    """(:class:`gripdesign.Design`, :class:`Units`) of the design file at ``path``, validated.

    ``ValueError`` (one line, naming the field and the file) on any problem; values out of the
    model's range are reported by :func:`gripdesign.validation` with the file named.
    """
    from gripdesign.design import Design, validate

    where = f" in {path}"
    fields, units = design_fields(read_toml(path), where)
    design = Design(**fields)
    try:
        validate(design)
    except ValueError as exc:
        raise ValueError(f"{exc}{where} (lengths in units of r1 = {units.r1_mm:g} mm, angles in rad)") from None
    return design, units


#: The keys of a design file's ``[dynamics]`` table: key -> (pint unit it is converted to, rule).
DYNAMICS_KEYS = {
    "link_mass": ("g", 'a mass > 0, e.g. "5 g"'),
    "object_mass": ("g", 'a mass > 0, e.g. "20 g"'),
    "joint_damping": ("N*mm*ms/rad", 'a torque per angular speed >= 0, e.g. "500 N*mm*ms/rad"'),
    "object_damping": ("N*ms/mm", 'a force per speed >= 0, e.g. "2 N*ms/mm"'),
    "rise_time": ("ms", 'a time >= 0, e.g. "50 ms"'),
    "timestep": ("ms", 'a time > 0, e.g. "0.002 ms"'),
}


def dynamics_values(path) -> dict:
    """The ``[dynamics]`` table of the design file at ``path`` as plain numbers in g, N mm ms/rad,
    N ms/mm and ms (only the keys it gives; ``{}`` without the table). ``ValueError`` naming the key
    and the file for an unknown key, a bare number, a wrong dimension or a value out of range."""
    where = f" in {path}"
    table = read_toml(path).get("dynamics", {})
    if not isinstance(table, dict):
        raise ValueError(f"invalid dynamics{where}: must be a table [dynamics] of {', '.join(DYNAMICS_KEYS)}")
    out = {}
    for key, value in table.items():
        if key not in DYNAMICS_KEYS:
            raise ValueError(f"invalid key 'dynamics.{key}'{where}: allowed keys are {', '.join(DYNAMICS_KEYS)}")
        unit, rule = DYNAMICS_KEYS[key]
        bad = ValueError(f"invalid dynamics.{key}{where}: must be {rule} (got {value!r})")
        if not isinstance(value, str):
            raise bad
        try:
            q = registry().Quantity(value)
            v = float(q.to(unit).magnitude) if not q.unitless else math.nan
        except Exception:
            raise bad from None
        if not (math.isfinite(v) and (v > 0 if key in ("link_mass", "object_mass", "timestep") else v >= 0)):
            raise bad
        out[key] = v
    return out


def length(text, name: str, units: Units | None) -> float:
    """A length given as a plain number (units of r1) or with a unit (``"50 mm"``, ``"5cm"``), in r1.

    A unit needs ``units`` (a design file) to know r1; ``ValueError`` naming ``name`` otherwise.
    """
    try:
        return float(text)
    except (TypeError, ValueError):
        pass
    if not _has_unit(text):
        raise ValueError(f"invalid {name}: must be a number (units of r1) or a length with a unit such as '50 mm' (got {text!r})")
    if units is None:
        raise ValueError(f"invalid {name}: a value with units ({text!r}) needs --design (which gives r1); a plain number is in units of r1")
    return quantity(str(text), name, "length") / units.r1_mm


def _has_unit(text) -> bool:
    """``text`` is not a plain number (``5e-1``, ``inf`` and ``nan`` are numbers: their letters are no unit)."""
    try:
        float(str(text))
        return False
    except ValueError:
        return any(c.isalpha() for c in str(text))


def length_range(spec, name: str, units: Units | None):
    """``start:stop:step`` (inclusive of stop) or one value, each part a number (r1) or a length with
    a unit (``20mm:60mm:1mm``), as a float array in units of r1 when any part has a unit, else ``spec``.

    With units the grid is laid out in mm (so that 1 mm steps stay exact) and then divided by r1.
    """
    parts = str(spec).split(":")
    if not any(_has_unit(p) for p in parts):
        return spec
    if units is None:
        raise ValueError(f"invalid {name}: a range with units ({spec!r}) needs --design (which gives r1)")
    if not all(_has_unit(p) for p in parts):
        raise ValueError(f"invalid {name}: give every part of {spec!r} a unit, e.g. 20mm:60mm:1mm")
    mm = [quantity(p, name, "length") for p in parts]
    if len(mm) == 1:
        return np.asarray(mm) / units.r1_mm
    if len(mm) != 3:
        raise ValueError(f"invalid {name}: expected start:stop:step (got {spec!r})")
    from gripdesign.io.ranges import inclusive_range

    return inclusive_range(*mm, f"{name} (mm)") / units.r1_mm


# ----------------------------------------------------------------------------- results in mm and N

#: Result scales: name -> (unit, factor as a function of Units). docs/model.md section 1 and the table above.
SCALES = {
    "length": ("mm", lambda u: u.r1_mm),
    "force": ("N", lambda u: u.tension_N),
    "stiffness": ("N/mm", lambda u: u.stiffness_N_per_mm),
    "Q_k": ("N^2/mm^2", lambda u: u.stiffness_N_per_mm**2),
    "torque": ("N*mm", lambda u: u.torque_Nmm),
}
#: analyze --json keys converted in the ``units`` block: key -> (scale, new key).
RESULT_KEYS = {
    "position": ("length", "position_mm"),
    "contact_lengths": ("length", "contact_lengths_mm"),
    "contact_forces": ("force", "contact_forces_N"),
    "palm_force": ("force", "palm_force_N"),
    "stiffness": ("stiffness", "stiffness_N_per_mm"),
    "Q_k": ("Q_k", "Q_k_N2_per_mm2"),
    "stop_torques": ("torque", "stop_torques_Nmm"),
    "potential": ("torque", "potential_Nmm"),
    "link_end_distances": ("length", "link_end_distances_mm"),
    "contact_margin": ("length", "contact_margin_mm"),
}
#: sweep columns converted: column -> scale (the new column is ``<column>_<unit tag>``).
SWEEP_COLUMNS = {
    **{c: "length" for c in ("radius", "base", "l1", "l2", "thickness", "x", "y", "c1", "c2", "c3", "c4", "contact_margin")},
    **{c: "force" for c in ("f1", "f2", "f3", "f4", "palm_force", "H_+x", "H_-x", "H_+y", "H_min")},
    **{c: "stiffness" for c in ("K_xx", "K_xy", "K_yy")},
    "Q_k": "Q_k",
    **{c: "torque" for c in ("stop_torque_left", "stop_torque_right", "potential")},
}
_TAGS = {"length": "mm", "force": "N", "stiffness": "N_per_mm", "Q_k": "N2_per_mm2", "torque": "Nmm"}


def scale(value, kind: str, units: Units):
    """``value`` (nested lists / numbers, None kept) times the factor of ``kind`` in :data:`SCALES`."""
    f = SCALES[kind][1](units)
    if value is None:
        return None
    if isinstance(value, (list, tuple)):
        return [scale(v, kind, units) for v in value]
    if isinstance(value, dict):
        return {k: scale(v, kind, units) for k, v in value.items()}
    return float(value) * f


def units_block(d: dict, units: Units, radius: float, design) -> dict:
    """The ``units`` block of ``analyze --json`` for the result dict ``d`` (``to_dict`` /
    ``complete_to_dict``): the scales, the design and radius in mm, and each result in mm, N,
    N/mm, N^2/mm^2 and N*mm (holding forces in N)."""
    out = {
        "source": units.source or None,
        "r1": {"value": units.r1_mm, "unit": "mm"},
        "tension": {"value": units.tension_N, "unit": "N"},
        "scales": {k: {"value": SCALES[k][1](units), "unit": SCALES[k][0]} for k in SCALES},
        "radius_mm": radius * units.r1_mm,
        "design_mm": {k: float(getattr(design, k)) * units.r1_mm for k in ("base", "l1", "l2", "thickness")},
    }
    for key, (kind, new) in RESULT_KEYS.items():
        if key in d:
            out[new] = scale(d[key], kind, units)
    if "link_forces" in d:
        out["link_forces_N"] = scale(d["link_forces"], "force", units)
    if "holding_force" in d:
        out["holding_force_N"] = scale(d["holding_force"], "force", units)
    return out


def _row(values, width=10):
    return "".join("-".rjust(width) if v is None else f"{v:{width}.4g}" for v in values)


def physical_lines(d: dict, units: Units, radius: float) -> list[str]:
    """Table lines in mm and N for the result dict ``d`` (printed below the non-dimensional table)."""
    u = units_block(d, units, radius, _NoDesign)
    src = f"  ({units.source})" if units.source else ""
    lines = [f"physical     r1 = {units.r1_mm:g} mm, T = {units.tension_N:g} N{src}:  O_r = {u['radius_mm']:.4g} mm"]
    if d.get("position") is None or d["position"][0] is None:
        return lines
    x, y = u["position_mm"]
    lines.append(f"position     x = {x:.4g} mm, y = {y:.4g} mm")
    lines.append("force [N]    " + _row(u["contact_forces_N"]))
    lines.append("c [mm]       " + _row(u["contact_lengths_mm"]))
    lines.append(f"stop torques L = {_row(u['stop_torques_Nmm'][:1]).strip()} N*mm, R = {_row(u['stop_torques_Nmm'][1:]).strip()} N*mm   palm force {_row([u['palm_force_N']]).strip()} N")
    if u.get("stiffness_N_per_mm") is not None:
        k = u["stiffness_N_per_mm"]
        lines.append(f"K_g [N/mm]   [[{k[0][0]:.5g}, {k[0][1]:.5g}], [{k[1][0]:.5g}, {k[1][1]:.5g}]]   Q_k = {u['Q_k_N2_per_mm2']:.5g} N^2/mm^2")
    if u.get("holding_force_N"):
        lines.append("holding [N]  " + ", ".join(f"{k} {'unbounded' if v is None else f'{v:.4g}'}" for k, v in u["holding_force_N"].items()))
    return lines


class _NoDesign:
    """Stand-in design for :func:`physical_lines` (the design is not printed there)."""

    base = l1 = l2 = thickness = math.nan


def physical_columns(df, units: Units):
    """``df`` (a sweep table) with a physical twin of every dimensional column: ``radius_mm``,
    ``f1_N``, ``K_xx_N_per_mm``, ``Q_k_N2_per_mm2``, ``potential_Nmm``, ... (non-dimensional columns kept)."""
    out = df.copy()
    for col, kind in SWEEP_COLUMNS.items():
        if col in out.columns:
            out[f"{col}_{_TAGS[kind]}"] = out[col].astype(float) * SCALES[kind][1](units)
    return out


# ----------------------------------------------------------------------------- command line

#: Design flags that a design file replaces: (argparse dest, flag, value meaning "not given").
#: analyze/draw parse them as floats, sweep as strings.
DESIGN_FLAGS = (
    ("base", "--base", (None,)), ("rho", "--rho", (None,)), ("stops", "--stops", (None,)),
    ("stop_left", "--stop-left", (None,)), ("stop_right", "--stop-right", (None,)),
    ("l1", "--l1", (12.0, "12")), ("l2", "--l2", (12.0, "12")), ("thickness", "--thickness", (0.5, "0.5")),
    ("ka", "--ka", (0.0, "0")), ("kb", "--kb", (0.0, "0")), ("rho_slope", "--rho-slope", (0.0, "0")),
    *((f, "--" + f.replace("_", "-").replace("k-a", "ka").replace("k-b", "kb"), (None,)) for f in ("l1_right", "l2_right", "rho_right", "rho_slope_right", "k_a_right", "k_b_right")),
)


def radius_arg(text: str):
    """argparse type of ``--radius``: a plain number stays a float (units of r1); text with a unit
    (``50mm``, ``"5 cm"``) or a range is kept as a string for :func:`design_args` to convert."""
    try:
        return float(text)
    except ValueError:
        return text


def _check_no_design_flags(args) -> None:
    for dest, flag, unset in DESIGN_FLAGS:
        if hasattr(args, dest) and getattr(args, dest) not in unset:
            raise ValueError(f"invalid {flag}: the design comes from --design {args.design}; set {dest} in that file instead")


def _required(args, names) -> None:
    for name in names:
        if getattr(args, name) is None:
            raise ValueError(f"missing --{name}: required unless --design gives the design")


def design_args(args):
    """(Design, radius in r1, Units or None) of ``analyze``/``draw`` arguments.

    Without ``--design`` the flags are the design (units of r1, as always) and a radius with a
    unit is refused. With ``--design FILE`` the file is the design, the design flags must be
    left out, and the radius is ``--radius`` (a plain number: r1; with a unit: converted) or
    ``--radius-mm``.
    """
    units = None
    if args.design is not None:
        _check_no_design_flags(args)
        design, units = load_design(args.design)
    else:
        _required(args, ("base", "rho"))
        design = None
    if args.radius is not None and getattr(args, "radius_mm", None) is not None:
        raise ValueError("invalid --radius-mm: give --radius or --radius-mm, not both")
    if getattr(args, "radius_mm", None) is not None:
        if units is None:
            raise ValueError("invalid --radius-mm: needs --design (which gives r1); --radius is in units of r1")
        radius = float(args.radius_mm) / units.r1_mm
    elif args.radius is None:
        raise ValueError("missing --radius: the object radius (units of r1, or with a unit and --design)")
    else:
        radius = length(args.radius, "--radius", units)
    return design, radius, units


def sweep_args(args, fixed: dict, stops):
    """(radius, base, rho, stops, fixed, Units or None) of ``sweep`` arguments (see :func:`design_args`);
    with ``--design`` the design's values replace the flags, and ``--radius`` may carry units."""
    if args.design is None:
        _required(args, ("base", "rho"))
        return length_range(args.radius, "--radius", None), args.base, args.rho, stops, fixed, None
    _check_no_design_flags(args)
    design, units = load_design(args.design)
    d = {k: v for k, v in design._asdict().items() if v is not None}
    stops = (d.pop("stop_left"), d.pop("stop_right")) if "stop_left" in d else None
    radius = length_range(args.radius, "--radius", units)
    return radius, d.pop("base"), d.pop("rho"), stops, d, units


def render(args, d: dict, table: str, design, radius: float, units: Units | None) -> str:
    """What ``analyze`` prints: the JSON of ``d`` (with a ``units`` block when ``units``) or the
    table (with the physical lines below it)."""
    from gripdesign.io.json import dumps

    if args.json:
        if units is not None:
            d = dict(d, units=units_block(d, units, radius, design))
        return dumps(d)
    return table if units is None else "\n".join([table, *physical_lines(d, units, radius)])


def write_physical(df, units: Units, out, csv: bool):
    """Add the physical columns to a finished sweep and rewrite ``out`` (and its ``.csv``)."""
    df = physical_columns(df, units)
    df.to_parquet(out)
    if csv:
        df.to_csv(str(out)[: -len(".parquet")] + ".csv", index=False)
    return df
