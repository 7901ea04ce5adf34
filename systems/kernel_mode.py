"""How the laws' compiled kernels run (`systems.kernels`), as this process's environment asks; read
without importing numba, so that a command can refuse a bad value before any work."""

from __future__ import annotations

import os

KERNELS_ENV = "VP_APF_KERNELS"
"""`compiled` (numba's machine code; compiled once per checkout, then loaded from numba's cache),
`python` (the same functions as plain Python: the same arithmetic, about 100× slower per update) or
`auto`, the default: compiled where `diagrams.compile_kernels` has compiled every law's kernels into
the cache of this checkout, else Python for this process while that compile runs in the background.
`NUMBA_DISABLE_JIT=1` means `python`."""
MODES = ("auto", "compiled", "python")


def wanted() -> str:
    """The mode the environment asks for; ValueError (one line) for a value that is none of MODES."""
    value = os.environ.get(KERNELS_ENV, "auto")
    if value not in MODES:
        raise ValueError(f"{KERNELS_ENV}={value!r}: expected one of {', '.join(MODES)}")
    return value
