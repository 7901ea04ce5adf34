"""DualArmPlanner: goal postures hold the goals with clearance, paths keep d + margin along every edge,
the conflict proof, determinism."""

import unittest
import numpy as np
import pytest

from diagrams.diffik_qp import make_collision_checker
from diagrams.scenario import load_scenario
from systems.dual_arm_planner import DualArmPlanner


class TestPlanner(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.sc = load_scenario("crossing")
        checker, arms = make_collision_checker(cls.sc)
        cls.planner = DualArmPlanner(checker=checker, arms=arms,
                                     safety_distance=cls.sc.safety_distance, margin=0.02)
        cls.q0 = np.r_[cls.sc.q0_left, cls.sc.q0_right]
        cls.goals = np.array([cls.sc.goal_left, cls.sc.goal_right])

    def test_goal_posture_holds_both_goals_with_clearance(self):
        q = self.planner.goal_configuration(self.q0, self.goals, np.random.default_rng(0))
        self.assertIsNotNone(q)
        np.testing.assert_allclose(self.planner.ee_positions(q), self.goals, atol=2e-4)
        self.assertGreaterEqual(self.planner.distance(q), self.sc.safety_distance + 0.02)

    def test_path_keeps_the_clearance_along_every_edge(self):
        P = self.planner
        q_goal = P.goal_configuration(self.q0, self.goals, np.random.default_rng(0))
        # The straight path between start and goal posture passes too close (the scenario's point):
        # the planner must go round.
        path = P.path(self.q0, q_goal, np.random.default_rng(1))
        self.assertIsNotNone(path)
        np.testing.assert_array_equal(path[0], self.q0)
        np.testing.assert_array_equal(path[-1], q_goal)
        worst = min(P.distance(a + s * (b - a)) for a, b in zip(path[:-1], path[1:])
                    for s in np.linspace(0.0, 1.0, 41))
        # The checker tests edges every 0.02 rad; between two tests the arms can close by a few mm.
        self.assertGreater(worst, self.sc.safety_distance + 0.02 - 0.005)

    def test_rrt_finds_a_path_where_the_trivial_ones_fail(self):
        P = self.planner
        q_goal = P.goal_configuration(self.q0, self.goals, np.random.default_rng(0))
        path = P._rrt_connect(self.q0, q_goal, np.random.default_rng(2), 1500, 0.25, P.edge_free)
        self.assertIsNotNone(path)
        short = P._shortcut(path, P.edge_free)
        self.assertLessEqual(len(short), len(path))
        self.assertTrue(all(P.edge_free(a, b) for a, b in zip(short[:-1], short[1:])))

    @pytest.mark.slow  # plans: seconds where the kernels run as Python
    def test_random_shortcuts_shorten_and_keep_every_edge_free(self):
        P = self.planner
        q_goal = P.goal_configuration(self.q0, self.goals, np.random.default_rng(0))
        path = P._rrt_connect(self.q0, q_goal, np.random.default_rng(2), 1500, 0.25, P.edge_free)
        short = P._random_shortcuts(path, np.random.default_rng(3))
        length = lambda w: float(np.linalg.norm(np.diff(w, axis=0), axis=1).sum())  # noqa: E731
        self.assertLessEqual(length(short), length(path) + 1e-9)
        np.testing.assert_array_equal(short[0], path[0])
        np.testing.assert_array_equal(short[1], path[1])  # the first edge is kept
        np.testing.assert_array_equal(short[-1], path[-1])
        self.assertTrue(all(P.edge_free(a, b) for a, b in zip(short[:-1], short[1:])))

    def test_same_rng_same_path(self):
        P = self.planner
        q_goal = P.goal_configuration(self.q0, self.goals, np.random.default_rng(0))
        a = P._rrt_connect(self.q0, q_goal, np.random.default_rng(5), 1500, 0.25, P.edge_free)
        b = P._rrt_connect(self.q0, q_goal, np.random.default_rng(5), 1500, 0.25, P.edge_free)
        np.testing.assert_array_equal(a, b)

    def test_conflict_proof(self):
        P = self.planner
        np.testing.assert_allclose(P.ee_depth, [0.05, 0.05], atol=1e-9)  # the tool point on its capsule's axis
        self.assertFalse(P.goals_conflict(self.goals, self.sc.safety_distance))
        g = np.array([[0.55, 0.02, -0.2], [0.55, -0.02, -0.2]])
        self.assertTrue(P.goals_conflict(g, self.sc.safety_distance))

    def test_yield_posture_puts_the_leader_on_its_goal(self):
        P = self.planner
        g = np.array([[0.55, 0.02, -0.2], [0.55, -0.02, -0.2]])
        q = P.goal_configuration(self.q0, g, np.random.default_rng(0), leader=0, seeds=4)
        self.assertIsNotNone(q)
        ee = P.ee_positions(q)
        self.assertLess(np.linalg.norm(ee[0] - g[0]), 2e-4)
        self.assertGreaterEqual(P.distance(q), self.sc.safety_distance + 0.02)
        self.assertGreater(np.linalg.norm(ee[1] - g[1]), 0.05)  # the follower could not get there


if __name__ == "__main__":
    unittest.main()
