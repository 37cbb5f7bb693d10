"""Object shapes from text: ``--object`` specs, polygon files and objects files (docs/objects.md).

A spec is ``shape:size:size...``::

    disc:R              a disc of radius R
    ellipse:A:B         semi-axes A (along the object's x) and B
    box:W:H             width and height (outer sizes)
    box:W:H:R           ... with corner radius R (also ``box:W:H:r=R``)
    polygon:FILE        a convex polygon's vertices from a TOML or CSV file (``:r=R`` rounds it,
                        ``:unit=mm`` gives the unit of a CSV file's numbers)

Each size is a plain number (units of r1, the model's unit) or a length with a unit
(``40mm``, ``"4 cm"``), which needs the design file's r1 (:class:`gripdesign.io.units.Units`).

A polygon file in TOML holds ``vertices = [[x, y], ...]`` (counter-clockwise), optionally
``unit = "mm"`` (the unit of those numbers) and ``corner_radius``; a CSV file holds one ``x, y``
pair a line (a first line that is not numbers is a header and skipped).

An objects file (TOML) lists objects, each a ``[[object]]`` table::

    [[object]]
    name = "cube"          # optional (default: its spec)
    shape = "box"          # disc, ellipse, box or polygon, or a whole spec: "box:40mm:40mm"
    width = "40 mm"
    height = "40 mm"
    corner_radius = "2 mm" # optional
    weight = 2.0           # optional, > 0 (default 1)
    required = true        # optional (default true): false marks an object a design may fail

with ``radius`` (disc), ``a``, ``b`` (ellipse), ``width``, ``height``, ``corner_radius`` (box),
``vertices`` (+ ``unit``) or ``file`` (a polygon file, relative to the objects file) and
``corner_radius`` (polygon). Every problem raises one ``ValueError`` line naming the field
(and the file), which the command line turns into exit status 2.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from gripdesign.io.units import Units, length, quantity, read_toml
from gripdesign.objects.shapes import SHAPE_NAMES, Box, Disc, Ellipse, Polygon, validate_object

#: Size fields of each shape, in the order a spec gives them (the optional ones last).
SIZES = {"disc": ("radius",), "ellipse": ("a", "b"), "box": ("width", "height", "corner_radius"), "polygon": ("corner_radius",)}
_ENTRY_KEYS = ("name", "shape", "weight", "required", "radius", "a", "b", "width", "height", "corner_radius", "vertices", "unit", "file")


class ObjectEntry(NamedTuple):
    """One object of an objects file: its ``name``, ``shape`` (a gripdesign shape, sizes in r1),
    ``weight`` (> 0) and whether it is ``required``."""

    name: str
    shape: Any
    weight: float = 1.0
    required: bool = True


def _shape_name(text: str, name: str) -> str:
    kind = text.strip().lower()
    if kind not in SHAPE_NAMES:
        raise ValueError(f"invalid {name}: unknown shape {text!r}; allowed shapes are {', '.join(SHAPE_NAMES)}")
    return kind


def parse_object(spec: str, units: Units | None = None, name: str = "--object", base: Path | None = None):
    """The shape of a spec (module docstring), validated; sizes in units of r1.

    ``name`` names the option in errors (``invalid --object width: ...``); ``base`` is the folder
    a polygon file's relative path starts from (the working directory by default).
    """
    parts = [p.strip() for p in str(spec).split(":")]
    kind = _shape_name(parts[0], name)
    args, options = [], {}
    for p in parts[1:]:
        key, eq, value = p.partition("=")
        if eq:
            if key.strip() not in ("r", "unit") or (key.strip() == "unit" and kind != "polygon"):
                raise ValueError(f"invalid {name}: unknown option {key.strip()!r} in {spec!r} (allowed: r=, and unit= for a polygon file)")
            options[key.strip()] = value.strip()
        else:
            args.append(p)
    if kind == "polygon":
        if len(args) != 1 or not args[0]:
            raise ValueError(f"invalid {name}: expected polygon:FILE (got {spec!r})")
        path = Path(args[0]) if base is None or Path(args[0]).is_absolute() else base / args[0]
        sizes = {"corner_radius": options["r"]} if "r" in options else {}
        return _polygon(load_polygon(path, units, name, options.get("unit")), sizes, units, name)
    fields = SIZES[kind]
    required = len(fields) - (kind == "box")
    if "r" in options:
        if kind != "box" or len(args) != 2:
            raise ValueError(f"invalid {name}: r= is a box's corner radius, box:W:H:r=R (got {spec!r})")
        args.append(options["r"])
    if not required <= len(args) <= len(fields):
        usage = {"disc": "disc:R", "ellipse": "ellipse:A:B", "box": "box:W:H or box:W:H:R"}[kind]
        raise ValueError(f"invalid {name}: expected {usage} (got {spec!r})")
    return _build(kind, dict(zip(fields, args)), units, name)


def _build(kind: str, sizes: dict, units: Units | None, name: str):
    values = {k: length(v, f"{name} {k}", units) for k, v in sizes.items()}
    obj = {"disc": Disc, "ellipse": Ellipse, "box": Box}[kind](**values)
    validate_object(obj, where=f"{name} ")
    return obj


def _polygon(vertices, sizes: dict, units: Units | None, name: str):
    r = length(sizes["corner_radius"], f"{name} corner_radius", units) if "corner_radius" in sizes else 0.0
    obj = Polygon(vertices, r)
    validate_object(obj, where=f"{name} ")
    return obj


def _scale(unit: str | None, name: str, units: Units | None) -> float:
    """The factor from a file's numbers to units of r1: 1 without a unit."""
    if unit is None:
        return 1.0
    if units is None:
        raise ValueError(f"invalid {name}: vertices in {unit!r} need --design (which gives r1); without a unit they are in units of r1")
    return quantity(f"1 {unit}", f"{name} unit", "length") / units.r1_mm


