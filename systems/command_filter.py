"""Commands a robot accepts: each joint's commanded position, velocity, acceleration and jerk kept
within the robot's limits before the command leaves the controller (`command_filter: ruckig`).

The filter is Ruckig's online trajectory generation (`ruckig` on PyPI, Berscheid and Kröger, RSS
2021): every control period it moves the commanded state, from where it is (position, velocity,
acceleration), time-optimally towards the law's desired velocity within the limits, the joints in
phase (`Synchronization.Phase`: the command moves along the law's direction in joint space; each
joint on its own where Ruckig cannot phase them), and commands where that trajectory is one period
later. Its accelerations are continuous and change by at most the jerk limit: what Franka's driver
asks of the commands it accepts. A limit that the robot does not publish (`inf`) is not imposed: on the
paper arm (no acceleration or jerk published) only positions and velocities are limited.

Ruckig's own position limits are not enforced in the version on PyPI, so positions are limited
here: a joint whose command, going on for two periods and then braking, could pass a limit brakes
towards it instead (Ruckig's position interface, POSITION_MARGIN inside the limit, aiming shorter by
whatever a try would pass it; `next_command`). `limit_violations` counts what a commanded trajectory
does, so that every run shows whether that suffices."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem
from ruckig import ControlInterface, InputParameter, Result, Ruckig, RuckigError, Synchronization, Trajectory

POSITION_TOLERANCE = 1e-9  # [rad] past a limit that is not worth another try
POSITION_MARGIN = 5e-4  # [rad] a braking joint aims this far inside its limit (Ruckig's stops are not exact)
POSITION_TRIES = 8  # Ruckig calls per command at most, each aiming shorter where the last passed a limit


@dataclass(frozen=True)
class JointLimits:
    """Per joint of the plant (its q order; one velocity per position): [rad], [rad/s], [rad/s²],
    [rad/s³]; inf where not published."""

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray


def joint_limits(plant, jerk: dict | None = None) -> JointLimits:
    """The plant's joint limits (position, velocity, and acceleration where the model gives
    `drake:acceleration`), and `jerk` {q index: limit} (a robot file's, `models.robot`); every joint
    one-DOF (nq = nv)."""
    nq = plant.num_positions()
    if nq != plant.num_velocities():
        raise ValueError("command_filter needs one velocity per position (revolute or prismatic joints only)")
    v = plant.GetVelocityUpperLimits()
    a = plant.GetAccelerationUpperLimits()
    j = np.full(nq, np.inf)
    for i, limit in (jerk or {}).items():
        j[i] = limit
    return JointLimits(lower=plant.GetPositionLowerLimits(), upper=plant.GetPositionUpperLimits(),
                       velocity=np.asarray(v, float), acceleration=np.asarray(a, float), jerk=j)


class JerkLimitedCommand(LeafSystem):
    """The law's desired state → a command within the joints' limits (Ruckig's next step towards it).

    .. pydrake_system::

        name: JerkLimitedCommand
        input_ports:
        - desired_state
        output_ports:
        - commanded_state

    desired_state, commanded_state: [q; v] of the plant (n positions, n velocities). Every `period`,
    `offset` after the law's update (the plant's step: the command then reaches the plant one plant
    step later than unfiltered, and the filter runs once per period), the command moves to where the
    trajectory from the last command towards the law's velocity is one period on (`next_command`).
    State: the
    command's position, velocity and acceleration; it starts at rest at q0."""

    def __init__(self, limits: JointLimits, q0, period: float, offset: float):
        super().__init__()
        self._limits, self._dt = limits, float(period)
        n = len(q0)
        self._n = n
        # Ruckig's velocity interface needs a finite acceleration: an unlimited one reaches any speed
        # within a thousandth of a period.
        self._acceleration = np.where(np.isfinite(limits.acceleration), limits.acceleration,
                                      1e3 * limits.velocity / self._dt)
        # How far a joint commanded at speed s may still go (`_past_limit`): on at s for two periods
        # (this one, and the next, in which it may start braking), then braking (the deceleration
        # ramped up at the jerk limit, held at its limit, ramped down: an upper bound):
        # s·(2 dt + a/2j) + s²/2a; no braking distance where the acceleration is unlimited.
        with np.errstate(divide="ignore", invalid="ignore"):
            finite_a = np.isfinite(limits.acceleration)
            self._ahead_1 = 2.0 * self._dt + np.where(finite_a & np.isfinite(limits.jerk),
                                                      limits.acceleration / (2.0 * limits.jerk), 0.0)
            self._ahead_2 = np.where(finite_a, 1.0 / (2.0 * limits.acceleration), 0.0)
        self._desired = self.DeclareVectorInputPort("desired_state", 2 * n)
        self._x = self.DeclareDiscreteState(BasicVector(np.concatenate([np.asarray(q0, float), np.zeros(2 * n)])))
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=period, offset_sec=offset, update=self._update)
        self.DeclareVectorOutputPort("commanded_state", 2 * n, self._output, prerequisites_of_calc={self.xd_ticket()})

    def next_command(self, pva: np.ndarray, desired: np.ndarray) -> np.ndarray:
        """[p; v; a] one period on from the command `pva` ([p; v; a]) towards `desired` ([q; v]).

        The command follows the law's velocity (Ruckig's velocity interface), so that a command held
        back by the limits does not wind up behind the law's own desired position: the laws are
        velocity laws (Eq 21–23), their desired position the integral of that velocity. A joint
        whose command, a period on, could pass a position limit (`_past_limit`) brakes towards it
        instead (the position interface, aiming short of the limit by whatever it would pass it)."""
        n, L = self._n, self._limits
        inp = InputParameter(n)
        inp.synchronization = Synchronization.Phase
        inp.current_position, inp.current_velocity, inp.current_acceleration = pva[:n], pva[n:2 * n], pva[2 * n:]
        inp.max_velocity, inp.max_acceleration, inp.max_jerk = L.velocity, self._acceleration, L.jerk
        inp.target_acceleration = np.zeros(n)
        inp.control_interface = ControlInterface.Velocity
        inp.target_velocity = np.clip(desired[n:], -L.velocity, L.velocity)
        trajectory = self._calculate(inp, pva)
        p, v, a = (np.array(x) for x in trajectory.at_time(self._dt))
        braking = self._past_limit(p, v, a)
        if braking.any():  # those joints brake towards their limit; the others follow the law's velocity
            inp.per_dof_control_interface = [ControlInterface.Position if b else ControlInterface.Velocity
                                             for b in braking]
            target = np.where(v > 0.0, L.upper - POSITION_MARGIN, L.lower + POSITION_MARGIN)
            speed = np.where(braking, 0.0, inp.target_velocity)
            for _ in range(POSITION_TRIES):
                inp.target_position, inp.target_velocity = target, speed
                trajectory = self._calculate(inp, pva)
                extrema = trajectory.position_extrema
                over = (np.maximum(np.array([e.max for e in extrema]) - L.upper, 0.0)
                        - np.maximum(L.lower - np.array([e.min for e in extrema]), 0.0))
                over[~braking | (np.abs(over) < POSITION_TOLERANCE)] = 0.0
                if not over.any():
                    break
                target = target - over  # it would pass the limit braking: aim short by as much
            p, v, a = (np.array(x) for x in trajectory.at_time(self._dt))
        return np.concatenate([p, v, a])

    def _calculate(self, inp, pva) -> Trajectory:
        generator, trajectory = Ruckig(self._n), Trajectory(self._n)  # per command: no state outside the context
        try:
            result = generator.calculate(inp, trajectory)
        except RuckigError:  # Ruckig's phase synchronisation fails on some near-zero motions
            inp.synchronization = Synchronization.No
            result = generator.calculate(inp, trajectory)
        if result not in (Result.Working, Result.Finished):
            raise RuntimeError(f"command_filter: Ruckig found no trajectory within the limits ({result.name}) "
                               f"from the command {np.round(pva, 4).tolist()}")
        return trajectory

    def _past_limit(self, p, v, a) -> np.ndarray:
        """Joints whose command (p, v, a) could pass a position limit, within POSITION_MARGIN: going on
        for two periods and then braking (the speed it still gains while its acceleration ramps down
        included)."""
        L = self._limits
        with np.errstate(invalid="ignore"):
            gain = np.where((a * v > 0.0) & np.isfinite(L.jerk), a * a / (2.0 * L.jerk), 0.0)
        s = np.abs(v) + gain
        ahead = p + np.sign(v) * (s * self._ahead_1 + s * s * self._ahead_2)
        return (ahead > L.upper - POSITION_MARGIN) | (ahead < L.lower + POSITION_MARGIN)

    def _output(self, context, output):
        output.SetFromVector(context.get_discrete_state(self._x).get_value()[:2 * self._n])

    def _update(self, context, discrete_state):
        pva = context.get_discrete_state(self._x).get_value()
        discrete_state.set_value(self._x, self.next_command(pva, self._desired.Eval(context)))


