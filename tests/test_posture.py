"""The planner's compiled geometry (`systems.kernels.posture`) against Drake's own answers: the
capsules' least distance against SceneGraph's, edges against the collision checker, goal postures
against the plant's kinematics and SceneGraph, and how often a posture is found against Drake's
InverseKinematics on the same benchmark tasks."""

import unittest

import numpy as np
import pytest

from diagrams.bench import _Sampler, bench_base, make_task
from diagrams.diffik_qp import make_collision_checker
from diagrams.scenario import load_scenario
from diagrams.simulation import build_simulation
from systems.dual_arm_planner import DualArmPlanner
from systems.kernels import posture as K
from systems.vp_apf_plus import VpApfPlusController
from tests import test_dual_arm_planner

MARGIN = 0.02


def compiled_and_drake_planners(scenario):
    """The planner of a vp_apf_plus law (on the law's compiled geometry) and one on Drake alone, both
    for `scenario`'s robot at d + MARGIN."""
    scenario.method = "vp_apf_plus"
    with build_simulation(scenario, check_reach=False) as sim:
        law = next(s for s in sim.diagram.GetSystems() if isinstance(s, VpApfPlusController))
        compiled = law._planner
    checker, arms = make_collision_checker(scenario)
    drake = DualArmPlanner(checker=checker, arms=arms, safety_distance=scenario.safety_distance, margin=MARGIN)
    compiled.margin = MARGIN
    return compiled, drake


class TestPlannerOnCompiledGeometry(test_dual_arm_planner.TestPlanner):
    """Every planner test again, on the compiled postures and edges."""

    @classmethod
    def setUpClass(cls):
        super().setUpClass()
        cls.planner, cls.drake = compiled_and_drake_planners(load_scenario("crossing"))
        assert cls.planner._chain is not None


class TestAgainstDrake(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.sc = load_scenario("crossing")
        cls.P, cls.D = compiled_and_drake_planners(cls.sc)
        cls.lo, cls.hi = np.maximum(cls.D.q_lower, -np.pi), np.minimum(cls.D.q_upper, np.pi)

    def test_least_distance_is_scene_graphs(self):
        """Within FCL's capsule tolerance (`SCENE_GRAPH_TOLERANCE`; measured here: a few µm)."""
        rng = np.random.default_rng(3)
        for _ in range(60):
            q = rng.uniform(self.lo, self.hi)
            self.assertAlmostEqual(self.P.distance(q), self.D.distance(q), delta=1e-5)

    @pytest.mark.slow  # 150 edges sampled 1001 times: minutes where the kernels run as Python
    def test_edges_agree_with_the_collision_checker(self):
        """Both sample an edge 0.02 apart (at different points): they agree on every edge whose least
        distance (sampled 50× finer, on the capsules whose distance is SceneGraph's, the test above) is
        3 mm away from the padding, and on most of the others."""
        padding = self.P.set_clearance(MARGIN)
        self.D.set_clearance(MARGIN)
        rng = np.random.default_rng(4)
        agree, clear_cases = 0, 0
        for _ in range(150):
            q0 = rng.uniform(self.lo, self.hi)
            q1 = q0 + rng.uniform(-0.4, 0.4, size=len(q0))
            ours, drakes = self.P.edge_free(q0, q1), self.D.edge_free(q0, q1)
            fine = min(self.P.distance(q0 + s * (q1 - q0)) for s in np.linspace(0.0, 1.0, 1001))
            agree += ours == drakes
            if abs(fine - padding) > 0.003:
                clear_cases += 1
                self.assertEqual(ours, fine >= padding, f"edge least distance {fine:.4f}, padding {padding:.3f}")
        self.assertGreater(clear_cases, 100)
        self.assertGreaterEqual(agree, 145)

    @pytest.mark.slow
    def test_goal_postures_on_benchmark_tasks_hold_in_drake(self):
        """On crossing and conflicting tasks of a seed of their own: every posture the compiled solve
        returns puts the end-effectors on their goals by the plant's kinematics (the leader's, on a
        yield) and keeps SceneGraph's distance ≥ d + margin, inside the joint limits; it finds a
        posture at least as often as Drake's InverseKinematics does."""
        base = bench_base(None, 10.0)
        sampler = _Sampler(base)
        found = {"compiled": 0, "drake": 0}
        for family in ("crossing", "conflicting"):
            for i in range(6):
                task = make_task(sampler, 17, family, i)
                q0 = np.r_[task["q0_left"], task["q0_right"]]
                goals = np.array([task["goal_left"], task["goal_right"]])
                leader = None if family == "crossing" else 0
                for name, planner in (("compiled", self.P), ("drake", self.D)):
                    q = planner.goal_configuration(q0, goals, np.random.default_rng(i), leader=leader, seeds=3,
                                                   margin=MARGIN)
                    if q is None:
                        continue
                    found[name] += 1
                    ee = self.D.ee_positions(q)
                    arms = (0, 1) if leader is None else (leader,)
                    for k in arms:
                        self.assertLess(np.linalg.norm(ee[k] - goals[k]), 2e-4, f"{family} {i} {name}")
                    self.assertGreaterEqual(self.D.distance(q), self.sc.safety_distance + MARGIN - 1e-9)
                    self.assertTrue(np.all(q >= self.D.q_lower - 1e-12) and np.all(q <= self.D.q_upper + 1e-12))
        self.assertGreaterEqual(found["compiled"], found["drake"], found)
        self.assertGreaterEqual(found["compiled"], 10, found)

    def test_a_posture_from_interpenetrating_arms_reaches_the_clearance(self):
        """A guess with the arms through each other: the clearance rows push them apart while the
        end-effectors stay on their goals."""
        q0 = np.r_[self.sc.q0_left, self.sc.q0_right]
        goals = self.D.ee_positions(q0)
        guess = q0.copy()
        rng = np.random.default_rng(0)
        for _ in range(400):  # a configuration with the arms overlapping, near q0
            guess = q0 + rng.normal(0.0, 0.6, size=len(q0))
            if self.D.distance(guess) < -0.01:
                break
        self.assertLess(self.D.distance(guess), -0.01)
        clearance = self.sc.safety_distance + MARGIN
        q, feasible, _, used = K.goal_posture(q0, guess, goals, -1, clearance, self.D.q_lower, self.D.q_upper,
                                              self.P._chain, self.P._mask, 1e-4, 300)
        if feasible:
            self.assertGreaterEqual(self.D.distance(q), clearance)
            np.testing.assert_allclose(self.D.ee_positions(q), goals, atol=1e-4)
        else:  # a local minimum is allowed, not a false claim: the answer is infeasible in Drake too
            self.assertTrue(self.D.distance(q) < clearance or
                            np.linalg.norm(self.D.ee_positions(q) - goals, axis=1).max() > 1e-4)
        self.assertLessEqual(used, 300)

    def test_joints_stay_inside_tight_bounds(self):
        """Bounds 0.1 rad either side of q0: every joint of the answer stays inside them."""
        q0 = np.r_[self.sc.q0_left, self.sc.q0_right]
        goals = np.array([self.sc.goal_left, self.sc.goal_right])
        lo, hi = q0 - 0.1, q0 + 0.1
        q, feasible, _, _ = K.goal_posture(q0, q0, goals, -1, -1.0, lo, hi, self.P._chain, self.P._mask, 1e-4, 200)
        self.assertTrue(np.all(q >= lo) and np.all(q <= hi))
        self.assertFalse(feasible)  # the goals are farther than the bounds allow


if __name__ == "__main__":
    unittest.main()
