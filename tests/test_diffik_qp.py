"""The QP peer: Drake's DifferentialInverseKinematicsSystem in the same station and scenarios."""

import unittest

import pytest

from diagrams.scenario import load_scenario
from diagrams.simulation import build_simulation


class TestDiffIkQp(unittest.TestCase):
    @pytest.mark.slow
    def test_keeps_clearance_on_crossing(self):
        sc = load_scenario("crossing")
        sc.method = "diffik_qp"
        sim = build_simulation(sc)
        m = sim.run()
        self.assertFalse(m["collided"])
        # Its constraint is a one-step linearisation at the measured state, and the PIDs lag the
        # integrated reference: measured, it dips up to 7 mm below d. 1 cm is the stated tolerance.
        self.assertGreater(m["min_distance_m"], sc.safety_distance - 0.01)
        self.assertIsInstance(m["qp_failure_steps"], int)
        self.assertIsNotNone(m["controller_step_us"])
        # The QP is solved once per control period, in the glue's discrete update, whose own wall time
        # is a state of the glue (logged), not a list on it.
        from diagrams.metrics import update_times_us
        self.assertEqual(update_times_us(sim.logs()).shape, (2, round(sc.duration / sc.control_period)))
        self.assertFalse(hasattr(sim.controller, "step_times_us"))

    def test_qp_failures_are_counted_in_the_context(self):
        """From a start inside d (0.5 m apart, d = 0.55 m) Drake's QP is infeasible at every update:
        each of the 40 updates of 0.2 s is counted, in the glue's discrete state, so a fresh context
        of the same system counts none; Drake's warning of each (a kilobyte line) is not printed."""
        sc = load_scenario("paper")
        sc.method, sc.duration, sc.safety_distance = "diffik_qp", 0.2, 0.55
        sim = build_simulation(sc)
        with self.assertNoLogs("drake", level="WARNING"):
            m = sim.run()
        self.assertEqual(m["qp_failure_steps"], 40)
        from run_sim import summary
        self.assertIn("QP failed     at 40 of 40 updates", summary(m))
        self.assertEqual(sim.controller.qp_failure_steps(sim.controller.CreateDefaultContext()), 0)

    def test_uses_drakes_class(self):
        from pydrake.multibody.inverse_kinematics import DifferentialInverseKinematicsSystem
        sc = load_scenario("paper")
        sc.method, sc.duration = "diffik_qp", 0.05
        sim = build_simulation(sc)
        self.assertIsInstance(sim.diagram.GetSubsystemByName("diffik_qp_solver"), DifferentialInverseKinematicsSystem)

    def test_checker_build_prints_no_info_line_and_keeps_the_log_level(self):
        import logging
        from diagrams.diffik_qp import make_collision_checker
        log = logging.getLogger("drake")
        before = log.level
        with self.assertNoLogs("drake", level="INFO"):
            make_collision_checker(load_scenario("paper"))
        self.assertEqual(log.level, before)
