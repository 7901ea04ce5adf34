"""VpApfController at the systems level: ports, hand-computed Eq 18–20, finiteness, reproducibility,
SceneGraph closest points against the paper's segment distance, another D-H table."""

import tempfile
import unittest
from pathlib import Path

import pytest
import numpy as np

from diagrams.scenario import Scenario, load_scenario
from diagrams.simulation import build_simulation
from models.dh import DualArmSpec, forward_kinematics, link_segment, paper_arm
from models.generate import write_package
from systems.apf_common import TELEMETRY
from tests.reference import damped_pinv_apply
from systems.capsule_distance import capsule_distance

T = {name: i for i, name in enumerate(TELEMETRY)}


def step_at(sim, q, goals=None):
    """Run the law's discrete update once at plant positions q, in a context of its own (so that a
    goals value fixed by one call is not seen by the next); returns (desired, telemetry). Goals
    need a law built with `goals_input=True`; without goals such a law's port is fixed to the
    scenario's."""
    root = sim.diagram.CreateDefaultContext()
    plant = sim.station.plant
    plant.SetPositions(plant.GetMyMutableContextFromRoot(root), q)
    law = sim.controller
    ctx = law.GetMyMutableContextFromRoot(root)
    if law.HasInputPort("goals"):
        if goals is None:
            goals = [sim.scenario.goal_left, sim.scenario.goal_right]
        law.GetInputPort("goals").FixValue(ctx, np.asarray(goals, dtype=float).ravel())
    elif goals is not None:
        raise ValueError("this law has no goals port (build it with goals_input=True)")
    x = law.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector(0).CopyToVector()
    parts = law.split_state(x)
    return parts["desired_state"], parts["telemetry"]


