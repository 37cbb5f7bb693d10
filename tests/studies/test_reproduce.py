"""Figures, the reproduce/draw/sweep commands and the exploration notebook (small grids)."""

import numpy as np
import pandas as pd
import pytest

from gripdesign.studies.reproduce import reproduce
from gripdesign.cli import main
from figcheck import assert_clean, saved_overlaps
from small_grids import SMALL
from notebook_run import run_notebook



@pytest.fixture(scope="module")
def figures(tmp_path_factory):
    out = tmp_path_factory.mktemp("figs")
    with pytest.MonkeyPatch.context() as mp:
        found = saved_overlaps(mp)
        paths = reproduce(out, SMALL, chunk_size=16, progress=False, log=lambda *_: None)
    return out, paths, found


def test_every_figure_and_table_written(figures):
    out, paths, _ = figures
    names = {p.name for p in paths}
    for k, stem in enumerate(["study1_max_radius", "study2_qk", "study3_immobilized", "study4_immobilized", "study5_configurations"], 1):
        assert f"{stem}.png" in names and f"{stem}.csv" in names
        png = out / f"{stem}.png"
        assert png.stat().st_size > 10_000
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_csv_shapes(figures):
    out, _, _ = figures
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


def test_no_figure_has_overlapping_text(figures):
    """Every figure of the six studies: no text runs into another or out of the figure."""
    _, paths, found = figures
    assert {p.name for p in paths if p.suffix == ".png"} <= set(found)
    assert_clean(found)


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


@pytest.mark.deep  # the explorer notebook end to end, in a kernel process of its own
def test_explore_notebook_runs(monkeypatch):
    run_notebook("explore.ipynb", monkeypatch)


@pytest.fixture(scope="module")
def both_models(tmp_path_factory):
    from gripdesign.studies.compare import reproduce_both

    out = tmp_path_factory.mktemp("both")
    with pytest.MonkeyPatch.context() as mp:
        found = saved_overlaps(mp)
        paths = reproduce_both(out, SMALL, chunk_size=16, progress=False, log=lambda *_: None)
    return out, paths, found


def test_both_models_figures_have_no_overlapping_text(both_models):
    """reproduce --model complete: both models' figures and the comparisons (studyK_compare.png)."""
    _, paths, found = both_models
    assert {p.name for p in paths if p.suffix == ".png"} <= set(found)
    assert_clean(found)


def test_reproduce_in_both_models(both_models):
    """reproduce --model complete: each study's files in both models, the comparisons, the summary;
    where both models immobilize the same four-contact vertex, the same holding force (docs/model.md
    section 9 reduces to sections 2-6 there)."""
    import json

    out, paths, _ = both_models
    names = {p.name for p in paths}
    for stem in ("study1_max_radius", "study2_qk", "study3_immobilized", "study4_immobilized", "study5_configurations"):
        for tag in ("", "_complete"):
            assert f"{stem}{tag}.png" in names and f"{stem}{tag}.csv" in names
    for k in (1, 2, 3, 4, 5):
        png = next(out.glob(f"study{k}_*compare.png"))
        assert png.stat().st_size > 10_000 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    s1, c1 = pd.read_csv(out / "study1_max_radius.csv"), pd.read_csv(out / "study1_max_radius_complete.csv")
    cmp1 = pd.read_csv(out / "study1_compare.csv").merge(s1, on=["base", "rho"]).merge(c1, on=["base", "rho"], suffixes=("", "_c"))
    floor = 6.0 - 2.0
    assert np.allclose(cmp1.difference, cmp1.max_radius_c.fillna(floor) - cmp1.max_radius.fillna(floor))
    cmp3 = pd.read_csv(out / "study3_immobilized_compare.csv")
    vertex = cmp3[(cmp3["class"] == 1) & cmp3.contact_mode.str.startswith("link1 + link2 + link3 + link4")]
    assert len(vertex) > 0
    np.testing.assert_allclose(vertex.H_min_complete, vertex.H_min_study, rtol=1e-8)
    # a lifted-link grasp immobilized by the complete model only (b_r = 9): the study calls it failed
    lifted = cmp3[cmp3["class"] == 3]
    assert len(lifted) > 0 and (lifted.outcome_study == "failed").all() and (lifted.H_min_complete > 0).all()
    summary = json.loads((out / "compare_summary.json").read_text())
    assert summary["study3"]["9"]["complete only"] == len(lifted[lifted.base == 9])
    s5 = pd.read_csv(out / "study5_configurations_complete.csv")
    assert len(s5) == 6 and s5.immobilized.sum() >= 2


def test_reproduce_model_flag_errors(tmp_path, capsys):
    assert main(["reproduce", "--model", "complete", "--studies", "6", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--studies" in err[0] and "1-5" in err[0]
    assert not (tmp_path / "x").exists()
