"""``gripdesign explore``: serve the interactive explorer (``notebooks/explorer.ipynb``) with Voila."""

from __future__ import annotations

import os

from .._explore import GRIDS


def register(sub) -> None:
    """Register ``gripdesign explore [--port P] [--grid NAME]`` on the CLI's subparsers."""
    e = sub.add_parser("explore", help="serve the interactive explorer as a web page (Voila; pip install -e \".[explore]\")")
    e.add_argument("--port", type=int, default=8866, help="port on 127.0.0.1 (default 8866; 0: any free port)")
    e.add_argument("--grid", choices=tuple(GRIDS), default="study", help="(b_r, rho, O_r) grid of the maps (default study: 10192 analyses per map)")
    e.set_defaults(func=run)


def free_port(port: int) -> int:
    """``port`` if it can be bound on 127.0.0.1 (0: a free one), else ``ValueError`` naming --port."""
    import socket

    if not 0 <= port <= 65535:
        raise ValueError(f"invalid --port: must be an integer in [0, 65535] (got {port})")
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        try:
            sock.bind(("127.0.0.1", port))
        except OSError as exc:
            raise ValueError(f"invalid --port: cannot listen on 127.0.0.1:{port} ({exc.strerror or exc})") from None
        return sock.getsockname()[1]


def run(args) -> int:
    import importlib.util
    import subprocess
    import sys
    import tempfile
    from pathlib import Path

    from .. import _explore

    port = free_port(args.port)
    missing = [m for m in ("voila", "ipywidgets", "ipyevents") if importlib.util.find_spec(m) is None]
    if missing:
        raise ValueError(f"invalid explore: needs {', '.join(missing)}; install the extra: pip install -e \".[explore]\"")
    with tempfile.TemporaryDirectory(prefix="gripdesign-explore-") as folder:
        notebook = Path(folder) / "explorer.ipynb"
        _explore.write_notebook(notebook)
        env = dict(os.environ, GRIPDESIGN_EXPLORE_GRID=args.grid)
        cmd = [sys.executable, "-m", "voila", str(notebook), f"--port={port}", "--no-browser", "--Voila.ip=127.0.0.1", "--Voila.port_retries=0"]
        print(f"gripdesign explorer: http://127.0.0.1:{port}/  (Voila; Ctrl-C stops it)", flush=True)
        proc = subprocess.Popen(cmd, env=env, cwd=folder)
        try:
            return proc.wait()
        except KeyboardInterrupt:
            proc.terminate()
            proc.wait(timeout=30)
            return 0
