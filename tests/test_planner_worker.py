"""PlannerWorker: vp_apf_plus's plans made in a process of their own (`--realtime`, `control`): the
same plan as the law's own, a paced run with the worker that moves as the simulation does, and a
worker that cannot start said in one line."""

import unittest

import numpy as np
import pytest
from pydrake.common.yaml import yaml_dump_typed

from diagrams.scenario import load_scenario
from diagrams.simulation import build_simulation
from systems.planner_worker import PlannerWorker, PlannerWorkerError
from systems.vp_apf_plus import VpApfPlusController


def crossing(**changes):
    sc = load_scenario("crossing")
    sc.method = "vp_apf_plus"
    for k, v in changes.items():
        setattr(sc, k, v)
    return sc


class TestPlannerWorker(unittest.TestCase):
    @pytest.mark.slow  # plans: seconds where the kernels run as Python
    def test_the_worker_answers_the_laws_own_plan(self):
        """The first plan of `crossing`, asked of the worker and made by the law in this process: the
        same waypoints, targets and kind (both deterministic in the scenario's seed and the attempt)."""
        sc = crossing()
        worker = PlannerWorker(yaml_dump_typed(sc))
        try:
            with build_simulation(sc, check_reach=False) as sim:
                law = next(s for s in sim.diagram.GetSystems() if isinstance(s, VpApfPlusController))
                q0, goals = sim.station.q0, np.array([sc.goal_left, sc.goal_right])
                here = law.make_plan(q0, goals)
            asked = worker.submit(q0, goals, 0, None)
            self.assertIsNone(worker.answer(asked + 1))  # nothing for a request never made
            plan, wall = worker.wait(asked, timeout=60.0)
        finally:
            worker.close()
        self.assertEqual(plan.kind, here.kind)
        np.testing.assert_array_equal(plan.W, here.W)
        np.testing.assert_array_equal(plan.targets, here.targets)
        np.testing.assert_array_equal(plan.table, here.table)
        self.assertGreater(wall, 0.0)

    def test_a_worker_that_cannot_build_its_law_says_so_in_one_line(self):
        sc = crossing()
        sc.robot = "no_such_robot.yaml"
        with self.assertRaises(PlannerWorkerError) as e:
            PlannerWorker(yaml_dump_typed(sc))
        self.assertIn("could not build the law", str(e.exception))
        self.assertEqual(len(str(e.exception).splitlines()), 1)

    @pytest.mark.slow
    def test_a_paced_run_plans_in_the_worker_and_moves_as_the_simulation(self):
        """`crossing` for 2 s at real-time rate 1 (its plans in the worker) and simulated as fast as
        possible (its plans in the events): with every plan back within its budget the worker's plan
        takes over at the same tick, so the two runs are the same run (distance and times to goal to
        the digit); a plan over budget would take over later, which the run says."""
        paced = build_simulation(crossing(duration=2.0, simulator_config=_realtime()))
        with paced:
            m_paced = paced.run()
        with build_simulation(crossing(duration=2.0)) as sim:
            m_sim = sim.run()
        self.assertTrue(m_paced["planner_worker"])
        self.assertFalse(m_sim["planner_worker"])
        if m_paced["plans_over_budget"] == 0:
            self.assertEqual(m_paced["min_distance_m"], m_sim["min_distance_m"])
            self.assertEqual(m_paced["time_to_goal_s"], m_sim["time_to_goal_s"])
        else:
            self.assertGreater(m_paced["longest_plan_s"], load_scenario("crossing").vp_apf_plus.plan_budget_s)
        self.assertTrue(m_paced["reached"]["left"] and m_paced["reached"]["right"])


def _realtime():
    from pydrake.systems.analysis import SimulatorConfig
    config = load_scenario("crossing").simulator_config
    return SimulatorConfig(integration_scheme=config.integration_scheme, max_step_size=config.max_step_size,
                           accuracy=config.accuracy, use_error_control=config.use_error_control,
                           target_realtime_rate=1.0, publish_every_time_step=config.publish_every_time_step)


if __name__ == "__main__":
    unittest.main()
