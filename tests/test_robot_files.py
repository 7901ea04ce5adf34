"""Robot files (models/robot.py): D-H tables in either convention become the plant Drake simulates,
the built-in pairs' generated packages match their tables, and a bad entry is one line."""

import tempfile
import unittest
from pathlib import Path

import numpy as np
import pytest

from diagrams.scenario import Scenario
from diagrams.station import make_plant
from models.generate import PACKAGE_DIR, robot_package
from models.generate import main as generate_main
from models.robot import builtin_robots, load_robot
from tests.in_process import run_main

TOL = 1e-9  # [m], forward kinematics: the same product of transforms, in another order


def standard_dh_point(rows, tool, q):
    """E of a standard D-H table, written out from the textbook product RotZ TransZ TransX RotX."""
    X = np.eye(4)
    for (a, alpha, d, *theta), qi in zip(rows, q):
        t = qi + (theta[0] if theta else 0.0)
        ct, st, ca, sa = np.cos(t), np.sin(t), np.cos(alpha), np.sin(alpha)
        X = X @ np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st], [0, sa, ca, d], [0, 0, 0, 1]])
    return (X @ np.r_[tool, 1.0])[:3]


def ee_points(scenario, q):
    plant, _, _, arms = make_plant(scenario)
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, q)
    return plant, arms, [a.ee_frame.CalcPoseInWorld(ctx).translation() for a in arms]


class TestBuiltinRobots(unittest.TestCase):
    def test_ur5e_standard_table_is_what_drake_simulates(self):
        robot = load_robot("ur5e_pair")
        rng = np.random.default_rng(3)
        for _ in range(10):
            q = rng.uniform(-np.pi, np.pi, 12)
            plant, arms, points = ee_points(Scenario(robot="ur5e_pair"), q)
            for arm, p, base in zip(arms, points, (robot.left_base, robot.right_base)):
                expected = standard_dh_point(robot.arm.dh, robot.arm.tool, q[arm.q_indices]) + base.translation
                np.testing.assert_allclose(p, expected, atol=TOL)

    def test_zero_poses_are_the_published_ones(self):
        # UR5e at q = 0: flange at (a2 + a3, -(d4 + d6), d1 - d5) in its base frame, the tool 0.05 m
        # further along the flange's z (-y there). Panda at q = 0: flange at (0.088, 0, 0.926).
        _, _, (p_ur, _) = ee_points(Scenario(robot="ur5e_pair"), np.zeros(12))
        np.testing.assert_allclose(p_ur - [0, 0.35, 0], [-0.8172, -(0.1333 + 0.0996 + 0.05), 0.1625 - 0.0997], atol=TOL)
        _, _, (p_panda, _) = ee_points(Scenario(robot="panda_pair"), np.zeros(14))
        np.testing.assert_allclose(p_panda - [0, 0.35, 0], [0.088, 0.0, 0.926], atol=TOL)

    def test_the_plant_has_the_tables_limits(self):
        robot = load_robot("panda_pair")
        plant, arms, _ = ee_points(Scenario(robot="panda_pair"), np.zeros(14))
        for arm in arms:
            self.assertEqual(len(arm.q_indices), 7)
            np.testing.assert_array_equal(arm.q_lower, robot.arm.position_lower)
            np.testing.assert_array_equal(arm.q_upper, robot.arm.position_upper)
            np.testing.assert_array_equal(arm.v_limit, robot.arm.velocity)
            joints = [plant.get_joint(j) for j in plant.GetJointIndices(arm.instance) if plant.get_joint(j).num_velocities()]
            np.testing.assert_array_equal([j.acceleration_upper_limits()[0] for j in joints], robot.arm.acceleration)

    def test_generated_packages_match_their_tables(self):
        for name in builtin_robots():
            with self.subTest(name):
                _, files = robot_package(name)
                for file, text in files.items():
                    self.assertEqual((PACKAGE_DIR.parent / name / file).read_text(), text,
                                     f"models/{name}/{file} drifted: python -m models.generate {name}")

    def test_the_package_and_the_robot_file_are_one_robot(self):
        q = np.random.default_rng(4).uniform(-1, 1, 12)
        _, _, a = ee_points(Scenario(robot="ur5e_pair"), q)
        _, _, b = ee_points(Scenario(robot="package://ur5e_pair/dual_arm.dmd.yaml"), q)
        np.testing.assert_allclose(a, b, atol=TOL)


