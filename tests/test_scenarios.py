"""Every built-in scenario with every method: a short smoke run, then the acceptance checks on
full runs (what the comparison tables of docs/results.md report)."""

import unittest

import pytest
import numpy as np

from diagrams.scenario import METHODS, builtin_scenarios, load_scenario
from diagrams.simulation import build_simulation


def run(name, method, **overrides):
    sc = load_scenario(name)
    sc.method = method
    for k, v in overrides.items():
        setattr(sc, k, v)
    sim = build_simulation(sc)
    return sim, sim.run()


class TestScenarios(unittest.TestCase):
    @pytest.mark.slow
    def test_every_scenario_file_loads_and_runs_briefly(self):
        self.assertIn("paper", builtin_scenarios())
        self.assertIn("crossing", builtin_scenarios())
        for name in builtin_scenarios():
            for method in METHODS:
                with self.subTest(name, method=method):
                    _, m = run(name, method, duration=0.3)
                    self.assertTrue(np.isfinite(m["min_distance_m"]))
                    self.assertFalse(m["collided"])

    def test_paper_quintic_violates_the_safety_distance(self):
        _, m = run("paper", "quintic")
        self.assertTrue(m["safety_violated"])
        self.assertTrue(m["reached"]["left"] and m["reached"]["right"])

    @pytest.mark.slow
    def test_crossing_quintic_collides(self):
        _, m = run("crossing", "quintic")
        self.assertTrue(m["collided"])

    @pytest.mark.slow
    def test_vp_apf_is_safe_on_both_and_reaches_on_crossing(self):
        for name in ("paper", "crossing"):
            with self.subTest(name):
                _, m = run(name, "vp_apf")
                self.assertFalse(m["collided"])
                self.assertFalse(m["safety_violated"])
                if name == "crossing":
                    self.assertTrue(m["reached"]["left"] and m["reached"]["right"], m["goal_error_m"])
                    self.assertLess(max(m["goal_error_m"].values()), m["goal_tolerance_m"])

    def test_explicit_euler_matches_rk3_within_tolerance(self):
        """The integrator only carries the PIDs' error integral. The plant is discrete, so between two
        plant steps that integral's derivative is constant and explicit Euler at the plant step is
        exact: with an integral gain on, it matches error-controlled RK3 to 1e-9 rad."""
        traj = []
        for scheme in ("explicit_euler", "runge_kutta3"):
            sc = load_scenario("crossing")
            sc.duration = 2.0
            sc.pid.ki_ratio = 2.0
            sc.simulator_config.integration_scheme = scheme  # the scenario's own SimulatorConfig
            if scheme != "explicit_euler":
                sc.simulator_config.use_error_control, sc.simulator_config.accuracy = True, 1e-6
            sim = build_simulation(sc)
            sim.run()
            traj.append(sim.logs()["state"].data()[:12])
        self.assertLess(np.abs(traj[0] - traj[1]).max(), 1e-9)

    @pytest.mark.slow
    def test_desired_state_respects_joint_limits(self):
        # Our laws clip to the limits exactly; Drake's QP holds its velocity bound as a constraint of an
        # OSQP solve, met to the solver's tolerance (3.6e-4 rad/s over a 2 rad/s bound seen on `paper`).
        for method, v_tol in (("vp_apf", 1e-9), ("t_apf", 1e-9), ("diffik_qp", 1e-3)):
            with self.subTest(method):
                sim, _ = run("paper", method, duration=3.0)
                des = sim.logs()["desired"].data()
                for arm in sim.station.arms:
                    v = des[12 + arm.v_indices]
                    q = des[arm.q_indices]
                    self.assertTrue(np.all(np.abs(v) <= arm.v_limit[:, None] + v_tol), np.abs(v).max())
                    self.assertTrue(np.all(q >= arm.q_lower[:, None] - 1e-12) and np.all(q <= arm.q_upper[:, None] + 1e-12))


