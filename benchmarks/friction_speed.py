"""The friction model's speed against the complete model's, side by side in one process, on the study grid.

    python benchmarks/friction_speed.py [--quick] [--mus 0,0.5] [--sample 256] [--out PATH]

For each grid (no stops, stops 0.40/0.35; the study grid O_r 4..12 step 0.2, b_r 2..14 step 1,
rho 0.5..2.0 step 0.1: 8528 points, ``--quick``: every 16th point) it calls ``gd.analyze_complete``
and ``gd.analyze_friction`` at each mu of ``--mus`` twice each, one after the other: the first call
(compile, or the compile cache's load, included) and the steady second call are reported apart,
with the friction call split into its stages (the closing pools, the complete model's polish, the
holding LPs, the rest). At mu = 0 the friction model's outcomes and positions are compared with the
complete model's; at mu > 0 the batched route (``analyze_friction``) is compared with the reference
route, the kernel vmapped in one program per batch (``batched=False``), on ``--sample`` points spread
over the grid: outcomes, positions, angles and holding forces. The load average is recorded before
and after each grid. Writes ``benchmarks/results/friction_speed_<quick|full>.json``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections import defaultdict

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

import record  # noqa: E402

GRIDS = {"no_stops": None, "stops_0.40_0.35": (0.40, 0.35)}


def _grid(stops, every, mu=0.0):
    import gripdesign as gd
    from gripdesign.drivers.sweep.sources import grid

    g = grid("4:12:0.2", "2:14:1", "0.5:2.0:0.1")
    idx = np.arange(0, len(g["radius"]), every)
    left, right = stops if stops else (None, None)
    return gd.Design(base=g["base"][idx], rho=g["rho"][idx], stop_left=left, stop_right=right, mu=mu), g["radius"][idx]


def _rows(design, radius, rows):
    import gripdesign as gd

    return gd.Design(*(np.asarray(f)[rows] if np.ndim(f) else f for f in design)), radius[rows]


class StageClock:
    """Seconds spent in the friction route's stages (:mod:`gripdesign.models.friction.batched`), by wrapping them."""

    def __init__(self):
        import jax

        from gripdesign.models.friction import batched as B
        from gripdesign.models.friction.holding import HOLD_DIRECTIONS

        self.seconds = defaultdict(float)
        self.lps = 0

        def timed(name, fn):
            def run(*a, **k):
                t0 = time.perf_counter()
                try:
                    return fn(*a, **k)
                finally:
                    self.seconds[name] += time.perf_counter() - t0
            return run

        B.friction_closings = timed("closings", B.friction_closings)
        B.polish_ends = timed("polish", B.polish_ends)
        make = B._holding_kernel

        def holding(options):
            kernel = make(options)

            def run(*a):
                self.lps += int(a[1].shape[0]) * (HOLD_DIRECTIONS + 2)
                return timed("holding", lambda *b: jax.block_until_ready(kernel(*b)))(*a)
            return run

        B._holding_kernel = holding

    def reset(self):
        self.seconds.clear()
        self.lps = 0


def _call(fn, design, radius, **kw):
    import jax

    t0 = time.perf_counter()
    out = fn(design, radius, **kw)
    jax.block_until_ready(out.outcome)
    return out, time.perf_counter() - t0


def _gap(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    both = np.isfinite(a) & np.isfinite(b)
    return float(np.max(np.abs(a - b)[both])) if both.any() else 0.0


def compare(a, b) -> dict:
    """Outcomes equal, largest position, angle and holding differences of two friction results."""
    ho_a, ho_b = np.asarray(a.friction_holding), np.asarray(b.friction_holding)
    kind = lambda h: np.select([np.isnan(h), np.isinf(h), h == 0], [1, 2, 3], 0)  # noqa: E731  (NaN: an LP not converged)
    rel = np.abs(ho_a - ho_b) / np.maximum(1.0, np.abs(ho_b))
    both = np.isfinite(ho_a) & np.isfinite(ho_b) & (ho_a != 0) & (ho_b != 0)
    return dict(points=int(len(np.asarray(a.outcome))), outcomes_equal=int(np.sum(np.asarray(a.outcome) == np.asarray(b.outcome))),
                max_position_diff=_gap(a.position, b.position), max_theta_diff=_gap(a.theta, b.theta),
                positions_over_1e9=int(np.sum(np.nan_to_num(np.max(np.abs(np.asarray(a.position) - np.asarray(b.position)), axis=-1)) > 1e-9)),
                max_holding_rel_diff=float(rel[both].max()) if both.any() else 0.0,
                holding_kind_diffs=int(np.sum(kind(ho_a) != kind(ho_b))), holding_entries=int(ho_a.size))


def run_grid(name, stops, mus, every, sample, clock) -> dict:
    import gripdesign as gd

    out = dict(grid=name, stops=stops, load_before=list(os.getloadavg()))
    design, radius = _grid(stops, every)
    n = int(len(radius))
    c_first = _call(gd.analyze_complete, design, radius)[1]
    complete, c_steady = _call(gd.analyze_complete, design, radius)
    out.update(points=n, complete=dict(first=c_first, steady=c_steady, held=int(np.sum(np.asarray(complete.outcome) != gd.Outcome.FAILED)),
                                      closing_steps=int(np.sum(np.asarray(complete.closing_steps)))))
    out["friction"] = {}
    for mu in mus:
        d_mu = design._replace(mu=mu)
        f_first = _call(gd.analyze_friction, d_mu, radius)[1]
        clock.reset()
        f, f_steady = _call(gd.analyze_friction, d_mu, radius)
        stages = dict(clock.seconds)
        stages["rest"] = f_steady - sum(stages.values())
        row = dict(mu=mu, first=f_first, steady=f_steady, steady_ratio=f_steady / c_steady, stages=stages, holding_lps=clock.lps,
                   held=int(np.sum(np.asarray(f.outcome) != gd.Outcome.FAILED)), closing_steps=int(np.sum(np.asarray(f.closing_steps))))
        if mu == 0:
            row["against_complete"] = dict(outcomes_equal=int(np.sum(np.asarray(f.outcome) == np.asarray(complete.outcome))),
                                           max_position_diff=_gap(f.position, complete.position), max_theta_diff=_gap(f.theta, complete.theta))
        elif sample:
            rows = np.linspace(0, n - 1, min(sample, n)).astype(int)
            ds, rs = _rows(d_mu, radius, rows)
            ref, t_ref = _call(gd.analyze_friction, ds, rs, batched=False)
            new = _call(gd.analyze_friction, ds, rs)[0]
            row["against_reference"] = dict(compare(new, ref), reference_seconds_incl_compile=t_ref)
        out["friction"][str(mu)] = row
        print(name, row, flush=True)
    out["load_after"] = list(os.getloadavg())
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="every 16th point of the grid")
    p.add_argument("--mus", default="0,0.5")
    p.add_argument("--sample", type=int, default=256, help="points compared with the reference route at mu > 0 (0: none)")
    p.add_argument("--grids", default=",".join(GRIDS))
    p.add_argument("--out", default=None)
    args = p.parse_args(argv)
    mus = [float(m) for m in args.mus.split(",")]
    every = 16 if args.quick else 1
    clock = StageClock()
    grids = [run_grid(name, GRIDS[name], mus, every, args.sample, clock) for name in args.grids.split(",")]
    mode = "quick" if args.quick else "full"
    path = record.write("friction_speed", mode, dict(every=every, grids=grids), out=args.out)
    print(path)


if __name__ == "__main__":
    main()
