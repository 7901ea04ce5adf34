"""TApfController: same ports as VP-APF, Eq 10 and Eq 12 by hand, Jacobian-transpose mapping."""

import unittest

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable

from diagrams.scenario import load_scenario
from diagrams.simulation import build_simulation
from systems.apf_common import TELEMETRY
from test_vp_apf import step_at

T = {name: i for i, name in enumerate(TELEMETRY)}


class TestTApf(unittest.TestCase):
    def setUp(self):
        sc = load_scenario("paper")
        sc.method = "t_apf"
        sc.safety_distance = 0.45
        sc.t_apf.pair_band = 0.0
        self.sc, self.sim = sc, build_simulation(sc)

    def test_same_ports_as_vp_apf(self):
        law = self.sim.controller
        self.assertEqual([law.get_input_port(i).get_name() for i in range(law.num_input_ports())],
                         ["estimated_state", "query_object"])
        self.assertEqual([law.get_output_port(i).get_name() for i in range(law.num_output_ports())], ["state"])
        self.assertEqual(list(law.output_sizes), ["desired_state", "telemetry"])

    def test_forces_and_transpose_mapping_by_hand(self):
        P = self.sc.t_apf
        desired, tel = step_at(self.sim, np.zeros(12))
        rho = tel[T["distance"]] - self.sc.safety_distance
        plant = self.sim.station.plant
        ctx = plant.CreateDefaultContext()
        W = plant.world_frame()
        for arm, goal, sign in zip(self.sim.station.arms, (self.sc.goal_left, self.sc.goal_right), (1, -1)):
            F_a = P.zeta * (np.asarray(goal) - [0, sign * 1.25, 0])                       # Eq 10
            np.testing.assert_allclose(tel[[T[f"v_att_{arm.name}_{c}"] for c in "xyz"]], F_a, atol=1e-9)
            F_r = P.eta * (1 / rho - 1 / P.p1) / rho**2                                   # Eq 12
            F_r_tel = tel[[T[f"v_rep_{arm.name}_{c}"] for c in "xyz"]]
            np.testing.assert_allclose(F_r_tel, [0, sign * F_r, 0], atol=1e-3 * F_r)
            J_E = plant.CalcJacobianTranslationalVelocity(ctx, JacobianWrtVariable.kV, arm.ee_frame, np.zeros(3), W, W)
            body = plant.GetBodyByName("link1", arm.instance)
            p_m = tel[[T[f"p_{arm.name}_m_{c}"] for c in "xyz"]]
            p_Bm = body.body_frame().CalcPoseInWorld(ctx).inverse().multiply(p_m)
            J_m = plant.CalcJacobianTranslationalVelocity(ctx, JacobianWrtVariable.kV, body.body_frame(), p_Bm, W, W)
            qd = P.transpose_gain * (J_E[:, arm.v_indices].T @ F_a + J_m[:, arm.v_indices].T @ F_r_tel)
            qd /= max(1.0, np.max(np.abs(qd) / arm.v_limit))
            np.testing.assert_allclose(desired[12 + arm.v_indices], qd, atol=1e-9)
