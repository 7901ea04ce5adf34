"""The compiled path's robot model (systems/serial_chain.py) against Drake's plant and SceneGraph."""

import dataclasses
import math
import unittest

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable

from diagrams.scenario import load_scenario
from diagrams.simulation import build_simulation
from systems.serial_chain import NotRepresentable, _check_against_plant, check_against_scene_graph


class TestSerialChains(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.sim = build_simulation(load_scenario("paper"))
        cls.law = cls.sim.controller
        cls.chains = cls.law._chains

    def test_kinematics_equal_the_plants(self):
        plant, arms = self.sim.station.plant, self.sim.station.arms
        ctx = plant.CreateDefaultContext()
        W = plant.world_frame()
        rng = np.random.default_rng(11)
        for _ in range(20):
            q = rng.uniform(-math.pi, math.pi, 12)
            plant.SetPositions(ctx, q)
            p_E, J_E, *_ = self.chains.geometry(q, math.inf)
            for k, arm in enumerate(arms):
                J = plant.CalcJacobianSpatialVelocity(ctx, JacobianWrtVariable.kV, arm.ee_frame, np.zeros(3), W, W)
                np.testing.assert_allclose(J_E[k], J, atol=1e-9)
                np.testing.assert_allclose(p_E[k], plant.CalcPointsPositions(ctx, arm.ee_frame, np.zeros(3), W)[:, 0],
                                           atol=1e-9)

    def test_capsule_distances_equal_scene_graphs(self):
        # Every capsule pair, 20 random configurations: within FCL's measured 1e-3 m (never below the
        # exact distance by more than rounding).
        st = self.sim.station
        worst = check_against_scene_graph(self.chains, st.plant, st.scene_graph, self.sim.diagram, st.arms,
                                          self.law._row, samples=20)
        self.assertLess(worst, 1e-3)

    def test_a_wrong_chain_is_caught_by_the_construction_check(self):
        st = self.sim.station
        axis = self.chains.axis.copy()
        axis[2] *= -1.0  # one joint turning the wrong way
        bad = dataclasses.replace(self.chains, axis=axis)
        inspector = st.scene_graph.model_inspector()
        element_of_body = {}  # not reached: the kinematics differ first
        with self.assertRaisesRegex(NotRepresentable, "does not reproduce the plant's kinematics"):
            _check_against_plant(bad, st.plant, st.arms, self.law._mask, element_of_body, inspector, self.law._row)


if __name__ == "__main__":
    unittest.main()
