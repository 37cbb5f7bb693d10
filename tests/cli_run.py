"""Run a ``gripdesign`` subcommand in-process through the real parser: (exit status, stdout, stderr)."""

import io
from contextlib import redirect_stderr, redirect_stdout

from gripdesign.cli import build_parser


def run(argv):
    args = build_parser().parse_args(argv)
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        rc = args.func(args)
    return rc, out.getvalue(), err.getvalue()
