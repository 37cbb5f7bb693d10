"""Render the benchmark tables from ``benchmarks/results/*.json`` into the documents.

    python benchmarks/report.py            # rewrite every block in place
    python benchmarks/report.py --check    # exit 1, naming each block that differs from the JSON

A block is the text between ``<!-- results:NAME -->`` and ``<!-- /results:NAME -->`` in
``benchmarks/README.md``, ``README.md`` or a docs page of :data:`DOCUMENTS`; only that text is rewritten.
A file without a given block is left alone. ``NAME`` is one of :data:`BLOCKS`. A block whose
results file is missing renders a line saying which command writes it.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path
from typing import Callable

sys.path.insert(0, str(Path(__file__).resolve().parent))

import record  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DOCUMENTS = (
    "benchmarks/README.md",
    "docs/performance.md",
    "README.md",
    "docs/processes.md",
    "docs/dynamics.md",
    "docs/friction.md",
    "docs/safe_closing.md",
    "docs/friction_findings.md",
    "docs/objects.md",
)
GRIDS = {"no_stops": "no stops", "stops_0.40_0.35": "stops 0.40/0.35"}
MARKER = re.compile(r"(<!-- results:(?P<name>[\w-]+) -->\n)(?P<body>.*?)(<!-- /results:(?P=name) -->)", re.S)


class Results:
    """The results files of one folder, read once each."""

    def __init__(self, folder: Path):
        self.folder = Path(folder)
        self._cache: dict = {}

    def get(self, name: str, mode: str | None) -> dict | None:
        key = (name, mode)
        if key not in self._cache:
            self._cache[key] = record.read(name, mode, self.folder)
        return self._cache[key]


def missing(command: str) -> str:
    return f"_No results yet: run `{command}`._"


def table(header: list, rows: list) -> str:
    """A markdown table; the first column left-aligned, the others right-aligned."""
    lines = ["| " + " | ".join(header) + " |", "|---|" + "---:|" * (len(header) - 1)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def secs(seconds: float) -> str:
    """Seconds with three decimals below 1 s, two below 10 s, one above."""
    return f"{seconds:.3f} s" if seconds < 1 else f"{seconds:.2f} s" if seconds < 10 else f"{seconds:.1f} s"


def rate(n: float, seconds: float) -> str:
    """``seconds`` and the rate ``n / seconds`` as ``1.23 s (4,567/s)``."""
    return f"{secs(seconds)} ({n / seconds:,.0f}/s)"


def machine_line(data: dict) -> str:
    """One line naming the machine, the dtype and the command mode of a results file."""
    m = data.get("machine") or {}
    parts = [f"{m['cpu_count']} cores" if m.get("cpu_count") else None, m.get("cpu") or None,
             f"jax {m['jax']}" if m.get("jax") else None, m.get("dtype"), f"mode `{data.get('mode')}`" if data.get("mode") else None]
    return "Machine: " + ", ".join(p for p in parts if p) + "."


def headline(res: Results) -> str:
    """The figures a user asks first: study grid throughput and speed-up, complete grid, warm analyze."""
    sweep, lat = res.get("sweep_throughput", "full"), res.get("latency", "full")
    if sweep is None:
        return missing("python benchmarks/sweep_throughput.py")
    rows = []
    for key, label in GRIDS.items():
        g = sweep["grids"][key]
        rows.append((f"study grid ({g['n']} designs), {label}: steady", rate(g["n"], g["gripdesign_s"]), f"{g['speedup']:,.0f}x"))
    for key, label in GRIDS.items():
        comp = (sweep.get("complete_shared") or sweep.get("complete") or {}).get("grids", {}).get(key)
        if comp is not None:
            procs = (sweep.get("complete_shared") or sweep["complete"])["processes"]
            rows.append((f"complete model, full grid, {label}: steady ({procs} processes)", rate(comp["n"], comp["gripdesign_s"]), "-"))
    if lat is not None and "analyze" in lat["results"]:
        a = lat["results"]["analyze"]
        rows.append(("`gripdesign analyze`, warm cache, own process", f"{a['warm']['seconds']:.2f} s", "-"))
        if "served" in a:
            rows.append(("`gripdesign analyze`, warm answer server", f"{a['served']['seconds']:.2f} s", "-"))
    return table(["what", "time (rate)", "speed-up over the SciPy baseline"], rows) + "\n\n" + machine_line(sweep)


def throughput(res: Results, mode: str = "full") -> str:
    """The study grid against the baseline: compile apart from the steady call, agreement."""
    d = res.get("sweep_throughput", mode)
    if d is None:
        return missing("python benchmarks/sweep_throughput.py" + (" --quick" if mode == "quick" else ""))
    rows = []
    for key, label in GRIDS.items():
        g, b = d["grids"][key], d["baseline"][key]
        rows.append((label, g["n"], f"{g['compile_s']:.2f} s", f"{g['first_call_s']:.2f} s", rate(g["n"], g["gripdesign_s"]),
                     f"{g['baseline_s']:.1f} s", f"{g['speedup']:,.1f}x", f"{b['agreement']:.4f} ({b['subsample']})"))
    rows.append(("both", d["n"], f"{d['compile_s']:.2f} s", "-", rate(d["n"], d["gripdesign_s"]), f"{d['baseline_s']:.1f} s",
                 f"{d['speedup']:,.1f}x", f"{d['agreement']:.4f}"))
    head = ["grid", "designs", "compile", "first call", "steady", "baseline (scaled)", "speed-up", "agreement (sample)"]
    return table(head, rows) + "\n\n" + machine_line(d)


def throughput_quick(res: Results) -> str:
    return throughput(res, "quick")


def float32(res: Results) -> str:
    """float32 against float64 on the study grid: steady time and outcome agreement."""
    d = res.get("sweep_throughput", "full")
    if d is None:
        return missing("python benchmarks/sweep_throughput.py")
    rows = []
    for key, label in GRIDS.items():
        g, f = d["grids"][key], d["float32"][key]
        rows.append((label, rate(g["n"], g["gripdesign_s"]), rate(g["n"], f["gripdesign_s"]),
                     f"{f['agreement_vs_float64']:.5f}", f["disagreements"]))
    return table(["grid", "float64 steady", "float32 steady", "outcome agreement", "designs that differ"], rows)


def scaling(res: Results) -> str:
    """Random designs in fixed-shape chunks: time, rate, recompiles, peak memory."""
    d = res.get("sweep_throughput", "full")
    if d is None:
        return missing("python benchmarks/sweep_throughput.py")
    rows = [(f"{r['n']:,}", "no stops" if r["stops"] == "none" else r["stops"], r["chunk"], rate(r["n"], r["seconds"]) + (" (extrapolated)" if r["extrapolated"] else ""),
             f"{r['compile_s']:.2f} s", r["recompiles_between_chunks"], f"{r['peak_rss_mb']:,.0f} MB") for r in d["scaling"]]
    return table(["designs", "stops", "chunk", "time (rate)", "compile", "recompiles", "peak RSS"], rows)


def complete_rows(part: dict) -> list:
    rows = []
    for key, label in GRIDS.items():
        g = part["grids"][key]
        rows.append((f"study grid, {label}: steady", rate(g["n"], g["gripdesign_s"])))
        rows.append((f"study grid, {label}: first call / compile", f"{g['first_call_s']:.2f} s / {g['compile_s']:.2f} s"))
    for r in part["scaling"]:
        rows.append((f"{r['n']:,} random designs, " + ("no stops" if r["stops"] == "none" else f"stops {r['stops']}"), rate(r["n"], r["seconds"]) + (" (extrapolated)" if r["extrapolated"] else "")))
    return rows


def complete(res: Results) -> str:
    """The complete model beside the study model: one process, and every call shared by two."""
    d = res.get("sweep_throughput", "full")
    if d is None or not d.get("complete"):
        return missing("python benchmarks/sweep_throughput.py")
    one = complete_rows(d["complete"])
    shared = complete_rows(d["complete_shared"]) if d.get("complete_shared") else [(r[0], "-") for r in one]
    procs = (d.get("complete_shared") or {}).get("processes", 2)
    rows = [(a[0], a[1], b[1]) for a, b in zip(one, shared)]
    return table(["rows", "complete model, 1 process", f"complete model, {procs} processes"], rows) + "\n\n" + machine_line(d)


def cell(row: dict | None) -> str:
    if row is None:
        return "-"
    return f"{row['seconds']:.2f}" + ("" if row["rc"] == 0 else f" (rc {row['rc']})")


def latency_table(results: dict) -> str:
    """One row per command: no cache, cold, warm (own process), warm other design, served."""
    base = results.get("import-gripdesign", {}).get("warm", {}).get("seconds")
    rows = []
    for res in results.values():
        other = cell(res.get("warm_other")) + (f" ({res['new_entries_other']} new entries)" if res.get("new_entries_other") else "")
        extra = f"{res['warm']['seconds'] - base:+.2f}" if base is not None and not res["command"].startswith("python -c") else "-"
        compile_s = f"{res['cold']['seconds'] - res['warm']['seconds']:.2f}" if "cold" in res and "warm" in res else "-"
        rows.append((f"`{res['command']}`", cell(res.get("no_cache")), cell(res.get("cold")), cell(res.get("warm")), compile_s, other,
                     extra, cell(res.get("served")), cell(res.get("served_other"))))
    head = ["command", "no cache [s]", "cold [s]", "warm, own process [s]", "cold - warm [s]", "warm, other design [s]",
            "warm - import [s]", "served [s]", "served, other design [s]"]
    return table(head, rows)


def latency(res: Results) -> str:
    d = res.get("latency", "full") or res.get("latency", "quick")
    if d is None:
        return missing("python benchmarks/latency.py")
    return latency_table(d["results"]) + "\n\n" + machine_line(d)


def dask(res: Results) -> str:
    """In-process against a local Dask cluster of 1 and 2 workers, steady throughput."""
    d = res.get("dask_scaling", "full")
    if d is None:
        return missing("python benchmarks/dask_scaling.py")
    rows = []
    for r in d["runs"]:
        label = "in-process" if r["mode"] == "in-process" else f"Dask, {r['workers']} worker{'s' if r['workers'] > 1 else ''}"
        start = f"{r['start_s']:.1f} s" if "start_s" in r else "-"
        same = "-" if "equal_to_in_process" not in r else ("yes" if r["equal_to_in_process"] else "NO")
        rows.append((label, rate(d["points"], r["seconds"]), f"{r['warmup_s']:.1f} s", start, same))
    return table(["run", "steady sweep (rate)", "warm-up", "cluster start", "same rows"], rows) + (
        f"\n\n{d['points']:,} points in chunks of {d['chunk_size']}, {d['bytes_per_row']:.1f} bytes per Parquet row. " + machine_line(d))


def second_run(res: Results) -> str:
    """The first, second and third whole-process complete-model sweep on a fresh cache."""
    d = res.get("second_run", None)
    if d is None:
        return missing("python benchmarks/second_run.py")
    rows = [(f"repeat {i + 1}", *(secs(s) for s in r["seconds"]), f"{r['seconds'][1] / r['seconds'][2]:.2f}") for i, r in enumerate(d["repeats"])]
    if "mean_seconds" in d:
        rows.append(("mean", *(secs(s) for s in d["mean_seconds"]), f"{d['mean_second_over_third']:.2f}"))
    head = ["", "first run", "second run", "third run", "second / third"]
    return table(head, rows) + f"\n\n`{d['command']}`, each run a new process on one fresh cache folder, {d['cpus']} cores."


def dynamic_speed(res: Results) -> str:
    """Dynamic closings per second: mujoco.rollout (1 and more threads) against MJX."""
    d = res.get("dynamic_speed", "quick")
    if d is None:
        return missing("python benchmarks/dynamic_speed.py --quick")
    rows = []
    for e in d["engines"]:
        label = f"rollout, {e['threads']} thread{'s' if e['threads'] > 1 else ''}" if e["engine"] == "rollout" else e["engine"].upper()
        first = f"{e['first_call_s']:.0f} s (compiling)" if "first_call_s" in e else "-"
        rows.append((label, f"{e['closings_per_s']:.2f}", f"{e['steps_per_s']:.2g}", first))
    return table(["engine", "closings per second", "steps per second", "first call"], rows) + (
        f"\n\n{d['n']} sampled designs, time step {d['timestep']}, t_max {d['t_max']:g}. " + machine_line(d))


def friction_identity(res: Results) -> str:
    """The friction model at mu = 0 against the complete model: equal outcomes, largest differences, steady times."""
    d = res.get("friction_identity", None)
    if d is None:
        return missing("python benchmarks/friction_identity.py")
    rows = []
    for g in d["grids"]:
        label = "no stops" if not g["stops"] else "stops " + "/".join(f"{v:.2f}" for v in g["stops"])
        t = g["seconds"]
        pts = f"{g['points']}" + ("" if g.get("every", 1) == 1 else f" (every {g['every']}th)")
        rows.append((label, pts, f"{g['outcomes_equal']}/{g['points']}", g["held"], f"{g['max_position_diff']:.1e}", f"{g['max_theta_diff']:.1e}",
                     f"{g['max_link_force_diff']:.1e}", f"{t['friction_steady']:.0f} s", f"{t['complete_steady']:.1f} s", f"{g['steady_ratio']:.0f}"))
    return table(["grid", "points", "outcomes equal", "held", "position", "angles", "link forces", "friction, steady", "complete, steady", "ratio"], rows)


def _friction_findings(res: Results):
    return res.get("friction_findings", None)


def _fmt_mu(v) -> str:
    return "-" if v is None else f"{v:.2f}"


def friction_findings(res: Results) -> str:
    """Study 8: per stop setting and mu, the points held and those friction gains, loses and changes against mu = 0."""
    d = _friction_findings(res)
    if d is None:
        return missing("python benchmarks/friction_findings.py")
    rows = []
    for sk, s in d["settings"].items():
        for mu, c in s["counts"].items():
            ex = c["examples"]
            show = lambda k: "; ".join(f"({e['radius']:g}, {e['base']:g}, {e['rho']:g})" for e in ex[k][:2]) or "-"  # noqa: E731
            both = lambda k: c[k] if c.get(f"{k}_overlapping") is None else f"{c[k]} ({c[k + '_overlapping']})"  # noqa: E731
            rows.append((sk, mu, f"{c['held']} (mu = 0: {c['held_frictionless']})", both("gained"), both("lost"), c["changed"], show("gained"), show("lost")))
    g = d["grids"]
    head = f"O_r {g['radii']}, b_r {g['bases']}, rho {g['rhos']}: {g['points']} points per row\n\n"
    return head + table(["stops", "mu", "held", "gained (fingers overlapping)", "lost (overlapping at mu = 0)", "changed", "gained, e.g. (O_r, b_r, rho)", "lost, e.g."], rows)


def friction_best_rho(res: Results) -> str:
    """Study 8: the rho of the longest grasp range per b_r, against mu (ties as lo-hi), no stops."""
    d = _friction_findings(res)
    if d is None:
        return missing("python benchmarks/friction_findings.py")
    best = d["settings"]["none"]["best_rho"]
    mus = list(best)
    rows = []
    for k, row in enumerate(best[mus[0]]):
        cells = []
        for mu in mus:
            r = best[mu][k]
            cells.append("-" if r["rho_lo"] is None else (f"{r['rho_lo']:g}" if r["rho_lo"] == r["rho_hi"] else f"{r['rho_lo']:g}-{r['rho_hi']:g}") + f" ({r['range']:g})")
        rows.append((f"{row['base']:g}", *cells))
    return table(["b_r"] + [f"mu = {m}: best rho (range)" for m in mus], rows)


def friction_holding(res: Results) -> str:
    """Study 8: H_min with friction against mu at the points the complete model immobilizes (stops)."""
    d = _friction_findings(res)
    if d is None:
        return missing("python benchmarks/friction_findings.py")
    rows = []
    for sk, s in d["settings"].items():
        h = s.get("holding")
        if not h:
            continue
        for r in h["per_mu"]:
            rows.append((sk, f"{r['mu']:g}", f"{r['held']}/{h['points']}", r["firm"], _fmt_h(r["Hf_min_q25"]), _fmt_h(r["Hf_min_median"]), _fmt_h(r["Hf_min_q75"])))
    return table(["stops", "mu", "held", "H_min > 0", "H_min, lower quartile [T]", "median", "upper quartile"], rows)


def _fmt_h(v) -> str:
    return "-" if v is None else f"{v:.4f}"


def friction_pad(res: Results) -> str:
    """Study 8: the smallest mu holding every radius of the pad range, over (b_r, rho)."""
    d = _friction_findings(res)
    if d is None or "pad_map" not in d:
        return missing("python benchmarks/friction_findings.py")
    p, g = d["pad_map"], d["grids"]
    from gripdesign.io.ranges import parse_range

    bases, rhos = parse_range(g["bases"], "base"), parse_range(g["rhos"], "rho")
    rows = [(f"{b:g}", *(_fmt_mu(v) for v in row)) for b, row in zip(bases, p["mu"])]
    head = f"O_r in {', '.join(f'{r:g}' for r in p['radii'])}; " + ", ".join(f"{k} {v}" for k, v in p["status"].items()) + "\n\n"
    return head + table(["b_r \\ rho"] + [f"{r:g}" for r in rhos], rows)


def shape_identity(res: Results) -> str:
    """Round shapes against the disc on the study grid: the public route bit for bit, the shape kernel's outcomes and largest differences."""
    d = res.get("shape_identity", None)
    if d is None:
        return missing("python benchmarks/shape_identity.py")
    pts = f"{d['points']}" + ("" if d.get("every", 1) == 1 else f" (every {d['every']}th)")
    routed = ", ".join(f"{k} {'bit-equal' if v else 'DIFFERENT'}" for k, v in d["routed_bit_equal"].items())
    rows = [(pts, routed, f"{d['outcomes_equal']}/{d['points']}", d["held"], d.get("mirror_images", 0), f"{d['max_position_diff']:.1e}",
             f"{d['max_link_force_diff']:.1e}", f"{d['shape_path_seconds']:.0f} s")]
    return table(["study grid points", "analyze_complete: Box(2R, 2R, R), Ellipse(R, R)", "shape kernel, Ellipse(R, R): outcomes equal", "held",
                  "mirror images", "position", "link forces", "shape kernel, compile and run"], rows)


