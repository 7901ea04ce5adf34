"""Robots other than the paper's: arms of seven joints (a pair generated from a D-H table with a
seventh, wrist joint runs every avoiding method on the compiled path), a URDF without transmissions,
cylinder collision shapes on the compiled path (as their enclosing capsules)."""

import json
import tempfile
import unittest
from pathlib import Path

import numpy as np
import pytest

from models.dh import DHRow, DualArmSpec, LinkInertia, paper_arm
from models.generate import write_package
from tests.in_process import run_main

TASK = """description: seven
robot: dual_arm.dmd.yaml
ee_frame: link8
q0_left: [0, 0, 0, 0, 0, 0, 0]
q0_right: [0, 0, 0, 0, 0, 0, 0]
goal_left: [0.5, 0.35, -0.3]
goal_right: [0.5, -0.35, -0.3]
safety_distance: 0.1
duration: 4.0
"""


def seven_dof_pair(folder: Path) -> Path:
    """The paper's arm with a seventh joint (a zero-length wrist roll) before its tool, both sides."""
    arm = paper_arm()
    arm.dh.append(DHRow(-np.pi / 2, 0.0, 0.0))
    arm.links.append(LinkInertia(0.5, None, [0.002, 0.002, 0.002]))
    arm.velocity_limits = arm.velocity_limits + [2.0]
    arm.effort_limits = arm.effort_limits + [50.0]
    write_package(folder, DualArmSpec(arm=arm), package="seven_dof_pair")
    (folder / "task.yaml").write_text(TASK)
    return folder / "task.yaml"


