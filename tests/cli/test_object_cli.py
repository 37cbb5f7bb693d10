"""``analyze`` with a design file's ``[object]`` and with ``--object`` (gripdesign/cli/analyze.py).

A round object (a box with half its side as corner radius) from the file is the disc of that
radius: the same output as ``--radius``; flags override the file; bad input exits 2 with one line.
"""

import json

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
