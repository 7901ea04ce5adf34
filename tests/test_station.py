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

    def test_gains_are_stable_at_a_pose_where_the_start_pose_gains_were_not(self):
        """With gains from the start pose's inertias alone, the right arm's pose below (reached by
        vp_apf_plus on an out-of-benchmark task) needs a plant step under 0.7 ms, and at 1 ms the arm,
        told to hold it, vibrated at the effort limits. The station scales those inertias
        (`pid_inertia_stable_everywhere`): the step is stable there and the arm comes to rest on it."""
        from diagrams.station import pid_step_bounds
        q0_right = [2.017, 1.327, 1.613, -0.2, 2.004, 1.924]
        sim = build_simulation(Scenario(method="hold", duration=2.0, q0_right=q0_right))
        st = sim.station
        q = st.q0.copy()
        q[6:] = [2.575, -0.053, 0.19, 0.024, 0.215, 0.718]
        start_pose = st.pid_inertia.copy()
        for a in st.arms:
            start_pose[a.v_indices] /= st.pid_gain_scale[a.name]
        self.assertLess(pid_step_bounds(st.plant, st.arms, start_pose, 60.0, 2.0, q[:, None])["right"][0], 0.7e-3)
        self.assertLess(st.pid_gain_scale["right"], 0.9)
        self.assertGreater(st.pid_gain_scale["right"], 0.3)
        source = sim.diagram.GetSubsystemByName("hold")
        ctx = source.GetMyMutableContextFromRoot(sim.simulator.get_mutable_context())
        source.get_mutable_source_value(ctx).set_value(np.r_[q, np.zeros(12)])
        m = sim.run()
        x = sim.logs()["state"].data()
        self.assertFalse(m["pid_unstable"])
        self.assertGreater(m["pid_step_bound_s"]["right"], sim.scenario.plant_config.time_step)
        self.assertEqual(m["pid_gain_scale"], {k: round(c, 4) for k, c in st.pid_gain_scale.items()})
        self.assertLess(np.abs(x[18:, -20:]).max(), 1e-3)  # at rest in the last 0.1 s
        np.testing.assert_allclose(x[6:12, -1], q[6:], atol=1e-4)
        self.assertLess(np.abs(sim.logs()["torque"].data()[6:, -100:]).max(), 200.0)  # off the effort limits

    def test_gain_scale_is_the_largest_with_the_margin_at_the_sampled_poses(self):
        """c is exact: at c the worst of the sampled poses has PID_STEP_MARGIN steps; c ≤ 1."""
        from diagrams.station import PID_STEP_MARGIN, pid_inertia_stable_everywhere, pid_pose_samples, pid_step_bounds
        st = build_simulation(Scenario(method="hold", duration=0.01)).station
        ctx = st.plant.CreateDefaultContext()
        st.plant.SetPositions(ctx, st.q0)
        start_pose = 1.0 / np.diag(np.linalg.inv(st.plant.CalcMassMatrix(ctx)))
        for h in (1e-3, 2e-3):
            inertia, scale = pid_inertia_stable_everywhere(st.plant, st.arms, start_pose, st.q0, 60.0, 2.0, h)
            Q = pid_pose_samples(st.arms, st.q0)
            self.assertEqual(Q.shape, (12, 401))
            for name, b in pid_step_bounds(st.plant, st.arms, inertia, 60.0, 2.0, Q).items():
                with self.subTest(h=h, arm=name):
                    self.assertLessEqual(scale[name], 1.0)
                    self.assertAlmostEqual(b.min(), PID_STEP_MARGIN * h, delta=1e-9 * h)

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


class TestJointToActuator(unittest.TestCase):
    """The one PidController's output projection: each arm joint's torque on its own actuator."""

    URDF = """<robot name="r">
      <link name="world"/><link name="base"/>
      <joint name="weld" type="fixed"><parent link="world"/><child link="base"/></joint>
      <link name="a"><inertial><mass value="1"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial></link>
      <link name="b"><inertial><mass value="1"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial></link>
      <joint name="j1" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
      <joint name="j2" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
      {transmission}
    </robot>"""
    TRANSMISSION = """<transmission type="SimpleTransmission" name="t_{j}"><joint name="{j}"/><actuator name="m_{j}"/>
      <mechanicalReduction>1</mechanicalReduction></transmission>"""

    def _plant(self, actuated):
        from pydrake.multibody.parsing import Parser
        from pydrake.multibody.plant import MultibodyPlant
        plant = MultibodyPlant(0.001)
        text = self.URDF.format(transmission="".join(self.TRANSMISSION.format(j=j) for j in actuated))
        Parser(plant).AddModelsFromString(text, "urdf")
        plant.Finalize()
        return plant

    def test_the_station_robot_is_identity(self):
        from diagrams.station import joint_to_actuator
        plant, _, _, arms = make_plant(Scenario())
        v = np.concatenate([a.v_indices for a in arms])
        np.testing.assert_array_equal(joint_to_actuator(plant, v), np.eye(12))

    def test_actuators_in_another_order_are_followed(self):
        from diagrams.station import joint_to_actuator
        plant = self._plant(["j2", "j1"])  # actuator 0 drives j2
        P_y = joint_to_actuator(plant, np.array([0, 1]))
        np.testing.assert_array_equal(P_y, [[0.0, 1.0], [1.0, 0.0]])

    def test_an_unactuated_joint_is_a_scenario_error(self):
        from diagrams.scenario import ScenarioError
        from diagrams.station import joint_to_actuator
        plant = self._plant(["j1"])
        with self.assertRaisesRegex(ScenarioError, "joint 'j2' needs exactly one actuator"):
            joint_to_actuator(plant, np.array([0, 1]))


