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

    def test_a_pose_where_the_start_pose_gains_are_unstable_is_reported(self):
        """The PIDs' gains come from the start pose's inertias; at the right arm's pose below (reached by
        vp_apf_plus on an out-of-benchmark task) the same gains need a plant step under 0.7 ms, and at
        1 ms the arm, told to hold that pose, vibrates at the effort limits. The run says so
        (`pid_unstable`); the same start held in place is stable and at rest."""
        q0_right = [2.017, 1.327, 1.613, -0.2, 2.004, 1.924]
        for target, unstable in (([2.575, -0.053, 0.19, 0.024, 0.215, 0.718], True), (None, False)):
            sim = build_simulation(Scenario(method="hold", duration=1.0, q0_right=q0_right))
            q = sim.station.q0.copy()
            if target is not None:
                q[6:] = target
            source = sim.diagram.GetSubsystemByName("hold")
            ctx = source.GetMyMutableContextFromRoot(sim.simulator.get_mutable_context())
            source.get_mutable_source_value(ctx).set_value(np.r_[q, np.zeros(12)])
            m = sim.run()
            v = np.abs(sim.logs()["state"].data()[18:, -20:]).max()  # the right arm's speeds, last 0.1 s
            self.assertEqual(m["pid_unstable"], unstable)
            self.assertIsNone(m["pid_unstable_from_s"]["left"])
            self.assertGreater(m["pid_step_bound_s"]["left"], 2e-3)
            if unstable:
                self.assertLess(m["pid_step_bound_s"]["right"], sim.scenario.time_step)
                self.assertGreater(m["pid_unstable_from_s"]["right"], 0.0)
                self.assertGreater(v, 0.5)  # holding a fixed pose at 0.5 rad/s and more: the PID loop diverged
                self.assertAlmostEqual(m["max_joint_torque_nm"], 300.0, delta=1e-6)  # at the effort limit
            else:
                self.assertGreater(m["pid_step_bound_s"]["right"], 4e-3)
                self.assertLess(v, 1e-3)

    def test_pid_step_bounds_match_the_single_bound(self):
        from diagrams.station import pid_step_bounds, pid_time_step_bound
        sim = build_simulation(Scenario(method="hold", duration=0.01))
        st = sim.station
        rng = np.random.default_rng(3)
        lo = np.concatenate([a.q_lower for a in st.arms])
        hi = np.concatenate([a.q_upper for a in st.arms])
        Q = rng.uniform(lo, hi, size=(20, 12)).T
        bounds = pid_step_bounds(st.plant, st.arms, st.pid_inertia, 60.0, 2.0, Q)
        ctx = st.plant.CreateDefaultContext()
        for k in range(Q.shape[1]):
            st.plant.SetPositions(ctx, Q[:, k])
            M = st.plant.CalcMassMatrix(ctx)
            for a in st.arms:
                i = a.v_indices
                self.assertAlmostEqual(bounds[a.name][k], pid_time_step_bound(M[np.ix_(i, i)], st.pid_inertia[i], 60.0, 2.0),
                                       delta=1e-12)
