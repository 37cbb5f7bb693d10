"""Study 8, what friction changes (docs/findings.md): the friction model on a grid at several mu, with and without stops.

    python benchmarks/friction_findings.py [--quick | --grid coarse | --grid study] [--checkpoint DIR] [--out PATH] [--figures DIR]

Runs :func:`gripdesign.studies.friction.friction_study`: the friction model on (radius, b_r, rho)
at mu = 0, 0.25, 0.5, 1.0 (mu_palm = mu), without stops and with stops 0.40/0.35, and the
smallest-mu map. ``--grid coarse`` (the default): O_r 4..12 step 0.5, b_r 2..14 step 2, rho
0.5..2.0 step 0.25 (833 points per setting); ``--grid study``: the study's grid (8528 points per
setting, about 700 s per setting on 2 cores); ``--quick``: a 16-point grid at mu 0 and 0.5.
Each (stops, mu) frame is kept in ``--checkpoint`` (default /tmp/gripdesign_friction_findings)
and reused. Writes ``benchmarks/results/friction_findings[_quick|_study].json`` and the figures
``friction_*.png`` into ``--figures`` (default docs/figures; with --quick: none unless given).
"""

from __future__ import annotations

import argparse
import json
import os
import time

HERE = os.path.dirname(os.path.abspath(__file__))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a 16-point grid at mu 0 and 0.5")
    ap.add_argument("--grid", choices=("coarse", "study"), default="coarse")
    ap.add_argument("--checkpoint", default="/tmp/gripdesign_friction_findings")
    ap.add_argument("--out", default=None)
    ap.add_argument("--figures", default=None)
    args = ap.parse_args(argv)
    from gripdesign.studies.friction import QUICK_GRIDS, STUDY_GRIDS, FrictionGrids, friction_study, write_figures
    from gripdesign.io.json import dumps

    grids = QUICK_GRIDS if args.quick else (STUDY_GRIDS if args.grid == "study" else FrictionGrids())
    tag = "_quick" if args.quick else ("_study" if args.grid == "study" else "")
    out = args.out or os.path.join(HERE, "results", f"friction_findings{tag}.json")
    t0 = time.perf_counter()
    summary, _, table = friction_study(grids, checkpoint=args.checkpoint, log=lambda m: print(f"[{time.perf_counter() - t0:6.0f} s] {m}", flush=True))
    summary["grid"] = "quick" if args.quick else args.grid
    summary["wall_s"] = time.perf_counter() - t0
    figures = args.figures or (None if args.quick else os.path.join(HERE, "..", "docs", "figures"))
    if figures:
        summary["figures"] = [os.path.basename(str(f)) for f in write_figures(figures, grids, summary, table)]
    with open(out, "w") as f:
        f.write(dumps(summary, indent=1))
    print(f"-> {out} ({summary['wall_s']:.0f} s)")
    json.loads(open(out).read())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