class TestVpApfSystem(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.sim = build_simulation(load_scenario("paper"))  # method vp_apf by default
        cls.sim_goals = build_simulation(load_scenario("paper"), goals_input=True)  # a `goals` port

    def test_ports(self):
        law = self.sim.controller
        self.assertEqual(law.GetInputPort("estimated_state").size(), 24)
        self.assertTrue(law.HasInputPort("query_object"))
        self.assertFalse(law.HasInputPort("goals"))  # fixed goals: no port, nothing read per step
        self.assertEqual(law.num_input_ports(), 2)
        # One state output, split by a Demultiplexer into the named parts.
        self.assertEqual(law.num_output_ports(), 1)
        self.assertEqual(law.GetOutputPort("state").size(), 24 + len(TELEMETRY))
        self.assertEqual(law.output_sizes, {"desired_state": 24, "telemetry": len(TELEMETRY)})
        split = self.sim.diagram.GetSubsystemByName("vp_apf_outputs")
        self.assertEqual([split.get_output_port(i).size() for i in range(split.num_output_ports())],
                         [24, len(TELEMETRY)])
        root = self.sim.diagram.CreateDefaultContext()
        x = law.GetOutputPort("state").Eval(law.GetMyContextFromRoot(root))
        np.testing.assert_array_equal(split.get_output_port(0).Eval(split.GetMyContextFromRoot(root)), x[:24])
        np.testing.assert_array_equal(x[:12], self.sim.station.q0)  # the desired state starts at q0
        moving = self.sim_goals.controller
        self.assertEqual(moving.GetInputPort("goals").size(), 6)
        self.assertEqual(moving.num_input_ports(), 3)

    def test_goals_port_is_required_when_declared(self):
        sim = build_simulation(load_scenario("paper"), goals_input=True)
        with self.assertRaisesRegex(RuntimeError, "goals"):
            sim.run(0.01)

    def test_goals_input_is_refused_by_methods_without_goals(self):
        from diagrams.scenario import ScenarioError
        sc = load_scenario("paper")
        sc.method = "quintic"
        with self.assertRaisesRegex(ScenarioError, "no goals input"):
            build_simulation(sc, goals_input=True)

    def test_attraction_and_repulsion_match_eq_18_to_20_by_hand(self):
        # Zero pose: the closest pair is the two link-1 capsules, surfaces 0.5 m apart along y.
        sc = load_scenario("paper")
        sc.safety_distance = 0.45  # so that rho = 0.05 lies inside p1 = 0.1
        sim = build_simulation(sc)
        P = sc.vp_apf
        _, tel = step_at(sim, np.zeros(12))
        self.assertAlmostEqual(tel[T["distance"]], 0.5, delta=1e-6)
        rho = tel[T["distance"]] - sc.safety_distance
        for side, goal, sign in (("left", sc.goal_left, 1.0), ("right", sc.goal_right, -1.0)):
            p_E = np.array([0.0, sign * 1.25, 0.0])
            e = np.asarray(goal) - p_E
            en = np.linalg.norm(e)
            v_att = P.zeta * P.p0 * e / en  # Eq 18, ‖e‖ ≥ p0
            np.testing.assert_allclose(tel[[T[f"v_att_{side}_{c}"] for c in "xyz"]], v_att, atol=1e-9)
            g = min(en, P.goal_factor_cap)
            a = 1 / rho - 1 / P.p1
            v_rep = P.eta * a * g**P.n / rho**2 + 0.5 * P.n * P.eta * a**2 * g ** (P.n - 1)  # Eq 20
            # Eq 19: away from the other arm (+y for the left). Drake's normal is iterative (FCL): 1e-3.
            np.testing.assert_allclose(tel[[T[f"v_rep_{side}_{c}"] for c in "xyz"]], [0, sign * v_rep, 0],
                                       atol=1e-3 * v_rep)

    def test_joint_velocity_is_eq_21_to_23(self):
        sc = load_scenario("paper")
        sc.safety_distance = 0.45
        sc.vp_apf.pair_band = 0.0
        sim = build_simulation(sc)
        q = np.zeros(12)
        desired, tel = step_at(sim, q)
        plant = sim.station.plant
        ctx = plant.CreateDefaultContext()
        plant.SetPositions(ctx, q)
        from pydrake.multibody.tree import JacobianWrtVariable
        W = plant.world_frame()
        for k, arm in enumerate(sim.station.arms):
            J_E = plant.CalcJacobianTranslationalVelocity(ctx, JacobianWrtVariable.kV, arm.ee_frame, np.zeros(3), W, W)
            p_m = tel[[T[f"p_{arm.name}_m_{c}"] for c in "xyz"]]
            body = plant.GetBodyByName("link1", arm.instance)
            p_Bm = body.body_frame().CalcPoseInWorld(ctx).inverse().multiply(p_m)
            J_m = plant.CalcJacobianTranslationalVelocity(ctx, JacobianWrtVariable.kV, body.body_frame(), p_Bm, W, W)
            v_att = tel[[T[f"v_att_{arm.name}_{c}"] for c in "xyz"]]
            v_rep = tel[[T[f"v_rep_{arm.name}_{c}"] for c in "xyz"]]
            qd = (damped_pinv_apply(J_E[:, arm.v_indices], v_att, sc.vp_apf.damping)
                  + damped_pinv_apply(J_m[:, arm.v_indices], v_rep, sc.vp_apf.damping))
            scale = max(1.0, np.max(np.abs(qd) / arm.v_limit))
            np.testing.assert_allclose(desired[12 + arm.v_indices], qd / scale, atol=1e-9)
            np.testing.assert_allclose(desired[arm.q_indices], qd / scale * sc.control_period, atol=1e-12)

    def test_output_is_finite_for_every_input_it_can_meet(self):
        rng = np.random.default_rng(3)
        cases = {"zero pose (singular)": np.zeros(12)}
        # Penetration: the right arm folded onto the left one's workspace.
        q = np.zeros(12)
        q[6:12] = [np.pi - 0.2, 0, 0, 0, 0, 0]  # right arm swung over to the left
        cases["penetration"] = q
        for i in range(30):
            cases[f"random {i}"] = rng.uniform(-2.9, 2.9, 12)
        for name, q in cases.items():
            for goals in (None, [[0.0, -0.6, 0.0], [0.0, 0.6, 0.0]],  # goals on the other arm
                          [[0.0, 1.25, 0.0], [0.0, -1.25, 0.0]]):     # goals where the arms already are
                with self.subTest(name, goals=goals):
                    desired, tel = step_at(self.sim_goals, q, goals)
                    self.assertTrue(np.all(np.isfinite(desired)), desired)
                    self.assertTrue(np.all(np.isfinite(tel[2:])), tel)

    def test_one_system_two_contexts_each_its_own_goals(self):
        """No run state on the object: each context's goals port holds its own goals."""
        law, plant = self.sim_goals.controller, self.sim_goals.station.plant
        q = self.sim_goals.station.q0
        goals = np.array([[0.3, -0.3, -0.2], [0.5, 0.3, -0.2]])
        ctx = plant.CreateDefaultContext()
        plant.SetPositions(ctx, q)
        p_E = np.array([a.ee_frame.CalcPoseInWorld(ctx).translation() for a in self.sim_goals.station.arms])
        default = np.array([self.sim_goals.scenario.goal_left, self.sim_goals.scenario.goal_right])
        for order in ((goals, None), (None, goals)):  # whichever is asked first
            for g in order:
                _, tel = step_at(self.sim_goals, q, g)
                expected = np.linalg.norm((default if g is None else goals) - p_E, axis=1)
                with self.subTest(fixed=g is not None):
                    np.testing.assert_allclose(tel[[T["goal_error_left"], T["goal_error_right"]]], expected,
                                               atol=1e-9)
        self.assertEqual(law.GetInputPort("goals").HasValue(law.GetMyContextFromRoot(self.sim_goals.simulator.get_context())),
                         False)  # the simulator's own context was never touched

    def test_touching_shapes_with_nan_normal_give_finite_witnesses(self):
        from pydrake.geometry import SignedDistancePair
        law = self.sim.controller
        root = self.sim.simulator.get_mutable_context()
        sg = self.sim.station.scene_graph
        query = sg.get_query_output_port().Eval(sg.GetMyContextFromRoot(root))
        pair = query.ComputeSignedDistancePairwiseClosestPoints(np.inf)[0]
        touching = SignedDistancePair(id_A=pair.id_A, id_B=pair.id_B, p_ACa=pair.p_ACa, p_BCb=pair.p_BCb,
                                      distance=0.0, nhat_BA_W=np.full(3, np.nan))
        self.assertTrue(np.all(np.isnan(touching.nhat_BA_W)))
        n = law.touching_normal(query, touching)
        self.assertTrue(np.all(np.isfinite(n)))
        self.assertAlmostEqual(np.linalg.norm(n), 1.0, delta=1e-12)

    def test_compiled_damped_inverse_equals_numpys(self):
        from systems.kernels.linalg import add_damped_pinv, cholesky_solve3
        rng = np.random.default_rng(8)
        for _ in range(50):
            J, v = rng.normal(size=(3, 12)), rng.normal(size=3)
            A = J @ J.T + 0.01 * np.eye(3)
            x = cholesky_solve3(A[0, 0], A[1, 0], A[2, 0], A[1, 1], A[2, 1], A[2, 2], *v)
            np.testing.assert_allclose(x, np.linalg.solve(A, v), rtol=1e-10, atol=1e-12)
            qd = np.zeros(12)
            add_damped_pinv(qd, J, v, 0.05)
            np.testing.assert_allclose(qd, damped_pinv_apply(J, v, 0.05), rtol=1e-10, atol=1e-12)
            # `scale` (vp_apf_plus's split of a repulsion between Eq 22 and the null space) is the
            # same arithmetic as scaling v first: equal to the last bit.
            qd_scaled, qd_scale = np.zeros(12), np.zeros(12)
            add_damped_pinv(qd_scaled, J, 0.3 * v, 0.05)
            add_damped_pinv(qd_scale, J, v, 0.05, 0.3)
            np.testing.assert_array_equal(qd_scale, qd_scaled)
        qd = np.zeros(6)
        add_damped_pinv(qd, np.zeros((3, 6)), np.ones(3), 0.05)  # a singular Jacobian: finite, zero
        self.assertTrue(np.all(qd == 0.0))

    def test_damped_inverse_is_finite_at_and_near_singular_poses(self):
        J = np.zeros((3, 6))
        self.assertTrue(np.all(damped_pinv_apply(J, np.ones(3), 0.05) == 0))
        J = np.array([[1.0, 1, 0, 0, 0, 0], [0, 0, 0, 0, 0, 0], [0, 0, 1e-12, 0, 0, 0]])
        out = damped_pinv_apply(J, np.array([0.0, 1.0, 1.0]), 0.05)
        self.assertTrue(np.all(np.isfinite(out)))
        self.assertLess(np.abs(out).max(), 1.0 / 0.05)  # bounded by 1/(2λ) per unit speed, with margin

    def test_scene_graph_closest_distance_matches_the_papers_segment_distance(self):
        spec = DualArmSpec()
        rng = np.random.default_rng(5)
        checked = 0
        for _ in range(60):
            q = rng.uniform(-2.0, 2.0, 12)
            _, tel = step_at(self.sim, q)
            if not np.isfinite(tel[T["distance"]]):
                continue  # farther apart than d + p1: SceneGraph reports nothing
            segs = {}
            for arm in self.sim.station.arms:
                poses = forward_kinematics(spec.arm, q[arm.q_indices], spec.X_RB(arm.name))
                segs[arm.name] = [tuple((poses[i - 1] @ np.r_[p, 1.0])[:3] for p in link_segment(spec.arm, i))
                                  for i in (1, 3, 5, 6)]
            r = spec.arm.capsule_radius
            ours = min(capsule_distance(A, B, r, C, D, r)[0] for A, B in segs["left"] for C, D in segs["right"])
            # Drake's capsule distance is at most 1e-3 m above the exact value (tests/test_capsule_distance.py).
            self.assertLessEqual(ours, tel[T["distance"]] + 1e-9)
            self.assertAlmostEqual(ours, tel[T["distance"]], delta=1e-3)
            checked += 1
        self.assertGreater(checked, 5)


class TestGeometryBinding(unittest.TestCase):
    def test_witness_jacobians_equal_drakes_own(self):
        # The shifted end-effector Jacobian (ApfLawBase) against CalcJacobianTranslationalVelocity at
        # the witness points themselves, for every arm body with a collision geometry.
        from pydrake.multibody.tree import JacobianWrtVariable
        from systems.apf_common import _cross_matrix
        sim = build_simulation(load_scenario("paper"))
        law, plant = sim.controller, sim.station.plant
        ctx = plant.CreateDefaultContext()
        W = plant.world_frame()
        rng = np.random.default_rng(2)
        for _ in range(20):
            plant.SetPositions(ctx, rng.uniform(-2.5, 2.5, 12))
            for arm in sim.station.arms:
                k = 0 if arm.name == "left" else 1
                J_E = plant.CalcJacobianSpatialVelocity(ctx, JacobianWrtVariable.kV, arm.ee_frame, np.zeros(3), W, W)
                p_E = plant.CalcPointsPositions(ctx, arm.ee_frame, np.zeros(3), W)[:, 0]
                for gid, row in law.geometry_rows.items():
                    body = plant.GetBodyFromFrameId(sim.station.scene_graph.model_inspector().GetFrameId(gid))
                    if body.model_instance() != arm.instance:
                        continue
                    p_B = rng.uniform(-0.1, 0.1, 3)
                    p_W = plant.CalcPointsPositions(ctx, body.body_frame(), p_B, W)[:, 0]
                    J = (J_E[3:] - _cross_matrix(p_W - p_E) @ J_E[:3]) * law.joint_masks[row]
                    J_drake = plant.CalcJacobianTranslationalVelocity(ctx, JacobianWrtVariable.kV, body.body_frame(),
                                                                      p_B, W, W)
                    np.testing.assert_allclose(J, J_drake, atol=1e-12)
                    self.assertEqual(law.row_is_left[row], k == 0)

    def test_a_collision_body_beyond_the_end_effector_is_refused(self):
        from diagrams.scenario import ScenarioError
        sc = load_scenario("paper")
        sc.ee_frame = "link3"  # link5's and link6's capsules move with joints 4–6, which E does not have
        sc.q0_left, sc.q0_right = sc.q0_left[:3], sc.q0_right[:3]  # the arms are joints 1–3; 4–6 are held
        with self.assertRaisesRegex(ScenarioError, "not on the kinematic chain to the end-effector"):
            build_simulation(sc, check_reach=False)


class TestOtherCollisionGeometry(unittest.TestCase):
    def test_a_torso_with_a_collision_box_is_not_an_obstacle(self):
        # Each arm is the other's only obstacle (Section 3): torso-vs-arm pairs, which SceneGraph
        # reports once the torso has a collision shape, are neither repelled nor counted.
        with tempfile.TemporaryDirectory() as d:
            write_package(Path(d), DualArmSpec(), package="torso_collision")
            urdf = Path(d) / "torso.urdf"
            text = urdf.read_text()
            urdf.write_text(text.replace("</visual>", '</visual><collision name="torso_collision">'
                                         '<origin xyz="0 0 -0.35" rpy="0 0 0"/><geometry>'
                                         '<box size="0.2 0.36 0.6"/></geometry></collision>', 1))
            base = dict(description="torso", duration=0.5, goal_left=[0.168, -0.0427, -0.354],
                        goal_right=[0.618, 0.0427, -0.354], safety_distance=0.4)
            with_box = Scenario(robot=str(Path(d) / "dual_arm.dmd.yaml"), **base)
            sim = build_simulation(with_box)
            self.assertIsNotNone(sim.station.diagram.GetSubsystemByName("clearance_monitor")._arm_geometry)
            self.assertTrue(sim.controller.has_foreign_geometry)
            m = sim.run()
            tel = sim.logs()["telemetry"].data()
            plain = build_simulation(Scenario(**base))
            m_plain = plain.run()
        # The torso lies within 0.1 m of the shoulders: had it counted, the distances would be < 0.1 m.
        self.assertAlmostEqual(m["min_distance_m"], m_plain["min_distance_m"], delta=1e-6)
        timing = [T["update_time_us"], T["update_cpu_us"]]  # the two clock columns
        np.testing.assert_allclose(np.delete(tel, timing, 0), np.delete(plain.logs()["telemetry"].data(), timing, 0),
                                   atol=1e-9)


class TestClosedLoop(unittest.TestCase):
    def test_same_seed_same_trajectory(self):
        runs = []
        for _ in range(2):
            sc = load_scenario("crossing")
            sc.duration, sc.seed = 1.0, 11
            sim = build_simulation(sc)
            sim.run()
            runs.append(sim.logs()["state"].data())
        np.testing.assert_array_equal(runs[0], runs[1])

    def test_disturbance_is_seeded_and_fires_when_stuck(self):
        # Goals behind the other arm's shoulder keep both arms pressed together: a local minimum.
        traj = {}
        for seed in (1, 1, 2):
            sc = Scenario(description="stuck", method="vp_apf", duration=1.0, seed=seed,
                          goal_left=[0.2, -0.3, -0.3], goal_right=[0.2, 0.3, -0.3], safety_distance=0.3)
            sc.vp_apf.stall_speed = 10.0  # every update counts as stalled: the disturbance fires each time
            sim = build_simulation(sc)
            sim.run()
            modes = sim.logs()["telemetry"].data()[T["mode_left"]]
            self.assertTrue(np.any(modes == 2.0))
            traj.setdefault(seed, []).append(sim.logs()["state"].data())
        np.testing.assert_array_equal(traj[1][0], traj[1][1])
        self.assertGreater(np.abs(traj[1][0] - traj[2][0]).max(), 1e-6)

    @pytest.mark.slow
    def test_a_pair_of_arms_from_another_dh_table(self):
        with tempfile.TemporaryDirectory() as d:
            spec = DualArmSpec(arm=paper_arm(d2=0.25, d4=0.35, d6=0.22, tool=0.12, capsule_radius=0.04),
                               shoulder_offset=0.35)
            write_package(Path(d), spec, package="other_dual_arm")
            # 8 s: from the stretched (singular) zero pose the first motion, and with it the path, is
            # sensitive to the PIDs' gains (both goals at 4.4 s with the start pose's, 6.2 s with the
            # gains scaled to be stable at every sampled pose).
            sc = Scenario(description="other", robot=str(Path(d) / "dual_arm.dmd.yaml"), duration=8.0,
                          goal_left=[0.5, 0.35, -0.3], goal_right=[0.5, -0.35, -0.3], safety_distance=0.1)
            m = build_simulation(sc).run()
        self.assertFalse(m["collided"])
        self.assertFalse(m["safety_violated"])
        self.assertTrue(m["reached"]["left"] and m["reached"]["right"], m["goal_error_m"])


class TestDistanceBackends(unittest.TestCase):
    """The compiled backend (the chains' kinematics, Section 3.1's segment distance over all capsule
    pairs) against SceneGraph's."""

    def test_same_closest_points_and_same_command(self):
        sims = {}
        for backend in ("scene_graph", "compiled"):
            sc = load_scenario("paper")
            sc.vp_apf.backend = backend
            sc.vp_apf.pair_band = 0.0  # the single closest pair, so the telemetry shows its witnesses
            sc.vp_apf.disturbance_speed = 0.0
            sims[backend] = build_simulation(sc)
        rng = np.random.default_rng(9)
        compared = commands = 0
        for _ in range(80):
            q = rng.uniform(-2.0, 2.0, 12)
            out = {b: step_at(s, q) for b, s in sims.items()}
            d_sg, d_np = out["scene_graph"][1][T["distance"]], out["compiled"][1][T["distance"]]
            if not np.isfinite(d_sg):
                self.assertFalse(np.isfinite(d_np) and d_np < 0.5 - 1e-3)  # both report nothing within d + p1
                continue
            # FCL's capsule distance is at most 1e-3 m above the exact one (test_capsule_distance.py).
            self.assertLessEqual(d_np, d_sg + 1e-9)
            self.assertAlmostEqual(d_np, d_sg, delta=1e-3)
            if d_sg > 0.0:
                # Witness points: both on the capsules' surfaces (measured: within 3.5e-4 m).
                for side in ("left", "right"):
                    p_sg = out["scene_graph"][1][[T[f"p_{side}_m_{c}"] for c in "xyz"]]
                    p_np = out["compiled"][1][[T[f"p_{side}_m_{c}"] for c in "xyz"]]
                    self.assertLess(np.linalg.norm(p_sg - p_np), 2e-3)
            if d_sg - 0.4 >= 0.02:
                # The same joint velocities where the repulsion is not steep enough to amplify FCL's
                # distance error (measured: within 4 % of the largest joint speed); a wrong sign,
                # mask or row would differ by 100 %.
                v_sg, v_np = out["scene_graph"][0][12:], out["compiled"][0][12:]
                self.assertLess(np.abs(v_sg - v_np).max(), 0.1 * np.abs(v_sg).max() + 1e-9)
                commands += 1
            compared += 1
        self.assertGreater(compared, 10)
        self.assertGreater(commands, 5)

    def test_auto_takes_the_compiled_path_for_capsule_arms(self):
        sim = build_simulation(load_scenario("paper"))
        self.assertEqual(sim.controller.backend, "compiled")
        self.assertEqual(sim.run(0.05)["backend"], "compiled")

    def test_a_robot_with_a_box_link_uses_the_scene_graph_path(self):
        # A link whose collision shape is a box is outside the compiled path: `auto` falls back to
        # SceneGraph (and says why), `compiled` is refused with a one-line reason.
        import re

        from diagrams.scenario import ScenarioError
        with tempfile.TemporaryDirectory() as d:
            write_package(Path(d), DualArmSpec(), package="box_link")
            urdf = Path(d) / "arm.urdf"
            text = urdf.read_text()
            text = re.sub(r'(<collision name="link3_capsule">.*?)<capsule [^>]*/>', r'\1<box size="0.1 0.1 0.3"/>',
                          text, count=1)
            urdf.write_text(text)
            sc = Scenario(description="box", robot=str(Path(d) / "dual_arm.dmd.yaml"), duration=0.5)
            sim = build_simulation(sc)
            self.assertEqual(sim.controller.backend, "scene_graph")
            self.assertIn("Box", sim.controller.backend_reason)
            self.assertEqual(sim.run()["backend"], "scene_graph")
            sc.vp_apf.backend = "compiled"
            with self.assertRaisesRegex(ScenarioError, "backend compiled cannot drive this robot: .*Box"):
                build_simulation(sc)

    def test_unknown_backend_is_rejected(self):
        sc = load_scenario("paper")
        sc.vp_apf.backend = "sphere"
        from diagrams.scenario import ScenarioError, validate
        with self.assertRaises(ScenarioError):
            validate(sc)


class TestAgainstPlainReference(unittest.TestCase):
    """The batched, optimised update equals a plain per-pair implementation of Eq 18–23."""

    def reference_qdot(self, sim, q):
        from pydrake.multibody.tree import JacobianWrtVariable
        sc, P = sim.scenario, sim.scenario.vp_apf
        plant, sg = sim.station.plant, sim.station.scene_graph
        root = sim.simulator.get_mutable_context()
        plant.SetPositions(plant.GetMyMutableContextFromRoot(root), q)
        query = sg.get_query_output_port().Eval(sg.GetMyContextFromRoot(root))
        inspector = query.inspector()
        ctx = plant.CreateDefaultContext()
        plant.SetPositions(ctx, q)
        W = plant.world_frame()

        def jac(frame, p_B, arm):
            J = plant.CalcJacobianTranslationalVelocity(ctx, JacobianWrtVariable.kV, frame, p_B, W, W)
            return J[:, arm.v_indices]

        def dls(J, v):
            return J.T @ np.linalg.solve(J @ J.T + P.damping**2 * np.eye(3), v)
        pairs = query.ComputeSignedDistancePairwiseClosestPoints(sc.safety_distance + P.p1)
        d_min = min((p.distance for p in pairs), default=np.inf)
        qd = {}
        en = {}
        for arm, goal in zip(sim.station.arms, (sc.goal_left, sc.goal_right)):
            p_E = arm.ee_frame.CalcPoseInWorld(ctx).translation()
            e = np.asarray(goal) - p_E
            en[arm.name] = np.linalg.norm(e)
            v_att = P.zeta * (e if en[arm.name] < P.p0 else P.p0 * e / en[arm.name])
            qd[arm.name] = dls(jac(arm.ee_frame, np.zeros(3), arm), v_att)
        arm_of_body = {b: arm for arm in sim.station.arms for b in arm.body_indices}
        for p in pairs:
            if p.distance >= d_min + P.pair_band:
                continue
            w = 1.0 - (p.distance - d_min) / P.pair_band
            rho = max(p.distance - sc.safety_distance, P.clearance_floor)
            a = 1 / rho - 1 / P.p1
            for gid, p_G, sign in ((p.id_A, p.p_ACa, 1.0), (p.id_B, p.p_BCb, -1.0)):
                body = plant.GetBodyFromFrameId(inspector.GetFrameId(gid))
                arm = arm_of_body[body.index()]
                g = min(en[arm.name], P.goal_factor_cap)
                speed = P.eta * a * g**P.n / rho**2 + 0.5 * P.n * P.eta * a * a * g ** (P.n - 1)
                p_B = inspector.GetPoseInFrame(gid).multiply(p_G)
                qd[arm.name] = qd[arm.name] + dls(jac(body.body_frame(), p_B, arm), w * speed * sign * p.nhat_BA_W)
        out = np.zeros(12)
        for arm in sim.station.arms:
            v = qd[arm.name]
            out[arm.v_indices] = v / max(1.0, np.max(np.abs(v) / arm.v_limit))
        return out

    def test_matches_reference_on_random_configurations(self):
        # The reference reads SceneGraph's pairs: the same geometry as the scene_graph backend, so the
        # compiled law must match it to rounding (the compiled geometry: TestDistanceBackends).
        sc = load_scenario("paper")
        sc.vp_apf.backend = "scene_graph"
        sc.vp_apf.disturbance_speed = 0.0
        sim = build_simulation(sc)
        rng = np.random.default_rng(21)
        with_pairs = 0
        for _ in range(60):
            q = rng.uniform(-2.0, 2.0, 12)
            desired, tel = step_at(sim, q)
            np.testing.assert_allclose(desired[12:] * 1.0, self.reference_qdot(sim, q), atol=1e-9)
            with_pairs += tel[T["num_pairs"]] > 1
        self.assertGreater(with_pairs, 5)