def friction_speed(res: Results) -> str:
    """The friction model's steady call against the complete model's, side by side, with its stages and the reference check."""
    d = res.get("friction_speed", "full") or res.get("friction_speed", "quick")
    if d is None:
        return missing("python benchmarks/friction_speed.py")
    rows, checks = [], []
    for g in d["grids"]:
        label = "no stops" if not g["stops"] else "stops " + "/".join(f"{v:.2f}" for v in g["stops"])
        c = g["complete"]
        for f in g["friction"].values():
            st = f["stages"]
            rows.append((label, f"{f['mu']:g}", g["points"], f["held"], secs(c["steady"]), secs(f["steady"]), f"{f['steady_ratio']:.1f}",
                         secs(st.get("closings", 0)), secs(st.get("polish", 0)), f"{secs(st.get('holding', 0))} ({f['holding_lps']:,} LPs)",
                         secs(st.get("rest", 0)), f"{secs(max(c['first'] - c['steady'], 0))} / {secs(max(f['first'] - f['steady'], 0))}"))
            ref, same = f.get("against_reference"), f.get("against_complete")
            if same:
                checks.append(f"{label}, mu = 0, against the complete model: {same['outcomes_equal']}/{g['points']} outcomes equal, "
                              f"positions within {same['max_position_diff']:.1e}, angles {same['max_theta_diff']:.1e}")
            if ref:
                checks.append(f"{label}, mu = {f['mu']:g}: {ref['outcomes_equal']}/{ref['points']} outcomes equal, positions within "
                              f"{ref['max_position_diff']:.1e} ({ref['positions_over_1e9']} over 1e-9), angles {ref['max_theta_diff']:.1e}, "
                              f"holding forces {ref['max_holding_rel_diff']:.1e} relative where both are finite and nonzero, "
                              f"{ref['holding_kind_diffs']} of {ref['holding_entries']} entries of another kind (NaN, inf or 0)")
    loads = ", ".join(f"{g['load_before'][0]:.1f}-{g['load_after'][0]:.1f}" for g in d["grids"])
    text = table(["grid", "mu", "points", "held", "complete, steady", "friction, steady", "ratio", "closings", "polish", "holding LPs", "other",
                  "first call's extra: complete / friction"], rows)
    if checks:
        text += "\n\nThe friction model against the complete model (mu = 0), and its batched route against the reference route "
        text += "(the kernel vmapped in one program; mu > 0, on points spread over the grid):\n\n"
        text += "\n".join(f"- {c}" for c in checks)
    return text + f"\n\n1-minute load average before-after each grid: {loads}. " + machine_line(d)


