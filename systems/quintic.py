"""QuinticTrajectory: the paper's collision-blind baseline (Figures 6–7), a fifth-order joint trajectory."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from systems.update_clock import update_started, write_update_time


def quintic_blend(s: float) -> tuple[float, float]:
    """The fifth-order blend of the paper's baseline and its derivative at s ∈ [0, 1]:
    (10 s³ − 15 s⁴ + 6 s⁵, 30 s² − 60 s³ + 30 s⁴), zero velocity and acceleration at both ends."""
    return 10 * s**3 - 15 * s**4 + 6 * s**5, 30 * s**2 - 60 * s**3 + 30 * s**4


class QuinticTrajectory(LeafSystem):
    """q(t) = q0 + (qf − q0)(10 s³ − 15 s⁴ + 6 s⁵), s = t/T clipped to [0, 1]: zero velocity and
    acceleration at both ends (the fifth-order polynomial the paper plans with). No avoidance.

    Output `desired_state` ([q; v], a state read) is updated in a periodic discrete event;
    `update_time_us` is that update's own wall time and CPU time [µs] (`systems.update_clock`; a state
    read too: nothing is kept on the system).
    """

    def __init__(self, *, q0, qf, move_time: float, control_period: float):
        super().__init__()
        self._q0 = np.asarray(q0, dtype=float)
        self._dq = np.asarray(qf, dtype=float) - self._q0
        self._T = float(move_time)
        n = len(self._q0)
        self._index = self.DeclareDiscreteState(BasicVector(np.r_[self._q0, np.zeros(n)]))
        self._time_index = self.DeclareDiscreteState(2)  # [wall, CPU] µs
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=control_period, offset_sec=0.0, update=self._update)
        self.DeclareStateOutputPort("desired_state", self._index)
        self.DeclareStateOutputPort("update_time_us", self._time_index)

    def _update(self, context, discrete_state):
        started = update_started()
        s = min(max(context.get_time() / self._T, 0.0), 1.0)
        pos, rate = quintic_blend(s)
        vel = rate / self._T
        discrete_state.get_mutable_vector(self._index).SetFromVector(
            np.concatenate((self._q0 + pos * self._dq, vel * self._dq)))
        write_update_time(discrete_state.get_mutable_value(self._time_index), 0, started)
