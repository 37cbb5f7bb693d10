"""notebooks/designer.ipynb end to end (a design file in mm and N, a sweep, a map, a drawing, a MuJoCo
check), and the one-line title cell of every notebook."""

import pytest

from notebook_run import NOTEBOOKS, output_text, run_notebook


def test_every_notebook_opens_with_a_one_line_title():
    nbformat = pytest.importorskip("nbformat")
    paths = sorted(NOTEBOOKS.glob("*.ipynb"))
    assert {p.name for p in paths} >= {"designer.ipynb", "explore.ipynb", "explorer.ipynb", "optimize.ipynb", "beyond.ipynb"}
    for path in paths:
        first = nbformat.read(path, as_version=4).cells[0]
        title = first.source.splitlines()[0]
        assert first.cell_type == "markdown" and title.startswith("# ") and len(title) > 10, path.name


@pytest.mark.deep  # the notebook in a kernel process of its own (its sweep reuses the chunk-16 program of the reproduce tests)
def test_designer_notebook_runs(monkeypatch):
    outputs = run_notebook("designer.ipynb", monkeypatch)
    text = output_text(outputs)
    assert "r1 = 8 mm, T = 5 N" in text and "b_r = 6" in text
    assert "grasps analysed" in text and "picked: palm" in text and "contact forces f1..f4 [N]" in text
    assert sum("image/png" in o.get("data", {}) for o in outputs) == 2  # the map and the drawing
    try:
        import mujoco  # noqa: F401
    except ImportError:
        assert "MuJoCo check skipped" in text
    else:
        assert "MuJoCo:" in text and "agree: True" in text