#: (mode of benchmarks/results/dynamic_grid_<mode>.json, grid label, damping factor) of the dynamic grid runs.
DYNAMIC_GRIDS = (("nostops_d1", "no stops", 1.0), ("stops0.40-0.35_d1", "stops 0.40/0.35", 1.0), ("nostops_d0.5", "no stops", 0.5),
                 ("nostops_d0.3", "no stops", 0.3), ("nostops_d0.1", "no stops", 0.1))


def _grid_points(d: dict) -> str:
    g = d["grid"]
    return f"{d['points']}" if g.get("complete_run") else f"{d['points']} of {g.get('points_total', 8528)} (uniform random)"


def dynamic_grid(res: Results) -> str:
    """Dynamic closings on the study grid at each damping factor: the fraction in the complete model's grasp and the grasps lost."""
    if all(res.get("dynamic_grid", mode) is None for mode, _, _ in DYNAMIC_GRIDS):
        return missing("python benchmarks/dynamic_grid.py")
    rows = []
    for mode, label, f in DYNAMIC_GRIDS:
        d = res.get("dynamic_grid", mode)
        if d is None:
            stops = "" if mode.startswith("nostops") else " --stops 0.40/0.35"
            rows.append((label, f"{f:g}", missing(f"python benchmarks/dynamic_grid.py --damping {f:g}{stops}"), "", "", ""))
            continue
        o = d["outcomes"]
        rows.append((label, f"{f:g}", _grid_points(d), f"{100 * d['match_fraction']:.1f} %",
                     f"{d['grasps_lost']} of {d['complete_held']} ({100 * d['grasps_lost_fraction']:.1f} %)",
                     ", ".join(f"{k} {v}" for k, v in o.items() if v)))
    return table(["grid", "damping factor f", "points", "in the complete model's grasp", "quasi-static grasps lost", "dynamic outcomes"], rows)


