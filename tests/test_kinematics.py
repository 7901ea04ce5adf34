"""The paper's forward kinematics (Eq 1–2, numpy) agrees with Drake's MultibodyPlant."""

import unittest

import numpy as np

from diagrams.scenario import Scenario
from diagrams.station import make_plant
from models.dh import default_dual_arm, forward_kinematics


class TestForwardKinematics(unittest.TestCase):
    def test_numpy_fk_matches_plant_on_random_configurations(self):
        spec = default_dual_arm()
        plant, _, _, arms = make_plant(Scenario())
        ctx = plant.CreateDefaultContext()
        rng = np.random.default_rng(1)
        for _ in range(300):
            q = rng.uniform(-np.pi, np.pi, plant.num_positions())
            plant.SetPositions(ctx, q)
            for arm in arms:
                poses = forward_kinematics(spec.arm, q[arm.q_indices], spec.X_RB(arm.name))
                for i, X in enumerate(poses, start=1):
                    X_drake = plant.GetFrameByName(f"link{i}", arm.instance).CalcPoseInWorld(ctx)
                    np.testing.assert_allclose(X[:3, 3], X_drake.translation(), atol=1e-9, rtol=0)
                    np.testing.assert_allclose(X[:3, :3], X_drake.rotation().matrix(), atol=1e-9, rtol=0)

    def test_zero_pose_is_stretched_sideways(self):
        spec = default_dual_arm()
        p_left = forward_kinematics(spec.arm, np.zeros(6), spec.X_RB("left"))[-1][:3, 3]
        p_right = forward_kinematics(spec.arm, np.zeros(6), spec.X_RB("right"))[-1][:3, 3]
        reach = 0.30 + 0.30 + 0.25 + 0.10
        np.testing.assert_allclose(p_left, [0, 0.30 + reach, 0], atol=1e-12)
        np.testing.assert_allclose(p_right, [0, -0.30 - reach, 0], atol=1e-12)

    def test_joint6_moves_the_end_effector(self):
        spec = default_dual_arm()
        q = np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.0])
        p0 = forward_kinematics(spec.arm, q)[-1][:3, 3]
        q[5] = 0.5
        p1 = forward_kinematics(spec.arm, q)[-1][:3, 3]
        self.assertGreater(np.linalg.norm(p1 - p0), 0.04)
