"""What one call of an exported kernel costs on the host, beside the jitted function (issue #15).

    python benchmarks/kernel_calls.py [--lanes 64] [--calls 200]

A closing pool calls its burst kernel hundreds of times on the full study grid, and every warm
``gripdesign analyze`` call goes through exported kernels (``gripdesign/_aot.py``). Three ways to
call the same compiled program are timed in this process on the complete model's rest check
(:func:`gripdesign._complete.after_rest_check`, ``--lanes`` closings, real rest states of the
study grid) and on a trivial kernel of the same pytree (the call's fixed cost):

- ``jit``: the jitted function itself (traced in every process: the floor);
- ``export, eager``: ``Exported.call`` outside ``jit``, as ``_aot.call`` did until 2026-12-17;
- ``export, jitted``: ``jax.jit(Exported.call)``, memoized per kernel, as ``_aot.call`` does now.

Compile and first calls are excluded (each is called once first).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np


def _per_call(fn, args, calls):
    import jax

    jax.block_until_ready(fn(*args))
    t = time.perf_counter()
    for _ in range(calls):
        jax.block_until_ready(fn(*args))
    return (time.perf_counter() - t) / calls * 1e3


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lanes", type=int, default=64)
    ap.add_argument("--calls", type=int, default=200)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    if not 1 <= args.lanes <= 4096 or not 1 <= args.calls <= 100000:
        ap.error("--lanes must be in 1..4096 and --calls in 1..100000")

    import jax
    import jax.numpy as jnp
    from jax import export

    jax.config.update("jax_enable_x64", True)
    import gripdesign as gd
    from gripdesign import _complete as C
    from gripdesign._analyze import broadcast_inputs

    n = args.lanes
    rng = np.random.default_rng(0)
    design = gd.Design(base=rng.choice(np.arange(2.0, 15.0), n), rho=rng.choice(np.arange(5, 21) / 10, n))
    radius = rng.choice(np.arange(40, 121, 2) / 10, n)
    # rest states to check: the closings' own end points
    a = C.analyze_complete(design, radius)
    d = gd.Design(*(np.broadcast_to(np.asarray(f, float), (n,)).copy() for f in broadcast_inputs(design, radius)[0]))
    q = np.concatenate([a.theta, a.position], 1)
    lam = np.concatenate([a.link_forces, np.asarray(a.palm_force)[:, None], a.stop_torques], 1)
    opt = C.CompleteOptions()
    # each a closing at rest after phase 1, its nudge waiting on the check (built from closing_init, so new fields follow)
    state = jax.tree_util.tree_map(np.asarray, jax.vmap(lambda q, lam: C.closing_init(q, opt)._replace(phase=jnp.asarray(2), lam=lam, status=jnp.asarray(C.AT_NUDGE, jnp.int32)))(q, lam))
    check = jax.jit(jax.vmap(lambda st, d, r: C.after_rest_check(st, d, r, opt)))
    trivial = jax.jit(lambda st, d, r: jax.tree_util.tree_map(lambda x: x + 1, (st, d, r)))
    rows = []
    for name, fn in (("rest check", check), ("trivial", trivial)):
        ex = export.export(fn)(state, d, radius)
        eager, jitted = ex.call, jax.jit(ex.call)
        row = dict(kernel=name, lanes=n, jit_ms=_per_call(fn, (state, d, radius), args.calls))
        row["export_eager_ms"] = _per_call(eager, (state, d, radius), args.calls)
        row["export_jitted_ms"] = _per_call(jitted, (state, d, radius), args.calls)
        row["jit_again_ms"] = _per_call(fn, (state, d, radius), args.calls)  # the floor, measured twice around the others
        rows.append(row)
        print(f"{name:10s} {n} lanes: jit {row['jit_ms']:.3f} / {row['jit_again_ms']:.3f} ms, export eager {row['export_eager_ms']:.3f} ms, "
              f"export jitted {row['export_jitted_ms']:.3f} ms a call")
    if args.json:
        print(json.dumps(rows))


if __name__ == "__main__":
    main()
