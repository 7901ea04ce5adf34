import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import pytest


def pytest_configure(config):
    """The full suite runs the kernels compiled (compiling them first, where this checkout has not:
    `diagrams.compile_kernels`). The fast lane (`-m "not slow"`) runs them as the rest of the
    project does (`systems.kernels.KERNELS_ENV` auto): compiled where they are cached, else as Python
    while they compile in the background, so that its first run on a checkout waits for no compile."""
    fast_lane = "not slow" in (config.option.markexpr or "")
    if not fast_lane and os.environ.get("VP_APF_KERNELS", "auto") == "auto":
        os.environ["VP_APF_KERNELS"] = "compiled"


@pytest.fixture(scope="session", autouse=True)
def compiled_kernels():
    """Every law's kernels compiled (or loaded from numba's cache) once, before the first test, where
    this process runs them compiled: a first compile says so on stderr, and no test's output depends
    on which test happens to build a law first."""
    from diagrams.compile_kernels import ensure_compiled
    ensure_compiled()
