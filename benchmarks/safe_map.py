"""Study 7's map: the safe closing speed at the five study radii over the study's (rho, b_r) grid.

    python benchmarks/safe_map.py [--quick] [--chunk N] [--threads N] [--lo F] [--hi F] [--iterations K]

Runs :func:`gripdesign.safe_closing` (the lightest damping factor f in [lo, hi] on
``QUASI_STATIC`` at which the closing still ends in the complete model's grasp) at every point
of study 7's grid: the radii ``Grids.qk_radii`` (4, 6, 8, 10, 12) x b_r 2..14 step 1 x rho
0.5..2.0 step 0.1, no stops (1040 searches), with the defaults of ``gripdesign reproduce
--studies 7`` (lo 0.01, hi 1, 4 bisections). ``--quick``: 6 designs at O_r = 8, a coarser range.
Chunks of ``--chunk`` designs are written as they finish to ``benchmarks/results/partial/`` (a
rerun resumes). Then one closing per example is run again: the first design of each status (at
f_safe, and for ``found`` also at the unsafe factor below it), and every design that no speed
saves at f = hi (why it is lost: its dynamic outcome and grasp), and every ``found`` design at its unsafe factor
(how it is lost just below f_safe, counted by class; those still moving at t_max closed once more with t_max =
1000). Writes
``benchmarks/results/safe_map_<mode>.json`` (the per-design answers, the counts per status per
radius, the wall time, the machine) and, in full mode, ``docs/figures/safe_map_r<R>.png`` (the map
per radius) and ``docs/figures/safe_examples.png`` (one end state per class).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import record  # noqa: E402

import gripdesign as gd  # noqa: E402
from gripdesign.dynamics import QUASI_STATIC, SAFE_STATUSES, ClosingOutcome, RestCriteria, simulate_closing  # noqa: E402
from gripdesign.studies.dynamic import STUDY7_SEARCH, grid_points, safe_points, study7_grid  # noqa: E402

FIGURES = record.RESULTS.parents[1] / "docs" / "figures"
QUICK = dict(radii=[8.0], bases=[4.0, 10.0], rhos=[0.8, 1.2, 1.6], lo=0.1, hi=1.0, iterations=2)
COLUMNS = ("radius", "base", "rho", "status", "factor", "unsafe_factor", "margin", "complete_outcome")


def run_chunks(radius, base, rho, part_dir, chunk, log=print, only_done: bool = False, **kwargs) -> list:
    """(the per-design rows (dicts) of :func:`safe_points` over the points, the seconds of every chunk summed), ``chunk``
    designs at a time, each chunk written to ``part_dir`` as it finishes (with its seconds) and read back on a rerun
    (``only_done``: the chunks written so far, nothing searched)."""
    rows, t_run, t_all = [], 0.0, 0.0
    for k, lo in enumerate(range(0, len(radius), chunk)):
        f = part_dir / f"{k:04d}.json"
        if f.exists():
            done = json.loads(f.read_text())
            rows += done["rows"]
            t_all += done["seconds"]
            continue
        if only_done:
            continue
        sl = slice(lo, lo + chunk)
        t0 = time.perf_counter()
        df = safe_points(radius[sl], base[sl], rho[sl], **kwargs)
        dt = time.perf_counter() - t0
        t_run += dt
        t_all += dt
        part = [{c: (v if isinstance(v, str) else (None if not np.isfinite(v) else float(v))) for c, v in zip(COLUMNS, r)}
                for r in df[list(COLUMNS)].itertuples(index=False)]
        tmp = f.with_suffix(".tmp")
        tmp.write_text(json.dumps(dict(seconds=dt, rows=part)))
        tmp.replace(f)
        rows += part
        log(f"safe_map: {lo + len(part)}/{len(radius)} designs, {t_run:.0f} s this run", flush=True)
    return rows, t_all


def counts(rows, radii) -> dict:
    """{radius: {status: count}} and the totals."""
    out = {f"{r:g}": {s: sum(1 for x in rows if x["radius"] == r and x["status"] == s) for s in SAFE_STATUSES} for r in radii}
    out["all"] = {s: sum(c[s] for c in out.values()) for s in SAFE_STATUSES}
    return out


def examples(rows, lo, hi) -> list:
    """Closings run again: the first design of each status at its answer (found: also at the unsafe factor), and every
    design no speed saves at ``hi``. Returns dicts with the design, the factor, why it was run, and the end state."""
    picks = []
    for s in SAFE_STATUSES:
        first = next((x for x in rows if x["status"] == s), None)
        if first is None or s == "no_speed_saves":
            continue
        if s == "found":
            picks += [("found: at f_safe", first, first["factor"]), ("found: at the unsafe factor below it", first, first["unsafe_factor"])]
        else:
            picks.append((f"{s}: at f = {lo if s == 'every_speed_safe' else hi:g}", first, lo if s == "every_speed_safe" else hi))
    picks += [("no_speed_saves: at f = hi", x, hi) for x in rows if x["status"] == "no_speed_saves"]
    if not picks:
        return []
    res = simulate_closing(gd.Design(base=np.array([p[1]["base"] for p in picks]), rho=np.array([p[1]["rho"] for p in picks])),
                           np.array([p[1]["radius"] for p in picks]), damping_factor=np.array([p[2] for p in picks]))
    return [dict(why=why, radius=x["radius"], base=x["base"], rho=x["rho"], damping_factor=float(f), complete_outcome=x["complete_outcome"],
                 outcome=gd.CLOSING_OUTCOMES[int(res.outcome[i])], grasp=str(res.grasp[i]), contact_mode=str(res.contact_mode[i]),
                 matches_complete=bool(res.matches_complete[i]), position=[float(v) for v in res.position[i]], theta=[float(v) for v in res.theta[i]])
            for i, (why, x, f) in enumerate(picks)]


#: The longer ``t_max`` with which the designs still moving at the unsafe factor are closed again.
LONG_T_MAX = 1000.0


def close_again(found, t_max=None):
    """The closings of the ``found`` rows at their unsafe factors (one batch; ``t_max``: RestCriteria's default if None)."""
    kw = {} if t_max is None else dict(limits=RestCriteria(t_max=t_max))
    return simulate_closing(gd.Design(base=np.array([x["base"] for x in found]), rho=np.array([x["rho"] for x in found])),
                            np.array([x["radius"] for x in found]), damping_factor=np.array([x["unsafe_factor"] for x in found]), **kw)


def settle(found, res) -> dict:
    """The designs of ``found`` still moving at t_max in ``res``, closed again at the same factor with t_max = LONG_T_MAX:
    how many end in the complete model's grasp then (their limit was the time to settle, not a lost grasp)."""
    idx = np.flatnonzero(np.asarray(res.outcome) == ClosingOutcome.NOT_AT_REST)
    if idx.size == 0:
        return dict(t_max=LONG_T_MAX, designs=0, matches_complete=0, outcomes={})
    again = close_again([found[i] for i in idx], LONG_T_MAX)
    names = [gd.CLOSING_OUTCOMES[int(o)] for o in again.outcome]
    return dict(t_max=LONG_T_MAX, designs=int(idx.size), matches_complete=int(np.sum(again.matches_complete & (again.outcome == ClosingOutcome.HELD))),
                outcomes={k: names.count(k) for k in sorted(set(names))})


def unsafe_ends(rows) -> tuple:
    """How the ``found`` designs end just below f_safe: each closed again at its unsafe factor (one batch), counted by
    the dynamic end (outcome:grasp, and whether it is the complete model's grasp name), with the first example; and
    :func:`settle` of those still moving. Returns (the classes, the settle dict)."""
    found = [x for x in rows if x["status"] == "found"]
    if not found:
        return {}, {}
    res = close_again(found)
    out: dict = {}
    for i, x in enumerate(found):
        grasp = str(res.grasp[i])
        key = f"{gd.CLOSING_OUTCOMES[int(res.outcome[i])]}:{grasp}" + (" (the complete model's grasp name)" if grasp == x["complete_outcome"] else "")
        c = out.setdefault(key, dict(count=0, example=dict(radius=x["radius"], base=x["base"], rho=x["rho"], damping_factor=x["unsafe_factor"],
                                                             complete_outcome=x["complete_outcome"], contact_mode=str(res.contact_mode[i]))))
        c["count"] += 1
    return dict(sorted(out.items(), key=lambda kv: -kv[1]["count"])), settle(found, res)


def draw(out, rows, grid, lo, hi, ex):
    """The map per radius and one end state per class, into docs/figures/."""
    import pandas as pd

    from gripdesign.studies.dynamic import draw_examples, draw_map

    df = pd.DataFrame(rows).astype({"factor": float, "unsafe_factor": float, "margin": float})
    paths = [draw_map(out / f"safe_map_r{r:g}.png", df, [r], grid[1], grid[2], lo, hi) for r in grid[0]]
    classes = {}
    for e in ex:  # the first of each status, and of each way no speed saves a grasp
        key = e["why"] + (f" ({e['outcome']}:{e['grasp']})" if e["why"].startswith("no_speed_saves") else "")
        classes.setdefault(key, e)
    drawn = [(f"{k}\n{e['outcome']}: {e['contact_mode'] or '-'}", e) for k, e in classes.items()]
    paths.append(draw_examples(out / "safe_examples.png", drawn, None, "Study 7: one dynamic closing per class (complete model's grasp kept or not)"))
    return paths


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--chunk", type=int, default=64)
    ap.add_argument("--threads", type=int, default=None, help="rollout threads (default: one per CPU)")
    ap.add_argument("--lo", type=float, default=None)
    ap.add_argument("--hi", type=float, default=None)
    ap.add_argument("--iterations", type=int, default=None)
    ap.add_argument("--out", default=None, help="the JSON file (default benchmarks/results/safe_map_<mode>.json)")
    ap.add_argument("--no-figures", action="store_true")
    ap.add_argument("--summary-only", action="store_true", help="summarize the chunks written so far (whole radii first: the grid's order)")
    args = ap.parse_args(argv)
    mode = "quick" if args.quick else "full"
    grid = (QUICK["radii"], QUICK["bases"], QUICK["rhos"]) if args.quick else study7_grid()
    base_kw = QUICK if args.quick else STUDY7_SEARCH
    lo, hi, iterations = (base_kw[k] if getattr(args, k) is None else getattr(args, k) for k in ("lo", "hi", "iterations"))
    radius, base, rho = grid_points(*grid)
    part_dir = record.RESULTS / "partial" / f"safe_map_{mode}_lo{lo:g}_hi{hi:g}_i{iterations}"
    part_dir.mkdir(parents=True, exist_ok=True)
    (part_dir.parent / ".gitignore").write_text("*\n")
    t0 = time.perf_counter()
    rows, t_chunks = run_chunks(radius, base, rho, part_dir, args.chunk, only_done=args.summary_only, lo=lo, hi=hi, iterations=iterations, threads=args.threads)
    t_map = time.perf_counter() - t0
    t1 = time.perf_counter()
    ex = examples(rows, lo, hi)
    lost_below, settled = unsafe_ends(rows)
    t_ex = time.perf_counter() - t1
    out = dict(grid=dict(radii=[float(r) for r in grid[0]], bases=[float(b) for b in grid[1]], rhos=[float(p) for p in grid[2]], stops=None,
                         points_total=len(radius), complete_run=len(rows) == len(radius)),
               lo=lo, hi=hi, iterations=iterations, dynamics=QUASI_STATIC._asdict(), designs=len(rows), counts=counts(rows, grid[0]),
               seconds_map=t_chunks, seconds_this_run=t_map, seconds_examples=t_ex, threads=args.threads, answers={c: [x[c] for x in rows] for c in COLUMNS}, examples=ex,
               unsafe_ends=lost_below, unsafe_settled=settled)
    path = record.write("safe_map", mode, out, out=args.out)
    print(f"safe_map: {len(rows)} designs in {t_chunks:.0f} s of chunks ({t_map:.0f} s this run) (+{t_ex:.0f} s of examples); wrote {path}")
    for r, c in out["counts"].items():
        print(f"  O_r {r:>4}: " + ", ".join(f"{s} {n}" for s, n in c.items()))
    if not args.quick and not args.no_figures:
        for p in draw(FIGURES, rows, grid, lo, hi, ex):
            print(f"drew {p}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
