"""The complete model's first call on a cold cache, with and without background compiles (issue #15).

    python benchmarks/cold_start.py [--cases grid,design,random1024] [--stops] [--repeat 1]
                                    [--baseline DIR] [--json PATH]

Each run is a new process with a fresh, empty ``GRIPDESIGN_CACHE_DIR`` (nothing compiled, nothing
exported) that calls ``gd.analyze_complete`` twice on the same batch: the first call (trace,
export, compile and run of every kernel) and the second (the steady run). A second process then
does the same on that folder, now warm (the ``warm`` rows: every kernel is loaded from it). The two modes
alternate, ``GRIPDESIGN_BACKGROUND_COMPILE=0`` (every kernel compiled when it is first called)
and ``1`` (``gripdesign._complete.prepare_kernels``: compiled ahead in a background thread), and
each run reports its process CPU time and which prepared kernels it called. The answers of the
two modes are compared leaf by leaf (they are the same programs).

``--baseline DIR`` (another checkout, e.g. ``git worktree add /tmp/base <commit>``) compares that
tree with this one instead, both with background compiles on (the default): per repeat the two
trees alternate (baseline first, then this tree first), cold then warm, and the grasps of the
two are compared leaf by leaf.

Cases: ``grid`` is study 1's full grid without stops (8528 points); ``design`` is one design
(O_r = 7.6, b_r = 8, rho = 1.3), what ``gripdesign analyze --model complete`` computes;
``random1024`` is 1024 points of the grid drawn with seed 0 (the issue's 1024 random designs).
``--stops`` gives every case stops 0.40/0.35.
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
CASES = ("grid", "design", "random1024")

CHILD = r"""
import json, os, sys, time
t0 = time.perf_counter()
import numpy as np, jax
import gripdesign as gd
from gripdesign import _aot
case, out, stops = sys.argv[1], sys.argv[2], sys.argv[4] == "1"
if case in ("grid", "random1024"):
    import pandas as pd
    ref = pd.read_csv(sys.argv[3])
    if case == "random1024":
        ref = ref.iloc[np.random.default_rng(0).choice(len(ref), 1024, replace=False)]
    design, radius = gd.Design(base=ref.base.values, rho=ref.rho.values), ref.radius.values
else:
    design, radius = gd.Design(base=8.0, rho=1.3), 7.6
if stops:
    design = design._replace(stop_left=0.4, stop_right=0.35)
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


def run(case: str, background: str, scratch: str, cache: str | None = None, stops: bool = False,
        package: str | None = None) -> tuple[dict, dict, str]:
    """One child process on ``cache`` (a new, empty folder if None); ``package``: the checkout whose
    gripdesign it imports (None: the installed one)."""
    cache = cache or tempfile.mkdtemp(prefix="cold-", dir=scratch)
    out = os.path.join(cache, "answers.npz")
    env = dict(os.environ, GRIPDESIGN_CACHE_DIR=cache, GRIPDESIGN_BACKGROUND_COMPILE=background, GRIPDESIGN_SERVER="0")
    env.pop("GRIPDESIGN_PROCESSES", None)
    if package:
        env["PYTHONPATH"] = package + os.pathsep + env.get("PYTHONPATH", "")
    res = subprocess.run([sys.executable, "-c", CHILD, case, out, REF, "1" if stops else "0"], env=env, capture_output=True,
                         text=True, cwd=scratch)
    if res.returncode != 0:
        sys.exit(f"cold_start: the {case} run (background {background}) failed:\n{res.stderr[-3000:]}")
    row = json.loads(res.stdout.strip().splitlines()[-1])
    with np.load(out) as f:
        return row, {k: f[k] for k in f.files}, cache


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cases", default=",".join(CASES), help="comma-separated, of: " + ", ".join(CASES))
    p.add_argument("--repeat", type=int, default=1, help="runs per mode and case (default 1)")
    p.add_argument("--stops", action="store_true", help="stops 0.40/0.35 in every case")
    p.add_argument("--baseline", default=None, help="another checkout to compare with this tree (background compiles on)")
    p.add_argument("--json", default=None, help="also write the rows to this file")
    a = p.parse_args()
    if a.baseline and not os.path.isfile(os.path.join(a.baseline, "gripdesign", "__init__.py")):
        print(f"cold_start: invalid --baseline {a.baseline!r}: must be a directory holding a gripdesign package", file=sys.stderr)
        sys.exit(2)
    cases = [c.strip() for c in a.cases.split(",") if c.strip()]
    bad = [c for c in cases if c not in CASES]
    if bad or not cases:
        print(f"cold_start: invalid --cases {a.cases!r}: must be a comma-separated list of {', '.join(CASES)}", file=sys.stderr)
        sys.exit(2)
    if a.repeat < 1:
        print(f"cold_start: invalid --repeat {a.repeat}: must be 1 or more", file=sys.stderr)
        sys.exit(2)
    rows = compare(cases, a.repeat, a.stops, os.path.abspath(a.baseline)) if a.baseline else modes(cases, a.repeat, a.stops)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=1)


def compare(cases, repeat: int, stops: bool, baseline: str) -> list[dict]:
    """Rows of the baseline checkout and this tree, alternated, cold then warm, background compiles on."""
    return measure(cases, repeat, stops, "tree", [("baseline", "1", baseline), ("this", "1", None)])


def modes(cases, repeat: int, stops: bool) -> list[dict]:
    """Rows of this tree with background compiles off and on, alternated, cold then warm."""
    return measure(cases, repeat, stops, "background compiles", [("off", "0", None), ("on", "1", None)])


def measure(cases, repeat: int, stops: bool, column: str, sides) -> list[dict]:
    """Each case run by both ``sides`` (name, GRIPDESIGN_BACKGROUND_COMPILE, package), in turn (the
    order flipped every other repeat), each cold then warm; their answers compared leaf by leaf."""
    rows = []
    with tempfile.TemporaryDirectory(prefix="gd-cold-") as scratch:
        for case in cases:
            answers = {}
            for i in range(repeat):
                for name, background, package in (sides if i % 2 == 0 else sides[::-1]):
                    cache = None
                    for cold in (True, False):
                        row, ans, cache = run(case, background, scratch, cache, stops, package)
                        row.update(case=case, side=name, background=background == "1", stops=stops, cache="cold" if cold else "warm")
                        rows.append(row)
                        print(f"{case:10s} {column} {name:8s} {row['cache']}  first {row['first_s']:6.2f} s  second {row['second_s']:6.2f} s  "
                              f"cpu {row['cpu_s']:6.1f} s  prepared {row['prepared_called']}/{row['prepared']} called", flush=True)
                        answers.setdefault(name, ans)
            first, second = (answers[name] for name, _, _ in sides)
            same = all(np.array_equal(first[k], second[k], equal_nan=True) for k in first)
            print(f"{case}: the answers of {column} {sides[0][0]} and {sides[1][0]} are {'identical' if same else 'DIFFERENT'}")
            rows.append({"case": case, "answers_identical": same})
    print(f"\n| case | {column} | cache | first call [s] | second call [s] | process CPU [s] | prepared kernels called |")
    print("|---|---|---|---:|---:|---:|---:|")
    for r in rows:
        if "first_s" in r:
            print(f"| {r['case']}{' (stops)' if r['stops'] else ''} | {r['side']} | {r['cache']} | {r['first_s']:.2f} | {r['second_s']:.2f} | "
                  f"{r['cpu_s']:.1f} | {r['prepared_called']}/{r['prepared']} |")
    return rows


if __name__ == "__main__":
    main()
