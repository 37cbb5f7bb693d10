"""A design file's ``[object]`` table (gripdesign/io/objects.py ``design_object``, docs/objects.md).

Each size in the file's units, divided by the file's r1 by hand here; every bad key or value one
``ValueError`` line naming the field and the file.
"""

import numpy as np
import pytest

import gripdesign as gd
from gripdesign.io.objects import design_object
from gripdesign.io.units import load_design

HAND = 'r1 = "8 mm"\ntension = "5 N"\nbase = "64 mm"\nrho = 1.3\nl1 = "96 mm"\nl2 = "96 mm"\nthickness = "4 mm"\n'


def _file(tmp_path, table):
    p = tmp_path / "hand.toml"
    p.write_text(HAND + table)
    return p


@pytest.mark.parametrize("table, want", [
    ('[object]\nshape = "box"\nwidth = "40mm"\nheight = "24 mm"\ncorner_radius = "2 mm"\n', gd.Box(5.0, 3.0, 0.25)),
    ('[object]\nshape = "box"\nwidth = "4 cm"\nheight = 3\n', gd.Box(5.0, 3.0, 0.0)),
    ('[object]\nshape = "ellipse"\na = "20 mm"\nb = "12 mm"\n', gd.Ellipse(2.5, 1.5)),
    ('[object]\nshape = "disc"\nradius = "30 mm"\n', gd.Disc(3.75)),
    ('[object]\nshape = "box:40mm:24mm:r=4mm"\n', gd.Box(5.0, 3.0, 0.5)),
])
def test_sizes_in_the_files_units(tmp_path, table, want):
    """Lengths with a unit are divided by r1 = 8 mm; a plain number is already in units of r1."""
    p = _file(tmp_path, table)
    design, units = load_design(p)  # the [object] table is no design field
    got = design_object(p, units)
    assert type(got) is type(want) and np.allclose(np.asarray(got, float), np.asarray(want, float), rtol=0, atol=1e-15)
    assert float(design.base) == 8.0


def test_polygon_vertices_and_file(tmp_path):
    """A polygon's vertices inline (with their unit) or from a CSV file beside the design file."""
    tri = np.array([[0.0, 0.0], [40.0, 0.0], [20.0, 30.0]])
    p = _file(tmp_path, '[object]\nshape = "polygon"\nvertices = [[0, 0], [40, 0], [20, 30]]\nunit = "mm"\ncorner_radius = "4 mm"\n')
    got = design_object(p, load_design(p)[1])
    assert np.allclose(got.vertices, tri / 8.0, atol=1e-15) and got.corner_radius == 0.5
    (tmp_path / "tri.csv").write_text("x, y\n" + "\n".join(f"{x}, {y}" for x, y in tri))
    p = _file(tmp_path, '[object]\nshape = "polygon"\nfile = "tri.csv"\nunit = "mm"\n')
    assert np.allclose(design_object(p, load_design(p)[1]).vertices, tri / 8.0, atol=1e-15)


def test_no_table_is_none(tmp_path):
    p = _file(tmp_path, "")
    assert design_object(p, load_design(p)[1]) is None


@pytest.mark.parametrize("table, line", [
    ('[object]\nshape = "box"\nwidth = "-40mm"\nheight = "24mm"\n', "invalid object width: must be a finite number > 0 (got -5.0)"),
    ('[object]\nshape = "tri"\n', "invalid object shape: unknown shape 'tri'; allowed shapes are disc, ellipse, box, polygon"),
    ('[object]\nshape = "box"\nwidth = "40mm"\n', "missing object height: a box needs width, height"),
    ('[object]\nshape = "ellipse"\na = 3\nb = 2\ncolour = "red"\n', "invalid key 'object.colour'"),
    ('[object]\nwidth = 3\n', "missing object.shape"),
    ('object = 3\n', "invalid object"),
    ('[object]\nshape = "box"\nwidth = "40 N"\nheight = 3\n', "invalid object width"),
    ('[object]\nshape = "disc"\nradius = 3\na = 2\n', "invalid object a: a disc takes radius"),
    ('[object]\nshape = "polygon"\nvertices = [[0, 0], [4, 4], [4, 0]]\n', "invalid object vertices: must be a convex polygon, counter-clockwise"),
])
def test_bad_tables(tmp_path, table, line):
    """One ValueError line that names the field and the file."""
    p = _file(tmp_path, table)
    with pytest.raises(ValueError) as exc:
        design_object(p, load_design(p)[1])
    msg = str(exc.value)
    assert msg.startswith(line) and str(p) in msg and "\n" not in msg, msg