def dynamic_classes(res: Results) -> str:
    """Every class of end state that is not the complete model's grasp, per grid run, with its count and first example."""
    rows = []
    for mode, label, f in DYNAMIC_GRIDS:
        classes = list(((res.get("dynamic_grid", mode) or {}).get("classes") or {}).items())
        shown = 5 if f == 1 else 2  # every class is in the JSON; the convergence runs list more here
        for key, c in classes[:shown]:
            e = c["example"]
            rows.append((f"{label}, f = {f:g}", key, c["count"], f"({e['radius']:g}, {e['base']:g}, {e['rho']:g}): {e['contact_mode'] or '-'}"))
        if len(classes) > shown:
            rest = classes[shown:]
            rows.append((f"{label}, f = {f:g}", f"{len(rest)} more classes (benchmarks/results/dynamic_grid_{mode}.json)", sum(c["count"] for _, c in rest), ""))
    if not rows:
        return missing("python benchmarks/dynamic_grid.py")
    return table(["run", "dynamic end : grasp vs the complete model", "count", "example (O_r, b_r, rho): contacts"], rows)


#: The bins of the lightest safe damping factor in the safe-map block: (upper end, label). The search's factors are
#: 10^(k/8) (0.01 .. 1, 4 bisections), so each upper end lies between two of them: 10^-1.5, 10^-1, 10^-0.5 and above.
SAFE_BINS = ((0.035, "f_safe <= 0.032"), (0.11, "0.032 < f_safe <= 0.1"), (0.35, "0.1 < f_safe <= 0.32"), (float("inf"), "f_safe > 0.32"))