def load_polygon(path, units: Units | None = None, name: str = "--object", unit: str | None = None) -> np.ndarray:
    """Vertices (N, 2) in units of r1 from a TOML (``vertices``, ``unit``) or CSV polygon file."""
    p = Path(path)
    if p.suffix.lower() == ".toml":
        table = read_toml(p, name)
        bad = sorted(set(table) - {"vertices", "unit", "corner_radius"})
        if bad:
            raise ValueError(f"invalid {name}: unknown key {bad[0]!r} in {p} (allowed: vertices, unit, corner_radius)")
        if "corner_radius" in table:
            raise ValueError(f"invalid {name}: give a polygon file's corner radius in the spec (polygon:{p}:r=R), not in {p}")
        rows, unit = table.get("vertices"), table.get("unit", unit)
    else:
        try:
            lines = [ln.strip() for ln in p.read_text().splitlines() if ln.strip()]
        except OSError as exc:
            raise ValueError(f"invalid {name}: cannot read {str(p)!r} ({exc.strerror or exc})") from None
        rows = [ln.replace(";", ",").split(",") for ln in lines]
        if rows and not _numbers(rows[0]):
            rows = rows[1:]  # a header
    v = _vertex_array(rows, name, p)
    return v * _scale(unit, name, units)


def _numbers(row) -> bool:
    try:
        [float(x) for x in row]
        return True
    except (TypeError, ValueError):
        return False


def _vertex_array(rows, name: str, path) -> np.ndarray:
    if not isinstance(rows, list) or not rows or not all(isinstance(r, (list, tuple)) and len(r) == 2 and _numbers(r) for r in rows):
        raise ValueError(f"invalid {name} vertices in {path}: must be a list of [x, y] number pairs (counter-clockwise)")
    return np.array([[float(x), float(y)] for x, y in rows])


def load_objects(path, units: Units | None = None) -> list[ObjectEntry]:
    """The :class:`ObjectEntry` list of an objects file (module docstring), every shape validated."""
    table = read_toml(path, "--objects")
    where = f" in {path}"
    if set(table) != {"object"} or not isinstance(table["object"], list) or not table["object"]:
        raise ValueError(f"invalid objects file{where}: must hold a list of [[object]] tables and nothing else")
    out, names = [], set()
    for k, entry in enumerate(table["object"], 1):
        obj = _entry(entry, k, units, Path(path).parent, where)
        if obj.name in names:
            raise ValueError(f"invalid name of object {k}{where}: {obj.name!r} is used twice")
        names.add(obj.name)
        out.append(obj)
    return out


