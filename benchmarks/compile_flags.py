"""Compile time of gripdesign's kernels with XLA:CPU's default fusion emitters and with the legacy
emitters that ``gripdesign/_xla.py`` selects, side by side in one run (issue #19).

Each (setting, kernel) is measured in a fresh process with the persistent cache off, so every
number is a real compile. Reported: wall and process-CPU seconds of ``lower`` and ``compile``
(CPU seconds are the cost on a shared 2-core machine; wall depends on the load), the run time of
the compiled kernel, and whether the outputs agree with XLA's defaults (to ``rtol`` = 1e-9).
The third setting is the test suite's (``tests/conftest.py``: -O0 on top of gripdesign's flag).

    python benchmarks/compile_flags.py [--out benchmarks/latest_compile_flags.json]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

SETTINGS = {
    "fusion emitters (XLA default)": {"GRIPDESIGN_XLA_TUNING": "0"},
    "legacy emitters (gripdesign)": {},
    "legacy emitters, -O0 (test suite)": {"XLA_FLAGS": "--xla_backend_optimization_level=0"},
}

#: One kernel per case: the 16-lane CLI program, a 4096-lane sweep chunk, jacfwd of analyze_point.
CHILD = r"""
import json, sys, time
import jax, jax.numpy as jnp, numpy as np
import gripdesign as gd
from gripdesign import _analyze as A
from gripdesign._design import normalize

case, out = sys.argv[1], sys.argv[2]
def timed(f):
    t, c = time.perf_counter(), time.process_time()
    r = f()
    return r, time.perf_counter() - t, time.process_time() - c

if case == "jacfwd":
    def outputs(base, rho, radius, d):
        a = gd.analyze_point(d._replace(base=base, rho=rho), radius)
        return jnp.stack([a.position[1], a.theta[0], a.Q_k, a.holding_force[3]])
    d = normalize(gd.Design(base=4.0, rho=1.6, stop_left=0.4, stop_right=0.35))
    fn, args = jax.jit(jax.jacfwd(outputs, argnums=(0, 1, 2))), (d.base, d.rho, jnp.asarray(7.0), d)
else:
    n = int(case)
    rng = np.random.default_rng(0)
    d0 = jax.tree_util.tree_map(np.asarray, normalize(gd.Design(base=8.0, rho=1.3)))
    d = gd.Design(*(np.broadcast_to(f, (n,)).copy() for f in d0))._replace(base=rng.uniform(0.5, 14, n), rho=rng.uniform(0.5, 2, n))
    r = rng.uniform(3, 14, n)
    fn, args = A._flat_kernel(A.specialize(gd.SolverOptions(), d.stop_left, d.stop_right), True), (d, r)
low, lw, lc = timed(lambda: fn.lower(*args))
comp, cw, cc = timed(lambda: low.compile())
jax.block_until_ready(comp(*args))
res, rw, rc = timed(lambda: jax.block_until_ready(comp(*args)))
# the grasp (every Analysis field but the candidate list, whose unselected slots are scratch), or the Jacobian
tree = res._replace(equilibria=None) if hasattr(res, "equilibria") else res
leaves = {str(i): np.asarray(x).tolist() for i, x in enumerate(jax.tree_util.tree_leaves(tree))}
json.dump(dict(lower_wall=lw, lower_cpu=lc, compile_wall=cw, compile_cpu=cc, run_wall=rw, run_cpu=rc, leaves=leaves), open(out, "w"))
"""


def measure(case: str, env_extra: dict) -> dict:
    env = dict(os.environ)
    env.pop("XLA_FLAGS", None)
    env.update(GRIPDESIGN_CACHE="0", **env_extra)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "r.json"
        subprocess.run([sys.executable, "-c", CHILD, case, str(out)], env=env, check=True)
        return json.loads(out.read_text())


def agree(a: dict, b: dict, rtol=1e-9) -> bool:
    """Every leaf equal to ``rtol`` relative (1e-12 absolute for entries that vanish), NaNs in the same places."""
    import numpy as np

    for k in a:
        x, y = np.asarray(a[k], dtype=float), np.asarray(b[k], dtype=float)
        if not np.allclose(x, y, rtol=rtol, atol=1e-12, equal_nan=True):
            return False
    return True


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(Path(__file__).with_name("latest_compile_flags.json")))
    ap.add_argument("--cases", default="16,4096,jacfwd")
    args = ap.parse_args()
    rows = []
    for case in args.cases.split(","):
        res = {name: measure(case, env) for name, env in SETTINGS.items()}
        base = next(iter(res.values()))["leaves"]
        for name, r in res.items():
            same = agree(base, r.pop("leaves"))  # against XLA's defaults
            rows.append(dict(kernel=case, setting=name, outputs_agree=same, **{k: round(v, 3) for k, v in r.items()}))
            print(f"{case:>7}  {name:30s} lower {r['lower_cpu']:6.2f} s cpu  compile {r['compile_wall']:6.2f} s wall "
                  f"{r['compile_cpu']:6.2f} s cpu  run {r['run_wall'] * 1e3:7.1f} ms  agree {same}", flush=True)
    Path(args.out).write_text(json.dumps(dict(cores=os.cpu_count(), rows=rows), indent=1))


if __name__ == "__main__":
    main()
