"""RealtimeMonitor: how late, by the wall clock, the control updates of a real-time run start."""

from __future__ import annotations

import time

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

T0, UPDATES, MISSED, WORST = range(4)


class RealtimeMonitor(LeafSystem):
    """At every control period t, the wall-clock time since the run's first update minus t: an update
    that starts more than one period late is a missed control period (a robot's loop would have
    skipped it). Meaningful where the simulator paces itself at real-time rate 1.0 (`--realtime`);
    the state holds wall-clock readings, so two runs differ.

    .. pydrake_system::

        name: RealtimeMonitor
        output_ports:
        - lateness

    State (and `lateness`): [the wall clock at t = 0 (s), updates, missed periods, the largest
    lateness (s)].
    """

    def __init__(self, period: float):
        super().__init__()
        self._period = float(period)
        self._state = self.DeclareDiscreteState(BasicVector(np.array([np.nan, 0.0, 0.0, 0.0])))
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=self._period, offset_sec=0.0, update=self._update)
        self.DeclareStateOutputPort("lateness", self._state)

    def _update(self, context, discrete_state):
        now = time.perf_counter()
        x = discrete_state.get_mutable_value(self._state)
        if np.isnan(x[T0]):
            x[T0] = now - context.get_time()
        late = (now - x[T0]) - context.get_time()
        x[UPDATES] += 1.0
        x[MISSED] += late > self._period
        x[WORST] = max(x[WORST], late)

    def summary(self, root_context) -> dict:
        """`missed_control_periods` and `worst_lateness_s` of the run so far."""
        x = self.GetMyContextFromRoot(root_context).get_discrete_state(self._state).get_value()
        return {"missed_control_periods": int(x[MISSED]), "worst_lateness_s": round(float(x[WORST]), 6)}
