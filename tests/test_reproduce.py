"""Figures, the reproduce/draw/sweep commands and the exploration notebook (small grids)."""

from pathlib import Path

import pandas as pd
import pytest

from gripdesign._reproduce import Grids, reproduce
from gripdesign.cli import main

SMALL = Grids(radii="6:10:2", bases="4:9:5", rhos="0.8:1.6:0.4", qk_radii=(6.0, 8.0), qk_rhos="0.8:1.6:0.4", immobilized_bases=(9.0, 4.0))


@pytest.fixture(scope="module")
def figures(tmp_path_factory):
    out = tmp_path_factory.mktemp("figs")
    paths = reproduce(out, SMALL, chunk_size=16, progress=False, log=lambda *_: None)
    return out, paths


def test_every_figure_and_table_written(figures):
    out, paths = figures
    names = {p.name for p in paths}
    for k, stem in enumerate(["study1_max_radius", "study2_qk", "study3_immobilized", "study4_immobilized", "study5_configurations"], 1):
        assert f"{stem}.png" in names and f"{stem}.csv" in names
        png = out / f"{stem}.png"
        assert png.stat().st_size > 10_000
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_csv_shapes(figures):
    out, _ = figures
    s1 = pd.read_csv(out / "study1_max_radius.csv")
    assert len(s1) == 2 * 3 and {"base", "rho", "max_radius", "n_graspable", "max_radius_robust", "contiguous_max_radius", "n_fragile"} <= set(s1.columns)
    # hiding fragile grasps can only lower a design's largest radius
    assert (s1.max_radius_robust.fillna(0) <= s1.max_radius.fillna(0)).all()
    s2 = pd.read_csv(out / "study2_qk.csv")
    assert len(s2) == 2 * 3 and {"radius", "rho", "Q_k", "outcome"} <= set(s2.columns)
    s3 = pd.read_csv(out / "study3_immobilized.csv")
    assert len(s3) == 2 * 3 and {"base", "rho", "min_radius", "max_radius", "n_immobilized"} <= set(s3.columns)
    s4 = pd.read_csv(out / "study4_immobilized.csv")
    assert len(s4) == 3 and set(s4.base) == {6.0}
    s5 = pd.read_csv(out / "study5_configurations.csv")
    assert len(s5) == 6
    assert set(s5.outcome) == {"four_point", "five_point", "on_stop", "immobilized", "failed"}


def test_draw_command(tmp_path):
    out = tmp_path / "d.png"
    assert main(["draw", "--radius", "7", "--base", "4", "--rho", "1.6", "--stops", "0.40", "0.35", "--out", str(out)]) == 0
    assert out.stat().st_size > 10_000
    assert main(["draw", "--radius", "7", "--base", "4", "--rho", "1.6", "--out", str(tmp_path / "d.jpg")]) == 2
    assert main(["draw", "--radius", "-7", "--base", "4", "--rho", "1.6", "--out", str(out)]) == 2


def test_sweep_command(tmp_path, capsys):
    out = tmp_path / "s.parquet"
    assert main(["sweep", "--radius", "6:8:1", "--base", "6", "--rho", "1:1.2:0.2", "--out", str(out), "--csv", "--quiet", "--chunk-size", "16"]) == 0
    df = pd.read_parquet(out)
    assert len(df) == 6 and (tmp_path / "s.csv").exists()
    assert "6 points" in capsys.readouterr().out
    for bad, name in ((["--radius", "8:6:1"], "radius"), (["--radius", "6:8:0"], "radius"), (["--radius", "6:8:x"], "radius")):
        assert main(["sweep", *bad, "--base", "6", "--rho", "1", "--out", str(out)]) == 2
        assert name in capsys.readouterr().err


def test_explore_notebook_runs():
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    path = Path(__file__).resolve().parents[1] / "notebooks" / "explore.ipynb"
    nb = nbformat.read(path, as_version=4)
    nbclient.NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(path.parent)}}).execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if o.get("output_type") == "error"]
    assert not errors
