"""The laws' per-step arithmetic, compiled with numba: one concept per module, written as plain loops.

The *geometry* of one step (what every law reads) is
  p_E (2, 3)          both end-effector positions in the world,
  J_E (2, 6, nv)      their spatial Jacobians [J_ω; J_v] (all nv columns: the other arm's are zero),
  the pairs           every left-right capsule pair within d + p1: distance (m,), n̂ (m, 3) from the
                      right witness to the left one, both witnesses p_l, p_r (m, 3) and their rows
                      (row_l, row_r: which collision geometry, so which joints move it, `mask`);
made either by `chain.serial_chain_geometry` (the compiled path: each arm's serial chain read from the
MultibodyPlant, Section 3.1's segment distance over every capsule pair) or by Drake (the SceneGraph
path of `systems.apf_common.ApfLawBase`).

  linalg        3-vector helpers, J Jᵀ, the damped and exact pseudo-inverse, null-space projector
  chain         forward kinematics and end-effector Jacobians of serial chains (Eq 1–2's chains)
  segment       Section 3.1's segment–segment distance (Eq 3–8) and the capsule pairs
  layout        the laws' state, telemetry and constant tables, and the named parameter records
  command       joint-velocity limits and the integration into the PIDs' desired state
  field         the potential field the three laws share: Eq 10/18 attraction, Eq 12/19–20 repulsion
                at every repelling pair (one per-pair loop), Algorithm 1's stall test, the modes
  disturbance   Algorithm 1's random joint speeds (NumPy's draw, compiled)
  t_apf, vp_apf, vp_apf_plus   each law's update, once

Hand-written, as the paper defines it: Section 3.1's distance (Eq 3–8), Eq 9–14 (T-APF), Eq 15–23
(VP-APF), Algorithm 1. The chains' kinematics are checked against Drake's own answers when a law is
built (`systems/serial_chain.py`). `cache=True` keeps the machine code in `__pycache__`; until
`diagrams.compile_kernels` has filled it (the first run on a checkout starts it in the background), a
process runs the kernels as plain Python (`KERNELS_ENV`), as `NUMBA_DISABLE_JIT=1` always does.
"""

import hashlib
import os
import sys
from pathlib import Path

import numba
from numba import njit

from systems.kernel_mode import KERNELS_ENV, wanted

NOTICE = "compiling the "
"""How every line this package writes on stderr begins (a test filters them)."""


def _cache_dir() -> Path:
    """Where numba caches this package's machine code: `NUMBA_CACHE_DIR` if set, else `__pycache__`."""
    root = os.environ.get("NUMBA_CACHE_DIR")
    return Path(root) if root else Path(__file__).resolve().parent / "__pycache__"


def sources_key() -> str:
    """What numba's cache of these kernels depends on: each module's text and modification stamp
    (numba keys its index on the stamp), numba's and Python's versions, and the machine."""
    h = hashlib.sha256(f"{numba.__version__} {sys.version} {os.uname().machine} "
                       f"{os.environ.get('NUMBA_OPT', '')}".encode())
    for f in sorted(Path(__file__).resolve().parent.glob("*.py")):
        st = f.stat()
        h.update(f"{f.name} {st.st_mtime_ns} {st.st_size}".encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def ready_marker() -> Path:
    """The file `diagrams.compile_kernels` writes once every law's kernels are in numba's cache."""
    here = hashlib.sha256(str(Path(__file__).resolve()).encode()).hexdigest()[:12]
    return _cache_dir() / f"vp_apf_kernels-{here}.ready"


def cache_ready() -> bool:
    """Whether numba's cache holds every law's kernels for these very sources."""
    try:
        return ready_marker().read_text() == sources_key()
    except OSError:
        return False


def mark_cache_ready(key: str) -> None:
    """Say (for the next imports) that numba's cache now holds every law's kernels compiled from the
    sources whose `sources_key` was `key` when the compile began."""
    marker = ready_marker()
    marker.parent.mkdir(parents=True, exist_ok=True)
    tmp = marker.with_suffix(f".{os.getpid()}")
    tmp.write_text(key)
    tmp.replace(marker)


def _mode(asked: str) -> str:
    if numba.config.DISABLE_JIT:
        return "python"
    if asked == "auto":
        return "compiled" if cache_ready() else "python"
    return asked


_ASKED = wanted()
MODE = _mode(_ASKED)
"""`compiled` or `python`: how this process runs the kernels (`systems.kernel_mode.KERNELS_ENV`)."""
AWAITING_COMPILE = MODE == "python" and _ASKED == "auto" and not numba.config.DISABLE_JIT
"""Python only because the cache is not ready yet (`auto`): the first law built starts the compile."""

jit = njit(cache=True) if MODE == "compiled" else (lambda f: f)


def _detached_and_behind() -> None:
    """In the background compile's process, before it starts: its own process group (a Ctrl-C of the
    run that started it does not stop it) at a lower priority than that run."""
    os.setsid()
    os.nice(10)


def start_background_compile() -> None:
    """Where this process runs the kernels as Python only because they are not compiled yet: say so
    once on stderr, and start `python -m diagrams.compile_kernels` (detached, one at a time) so that
    the next runs load machine code."""
    global AWAITING_COMPILE
    if not AWAITING_COMPILE:
        return
    AWAITING_COMPILE = False
    import subprocess
    root = Path(__file__).resolve().parents[2]
    env = dict(os.environ, **{KERNELS_ENV: "compiled"})
    try:
        subprocess.Popen([sys.executable, "-m", "diagrams.compile_kernels", "--quiet"], cwd=root, env=env,
                         stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                         preexec_fn=_detached_and_behind)
    except OSError:
        return
    print(f"{NOTICE}law kernels in the background (once per checkout, about a minute): until they are "
          "in numba's cache, runs interpret them (the same arithmetic, slower updates)", file=sys.stderr, flush=True)


class compiling:
    """A context manager around a first call into compiled code: where the call takes longer than
    `notice_after` seconds (numba compiling, not loading its cache), it says so once on stderr, and
    how long it took, so that a first run on a checkout is not silent."""

    def __init__(self, what: str, notice_after: float = 1.0):
        self._what, self._after = what, notice_after

    def __enter__(self):
        import sys
        import threading
        import time
        self._t0 = time.perf_counter()
        self._said = threading.Event()

        def notice():
            self._said.set()
            print(f"{NOTICE}{self._what} kernels (once per checkout; numba caches them) ...", end="",
                  file=sys.stderr, flush=True)
        self._timer = threading.Timer(self._after, notice)
        self._timer.daemon = True
        self._timer.start()
        return self

    def __exit__(self, *exc):
        import sys
        import time
        self._timer.cancel()
        self._timer.join()
        if self._said.is_set():
            print(f" done in {time.perf_counter() - self._t0:.1f} s", file=sys.stderr, flush=True)
        return False
