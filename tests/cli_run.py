"""Run a ``gripdesign`` subcommand in-process through the real parser: (exit status, stdout, stderr)."""

import io
from contextlib import redirect_stderr, redirect_stdout

from gripdesign.cli import main


def run(argv):
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        rc = main(argv)
    return rc, out.getvalue(), err.getvalue()