def safe_map(res: Results) -> str:
    """Study 7's map per radius: the designs by status, those found binned by their lightest safe damping factor."""
    d = res.get("safe_map", "full")
    if d is None:
        return missing("python benchmarks/safe_map.py")
    a = d["answers"]
    rows = []
    for r in d["grid"]["radii"] + [None]:
        idx = [i for i, x in enumerate(a["radius"]) if r is None or x == r]
        if not idx:
            rows.append((f"{r:g}", "not run yet") + ("",) * (len(SAFE_BINS) + 3))
            continue
        st = [a["status"][i] for i in idx]
        found = [a["factor"][i] for i in idx if a["status"][i] == "found"]
        bins, lo = [], 0.0
        for hi, _ in SAFE_BINS:
            bins.append(sum(1 for f in found if lo < f <= hi))
            lo = hi
        rows.append(("all" if r is None else f"{r:g}", len(idx), st.count("no_grasp"), st.count("every_speed_safe"), *bins, st.count("no_speed_saves")))
    head = ["O_r", "designs", "no quasi-static grasp", f"safe at every tested speed (f = {d['lo']:g})"] + [b for _, b in SAFE_BINS] + [f"no speed saves (not even f = {d['hi']:g})"]
    g, threads = d["grid"], d["threads"] or d["machine"]["cpu_count"]
    part = "" if g.get("complete_run", True) else f"Partial: {d['designs']} of {g['points_total']} designs (the grid's order, whole radii first). "
    return table(head, rows) + (f"\n\n{part}b_r {d['grid']['bases'][0]:g}..{d['grid']['bases'][-1]:g} x rho {d['grid']['rhos'][0]:g}..{d['grid']['rhos'][-1]:g}, no stops; "
                                f"f searched in {d['lo']:g} .. {d['hi']:g}, {d['iterations']} bisections of log f; {secs(d['seconds_map'])} for the map "
                                f"({threads} rollout thread{'s' if threads > 1 else ''}). " + machine_line(d))


