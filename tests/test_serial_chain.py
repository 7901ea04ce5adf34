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
        cls.chains = cls.law.serial_chains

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
                                          self.law.geometry_rows, samples=20)
        self.assertLess(worst, 1e-3)

    def test_a_wrong_chain_is_caught_by_the_construction_check(self):
        st = self.sim.station
        axis = self.chains.axis.copy()
        axis[2] *= -1.0  # one joint turning the wrong way
        bad = dataclasses.replace(self.chains, axis=axis)
        inspector = st.scene_graph.model_inspector()
        element_of_body = {}  # not reached: the kinematics differ first
        with self.assertRaisesRegex(NotRepresentable, "does not reproduce the plant's kinematics"):
            _check_against_plant(bad, st.plant, st.arms, self.law.joint_masks, element_of_body, inspector,
                                self.law.geometry_rows)


class TestLawTables(unittest.TestCase):
    def test_packed_tables_unpack_into_the_same_arrays(self):
        # What a law's update reads is packed once into two buffers (layout.pack_law_tables) and
        # unpacked inside the kernels (law_tables): every part comes back equal, in shape and value.
        from systems.kernels.layout import law_tables, pack_law_tables
        rng = np.random.default_rng(3)
        chain = (rng.normal(size=17), rng.integers(0, 9, size=11))
        mask, prm = (rng.random((14, 12)) > 0.5).astype(float), rng.normal(size=13)
        lim = (np.arange(12) // 6, rng.random(12) + 1.0, -rng.random(12), rng.random(12), 0.001, 12)
        on_ee = rng.random(14) > 0.5
        first_three = np.array([[0, 1, 2], [6, 7, 8]])
        for chain_in, on_ee_in, seed in ((chain, on_ee, 2**63 - 1), (None, None, 0)):
            t = law_tables(*pack_law_tables(chain=chain_in, mask=mask, prm=prm, arm_of_v=lim[0], v_limit=lim[1],
                                            q_lower=lim[2], q_upper=lim[3], dt=lim[4], max_distance=0.35,
                                            on_ee=on_ee_in, seed=seed, first_three=first_three))
            c, m, p, limits, bound, ee = t.chain, t.mask, t.prm, t.limits, t.max_distance, t.on_ee
            self.assertEqual(t.seed, seed)
            np.testing.assert_array_equal(t.first_three, first_three)
            if chain_in is None:
                self.assertEqual((len(c[0]), len(c[1])), (0, 0))
                np.testing.assert_array_equal(ee, np.zeros(14))
            else:
                np.testing.assert_array_equal(c[0], chain[0])
                np.testing.assert_array_equal(c[1], chain[1])
                np.testing.assert_array_equal(ee, on_ee.astype(int))
            np.testing.assert_array_equal(m, mask)
            np.testing.assert_array_equal(p, prm)
            self.assertEqual(bound, 0.35)
            arm_of_v, v_limit, q_lower, q_upper, dt, nq = limits
            for got, want in zip((arm_of_v, v_limit, q_lower, q_upper), lim[:4]):
                np.testing.assert_array_equal(got, want)
            self.assertEqual((dt, nq), (0.001, 12))

    def test_packed_plan_unpacks_into_the_same_arrays(self):
        # vp_apf_plus's plan is one float buffer (kernels.vp_apf_plus.pack_plan), its flags held as floats:
        # plan_tables gives back every table and the flags as integers (a yielding arm of −1 included).
        from systems.kernels.vp_apf_plus import pack_plan, plan_tables
        rng = np.random.default_rng(4)
        K, nq = 7, 12
        W, E, T = rng.normal(size=(K, nq)), rng.normal(size=(K, 2, 3)), rng.random(K - 1)
        V, targets, goals = rng.random(K), rng.normal(size=(2, 3)), rng.normal(size=(2, 3))
        for flags in ((True, -1, False), (False, 1, True)):
            got = plan_tables(pack_plan(W, E, T, V, targets, goals, flags))
            for a, b in zip(got[:6], (W, E, T, V, targets, goals)):
                np.testing.assert_array_equal(a, b)
            self.assertEqual(tuple(got[6]), tuple(int(f) for f in flags))


if __name__ == "__main__":
    unittest.main()