def _entry(entry: dict, k: int, units: Units | None, base: Path, where: str) -> ObjectEntry:
    label = f"object {k}"
    bad = sorted(set(entry) - set(_ENTRY_KEYS))
    if bad:
        raise ValueError(f"invalid key {bad[0]!r} of {label}{where}: allowed keys are {', '.join(_ENTRY_KEYS)}")
    if "shape" not in entry or not isinstance(entry["shape"], str):
        raise ValueError(f"missing shape of {label}{where}: one of {', '.join(SHAPE_NAMES)} or a spec such as 'box:40mm:25mm'")
    name = entry.get("name", entry["shape"] if ":" in entry["shape"] else label)
    if not isinstance(name, str):
        raise ValueError(f"invalid name of {label}{where}: must be a string (got {name!r})")
    label = f"object {k} ({name})"
    weight, required = entry.get("weight", 1.0), entry.get("required", True)
    if isinstance(weight, bool) or not isinstance(weight, (int, float)) or not (np.isfinite(weight) and weight > 0):
        raise ValueError(f"invalid weight of {label}{where}: must be a finite number > 0 (got {weight!r})")
    if not isinstance(required, bool):
        raise ValueError(f"invalid required of {label}{where}: must be true or false (got {required!r})")
    try:
        shape = _entry_shape(entry, units, base, f"{label}")
    except ValueError as exc:
        raise ValueError(f"{exc}{where}") from None
    return ObjectEntry(name, shape, float(weight), required)


def _entry_shape(entry: dict, units: Units | None, base: Path, label: str):
    text = entry["shape"]
    sizes = {key: entry[key] for key in ("radius", "a", "b", "width", "height", "corner_radius", "vertices", "unit", "file") if key in entry}
    if ":" in text:
        if sizes:
            raise ValueError(f"invalid {label} {sorted(sizes)[0]}: the spec {text!r} gives the sizes already")
        return parse_object(text, units, label, base)
    kind = _shape_name(text, f"{label} shape")
    allowed = set(SIZES[kind]) | ({"vertices", "unit", "file"} if kind == "polygon" else set())
    extra = sorted(set(sizes) - allowed)
    if extra:
        raise ValueError(f"invalid {label} {extra[0]}: a {kind} takes {', '.join(sorted(allowed))}")
    if kind != "polygon":
        for field in SIZES[kind]:
            if field not in sizes and field != "corner_radius":
                raise ValueError(f"missing {label} {field}: a {kind} needs {', '.join(f for f in SIZES[kind] if f != 'corner_radius')}")
        return _build(kind, sizes, units, label)
    if ("vertices" in sizes) == ("file" in sizes):
        raise ValueError(f"missing {label} vertices: a polygon needs vertices = [[x, y], ...] or file = \"...\" (one of them)")
    if "file" in sizes:
        v = load_polygon(base / sizes["file"], units, label, sizes.get("unit"))
    else:
        v = _vertex_array(sizes["vertices"], label, "the objects file") * _scale(sizes.get("unit"), label, units)
    return _polygon(v, sizes, units, label)


#: Keys of a design file's ``[object]`` table: the shape and its sizes (no name, weight or flag).
DESIGN_OBJECT_KEYS = ("shape", "radius", "a", "b", "width", "height", "corner_radius", "vertices", "unit", "file")


def design_object(path, units: Units | None = None):
    """The shape of the ``[object]`` table of the design file at ``path`` (sizes in units of r1), or None.

    The table holds ``shape`` and that shape's sizes as an objects file's entry does (module
    docstring; ``file`` is relative to the design file), each length with its unit and converted
    with the design's r1 (``units``). ``ValueError`` naming the field and the file otherwise.
    """
    table = read_toml(path).get("object")
    if table is None:
        return None
    where = f" in {path}"
    if not isinstance(table, dict):
        raise ValueError(f"invalid object{where}: must be one [object] table of {', '.join(DESIGN_OBJECT_KEYS)}")
    bad = sorted(set(table) - set(DESIGN_OBJECT_KEYS))
    if bad:
        raise ValueError(f"invalid key 'object.{bad[0]}'{where}: allowed keys are {', '.join(DESIGN_OBJECT_KEYS)}")
    if not isinstance(table.get("shape"), str):
        raise ValueError(f"missing object.shape{where}: one of {', '.join(SHAPE_NAMES)} or a spec such as 'box:40mm:25mm'")
    try:
        return _entry_shape(table, units, Path(path).parent, "object")
    except ValueError as exc:
        raise ValueError(f"{exc}{where}") from None
