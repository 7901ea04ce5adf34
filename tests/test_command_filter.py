"""Commands a robot accepts (`command_filter: ruckig`): the filtered command stays within each joint's
position, velocity, acceleration and jerk limits where the law's does not, and follows it."""

import tempfile
import unittest
from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from diagrams.controllers import command_limits
from diagrams.scenario import load_scenario
from diagrams.simulation import run
from diagrams.station import make_dual_arm_station
from in_process import run_main
from systems.command_filter import JerkLimitedCommand, limit_violations

DT = 0.005  # [s] the control period


def panda_limits():
    sc = load_scenario("panda_crossing")
    station = make_dual_arm_station(sc)
    return command_limits(station.plant, station.arms, sc), station.q0


def filtered(limits, q0, times, positions, duration=1.0):
    """The filter alone on a desired state that moves through `positions` (n × len(times)) linearly
    (its velocity the slope): the desired and the commanded states every period."""
    builder = DiagramBuilder()
    source = builder.AddSystem(TrajectorySource(PiecewisePolynomial.FirstOrderHold(times, positions),
                                                output_derivative_order=1))
    f = builder.AddSystem(JerkLimitedCommand(limits, q0, DT, offset=0.001))
    builder.Connect(source.get_output_port(), f.get_input_port())
    desired = LogVectorOutput(source.get_output_port(), builder, DT)
    commanded = LogVectorOutput(f.get_output_port(), builder, DT)
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(duration)
    ctx = simulator.get_context()
    return desired.FindLog(ctx).data(), commanded.FindLog(ctx).data()


NONE = {"position": 0, "velocity": 0, "acceleration": 0, "jerk": 0}


class TestFilterAlone(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.limits, cls.q0 = panda_limits()

    def test_the_panda_limits_are_the_robot_files(self):
        L = self.limits
        self.assertAlmostEqual(L.jerk[0], 7500.0)  # Franka's published jerk limit of joint 1 [rad/s³]
        self.assertAlmostEqual(L.acceleration[0], 15.0)
        self.assertAlmostEqual(L.velocity[0], 2.175)
        self.assertTrue(np.isfinite(L.jerk).all())

    def test_a_velocity_step_is_followed_within_every_limit(self):
        """The desired state starts moving at 1 rad/s at once (an infinite acceleration), for 0.4 s."""
        n, L = len(self.q0), self.limits
        desired, commands = filtered(L, self.q0, [0.0, 0.2, 0.6], np.c_[self.q0, self.q0, self.q0 + 0.4])
        self.assertGreater(limit_violations(desired, L, DT)["acceleration"], 0)  # the count can fail
        self.assertEqual(limit_violations(commands, L, DT), NONE)
        v = commands[n:]
        np.testing.assert_allclose(v[:, int(0.5 / DT)], 1.0, atol=1e-6)  # following the law's speed
        np.testing.assert_allclose(v[:, -1], 0.0, atol=1e-9)  # and stopping with it
        lag = desired[:n, -1] - commands[:n, -1]  # as late to stop as to start: about where the law is
        self.assertLess(np.abs(lag).max(), 0.01, lag)

    def test_a_desired_state_past_a_joint_limit_stops_at_the_limit(self):
        n, L = len(self.q0), self.limits
        start = np.clip(L.upper - 0.3, L.lower, L.upper)
        _, commands = filtered(L, start, [0.0, 2.0], np.c_[start, start + 2.0], duration=2.0)  # at 1 rad/s, on
        self.assertEqual(limit_violations(commands, L, DT), NONE)
        np.testing.assert_allclose(commands[:n, -1], L.upper, atol=1e-3)
        np.testing.assert_allclose(commands[n:, -1], 0.0, atol=1e-9)

    def test_an_unlimited_acceleration_limits_velocity_only(self):
        """The paper arm publishes no acceleration or jerk: the filter then limits the speed alone."""
        sc = load_scenario("paper")
        station = make_dual_arm_station(sc)
        L = command_limits(station.plant, station.arms, sc)
        self.assertTrue(np.isinf(L.acceleration).all() and np.isinf(L.jerk).all())
        n, q0 = len(station.q0), station.q0
        fast = 2.0 * L.velocity.max()
        _, commands = filtered(L, q0, [0.0, 0.5], np.c_[q0, q0 + 0.5 * fast], duration=0.4)
        self.assertEqual(limit_violations(commands, L, DT)["velocity"], 0)
        np.testing.assert_allclose(commands[n:, 1:], np.tile(L.velocity[:, None], commands.shape[1] - 1), atol=1e-9)


class TestInTheLoop(unittest.TestCase):
    @pytest.mark.slow
    def test_the_panda_crossing_commands_keep_the_limits_and_the_outcome(self):
        out = {}
        for f in ("none", "ruckig"):
            sc = load_scenario("panda_crossing")
            sc.method, sc.command_filter, sc.duration = "vp_apf", f, 3.0
            out[f] = run(sc)
        self.assertGreater(out["none"]["command_limit_violations"]["acceleration"], 0)  # the law's commands do not
        self.assertEqual(out["ruckig"]["command_limit_violations"],
                         {"position": 0, "velocity": 0, "acceleration": 0, "jerk": 0})
        self.assertEqual(out["ruckig"]["reached"], out["none"]["reached"])
        self.assertAlmostEqual(out["ruckig"]["min_distance_m"], out["none"]["min_distance_m"], delta=0.005)

    def test_an_unknown_filter_is_a_one_line_error(self):
        with tempfile.TemporaryDirectory() as d:
            p = Path(d) / "s.yaml"
            p.write_text("command_filter: smooth\n")
            rc, _, err = run_main("--scenario-file", str(p))
        self.assertEqual(rc, 2)
        self.assertEqual(err.strip(), "error: command_filter must be none or ruckig, got 'smooth'")