GOOD = """arm:
  convention: modified
  dh: [[0, 0, 0.3], [0, -1.5707963267948966, 0], [0.4, 0, 0], [0.3, 0, 0]]
  tool: [0.1, 0, 0]
  position_lower: [-3, -3, -3, -3]
  position_upper: [3, 3, 3, 3]
  velocity: [2, 2, 2, 2]
  effort: [100, 100, 50, 50]
  radius: [0.04]
left_base: {translation: [0, 0.3, 0]}
right_base: {translation: [0, -0.3, 0], rpy_deg: [0, 0, 180]}
"""


class TestRobotFile(unittest.TestCase):
    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory()
        self.dir = Path(self.tmp.name)

    def tearDown(self):
        self.tmp.cleanup()

    def write(self, text, name="robot.yaml"):
        (self.dir / name).write_text(text)
        (self.dir / "task.yaml").write_text(f"robot: {name}\nq0_left: [0, 0, 0, 0]\nq0_right: [0, 0, 0, 0]\n"
                                            "goal_left: [0.5, 0.3, 0.0]\ngoal_right: [0.5, -0.3, 0.0]\n"
                                            "safety_distance: 0.05\n")
        return self.dir / "task.yaml"

    def test_a_mirrored_four_joint_pair_runs(self):
        task = self.write(GOOD)
        rc, out, err = run_main("run", "--scenario-file", str(task), "--method", "vp_apf", "--duration", "0.5")
        self.assertEqual(rc, 0, err)
        _, _, (p_left, p_right) = ee_points(Scenario(robot=str(self.dir / "robot.yaml"), q0_left=[0] * 4,
                                                     q0_right=[0] * 4), np.zeros(8))
        np.testing.assert_allclose(p_left, [0.8, 0.3, 0.3], atol=TOL)
        np.testing.assert_allclose(p_right, [-0.8, -0.3, 0.3], atol=TOL)  # yawed by 180°: mirrored

    def test_generate_writes_a_package_drake_loads(self):
        (self.dir / "robot.yaml").write_text(GOOD)
        rc, out, err = run_main(str(self.dir / "robot.yaml"), "--out", str(self.dir / "pkg"), main=generate_main)
        self.assertEqual(rc, 0, err)
        self.assertEqual(sorted(p.name for p in (self.dir / "pkg").iterdir()),
                         ["arm.urdf", "dual_arm.dmd.yaml", "package.xml"])
        _, _, b = ee_points(Scenario(robot=str(self.dir / "pkg" / "dual_arm.dmd.yaml")), np.zeros(8))
        np.testing.assert_allclose(b[0], [0.8, 0.3, 0.3], atol=TOL)

    def test_bad_entries_are_one_line(self):
        cases = {
            "dh: [[0, 0, 0.3], [0, -1.5707963267948966, 0], [0.4, 0, 0], [0.3, 0, 0]]":
                ("dh: [[0, 0, 0.3], [0, -1.5707963267948966, 0, 0, 1], [0.4, 0, 0], [0.3, 0, 0]]",
                 "arm.dh[1] has 5 numbers; a row is [a, alpha, d] or [a, alpha, d, theta]"),
            "radius: [0.04]": ("radius: [-0.04]", "arm.radius[0] must be a positive finite number, got -0.04"),
            "convention: modified": ("convention: craig", "arm.convention 'craig' is not one of modified, standard"),
            "velocity: [2, 2, 2, 2]": ("velocity: [2, 2, 2]", "arm.velocity needs 4 numbers (one per joint), got 3"),
            "left_base: {translation: [0, 0.3, 0]}": ("left_base: {translation: [0, 0.3, 0], rpy: [0, 0, 0]}",
                                                      "left_base has no key 'rpy' (did you mean rpy_deg?)"),
        }
        for good, (bad, message) in cases.items():
            with self.subTest(bad):
                task = self.write(GOOD.replace(good, bad))
                rc, _, err = run_main("run", "--scenario-file", str(task), "--duration", "0.05")
                self.assertEqual(rc, 2, err)
                self.assertEqual(err.strip(), f"error: bad robot file robot.yaml: {message}")
                rc, _, err = run_main(str(self.dir / "robot.yaml"), "--out", str(self.dir / "pkg"), main=generate_main)
                self.assertEqual(rc, 2, err)
                self.assertEqual(err.strip(), f"error: bad robot file robot.yaml: {message}")


