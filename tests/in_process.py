"""`run_sim.main()` called in-process, its output captured: the tests' one way to run the command line
without a subprocess."""

import contextlib
import io

import run_sim


def run_main(*args):
    """(exit code, stdout, stderr) of `run_sim.main(args)`."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = run_sim.main(list(args))
    return rc, out.getvalue(), err.getvalue()
