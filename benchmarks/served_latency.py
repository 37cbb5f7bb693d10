"""Latency of a served ``gripdesign analyze`` (the warm answer server), this tree against a baseline tree.

    python benchmarks/served_latency.py --baseline DIR [--repeat 5]

``DIR`` is another checkout of gripdesign (e.g. ``git worktree add /tmp/base HEAD~1``). Each tree
runs through a console-script shim of its own (``gripdesign`` on PATH, as ``pip install`` makes
it) with ``PYTHONPATH`` set to the tree, its own temporary folder (so its own server) and one
shared compile cache: a first call answers itself and starts the tree's server, then ``--repeat``
calls of each tree alternate, each timed from the process start to its exit. Prints each call's
seconds and whether the two trees' answers are byte for byte the same; stops both servers.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ARGS = ["analyze", "--radius", "8.2", "--base", "6", "--rho", "1", "--json"]
HERE = Path(__file__).resolve().parents[1]


def _env(tree: Path, tmp: Path, cache: Path) -> dict:
    return dict(os.environ, PYTHONPATH=str(tree), TMPDIR=str(tmp), GRIPDESIGN_CACHE_DIR=str(cache), GRIPDESIGN_SERVER="1")


def _call(shim: Path, env: dict, cwd: Path):
    t = time.perf_counter()
    r = subprocess.run([str(shim), *ARGS], env=env, cwd=cwd, capture_output=True, text=True, timeout=600)
    return time.perf_counter() - t, r


def _control(what: str, env: dict, cwd: Path):
    code = f"from gripdesign.cli import _server; print(_server.control({what!r}))"
    return subprocess.run([sys.executable, "-c", code], env=env, cwd=cwd, capture_output=True, text=True, timeout=120).stdout.strip()


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--baseline", required=True, help="another gripdesign checkout (a git worktree)")
    p.add_argument("--repeat", type=int, default=5, help="served calls per tree (default 5)")
    a = p.parse_args()
    base = Path(a.baseline).resolve()
    if not (base / "gripdesign" / "cli" / "_server.py").is_file():
        print(f"served_latency: error: invalid --baseline: {base} is not a gripdesign checkout", file=sys.stderr)
        return 2
    if not 1 <= a.repeat <= 100:
        print(f"served_latency: error: invalid --repeat: must be an integer in [1, 100] (got {a.repeat})", file=sys.stderr)
        return 2
    root = Path(tempfile.mkdtemp(prefix="gds-lat-", dir="/tmp"))  # short: socket paths stay under ~100 characters
    trees = {"baseline": base, "this tree": HERE}
    runs, outs = {}, {}
    for name, tree in trees.items():
        (root / name[:4]).mkdir()
        shim = root / name[:4] / "gripdesign"
        shim.write_text(f"#!{sys.executable}\nimport sys\nfrom gripdesign.cli import main\nsys.exit(main())\n")
        shim.chmod(0o755)
        env = _env(tree, root / name[:4], root / "cache")
        s, r = _call(shim, env, root)
        print(f"{name}: first call (answers itself, starts its server) {s:.2f} s, rc {r.returncode}", flush=True)
        runs[name] = (shim, env, [])
    time.sleep(30)  # both servers load their kernels
    for _ in range(a.repeat):
        for name, (shim, env, times) in runs.items():
            s, r = _call(shim, env, root)
            times.append(s)
            outs[name] = r.stdout
            print(f"{name}: served {s:.3f} s, rc {r.returncode}", flush=True)
    for name, (shim, env, times) in runs.items():
        print(f"{name}: {min(times):.3f}-{max(times):.3f} s over {len(times)} calls; server {_control('stats', env, root)}")
        _control("stop", env, root)
    print("answers identical" if len(set(outs.values())) == 1 else "ANSWERS DIFFER")
    return 0


if __name__ == "__main__":
    sys.exit(main())
