"""The wall-clock-paced loop's place on the machine: one CPU of its own and a real-time scheduling
class where the operating system grants one, as a robot's control process is run (Linux's
SCHED_FIFO; Franka's and Drake's hardware drivers ask for the same). Used by paced runs (`run
--realtime`, `bench --realtime`) and the LCM `control` process (`control_cpu`), and the LCM `driver`
(`first_cpu`); the planner worker takes the CPUs but the control loop's (`other_cpus`), at a lower
priority than either.

Nothing here changes what a run computes: only when the operating system lets it run.
"""

from __future__ import annotations

import contextlib
import os

CONTROL_PRIORITY = 50  # SCHED_FIFO priority of the paced loop (1–99; the kernel's own threads sit at 50–99)


def _own_cpu(pick) -> int | None:
    """`pick` of the CPUs this process may run on (sorted), or None where it may run on only one."""
    cpus = sorted(os.sched_getaffinity(0))
    return pick(cpus) if len(cpus) > 1 else None


def control_cpu() -> int | None:
    """The CPU the paced loop is pinned to: the last this process may run on (the first takes more of
    the machine's interrupts), or None where it may run on only one."""
    return _own_cpu(lambda cpus: cpus[-1])


def first_cpu() -> int | None:
    """The CPU a second paced process takes (the simulated robot beside its controller, `driver`): the
    first this process may run on, or None where it may run on only one."""
    return _own_cpu(lambda cpus: cpus[0])


def other_cpus() -> set[int]:
    """The CPUs left to the rest of the run's work (the planner worker): all but `control_cpu`."""
    cpus, mine = set(os.sched_getaffinity(0)), control_cpu()
    return cpus - {mine} if mine is not None else cpus


@contextlib.contextmanager
def paced_loop(cpu: int | None):
    """Within the block the calling thread runs on `cpu` alone (`control_cpu` or `first_cpu`; None:
    where it ran), at SCHED_FIFO CONTROL_PRIORITY where permitted (root, CAP_SYS_NICE or an rtprio
    limit) and the process may run on more than one CPU; both are undone after. Yields what it got,
    for the run's JSON: {"cpu": int | None, "scheduler": "SCHED_FIFO 50" or "SCHED_OTHER (…why)"}."""
    affinity, got = os.sched_getaffinity(0), {"cpu": None, "scheduler": "SCHED_OTHER"}
    policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    if cpu is not None:
        os.sched_setaffinity(0, {cpu})
        got["cpu"] = cpu
    if len(affinity) < 2:  # a loop that fell behind would leave the machine nothing else to run
        got["scheduler"] = "SCHED_OTHER (one CPU: SCHED_FIFO not asked for)"
    else:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(CONTROL_PRIORITY))
            got["scheduler"] = f"SCHED_FIFO {CONTROL_PRIORITY}"
        except (PermissionError, OSError) as e:
            got["scheduler"] = f"SCHED_OTHER (SCHED_FIFO not permitted: {e.strerror or e})"
    try:
        yield got
    finally:
        with contextlib.suppress(OSError):
            os.sched_setscheduler(0, policy, param)
        os.sched_setaffinity(0, affinity)
