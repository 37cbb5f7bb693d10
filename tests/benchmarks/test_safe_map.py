"""benchmarks/safe_map.py on three designs: its statuses against independent facts, its chunks resumed, its examples closed again.

The designs (O_r, b_r, rho): (12, 3, 1.8), which the complete model's own analysis does not hold
(no_grasp); (10, 6, 1), a four-point grasp kept from f = 1 down to f = 0.3; and (8.4, 12, 1.2),
kept at f = 1 and lost at 0.3 (it wraps; docs/dynamics.md's table), so one bisection brackets it.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mujoco")

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "benchmarks"))

import safe_map  # noqa: E402

import gripdesign as gd  # noqa: E402
from gripdesign.codes import Outcome  # noqa: E402

CASES = np.array([(12.0, 3.0, 1.8), (10.0, 6.0, 1.0), (8.4, 12.0, 1.2)])
LO, HI, ITER = 0.3, 1.0, 1


@pytest.fixture(scope="module")
def mapped(tmp_path_factory):
    folder = tmp_path_factory.mktemp("parts")
    rows, seconds = safe_map.run_chunks(CASES[:, 0], CASES[:, 1], CASES[:, 2], folder, chunk=2, log=lambda *a, **k: None, lo=LO, hi=HI, iterations=ITER)
    return folder, rows, seconds


def test_statuses_are_independent_facts(mapped):
    _, rows, seconds = mapped
    assert [r["status"] for r in rows] == ["no_grasp", "every_speed_safe", "found"] and seconds > 0
    outcome = np.asarray(gd.get_model("complete").analyze(gd.Design(base=CASES[:, 1], rho=CASES[:, 2]), CASES[:, 0]).outcome)
    assert list(outcome == Outcome.FAILED) == [True, False, False]  # the complete model's own analysis, its default closing
    assert rows[0]["factor"] is None and rows[0]["margin"] is None
    assert rows[1]["factor"] == LO and rows[1]["unsafe_factor"] is None and rows[1]["margin"] == pytest.approx(np.log10(HI / LO))
    f, u = rows[2]["factor"], rows[2]["unsafe_factor"]
    assert u == LO and f == pytest.approx(np.sqrt(LO * HI))  # one bisection of log f between the unsafe lo and the safe hi


def test_examples_closed_again_keep_or_lose_the_grasp(mapped):
    _, rows, _ = mapped
    ex = {e["why"]: e for e in safe_map.examples(rows, LO, HI)}
    assert set(ex) == {"no_grasp: at f = 1", "every_speed_safe: at f = 0.3", "found: at f_safe", "found: at the unsafe factor below it"}
    for why in ("every_speed_safe: at f = 0.3", "found: at f_safe"):
        assert ex[why]["matches_complete"] and ex[why]["outcome"] == "held", ex[why]
    assert not ex["found: at the unsafe factor below it"]["matches_complete"]
    assert ex["found: at the unsafe factor below it"]["damping_factor"] == LO and ex["found: at f_safe"]["damping_factor"] == rows[2]["factor"]
    assert ex["no_grasp: at f = 1"]["complete_outcome"] == "failed"
    classes, settled = safe_map.unsafe_ends(rows)  # the found design at its unsafe factor 0.3: it wraps (docs/dynamics.md)
    assert [c["count"] for c in classes.values()] == [1] and next(iter(classes)).startswith("wrapped:") and settled["designs"] == 0


def test_a_rerun_reads_the_chunks_and_counts_them(mapped, monkeypatch):
    folder, rows, seconds = mapped
    assert sorted(p.name for p in folder.glob("*.json")) == ["0000.json", "0001.json"]
    monkeypatch.setattr(safe_map, "safe_points", lambda *a, **k: pytest.fail("a finished chunk was searched again"))
    again, t = safe_map.run_chunks(CASES[:, 0], CASES[:, 1], CASES[:, 2], folder, chunk=2, lo=LO, hi=HI, iterations=ITER)
    assert again == rows and t == pytest.approx(seconds)
    c = safe_map.counts(rows, [12.0, 10.0, 8.4])
    assert c["all"] == {"found": 1, "every_speed_safe": 1, "no_speed_saves": 0, "no_grasp": 1} and c["10"]["every_speed_safe"] == 1
    assert json.loads((folder / "0001.json").read_text())["rows"] == rows[2:]
