"""How every controller's update times itself: its wall time, and for a long one its own thread's CPU
time as well, written into the controller's state (a Context value like the rest of the run).

The wall time says when the command was ready; on a shared machine it also holds whatever ran while
the update's thread was off the CPU (another process, or the hypervisor's steal). The thread's CPU
time (`time.thread_time_ns`, which on a paravirtualised kernel leaves stolen time out) is what the
update itself computed. Reading it is a system call (1–3 µs on the 2-core VM, against 0.1 µs for
the wall clock), so it is read at every start but at the end only where the wall time passed
`CPU_READ_AFTER_US`; below that the wall time is the column's value, an upper bound of the CPU time.
"""

from __future__ import annotations

import time

# A fifth of the 5 ms control period; twice the longest update of any controller when nothing interferes
# (Drake's QP, about 0.5 ms on the 2-core VM).
CPU_READ_AFTER_US = 1000.0


def update_started() -> tuple[float, int]:
    """The wall clock [s] and this thread's CPU clock [ns] at an update's start."""
    return time.perf_counter(), time.thread_time_ns()


def write_update_time(out, i: int, started: tuple[float, int]) -> None:
    """out[i] ← the update's wall time since `started` [µs]; out[i + 1] ← its CPU time [µs] where the
    wall time passed CPU_READ_AFTER_US, else the wall time (which bounds it)."""
    wall = (time.perf_counter() - started[0]) * 1e6
    out[i] = wall
    out[i + 1] = min(wall, (time.thread_time_ns() - started[1]) * 1e-3) if wall > CPU_READ_AFTER_US else wall