class TestStableAtTheGoal(unittest.TestCase):
    """An arm that reaches its goal stays there: on the Panda pair's free task the apparent-inertia
    PIDs' gain scale (0.087) leaves the arm's modes a damping ratio of 0.59, and the left arm, once
    arrived, swung on its wrist for the rest of the run; `pid.mode: auto` derives computed torque."""

    def last_second_motion(self, mode):
        from dataclasses import replace

        from diagrams.scenario import load_scenario
        from diagrams.simulation import run
        sc = load_scenario("panda_free")
        sc = replace(sc, method="vp_apf", pid=replace(sc.pid, mode=mode))

        def motion(sim, metrics):
            t = sim.logs()["state"].sample_times()
            last = t >= t[-1] - 1.0
            moved = {k: float(np.linalg.norm(np.ptp(p[last], axis=0))) for k, p in sim.ee_positions().items()}
            return metrics, moved
        return run(sc, then=motion)

    @pytest.mark.slow
    def test_the_panda_arms_stay_at_their_goals(self):
        metrics, moved = self.last_second_motion("auto")
        self.assertEqual(metrics["pid_mode"], "inverse_dynamics")
        self.assertTrue(metrics["reached"]["left"] and metrics["reached"]["right"], metrics["goal_error_m"])
        self.assertLess(max(moved.values()), 0.001)  # [m] of end-effector motion in the last second

    @pytest.mark.slow
    def test_the_apparent_inertia_pids_let_the_arm_swing_there(self):
        metrics, moved = self.last_second_motion("apparent_inertia")
        self.assertFalse(metrics["reached"]["left"])
        self.assertGreater(moved["left"], 0.01)  # [m]: the limit cycle the derived mode removes


    @pytest.mark.slow
    def test_a_mode_that_meets_routh_by_2_percent_is_not_trusted(self):
        # The Panda pair's crossing task 93 of the bench's seed 0: the right arm's least damped mode
        # meets the unmargined Routh bound by 2 %; with apparent-inertia PIDs that arm arrived (3.6 s)
        # and cycled by up to 5 cm about its goal for the rest of the run. The gain margin derives
        # computed torque, and the arm stays.
        from diagrams import bench
        from diagrams.simulation import run
        base = bench.bench_base("panda_pair", 10.0)
        task = bench.make_task(bench._Sampler(base), 0, "crossing", 93)

        def last_second(sim, metrics):
            t = sim.logs()["state"].sample_times()
            last = t >= t[-1] - 1.0
            return metrics, {k: float(np.linalg.norm(np.ptp(p[last], axis=0))) for k, p in sim.ee_positions().items()}
        metrics, moved = run(bench.task_scenario(base, task, "vp_apf_plus"), then=last_second)
        self.assertEqual(metrics["pid_mode"], "inverse_dynamics")
        self.assertIn("gain margin", metrics["pid_mode_reason"])
        self.assertTrue(metrics["reached"]["left"] and metrics["reached"]["right"], metrics["goal_error_m"])
        self.assertLess(max(moved.values()), 0.001)  # [m] of end-effector motion in the last second


class TestExamples(unittest.TestCase):
    @pytest.mark.slow  # plans: seconds where the kernels run as Python
    def test_the_dh_example_runs(self):
        root = Path(__file__).resolve().parent.parent
        rc, out, err = run_main("run", "--scenario-file", str(root / "examples" / "dh_robot" / "task.yaml"),
                                "--method", "vp_apf_plus", "--duration", "0.5", "--format", "json")
        self.assertEqual(rc, 0, err)
        import json
        m = json.loads(out)
        self.assertEqual(m["backend"], "compiled")
        self.assertFalse(m["collided"])


if __name__ == "__main__":
    unittest.main()
