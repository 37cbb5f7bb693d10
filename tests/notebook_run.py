"""Run one of notebooks/ end to end in a kernel process of its own, on this checkout's gripdesign."""

import os
from pathlib import Path

import pytest

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"


def run_notebook(name: str, monkeypatch, *, timeout: int = 600, small: bool = False) -> list:
    """Execute ``notebooks/<name>`` and return its code cells' outputs; fail on any error output.

    The kernel inherits this process's environment: PYTHONPATH gains the checkout (the kernel imports
    the gripdesign under test, not whichever one is installed), GRIPDESIGN_CACHE_DIR shares the compiled
    kernels, and ``small`` sets GRIPDESIGN_NOTEBOOK_SMALL (the notebooks' small problems)."""
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    root = str(NOTEBOOKS.parent)
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH")) if p))
    if small:
        monkeypatch.setenv("GRIPDESIGN_NOTEBOOK_SMALL", "1")
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    nbclient.NotebookClient(nb, timeout=timeout, kernel_name="python3", resources={"metadata": {"path": str(NOTEBOOKS)}}).execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    errors = [o for o in outputs if o.get("output_type") == "error"]
    assert not errors, errors[0].get("evalue")
    return outputs


def output_text(outputs) -> str:
    """The stream text of ``outputs`` (from :func:`run_notebook`), concatenated."""
    return "".join(o.get("text", "") for o in outputs)
