"""DiffIkIntegrator: the glue that samples Drake's DifferentialInverseKinematicsSystem once per control
period and integrates its velocity into the PIDs' desired state, as the APF laws do."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from systems.kernels.command import integrate_within_limits
from systems.update_clock import update_started, write_update_time


class DiffIkIntegrator(LeafSystem):
    """Inputs: `commanded_velocity` (nv, from DifferentialInverseKinematicsSystem). Output:
    `desired_state` ([q; v], a state read). In each periodic discrete update the commanded velocity
    is evaluated (this is where the QP is solved: once per period, never per integrator stage) and
    q_des ← clip(q_des + v Δt, limits), the laws' own integration (`kernels.command`).

    Drake's system outputs zero velocity when its QP fails; such steps are counted in a second
    discrete state, read with `qp_failure_steps(context)` (an exactly zero command from a successful
    solve does not occur in practice). `update_time_us` is each update's own wall time and CPU time
    [µs] (`systems.update_clock`; a state read too: nothing is kept on the system).
    """

    def __init__(self, *, q0, q_lower, q_upper, control_period: float):
        super().__init__()
        self._q_lower, self._q_upper = np.asarray(q_lower, dtype=float), np.asarray(q_upper, dtype=float)
        self._dt = float(control_period)
        n = len(q0)
        self._nq = n
        self._v_port = self.DeclareVectorInputPort("commanded_velocity", n)
        self._index = self.DeclareDiscreteState(BasicVector(np.r_[np.asarray(q0, dtype=float), np.zeros(n)]))
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=self._dt, offset_sec=0.0, update=self._update)
        self._failures = self.DeclareDiscreteState(1)
        self._time_index = self.DeclareDiscreteState(2)  # [wall, CPU] µs
        self.DeclareStateOutputPort("desired_state", self._index)
        self.DeclareStateOutputPort("update_time_us", self._time_index)
        # Compiled (or loaded from numba's cache) here, not inside a timed run:
        integrate_within_limits(np.r_[q0, np.zeros(n)], np.zeros(n), self._q_lower, self._q_upper, self._dt, n)

    def qp_failure_steps(self, context) -> int:
        """Updates so far (in this system's `context`) at which Drake's QP failed."""
        return int(context.get_discrete_state(self._failures).get_value()[0])

    def _update(self, context, discrete_state):
        started = update_started()
        v = self._v_port.Eval(context)
        if not np.any(v):
            discrete_state.get_mutable_vector(self._failures).get_mutable_value()[0] += 1.0
        desired = discrete_state.get_mutable_vector(self._index).get_mutable_value()
        integrate_within_limits(desired, v, self._q_lower, self._q_upper, self._dt, self._nq)
        write_update_time(discrete_state.get_mutable_value(self._time_index), 0, started)
