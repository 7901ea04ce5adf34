"""PlannerWorker: `vp_apf_plus`'s planner in a process of its own, so that no plan blocks a control
update where the wall clock matters (`run --realtime`, `bench --realtime`, `control` over LCM).

The worker process builds the same law from the same scenario (sent as YAML, `yaml_dump_typed`) and
answers each request (id, q, goals, attempt, the leader of a yield) with (id, the Plan, its wall
time). The law keeps the id of the request it waits for in its Context; an answer waits in the
worker's mailbox, as an LCM message waits in its subscription, until the law's next poll collects it
(`VpApfPlusController`). The process runs at a lower priority than the control loop (nice +5), on
the CPUs the paced loop leaves it (`diagrams.realtime`), and ends with the law's simulation
(`close`), or with this process.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import time

import numpy as np

READY_TIMEOUT_S = 120.0  # the worker's start: Drake's import and the law's build


class PlannerWorkerError(RuntimeError):
    pass


def _serve(conn, scenario_yaml: str, cpus: set[int]) -> None:
    """The worker process, on `cpus`: build the law, say ready, answer requests until None (or the
    pipe closes)."""
    import logging
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a Ctrl-C of the run is the run's to handle; close() ends this
    logging.getLogger("drake").setLevel(logging.ERROR)
    try:
        os.nice(5)
        os.sched_setaffinity(0, cpus)
    except OSError:
        pass
    try:
        from pydrake.common.yaml import yaml_load_typed
        from diagrams.scenario import Scenario
        from diagrams.simulation import build_simulation
        from systems.vp_apf_plus import VpApfPlusController
        scenario = yaml_load_typed(schema=Scenario, data=scenario_yaml)
        scenario.simulator_config.target_realtime_rate = 0.0  # its own law plans in place: no worker of its own
        sim = build_simulation(scenario, check_reach=False)
        law = next(s for s in sim.diagram.GetSystems() if isinstance(s, VpApfPlusController))
    except Exception as e:  # the parent reports it
        conn.send(("error", f"{type(e).__name__}: {e}"))
        return
    conn.send(("ready",))
    while True:
        try:
            request = conn.recv()
        except (EOFError, OSError):
            return
        if request is None:
            return
        request_id, q, goals, attempt, yield_leader = request
        t0 = time.perf_counter()
        plan = law.make_plan(q, goals, attempt=attempt, yield_leader=yield_leader)
        conn.send((request_id, plan, time.perf_counter() - t0))


class PlannerWorker:
    """A planner process for one law (see module docstring).

    Args:
        scenario_yaml: the law's scenario (`yaml_dump_typed`), its method vp_apf_plus.
    """

    def __init__(self, scenario_yaml: str):
        ctx = mp.get_context("spawn")
        self._conn, child = ctx.Pipe()
        from diagrams.realtime import other_cpus  # the paced loop keeps a CPU of its own
        self._process = ctx.Process(target=_serve, args=(child, scenario_yaml, other_cpus()), daemon=True,
                                    name="planner")
        self._process.start()
        child.close()
        self._next_id = 0
        self._mailbox = {}
        if not self._conn.poll(READY_TIMEOUT_S):
            self.close()
            raise PlannerWorkerError(f"the planner worker did not start within {READY_TIMEOUT_S:.0f} s")
        reply = self._conn.recv()
        if reply[0] != "ready":
            self.close()
            raise PlannerWorkerError(f"the planner worker could not build the law: {reply[1]}")

    def submit(self, q, goals, attempt: int, yield_leader) -> int:
        """Ask for a plan; returns the request's id (0, 1, 2 … in the order asked)."""
        request_id = self._next_id
        self._next_id += 1
        self._conn.send((request_id, np.asarray(q, dtype=float), np.asarray(goals, dtype=float), int(attempt),
                         None if yield_leader is None else int(yield_leader)))
        return request_id

    def answer(self, request_id: int):
        """(Plan, wall time [s]) of request `request_id` if it has arrived, else None (never waits)."""
        while self._conn.poll():
            rid, plan, wall = self._conn.recv()
            self._mailbox[rid] = (plan, wall)
        return self._mailbox.pop(request_id, None)

    def wait(self, request_id: int, timeout: float):
        """`answer`, waiting up to `timeout` seconds for it."""
        deadline = time.monotonic() + timeout
        while True:
            got = self.answer(request_id)
            if got is not None:
                return got
            left = deadline - time.monotonic()
            if left <= 0.0 or not self._conn.poll(left):
                return self.answer(request_id)

    def close(self) -> None:
        """End the worker process (idempotent)."""
        if self._process is None:
            return
        try:
            self._conn.send(None)
        except (OSError, ValueError):
            pass
        self._process.join(timeout=2.0)
        if self._process.is_alive():
            self._process.terminate()
            self._process.join(timeout=2.0)
        self._conn.close()
        self._process = None
