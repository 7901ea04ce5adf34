"""The station: collision filtering, gravity feed-forward + PID hold, logging, integrator choice."""

import unittest

import numpy as np

from diagrams.scenario import Scenario
from diagrams.simulation import build_simulation
from diagrams.station import make_plant


class TestStation(unittest.TestCase):
    def test_only_inter_arm_pairs_are_reported(self):
        plant, sg, diagram, arms = make_plant(Scenario())
        ctx = diagram.CreateDefaultContext()
        query = sg.get_query_output_port().Eval(sg.GetMyContextFromRoot(ctx))
        pairs = query.ComputeSignedDistancePairwiseClosestPoints(np.inf)
        inspector = query.inspector()
        left = {plant.GetBodyFrameIdOrThrow(b) for b in arms[0].body_indices}
        self.assertEqual(len(pairs), 16)  # 4 capsules per arm, every left-right pair, nothing else
        for p in pairs:
            in_left = [inspector.GetFrameId(g) in left for g in (p.id_A, p.id_B)]
            self.assertEqual(sum(in_left), 1)
        # Zero pose: shoulders 0.6 m apart, capsule radius 0.05 -> surfaces 0.5 m apart.
        self.assertAlmostEqual(min(p.distance for p in pairs), 0.5, delta=1e-6)

    def test_hold_keeps_the_start_pose_under_gravity(self):
        sc = Scenario(method="hold", duration=1.0, q0_left=[0.3, -0.4, 0.2, 0.5, -0.3, 0.1])
        sim = build_simulation(sc)
        m = sim.run()
        x = sim.logs()["state"].data()
        nq = sim.station.plant.num_positions()
        self.assertLess(np.abs(x[:nq] - sim.station.q0[:, None]).max(), 1e-3)
        self.assertGreater(m["max_joint_torque_nm"], 10.0)  # gravity is on and compensated
        self.assertEqual(m["iterations"], 200)
        self.assertIsNone(m["controller_step_us"])

    def test_pid_tracks_a_step_in_desired_state(self):
        from pydrake.systems.framework import DiagramBuilder  # noqa: F401 (documented path)
        sc = Scenario(method="hold", duration=1.5)
        sim = build_simulation(sc)
        target = sim.station.q0.copy()
        target[:3] = [0.2, -0.2, 0.2]
        source = sim.diagram.GetSubsystemByName("hold")
        ctx = source.GetMyMutableContextFromRoot(sim.simulator.get_mutable_context())
        source.get_mutable_source_value(ctx).set_value(np.r_[target, np.zeros(12)])
        sim.run()
        q = sim.logs()["state"].data()[:12, -1]
        np.testing.assert_allclose(q, target, atol=2e-3)
