"""Commands a robot accepts (`command_filter: ruckig`): the filtered command stays within each joint's
position, velocity, acceleration and jerk limits where the law's does not, and follows it."""

import tempfile
import unittest
from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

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


def filtered_step(limits, q0, desired, duration=1.0):
    """The filter alone on a constant desired state: its commands every period."""
    builder = DiagramBuilder()
    source = builder.AddSystem(ConstantVectorSource(desired))
    f = builder.AddSystem(JerkLimitedCommand(limits, q0, DT, offset=0.001))
    builder.Connect(source.get_output_port(), f.get_input_port())
    log = LogVectorOutput(f.get_output_port(), builder, DT)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(duration)
    return log.FindLog(simulator.get_context()).data()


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

    def test_a_step_is_followed_within_every_limit(self):
        n = len(self.q0)
        step = np.r_[self.q0 + 0.3, np.zeros(n)]
        unfiltered = np.c_[np.r_[self.q0, np.zeros(n)], np.tile(step[:, None], 199)]  # the step itself
        self.assertGreater(limit_violations(unfiltered, self.limits, DT)["acceleration"], 0)  # the count can fail
        commands = filtered_step(self.limits, self.q0, step)
        self.assertEqual(limit_violations(commands, self.limits, DT),
                         {"position": 0, "velocity": 0, "acceleration": 0, "jerk": 0})
        np.testing.assert_allclose(commands[:n, -1], step[:n], atol=1e-9)  # there within 1 s
        np.testing.assert_allclose(commands[n:, -1], 0.0, atol=1e-9)

    def test_a_desired_state_past_a_joint_limit_stops_at_the_limit(self):
        n = len(self.q0)
        L = self.limits
        desired = np.r_[L.upper + 0.5, np.full(n, 1.0)]  # past every upper limit, moving on
        start = np.clip(L.upper - 0.3, L.lower, L.upper)
        commands = filtered_step(L, start, desired, duration=2.0)
        self.assertEqual(limit_violations(commands, L, DT)["position"], 0)
        np.testing.assert_allclose(commands[:n, -1], L.upper, atol=1e-6)

    def test_an_unlimited_acceleration_limits_velocity_only(self):
        """The paper arm publishes no acceleration or jerk: the filter then limits the speed alone."""
        sc = load_scenario("paper")
        station = make_dual_arm_station(sc)
        L = command_limits(station.plant, station.arms, sc)
        self.assertTrue(np.isinf(L.acceleration).all() and np.isinf(L.jerk).all())
        n = len(station.q0)
        commands = filtered_step(L, station.q0, np.r_[station.q0 + 1.0, np.zeros(n)], duration=0.5)
        v = commands[n:]
        self.assertEqual(limit_violations(commands, L, DT)["velocity"], 0)
        self.assertGreater(np.abs(v).max(), 0.99 * L.velocity.min())  # at the speed limit, not slower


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