def limit_violations(desired: np.ndarray, limits: JointLimits, period: float, rows=None) -> dict:
    """How many samples of a commanded trajectory (`desired`: [q; v] × samples every `period`)
    break each limit, summed over the joints `rows` (all: None): position; velocity (the commanded
    velocity, and the commanded position's change per period); acceleration and jerk (the first and
    second change per period of the commanded velocity, and the second and third of the commanded
    position: a jump in position is a jump in velocity, acceleration and jerk). A finite difference
    of a trajectory within a limit is within it too (it is an average of the derivative), so a
    trajectory that keeps its limits between the samples counts 0. A value counts where it exceeds
    its limit by more than 1e-6 of it (and 1e-9)."""
    n = len(limits.lower)
    rows = np.arange(n) if rows is None else np.asarray(rows)
    q, v = desired[:n][rows], desired[n:][rows]

    def past(limit, *derivatives):  # samples where any of the derivatives (trimmed alike) is past the limit
        k = min(x.shape[1] for x in derivatives)
        bound = limit[rows][:, None] * (1 + 1e-6) + 1e-9
        return int(np.logical_or.reduce([np.abs(x[:, x.shape[1] - k:]) > bound for x in derivatives]).sum())

    lo, hi = limits.lower[rows][:, None], limits.upper[rows][:, None]
    slack = 1e-6 * np.maximum(1.0, np.abs(np.r_[lo, hi]).max()) + 1e-9
    return {"position": int(((q < lo - slack) | (q > hi + slack)).sum()),
            "velocity": past(limits.velocity, v, np.diff(q, axis=1) / period),
            "acceleration": past(limits.acceleration, np.diff(v, axis=1) / period, np.diff(q, 2, axis=1) / period**2),
            "jerk": past(limits.jerk, np.diff(v, 2, axis=1) / period**2, np.diff(q, 3, axis=1) / period**3)}
