"""``analyze`` with a design file's ``[object]`` and with ``--object`` (gripdesign/cli/analyze.py).

A round object (a box with half its side as corner radius) from the file is the disc of that
radius: the same output as ``--radius``; flags override the file; bad input exits 2 with one line.
"""

import json

import numpy as np

import pytest

from cli_run import run

HAND = 'r1 = "8 mm"\ntension = "5 N"\nbase = "64 mm"\nrho = 1.3\nl1 = "96 mm"\nl2 = "96 mm"\nthickness = "4 mm"\n'
ROUND_BOX = '[object]\nshape = "box"\nwidth = "64 mm"\nheight = "64 mm"\ncorner_radius = "32 mm"\n'  # the disc of radius 4 r1


def _files(tmp_path, table=ROUND_BOX):
    plain, with_object = tmp_path / "plain.toml", tmp_path / "hand.toml"
    plain.write_text(HAND)
    with_object.write_text(HAND + table)
    return str(plain), str(with_object)


def _json(argv):
    rc, out, err = run(argv)
    assert rc == 0, err
    return json.loads(out)


@pytest.mark.parametrize("model", ["study", "complete"])
def test_round_object_from_the_file_is_the_disc(tmp_path, model):
    """``--design hand.toml`` with a round [object] prints what ``--radius 4`` prints, for each model."""
    plain, hand = _files(tmp_path)
    got = _json(["analyze", "--design", hand, "--model", model, "--json"])
    want = _json(["analyze", "--design", plain, "--radius", "4", "--model", model, "--json"])
    assert got.pop("units")["source"] == hand and want.pop("units")["source"] == plain
    assert got == want


def test_flags_override_the_file(tmp_path):
    """``--radius`` and ``--object`` replace the file's [object]."""
    plain, hand = _files(tmp_path)
    want = _json(["analyze", "--design", plain, "--radius", "5", "--json"])
    for flag in (["--radius", "5"], ["--radius", "40mm"], ["--radius-mm", "40"], ["--object", "disc:40mm"], ["--object", "box:10:10:5"]):
        got = _json(["analyze", "--design", hand, *flag, "--json"])
        assert got["outcome"] == want["outcome"] and got["position"] == want["position"], flag


@pytest.mark.parametrize("table, line", [
    ('[object]\nshape = "box"\nwidth = "40 mm"\nheight = "24 mm"\n', "invalid --model: the [object] of {hand} takes --model complete (got study)"),
    ('[object]\nshape = "box"\nwidth = "-40 mm"\nheight = "24 mm"\n', "invalid object width: must be a finite number > 0 (got -5.0) in {hand}"),
    ('[object]\nshape = "cone"\n', "invalid object shape: unknown shape 'cone'; allowed shapes are disc, ellipse, box, polygon in {hand}"),
    ('[object]\nshape = "box"\nwidth = 3\nheight = 2\nmass = "3 g"\n', "invalid key 'object.mass' in {hand}: allowed keys are"),
])
def test_bad_object_table_exits_2(tmp_path, table, line):
    _, hand = _files(tmp_path, table)
    rc, out, err = run(["analyze", "--design", hand])
    lines = err.strip().splitlines()
    assert rc == 2 and out == "" and len(lines) == 1 and line.format(hand=hand) in lines[0], err


def test_draw_round_object_from_the_file_is_the_disc_drawing(tmp_path):
    """``draw --design hand.toml`` with a round [object] writes the very PNG that ``--radius 4`` writes."""
    plain, hand = _files(tmp_path)
    a, b = tmp_path / "a.png", tmp_path / "b.png"
    assert run(["draw", "--design", hand, "--out", str(a)])[0] == 0
    assert run(["draw", "--design", plain, "--radius", "4", "--out", str(b)])[0] == 0
    assert a.read_bytes() == b.read_bytes()


@pytest.mark.parametrize("argv, line", [
    (["--object", "box:-1:2"], "invalid --object width: must be a finite number > 0 (got -1.0)"),
    (["--object", "box:4:2", "--radius", "3"], "invalid --object: give --object or --radius, not both"),
    (["--object", "box:2e6:2"], "invalid --object: a drawing to scale needs an object within 1e+06 (units of r1) (got 2e+06)"),
    (["--object", "ellipse:3"], "invalid --object: expected ellipse:A:B (got 'ellipse:3')"),
])
def test_draw_bad_object_exits_2(tmp_path, argv, line):
    rc, out, err = run(["draw", "--base", "8", "--rho", "1", *argv, "--out", str(tmp_path / "x.png")])
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and lines[0].endswith(line), err
    assert not (tmp_path / "x.png").exists()


@pytest.mark.deep
def test_draw_box_as_it_lies(tmp_path, monkeypatch):
    """``draw --object box:6:3``: the complete model's grasp drawn with the box's outline at the
    grasp's pose, its rotation in the title, and no text that overlaps or leaves the figure."""
    from matplotlib.figure import Figure
    from matplotlib.patches import Polygon

    import gripdesign as gd
    from figcheck import assert_clean, saved_overlaps

    found, seen = saved_overlaps(monkeypatch), {}
    save = Figure.savefig

    def keep(fig, fname, *a, **kw):
        seen["fig"] = fig
        return save(fig, fname, *a, **kw)

    monkeypatch.setattr(Figure, "savefig", keep)
    out = tmp_path / "box.png"
    rc, _, err = run(["draw", "--base", "8", "--rho", "0.8", "--object", "box:6:3", "--out", str(out)])
    assert rc == 0 and out.stat().st_size > 0, err
    result = gd.analyze_complete(gd.Design(base=8.0, rho=0.8), gd.Box(6.0, 3.0))
    ax = seen["fig"].axes[0]
    outline = [p.get_xy() for p in ax.patches if isinstance(p, Polygon) and len(p.get_xy()) == 65][0][:-1]  # 4 corners x 16 points
    want = np.asarray(gd.object_outline(gd.Box(6.0, 3.0), np.array([*result.position, result.rotation])))
    assert np.allclose(outline, want, atol=1e-12)
    assert f"rotation {abs(np.degrees(float(result.rotation))):.1f} deg" in ax.get_title()  # this grasp lies flat: 0.0, unsigned
    assert_clean(found)