class TestSampling(unittest.TestCase):
    def test_a_law_reads_the_state_of_the_instant_it_updates_at(self):
        """The plant's step is a discrete update (unsampled output ports), simultaneous with the
        law's: the update at t_k reads the plant state of t_k, the one the state logger records at t_k
        (its goal error, logged at t_k+1, is that state's to 1e-12 m). With sampled ports the plant
        stepped first and the law read the state of t_k + 1 ms (millimetres apart while moving)."""
        from diagrams.scenario import load_scenario
        from systems.apf_common import TELEMETRY
        import dataclasses
        sim = build_simulation(dataclasses.replace(load_scenario("crossing"), duration=0.3))
        sim.run()
        logs = sim.logs()
        x, tel = logs["state"].data(), logs["telemetry"].data()
        np.testing.assert_allclose(logs["state"].sample_times(), logs["telemetry"].sample_times())
        plant, arm = sim.station.plant, sim.station.arms[0]
        ctx = plant.CreateDefaultContext()
        column = TELEMETRY.index("goal_error_left")
        moved = 0.0
        for k in range(10, x.shape[1] - 1):
            plant.SetPositions(ctx, x[:plant.num_positions(), k])
            p = plant.CalcPointsPositions(ctx, arm.ee_frame, np.zeros(3), plant.world_frame())[:, 0]
            expected = np.linalg.norm(np.asarray(sim.scenario.goal_left) - p)
            self.assertAlmostEqual(tel[column, k + 1], expected, delta=1e-12)
            moved = max(moved, abs(tel[column, k + 1] - tel[column, k]))
        self.assertGreater(moved, 1e-3)  # the arm moves: a one-step-late read would not pass


class TestPidMode(unittest.TestCase):
    """`station.pid_mode`'s two derived conditions (ζ √c ≥ 1; the law's loop around the least damped
    joint mode is Hurwitz with a gain margin g, 2 ζ_m ω_m > g K (1 − 4 ζ_m²)) at the defaults ω = 60,
    ζ = 2, K = 6, g = 1.25."""

    def mode(self, c=1.0, zeta_m=0.5, held=False, law_rate=6.0):
        from diagrams.scenario import PidParams
        from diagrams.station import pid_mode
        scales = {"left": 1.0, "right": c, **({"held": 1.0} if held else {})}
        lam = (zeta_m / 2.0) ** 2  # ζ_m = ζ √λ
        return pid_mode(PidParams(), scales, {"left": 1.0, "right": lam}, law_rate)[0]

    def test_the_bounds(self):
        self.assertEqual(self.mode(), "apparent_inertia")
        self.assertEqual(self.mode(c=0.24), "inverse_dynamics")  # ζ √c = 0.98
        self.assertEqual(self.mode(c=0.26), "apparent_inertia")  # 1.02
        # Routh at g K = 7.5, ω_m = 30 ζ_m: 2 ζ_m ω_m = 60 ζ_m² > 7.5 (1 − 4 ζ_m²)  <=>  ζ_m > 0.2887
        self.assertEqual(self.mode(zeta_m=0.28), "inverse_dynamics")  # Hurwitz (ζ_m > 0.2673), no margin
        self.assertEqual(self.mode(zeta_m=0.30), "apparent_inertia")
        self.assertEqual(self.mode(zeta_m=0.30, law_rate=12.0), "inverse_dynamics")  # a faster law needs more
        self.assertEqual(self.mode(zeta_m=0.5, law_rate=1e6), "apparent_inertia")  # ζ_m ≥ 1/2: any rate
        self.assertEqual(self.mode(held=True), "inverse_dynamics")