def safe_lost(res: Results) -> str:
    """The designs that no speed saves, with the dynamic closing's end at the slowest factor, and one row per class drawn."""
    d = res.get("safe_map", "full")
    if d is None:
        return missing("python benchmarks/safe_map.py")
    rows = [(f"({e['radius']:g}, {e['base']:g}, {e['rho']:g})", e["complete_outcome"], f"{e['damping_factor']:.3g}", f"{e['outcome']}: {e['grasp']}", e["contact_mode"] or "-")
            for e in d["examples"] if e["why"].startswith("no_speed_saves")]
    if not rows:
        rows = [("none", "", "", "", "")]
    return table(["(O_r, b_r, rho)", "complete model", "damping factor f", "dynamic end: grasp", "contacts"], rows)



def safe_below(res: Results) -> str:
    """How the designs with a safe factor end when closed at the unsafe factor just below it, by class."""
    d = res.get("safe_map", "full")
    if d is None or "unsafe_ends" not in d:
        return missing("python benchmarks/safe_map.py")
    rows = [(key, c["count"], f"({c['example']['radius']:g}, {c['example']['base']:g}, {c['example']['rho']:g}) at f = {c['example']['damping_factor']:.3g}: "
             f"{c['example']['contact_mode'] or '-'}") for key, c in d["unsafe_ends"].items()]
    st = d.get("unsafe_settled") or {}
    more = "" if not st.get("designs") else (f"\n\nThe {st['designs']} still moving at t_max, closed again at the same factor with t_max = {st['t_max']:g}: "
                                            f"{st['matches_complete']} end in the complete model's grasp (" + ", ".join(f"{k} {v}" for k, v in st["outcomes"].items()) + ").")
    return table(["dynamic end just below f_safe: grasp", "designs", "first example (O_r, b_r, rho): contacts"], rows) + more

