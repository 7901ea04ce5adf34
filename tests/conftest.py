import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import pytest


@pytest.fixture(scope="session", autouse=True)
def compiled_kernels():
    """Compile (or load from numba's cache) every law's kernels once, before the first test: on a
    fresh checkout the first compile says so on stderr, and no test's output should depend on which
    test happens to build a law first."""
    from diagrams.scenario import load_scenario
    from diagrams.simulation import build_simulation
    for method in ("t_apf", "vp_apf", "vp_apf_plus", "diffik_qp"):
        for backend in (("compiled", "scene_graph") if method != "diffik_qp" else (None,)):
            sc = load_scenario("crossing")
            sc.method = method
            if backend is not None:
                getattr(sc, method).backend = backend
            build_simulation(sc).close()
