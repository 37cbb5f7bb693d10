"""Study 6, the stop-pair map: its tables against an independent per-design brute force,
the equal/unequal claim's bookkeeping, the files, and the --studies selection."""

import json

import numpy as np
import pandas as pd
import pytest

import gripdesign as gd
from gripdesign.studies.reproduce import STUDY_PAIRS, Grids, parse_studies, reproduce
from gripdesign.cli import main
from figcheck import assert_clean, saved_overlaps

TINY = Grids(radii="6:10:2", rhos="1.2:1.6:0.4", stop_bases=(4.0, 6.0), stops="0.3:0.6:0.15")


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("s6")
    with pytest.MonkeyPatch.context() as mp:
        found = saved_overlaps(mp)
        paths = reproduce(out, TINY, chunk_size=16, progress=False, log=lambda *_: None, studies=[6])
    return out, paths, found


def test_map_figure_has_no_overlapping_text(study):
    _, _, found = study
    assert set(found) == {"study6_stop_map.png"}
    assert_clean(found)


def _brute(base, rho, left, right, radii):
    """(count immobilized, smallest H_min among them) by analyze, one design at a time."""
    a = gd.analyze(gd.Design(base=base, rho=rho, stop_left=left, stop_right=right), radii)
    imm = np.asarray(a.outcome) == gd.OUTCOMES.index("immobilized")
    h = np.asarray(a.holding_force)[:, 3]
    return int(imm.sum()), (float(h[imm].min()) if imm.any() else np.nan)


def test_map_and_best_pairs_equal_brute_force(study):
    out, paths, _ = study
    assert {p.name for p in paths} == {"study6_stop_map.png", "study6_stop_pairs.csv", "study6_stop_map.csv", "study6_summary.json"}
    assert (out / "study6_stop_map.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    table = pd.read_csv(out / "study6_stop_map.csv")
    best = pd.read_csv(out / "study6_stop_pairs.csv")
    radii = np.array([6.0, 8.0, 10.0])
    stops = [0.3, 0.45, 0.6]
    pairs = [(a, b) for a in stops for b in stops] + list(STUDY_PAIRS)
    assert len(table) == 2 * 2 * len(pairs) and len(best) == 4
    for (base, rho), g in best.groupby(["base", "rho"]):
        counts = {p: _brute(base, rho, *p, radii) for p in pairs}
        for p, (n, h) in counts.items():
            row = table[(table.base == base) & (table.rho == rho) & np.isclose(table.stop_left, p[0]) & np.isclose(table.stop_right, p[1])].iloc[0]
            assert row.n_immobilized == n and row.immobilized_range == pytest.approx(2.0 * n)
            np.testing.assert_allclose(row.H_min_min, h, rtol=1e-9, equal_nan=True)
        top = max(n for n, _ in counts.values())
        r = g.iloc[0]
        assert r.widest_n == top and counts[(r.widest_left, r.widest_right)][0] == top
        # the firmest pair holds at least half the widest count, and no such pair holds harder
        enough = [h for n, h in counts.values() if n >= max(1, np.ceil(top / 2)) and np.isfinite(h)]
        if enough:
            assert r.firmest_H_min_min == pytest.approx(max(enough), rel=1e-12)
        for left, right in STUDY_PAIRS:
            assert r[f"study_{left:.2f}_{right:.2f}_range"] == pytest.approx(2.0 * counts[(left, right)][0])


def test_claim_bookkeeping(study):
    out, _, _ = study
    s = json.loads((out / "study6_summary.json").read_text())
    table = pd.read_csv(out / "study6_stop_map.csv")
    eq = np.isclose(table.stop_left, table.stop_right)
    claim = s["claim"]
    assert claim["equal"]["points"] == table.n_immobilized[eq].sum()
    assert claim["unequal"]["points"] == table.n_immobilized[~eq].sum()
    for k in ("equal", "unequal"):
        c = claim[k]
        assert sum(c["active_sets"].values()) == c["points"]
        if c["points"]:
            assert 0.0 <= c["frac_both_x_pos"] <= min(c["frac_H_plus_x_pos"], c["frac_H_minus_x_pos"]) <= 1.0
    assert set(s["best"]) == {"4", "6"}


def test_studies_selection():
    assert parse_studies("1-5") == (1, 2, 3, 4, 5)
    assert parse_studies("6,1,3") == (1, 3, 6)
    assert parse_studies("8") == (8,)  # study 8 (friction) runs when asked for
    for bad in ("0", "9", "1-9", "x", "", "1,,2"):
        with pytest.raises(ValueError, match="invalid --studies"):
            parse_studies(bad)


def test_cli_bad_studies_exit_2(tmp_path, capsys):
    assert main(["reproduce", "--out", str(tmp_path / "r"), "--studies", "9"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "invalid --studies" in err[0]
