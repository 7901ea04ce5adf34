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
built (`systems/serial_chain.py`). `NUMBA_DISABLE_JIT=1` runs all of it as plain Python; `cache=True`
keeps the machine code in `__pycache__`, so only the first run on a checkout compiles.
"""

from numba import njit

jit = njit(cache=True)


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
            print(f"compiling the {self._what} kernels (once per checkout; numba caches them) ...", end="",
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