class TestSevenJoints(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory()
        cls.task = seven_dof_pair(Path(cls.tmp.name))

    @classmethod
    def tearDownClass(cls):
        cls.tmp.cleanup()

    def run_method(self, method, *extra):
        rc, out, err = run_main("run", "--scenario-file", str(self.task), "--method", method, "--format", "json", *extra)
        self.assertEqual(rc, 0, err)
        return json.loads(out)

    @pytest.mark.slow
    def test_every_avoiding_method_runs_and_vp_apf_plus_reaches(self):
        for method in ("t_apf", "vp_apf", "vp_apf_plus", "diffik_qp"):
            with self.subTest(method):
                m = self.run_method(method)
                self.assertFalse(m["collided"])
                self.assertTrue(all(np.isfinite(v) for v in m["goal_error_m"].values()))
                if method != "diffik_qp":
                    self.assertEqual(m["backend"], "compiled")  # seven joints, capsules: the compiled path
                    self.assertFalse(m["safety_violated"])
                if method == "vp_apf_plus":  # a free task: both goals, well inside the run
                    self.assertTrue(m["reached"]["left"] and m["reached"]["right"], m["goal_error_m"])
                    self.assertLess(max(m["time_to_goal_s"].values()), 3.0)

    def test_a_start_of_the_wrong_length_is_one_line(self):
        text = self.task.read_text().replace("q0_left: [0, 0, 0, 0, 0, 0, 0]", "q0_left: [0, 0, 0, 0, 0, 0]")
        bad = self.task.with_name("six_angles.yaml")
        bad.write_text(text)
        rc, _, err = run_main("run", "--scenario-file", str(bad), "--duration", "0.05")
        self.assertEqual(rc, 2, err)
        self.assertEqual(err.strip(), "error: q0_left has 6 angles, the left arm has 7 joints")


if __name__ == "__main__":
    unittest.main()


class TestNoTransmissions(unittest.TestCase):
    def test_a_urdf_without_transmissions_gets_its_actuators(self):
        # Most URDFs have no <transmission>: the arms' joints get actuators of their own when loaded.
        # On a run whose torques stay inside the generated limits, the same run as with them.
        import re

        from diagrams.scenario import load_scenario
        text = (Path(__file__).resolve().parent.parent / "models" / "scenarios" / "crossing.yaml").read_text()
        runs = {}
        with tempfile.TemporaryDirectory() as d:
            for name, strip in (("with", False), ("without", True)):
                folder = Path(d) / name
                write_package(folder, DualArmSpec(), package=f"pair_{name}")
                if strip:
                    urdf = folder / "arm.urdf"
                    urdf.write_text(re.sub(r"\s*<transmission.*?</transmission>", "", urdf.read_text(), flags=re.S))
                    self.assertNotIn("transmission", urdf.read_text())
                (folder / "task.yaml").write_text(text + "robot: dual_arm.dmd.yaml\n")
                self.assertTrue(load_scenario(path=folder / "task.yaml").robot.endswith("dual_arm.dmd.yaml"))
                rc, out, err = run_main("run", "--scenario-file", str(folder / "task.yaml"), "--duration", "1.0",
                                        "--format", "json")
                self.assertEqual(rc, 0, err)
                runs[name] = json.loads(out)
        self.assertLess(runs["with"]["max_joint_torque_nm"], 100.0)  # inside every generated effort limit
        for key in ("min_distance_m", "goal_error_m", "max_joint_torque_nm"):
            self.assertEqual(runs["without"][key], runs["with"][key], key)


class TestCylinders(unittest.TestCase):
    def test_cylinder_links_run_on_the_compiled_path_as_enclosing_capsules(self):
        import re
        text = (Path(__file__).resolve().parent.parent / "models" / "scenarios" / "crossing.yaml").read_text()
        runs = {}
        with tempfile.TemporaryDirectory() as d:
            folder = Path(d)
            write_package(folder, DualArmSpec(), package="cylinder_pair")
            urdf = folder / "arm.urdf"
            # Every collision capsule a cylinder of the same radius and length (visuals kept).
            urdf.write_text(re.sub(r'(<collision name="[^"]*">[^\n]*?)<capsule ', r'\1<cylinder ', urdf.read_text()))
            self.assertEqual(urdf.read_text().count("<cylinder "), 4)  # links 1, 3, 5, 6
            for backend in ("auto", "scene_graph"):
                (folder / f"{backend}.yaml").write_text(text + f"robot: dual_arm.dmd.yaml\nvp_apf: {{backend: {backend}}}\n")
                rc, out, err = run_main("run", "--scenario-file", str(folder / f"{backend}.yaml"), "--duration", "3.0",
                                        "--format", "json")
                self.assertEqual(rc, 0, err)
                runs[backend] = json.loads(out)
        compiled, exact = runs["auto"], runs["scene_graph"]
        self.assertEqual(compiled["backend"], "compiled")
        self.assertIn("8 cylinders", compiled["backend_reason"])  # both arms' four
        self.assertIn("conservative", compiled["backend_reason"])
        self.assertEqual(exact["backend"], "scene_graph")
        for m in (compiled, exact):  # the reported distances are SceneGraph's, of the cylinders
            self.assertFalse(m["safety_violated"])
            self.assertTrue(m["reached"]["left"] and m["reached"]["right"])
        # The enclosing capsules keep the cylinders at least as far apart as the exact shapes do.
        self.assertGreaterEqual(compiled["min_distance_m"], exact["min_distance_m"] - 1e-3)


class TestOwnDiagram(unittest.TestCase):
    @pytest.mark.slow
    def test_the_example_keeps_d_and_reaches_both_goals(self):
        # examples/own_diagram.py: a plant of its own, Drake's InverseDynamicsController, VP-APF between.
        import re
        import subprocess
        import sys
        root = Path(__file__).resolve().parent.parent
        for method in ("vp_apf", "vp_apf_plus"):
            with self.subTest(method):
                r = subprocess.run([sys.executable, str(root / "examples" / "own_diagram.py"), method],
                                   capture_output=True, text=True, timeout=300)
                self.assertEqual(r.returncode, 0, r.stderr[-2000:])
                d, left, right = map(float, re.search(r"saw ([\d.]+) m .* errors ([\d.]+) and ([\d.]+) m",
                                                      r.stdout).groups())
                self.assertGreater(d, 0.1)
                self.assertLess(max(left, right), 0.005)

    def test_an_unknown_method_is_refused(self):
        from diagrams.law import add_avoidance_law
        with self.assertRaisesRegex(ValueError, "method must be one of t_apf, vp_apf, vp_apf_plus, got 'quintic'"):
            add_avoidance_law(None, plant=None, scene_graph=None, method="quintic", goals=[[0, 0, 0]] * 2,
                              safety_distance=0.1, q0=[])

    def test_vp_apf_plus_needs_its_planners_checker(self):
        from diagrams.law import add_avoidance_law
        with self.assertRaisesRegex(ValueError, "vp_apf_plus, and only it, takes a collision_checker"):
            add_avoidance_law(None, plant=None, scene_graph=None, method="vp_apf_plus", goals=[[0, 0, 0]] * 2,
                              safety_distance=0.1, q0=[])
