"""Compile every law's kernels into numba's cache: `python -m diagrams.compile_kernels`.

Builds each avoiding law on the `crossing` scenario on both geometry paths (the serial chains and
SceneGraph), and makes vp_apf_plus's first plan, so that every compiled entry point is typed and cached, then marks the cache ready
(`systems.kernels.cache_ready`): from then on every process of this checkout loads machine code. The
first run on a checkout starts this in the background (`systems.kernels.start_background_compile`);
`bench`, `perf` and the full test suite run it in the foreground first. One compile at a time: a
second one waits for the first, then finds the cache ready."""

from __future__ import annotations

import argparse
import fcntl
import os
import sys

LAWS = ("t_apf", "vp_apf", "vp_apf_plus")


def compile_all() -> None:
    """Build every law once on both geometry paths (compiling, or loading from numba's cache, each
    entry point), then mark the cache ready. Needs the kernels compiled in this process
    (`systems.kernels.MODE`); under a lock, so that processes started side by side compile once."""
    from systems import kernels
    if kernels.MODE != "compiled":
        raise RuntimeError("this process runs the kernels as Python (VP_APF_KERNELS); set it to compiled to "
                           "compile them")
    if kernels.cache_ready():
        return
    marker = kernels.ready_marker()
    marker.parent.mkdir(parents=True, exist_ok=True)
    with open(marker.with_suffix(".lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # another compile of this checkout: wait for it
        if kernels.cache_ready():
            return
        key = kernels.sources_key()  # before the compile: a module edited meanwhile is compiled next time
        forget_cached_kernels()
        from diagrams.scenario import load_scenario
        from diagrams.simulation import build_simulation
        for method in LAWS:
            for backend in ("compiled", "scene_graph"):
                sc = load_scenario("crossing")
                sc.method = method
                getattr(sc, method).backend = backend
                with build_simulation(sc) as sim:
                    if method == "vp_apf_plus":  # its first plan: the planner's kernels (systems.kernels.posture)
                        sim.simulator.Initialize()
        kernels.mark_cache_ready(key)


def forget_cached_kernels() -> None:
    """Empty numba's cache index of every kernel. Numba keys a function's machine code on its own file
    alone, and freezes the globals it reads: a kernel whose file is unchanged would keep a constant of
    an edited module (a layout's size) and fail or misread the state. So a compile starts afresh
    (through each dispatcher's `_cache`, numba's own but private: a numba that renames it fails the
    compile with an AttributeError, not silently)."""
    import importlib
    import pkgutil

    import numba.core.registry

    from systems import kernels
    for info in pkgutil.iter_modules(kernels.__path__):
        module = importlib.import_module(f"{kernels.__name__}.{info.name}")
        for f in vars(module).values():
            if isinstance(f, numba.core.registry.CPUDispatcher) and f.__module__ == module.__name__:
                f._cache.flush()


def ensure_compiled() -> None:
    """In a process about to run many laws (bench, perf, the test suite): the kernels compiled, in
    the foreground where they are not cached yet (each compile says so on stderr). Called before
    anything imports `systems.kernels`, it sets `VP_APF_KERNELS=compiled` (unless it says `python`)
    for this process and its children; after, it compiles only where this process already runs
    machine code."""
    from systems.kernel_mode import KERNELS_ENV, wanted
    if "systems.kernels" not in sys.modules and wanted() == "auto":
        os.environ[KERNELS_ENV] = "compiled"
    from systems import kernels
    if kernels.MODE == "compiled":
        compile_all()


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m diagrams.compile_kernels", description=__doc__.splitlines()[0])
    p.add_argument("--quiet", action="store_true", help="no output (the background compile)")
    args = p.parse_args(argv)
    if args.quiet:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 2)
    ensure_compiled()
    return 0


if __name__ == "__main__":
    sys.exit(main())