#: block name -> renderer of the results folder
BLOCKS: dict[str, Callable[[Results], str]] = {
    "headline": headline, "throughput": throughput, "throughput-quick": throughput_quick, "float32": float32,
    "scaling": scaling, "complete": complete, "latency": latency, "dask": dask,
    "second-run": second_run, "dynamic-speed": dynamic_speed, "dynamic-grid": dynamic_grid, "friction-identity": friction_identity, "dynamic-classes": dynamic_classes,
    "safe-map": safe_map, "safe-lost": safe_lost, "safe-below": safe_below,
    "friction-findings": friction_findings, "friction-best-rho": friction_best_rho, "friction-holding": friction_holding, "friction-pad": friction_pad,
    "shape-identity": shape_identity,
    "friction-speed": friction_speed,
}


def render_text(text: str, res: Results) -> tuple[str, list]:
    """``text`` with every known block re-rendered, and the names of the blocks that changed.

    Raises KeyError on a block name without a renderer.
    """
    changed = []

    def sub(m):
        name = m.group("name")
        if name not in BLOCKS:
            raise KeyError(f"unknown results block {name!r} (known: {', '.join(BLOCKS)})")
        body = BLOCKS[name](res).rstrip("\n") + "\n"
        if body != m.group("body"):
            changed.append(name)
        return m.group(1) + body + m.group(4)

    return MARKER.sub(sub, text), changed


def run(root: Path, results: Path, check: bool) -> list:
    """Render (or with ``check`` compare) every document under ``root``; return ``file: block`` of the differences."""
    res = Results(results)
    diffs = []
    for rel in DOCUMENTS:
        path = root / rel
        if not path.is_file():
            continue
        text = path.read_text()
        new, changed = render_text(text, res)
        diffs += [f"{rel}: {name}" for name in changed]
        if changed and not check:
            path.write_text(new)
    return diffs


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="change nothing; exit 1 if a block differs from the JSON")
    ap.add_argument("--root", type=Path, default=ROOT, help="repository root holding the documents (default: this checkout)")
    ap.add_argument("--results", type=Path, default=None, help="results folder (default ROOT/benchmarks/results)")
    args = ap.parse_args(argv)
    try:
        diffs = run(args.root, args.results or args.root / "benchmarks" / "results", args.check)
    except KeyError as e:
        print(f"report: error: {e.args[0]}", file=sys.stderr)
        return 2
    for d in diffs:
        print(("differs from the JSON: " if args.check else "rendered: ") + d)
    return 1 if args.check and diffs else 0


if __name__ == "__main__":
    sys.exit(main())
