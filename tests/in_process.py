"""`run_sim.main()` (or another command's `main`) called in-process, its output captured: the tests'
one way to run a command line without a subprocess."""

import contextlib
import io

import run_sim


def run_main(*args, main=None):
    """(exit code, stdout, stderr) of `main(args)`, `run_sim.main` by default."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = (main or run_sim.main)(list(args))
    return rc, out.getvalue(), err.getvalue()
