"""MuJoCo pushes on the complete model's immobilized grasps that are not four-contact vertices.

The study grid of study 1 (O_r 4..12 step 0.2, b_r 2..14, rho 0.5..2.0 step 0.1) with stops
0.40/0.35 on every design is analysed in the complete model; of its immobilized ``other_grasp``
points (a lifted link or a fingertip contact) a sample per contact mode (proportional, at least
2 each, ``numpy.random.default_rng(seed)``) goes through ``gripdesign validate``'s comparison:
the closing simulated from the open pose, the model's pose simulated, and every rest state pushed
in +x, -x, +y at ``--below`` and ``--above`` times the model's holding force H. A grasp agrees when
MuJoCo rests in the same contact set and position and no push gives way below H while every push
gives way above it (``gives_way``: the disc moves more than 2e-3 r1 or its contact set changes).

    python benchmarks/lifted_pushes.py [--n 60] [--below 0.5] [--above 1.5] [--out docs/figures/lifted_pushes.json]
"""

from __future__ import annotations

import argparse
import collections
import json
import time
from pathlib import Path

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=60, help="grasps to simulate (split over the contact modes)")
    ap.add_argument("--below", type=float, default=0.5)
    ap.add_argument("--above", type=float, default=1.5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    if args.n < 1:
        ap.error(f"invalid --n: must be an integer >= 1 (got {args.n})")
    if not (0 < args.below < 1 < args.above < float("inf")):
        ap.error(f"invalid --below/--above: need 0 < below < 1 < above, finite (got {args.below}, {args.above})")
    from gripdesign import _validate as V
    from gripdesign._gridmap import grid_cases

    t0 = time.perf_counter()
    cases = grid_cases(stops=(0.40, 0.35))  # study 1's grid, as `validate --grid --grid-stops 0.40 0.35`
    models = V.model_results(cases, "complete")
    lifted = [(c, m) for c, m in zip(cases, models) if m.get("immobilized") and m["outcome"] == "other_grasp"]
    by_mode = collections.defaultdict(list)
    for c, m in lifted:
        by_mode[m["contact_mode"]].append((c, m))
    rng = np.random.default_rng(args.seed)
    picked = []
    for mode, items in sorted(by_mode.items()):
        k = min(len(items), max(2, round(args.n * len(items) / len(lifted))))
        picked += [items[i] for i in rng.choice(len(items), k, replace=False)]
    t1 = time.perf_counter()
    settings = V.SimSettings(push_below=args.below, push_above=args.above)
    rows = []
    for c, m in picked:
        rec = V.compare_case(c, m, settings)
        pushes = rec["simulated"]["pushes"] or {}
        rows.append(dict(case=c, contact_mode=m["contact_mode"], holding_force=m["holding_force"], agree=rec["agree"], explanation=rec["explanation"],
                         pushes=pushes, model_pose_holds=rec["model_pose"]["holds"]))
    pushes = [(row, d, p) for row in rows for d, p in row["pushes"].items()]
    summary = dict(
        grid_points=len(cases), lifted_immobilized=len(lifted), modes={k: len(v) for k, v in sorted(by_mode.items())},
        simulated=len(rows), agree=sum(r["agree"] for r in rows), below=args.below, above=args.above,
        below_gives_way=sum(p["below"]["gives_way"] for _, _, p in pushes),
        above_holds=sum(p["above"] is not None and not p["above"]["gives_way"] for _, _, p in pushes),
        above_stays_but_contacts_change=sum(p["above"] is not None and p["above"]["gives_way"] and not p["above"]["moves"] for _, _, p in pushes),
        pushes=len(pushes), largest_displacement_below=max((p["below"]["displacement"] for _, _, p in pushes), default=None),
        model_seconds=round(t1 - t0, 1), simulation_seconds=round(time.perf_counter() - t1, 1),
    )
    print(json.dumps(summary, indent=1))
    for r in rows:
        if not r["agree"]:
            print("disagrees:", r["case"], r["explanation"])
    if args.out:
        Path(args.out).write_text(json.dumps(dict(summary=summary, cases=rows), indent=1))


if __name__ == "__main__":
    main()