class TestEndEffectorPositions(unittest.TestCase):
    def test_computed_once_per_run_from_the_logged_states(self):
        # The metrics and the benchmark's record read the same positions (Simulation.ee_positions),
        # the plant's at every logged state, and a second run computes them again.
        from diagrams.metrics import ee_positions
        sim, m = run("paper", "vp_apf", duration=0.2)
        ee = sim.ee_positions()
        self.assertIs(sim.ee_positions(), ee)
        x = sim.logs()["state"].data()
        fresh = ee_positions(sim.station.plant, sim.station.arms, x[:sim.station.plant.num_positions()])
        for side in ("left", "right"):
            np.testing.assert_array_equal(ee[side], fresh[side])
            self.assertEqual(ee[side].shape, (x.shape[1], 3))
        goal = np.asarray(sim.scenario.goal_left)
        self.assertAlmostEqual(float(np.linalg.norm(ee["left"][-1] - goal)), m["goal_error_m"]["left"], places=6)
        sim.run(0.4)
        self.assertIsNot(sim.ee_positions(), ee)
        self.assertEqual(sim.ee_positions()["left"].shape[0], sim.logs()["state"].data().shape[1])


class TestStartInsideTheSafetyDistance(unittest.TestCase):
    """From a start 1 cm inside d, every avoiding law moves the arms apart and never closer than they
    started (1 mm tolerance)."""

    @pytest.mark.slow
    def test_avoiding_laws_never_come_closer(self):
        import logging
        logging.getLogger("drake").setLevel(logging.ERROR)  # the QP peer's per-step "QP failed" warnings
        for name in ("paper", "crossing"):
            start = build_simulation(load_scenario(name)).run(0.0)["start_distance_m"]
            for method in ("t_apf", "vp_apf", "vp_apf_plus", "diffik_qp"):
                sc = load_scenario(name)
                sc.method, sc.duration, sc.safety_distance = method, 4.0, start + 0.01
                m = build_simulation(sc).run()
                with self.subTest(name, method=method):
                    self.assertAlmostEqual(m["start_distance_m"], start, delta=1e-9)
                    self.assertGreaterEqual(m["min_distance_m"], start - 1e-3)
                    self.assertFalse(m["safety_violated"])
                    self.assertGreaterEqual(m["final_distance_m"], start - 1e-3)

    def test_coming_closer_from_inside_is_a_violation(self):
        start = build_simulation(load_scenario("paper")).run(0.0)["start_distance_m"]
        sc = load_scenario("paper")
        sc.method, sc.duration, sc.safety_distance = "quintic", 6.0, start + 0.01  # it does not avoid
        m = build_simulation(sc).run()
        self.assertLess(m["min_distance_m"], start - 1e-3)
        self.assertTrue(m["safety_violated"])


class TestScenarioFilePaths(unittest.TestCase):
    def test_a_relative_robot_path_is_relative_to_the_scenario_file(self):
        # A robot package beside the experiments, run from another folder: the file's own folder is
        # what the path is relative to, not the current one. URLs and absolute paths are kept.
        import os
        import tempfile
        from pathlib import Path

        from diagrams.station import make_plant
        from models.generate import write_package
        with tempfile.TemporaryDirectory() as d:
            write_package(Path(d) / "robot", package="my_arms")
            (Path(d) / "experiments").mkdir()
            path = Path(d) / "experiments" / "mine.yaml"
            path.write_text("robot: ../robot/dual_arm.dmd.yaml\n")
            cwd = os.getcwd()
            try:
                os.chdir(tempfile.gettempdir())
                sc = load_scenario(path=path)
                _, _, _, arms = make_plant(sc)
            finally:
                os.chdir(cwd)
            self.assertEqual(Path(sc.robot).resolve(), (Path(d) / "robot" / "dual_arm.dmd.yaml").resolve())
            self.assertEqual(len(arms), 2)
            for robot in ("package://vp_apf_dual_arm/dual_arm.dmd.yaml", str(Path(d) / "robot" / "dual_arm.dmd.yaml")):
                path.write_text(f"robot: {robot}\n")
                self.assertEqual(load_scenario(path=path).robot, robot)
