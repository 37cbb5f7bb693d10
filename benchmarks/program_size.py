"""Size and compile cost of gripdesign's largest programs, beside a baseline checkout (issue #19).

A cold process (a new user, a CI run) pays for each program it meets: tracing it (Python),
lowering it to StableHLO and compiling it with XLA. All three grow with the program's size,
which this counts as the primitives of its jaxpr, sub-jaxprs included (loop bodies, ``jit``
calls, custom-rule bodies). Each (checkout, case) runs in a fresh process with the persistent
cache off, so every compile is real. Reported per case: primitives, trace, lower and compile
wall seconds and the child's CPU seconds, at XLA's default level or ``-O0`` (the test suite's,
``tests/conftest.py``).

    python benchmarks/program_size.py [--baseline DIR] [--opt 0|default] [--json PATH]

``--baseline DIR`` is another checkout of the repository (``git worktree add /tmp/base <commit>``);
its package is imported from there (``PYTHONPATH``), so both columns come from the same run.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

CASES = ("analyze-16-stops", "analyze-16-asymmetric", "point-objectives-3", "complete-point-8")

CHILD = r"""
import json, sys, time, resource
import jax, jax.numpy as jnp, numpy as np
import gripdesign as gd
from gripdesign import _analyze as A, _complete as C, _optimize as O
from gripdesign._design import normalize
from gripdesign._equilibrium import SolverOptions
from jax.extend import core as jcore

def count(jaxpr):
    n = 0
    for e in jaxpr.eqns:
        n += 1
        for v in e.params.values():
            for x in (v if isinstance(v, (tuple, list)) else (v,)):
                if isinstance(x, jcore.ClosedJaxpr):
                    n += count(x.jaxpr)
                elif isinstance(x, jcore.Jaxpr):
                    n += count(x)
    return n

def batch(designs):
    ds = [normalize(d) for d in designs]
    return gd.Design(*[jnp.stack([jnp.asarray(getattr(d, f), jnp.float64) for d in ds]) for f in gd.Design._fields])

case = sys.argv[1]
rng = np.random.default_rng(0)
if case.startswith("analyze-16"):
    asym = case.endswith("asymmetric")
    d = batch([gd.Design(base=float(b), rho=float(p), stop_left=0.4, stop_right=0.35, l1_right=(11.0 if asym else None))
               for b, p in zip(rng.uniform(2, 14, 16), rng.uniform(0.5, 2, 16))])
    fn = jax.jit(lambda d, r: A._analyze_flat(d, r, SolverOptions(asymmetric=asym), True))
    args = (d, jnp.asarray(rng.uniform(4, 12, 16)))
elif case == "point-objectives-3":
    fn = O._point_objective_fn(SolverOptions(), 1.0, False, -9.2, 0.05).fn
    args = (batch([gd.Design(base=9.0, rho=0.9), gd.Design(base=9.0, rho=0.6), gd.Design(base=6.0, rho=1.0, k_a=0.01)]), jnp.asarray([8.0]))
elif case == "complete-point-8":
    d = batch([gd.Design(base=float(b), rho=float(p)) for b, p in zip(rng.uniform(4, 12, 8), rng.uniform(0.6, 1.8, 8))])
    r = jnp.asarray(rng.uniform(5, 10, 8))
    start = jax.vmap(C.default_start)(d, r)
    opts = C.CompleteOptions()
    fn = jax.jit(jax.vmap(lambda d, r, s: C.analyze_complete_point(d, r, s, opts)))
    args = (d, r, start)

def cpu():
    u = resource.getrusage(resource.RUSAGE_SELF)
    return u.ru_utime + u.ru_stime

out = {}
t, c = time.perf_counter(), cpu()
traced = fn.trace(*args)
out["trace_s"], out["trace_cpu_s"] = time.perf_counter() - t, cpu() - c
out["primitives"] = count(traced.jaxpr.jaxpr)
t, c = time.perf_counter(), cpu()
lowered = traced.lower()
out["lower_s"], out["lower_cpu_s"] = time.perf_counter() - t, cpu() - c
t, c = time.perf_counter(), cpu()
lowered.compile()
out["compile_s"], out["compile_cpu_s"] = time.perf_counter() - t, cpu() - c
print("RESULT " + json.dumps(out))
"""


def run_case(case: str, root: Path | None, opt: str) -> dict:
    env = dict(os.environ, GRIPDESIGN_CACHE="0", JAX_ENABLE_COMPILATION_CACHE="false")
    if opt == "0":
        env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + " --xla_backend_optimization_level=0").strip()
    if root is not None:
        env["PYTHONPATH"] = str(root) + os.pathsep + env.get("PYTHONPATH", "")
    cwd = root if root is not None else Path(__file__).resolve().parents[1]
    p = subprocess.run([sys.executable, "-c", CHILD, case], env=env, cwd=cwd, capture_output=True, text=True)
    for line in p.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[7:])
    return {"error": (p.stderr.strip().splitlines() or ["no output"])[-1]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--baseline", type=Path, help="another checkout of the repository, measured beside this one")
    ap.add_argument("--opt", choices=("0", "default"), default="0", help="XLA:CPU backend level (0: the test suite's)")
    ap.add_argument("--cases", default=",".join(CASES), help=f"comma-separated subset of {', '.join(CASES)}")
    ap.add_argument("--json", type=Path, help="write the results here")
    a = ap.parse_args(argv)
    cases = [c.strip() for c in a.cases.split(",") if c.strip()]
    bad = [c for c in cases if c not in CASES]
    if bad:
        print(f"invalid --cases: {bad[0]!r} is not one of {', '.join(CASES)}", file=sys.stderr)
        return 2
    if a.baseline is not None and not (a.baseline / "gripdesign" / "__init__.py").is_file():
        print(f"invalid --baseline: {a.baseline} is not a checkout of this repository (no gripdesign/__init__.py)", file=sys.stderr)
        return 2
    roots = {"this checkout": None} | ({f"baseline ({a.baseline})": a.baseline} if a.baseline else {})
    results = {}
    print("| case | checkout | primitives | trace [s] | lower [s] | compile [s] | CPU [s] |")
    print("|---|---|---:|---:|---:|---:|---:|")
    for case in cases:
        for label, root in roots.items():
            r = run_case(case, root, a.opt)
            results.setdefault(case, {})[label] = r
            if "error" in r:
                print(f"| {case} | {label} | error: {r['error']} | | | | |")
                continue
            cpu = r["trace_cpu_s"] + r["lower_cpu_s"] + r["compile_cpu_s"]
            print(f"| {case} | {label} | {r['primitives']:,} | {r['trace_s']:.1f} | {r['lower_s']:.1f} | {r['compile_s']:.1f} | {cpu:.1f} |", flush=True)
    if a.json:
        a.json.write_text(json.dumps({"opt": a.opt, "results": results}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
