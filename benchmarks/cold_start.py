"""The complete model's first call on a cold cache, with and without background compiles (issue #15).

    python benchmarks/cold_start.py [--cases grid,design] [--repeat 1] [--json PATH]

Each run is a new process with a fresh, empty ``GRIPDESIGN_CACHE_DIR`` (nothing compiled, nothing
exported) that calls ``gd.analyze_complete`` twice on the same batch: the first call (trace,
export, compile and run of every kernel) and the second (the steady run). A second process then
does the same on that folder, now warm (the ``warm`` rows: every kernel is loaded from it). The two modes
alternate, ``GRIPDESIGN_BACKGROUND_COMPILE=0`` (every kernel compiled when it is first called)
and ``1`` (``gripdesign._complete.prepare_kernels``: compiled ahead in a background thread), and
each run reports its process CPU time and which prepared kernels it called. The answers of the
two modes are compared leaf by leaf (they are the same programs).

Cases: ``grid`` is study 1's full grid without stops (8528 points); ``design`` is one design
(O_r = 7.6, b_r = 8, rho = 1.3), what ``gripdesign analyze --model complete`` computes.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
REF = os.path.join(HERE, "..", "docs", "figures", "complete_vs_study_full.csv")
CASES = ("grid", "design")

CHILD = r"""
import json, os, sys, time
t0 = time.perf_counter()
import numpy as np, jax
import gripdesign as gd
from gripdesign import _aot
case, out = sys.argv[1], sys.argv[2]
if case == "grid":
    import pandas as pd
    ref = pd.read_csv(sys.argv[3])
    design, radius = gd.Design(base=ref.base.values, rho=ref.rho.values), ref.radius.values
else:
    design, radius = gd.Design(base=8.0, rho=1.3), 7.6
t_import = time.perf_counter() - t0
walls = []
for _ in range(2):
    t = time.perf_counter()
    a = gd.analyze_complete(design, radius)
    jax.block_until_ready(a.outcome)
    walls.append(time.perf_counter() - t)
_aot.wait_prepared()
cpu = os.times()
np.savez(out, **{f: np.asarray(getattr(a, f)) for f in ("outcome", "status", "closing_steps", "position", "holding_force", "stiffness", "potential")})
print(json.dumps({"import_s": t_import, "first_s": walls[0], "second_s": walls[1], "cpu_s": cpu.user + cpu.system,
                  "prepared": len(_aot.prepared()), "prepared_called": sum(c for _, c in _aot.prepared().values())}))
"""


def run(case: str, background: str, scratch: str, cache: str | None = None) -> tuple[dict, dict, str]:
    cache = cache or tempfile.mkdtemp(prefix="cold-", dir=scratch)
    out = os.path.join(cache, "answers.npz")
    env = dict(os.environ, GRIPDESIGN_CACHE_DIR=cache, GRIPDESIGN_BACKGROUND_COMPILE=background, GRIPDESIGN_SERVER="0")
    env.pop("GRIPDESIGN_PROCESSES", None)
    res = subprocess.run([sys.executable, "-c", CHILD, case, out, REF], env=env, capture_output=True, text=True, cwd=scratch)
    if res.returncode != 0:
        sys.exit(f"cold_start: the {case} run (background {background}) failed:\n{res.stderr[-3000:]}")
    row = json.loads(res.stdout.strip().splitlines()[-1])
    with np.load(out) as f:
        return row, {k: f[k] for k in f.files}, cache


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cases", default=",".join(CASES), help="comma-separated, of: " + ", ".join(CASES))
    p.add_argument("--repeat", type=int, default=1, help="runs per mode and case (default 1)")
    p.add_argument("--json", default=None, help="also write the rows to this file")
    a = p.parse_args()
    cases = [c.strip() for c in a.cases.split(",") if c.strip()]
    bad = [c for c in cases if c not in CASES]
    if bad or not cases:
        print(f"cold_start: invalid --cases {a.cases!r}: must be a comma-separated list of {', '.join(CASES)}", file=sys.stderr)
        sys.exit(2)
    if a.repeat < 1:
        print(f"cold_start: invalid --repeat {a.repeat}: must be 1 or more", file=sys.stderr)
        sys.exit(2)
    rows = []
    with tempfile.TemporaryDirectory(prefix="gd-cold-") as scratch:
        for case in cases:
            answers = {}
            for i in range(a.repeat):
                for background in (("0", "1") if i % 2 == 0 else ("1", "0")):
                    cache = None
                    for cold in (True, False):
                        row, ans, cache = run(case, background, scratch, cache)
                        row.update(case=case, background=background == "1", cache="cold" if cold else "warm")
                        rows.append(row)
                        print(f"{case:6s} {row['cache']} background={background}  first {row['first_s']:6.2f} s  second {row['second_s']:6.2f} s  "
                              f"cpu {row['cpu_s']:6.1f} s  prepared {row['prepared_called']}/{row['prepared']} called", flush=True)
                        answers.setdefault(background, ans)
            same = all(np.array_equal(answers["0"][k], answers["1"][k], equal_nan=True) for k in answers["0"])
            print(f"{case}: the two modes' answers are {'identical' if same else 'DIFFERENT'}")
            rows.append({"case": case, "answers_identical": same})
    print("\n| case | cache | background compiles | first call [s] | second call [s] | process CPU [s] | prepared kernels called |")
    print("|---|---|---|---:|---:|---:|---:|")
    for r in rows:
        if "first_s" in r:
            print(f"| {r['case']} | {r['cache']} | {'on' if r['background'] else 'off'} | {r['first_s']:.2f} | {r['second_s']:.2f} | {r['cpu_s']:.1f} | "
                  f"{r['prepared_called']}/{r['prepared']} |")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
