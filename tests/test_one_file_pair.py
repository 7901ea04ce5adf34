"""One URDF holding both arms, the way bimanual robots ship (examples/one_file_pair: the paper's arm
twice on a chest turned by a waist joint, a prismatic finger on each arm, no transmissions): each arm
given by its base and end-effector frames, the waist and the fingers held by their PIDs and left out
of the laws; and the refusals of a bad arm description, one line each."""

import json
import tempfile
import unittest
from pathlib import Path

import numpy as np
import pytest

from diagrams.scenario import Scenario
from diagrams.station import held_joints, make_plant
from tests.in_process import run_main


EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "one_file_pair"


class TestOneFileWithBothArms(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory()
        cls.dir = Path(cls.tmp.name)
        cls.task = cls.dir / "task.yaml"  # the example's task, naming the example's robot by its path
        cls.task.write_text((EXAMPLE / "task.yaml").read_text().replace(
            "robot: both_arms.dmd.yaml", f"robot: {EXAMPLE / 'both_arms.dmd.yaml'}"))

    @classmethod
    def tearDownClass(cls):
        cls.tmp.cleanup()

    def scenario(self, **changes):
        return Scenario(robot=str(EXAMPLE / "both_arms.dmd.yaml"), left_model="both", right_model="both",
                        left_base_frame="left_link0", right_base_frame="right_link0",
                        left_ee_frame="left_link7", right_ee_frame="right_link7", **changes)

    def test_each_arm_is_its_chain_and_the_rest_is_held(self):
        plant, _, _, arms = make_plant(self.scenario())
        for arm in arms:
            names = [plant.get_joint(j).name() for j in plant.GetJointIndices(arm.instance)
                     if plant.get_joint(j).num_velocities() == 1 and plant.get_joint(j).velocity_start() in arm.v_indices]
            self.assertEqual(names, [f"{arm.name}_joint{i}" for i in range(1, 7)])
        self.assertEqual(sorted(j.name() for j in held_joints(plant, arms)),
                         ["left_finger_joint", "right_finger_joint", "waist"])
        self.assertEqual(plant.num_actuators(), 15)  # every moving joint, none had a transmission

    @pytest.mark.slow
    def test_the_laws_drive_the_arms_and_the_held_joints_stay(self):
        for method in ("vp_apf", "vp_apf_plus", "diffik_qp"):
            with self.subTest(method):
                rc, out, err = run_main("run", "--scenario-file", str(self.task), "--method", method, "--format", "json")
                self.assertEqual(rc, 0, err)
                m = json.loads(out)
                self.assertFalse(m["collided"])
                self.assertEqual(m["pid_mode"], "inverse_dynamics")  # held joints: computed torque holds them
                if method == "vp_apf_plus":
                    self.assertTrue(m["reached"]["left"] and m["reached"]["right"], m["goal_error_m"])
                if method != "diffik_qp":
                    self.assertEqual(m["backend"], "compiled")  # the fingers carry no collision geometry
                    self.assertFalse(m["safety_violated"])

    def test_held_joints_stay_at_their_start(self):
        from diagrams.simulation import run
        sc = self.scenario(goal_left=[0.5, 0.35, -0.3], goal_right=[0.5, -0.35, -0.3], safety_distance=0.1,
                           duration=1.0, method="vp_apf")

        def held_motion(sim, metrics):
            plant = sim.station.plant
            x = sim.logs()["state"].data()
            q = [x[j.position_start()] for j in held_joints(plant, sim.station.arms)]
            moved = [x[a.q_indices] for a in sim.station.arms]
            return max(np.ptp(row) for row in q), min(np.ptp(m, axis=1).max() for m in moved)

        held, arm = run(sc, then=held_motion)
        self.assertLess(held, 1e-3)  # [rad or m]: the PIDs hold what the law leaves out
        self.assertGreater(arm, 0.05)  # [rad]: while each arm moves

    def test_bad_arm_descriptions_are_one_line(self):
        cases = {
            "left_ee_frame: left_link7": ("left_ee_frame: left_hand",
                                          "left arm has no end-effector frame 'left_hand' in model instance 'both'"),
            "left_base_frame: left_link0": ("left_base_frame: right_link0",
                                            "the left arm's end-effector frame 'left_link7' is not below its base "
                                            "'right_link0': the joints between them are not a chain"),
            "right_base_frame: right_link0": ("right_base_frame: ''",
                                              "the two arms share body 'left_link0': give each arm's base (left_base_frame, "
                                              "right_base_frame) below the part they share"),
            "right_ee_frame: right_link7": ("right_ee_frame: left_link7",
                                            "left_model and right_model are both 'both': where one model holds both "
                                            "arms, give each arm's end-effector frame (left_ee_frame, right_ee_frame)"),
        }
        for good, (bad, message) in cases.items():
            with self.subTest(bad):
                path = self.dir / "bad.yaml"
                path.write_text(self.task.read_text().replace(good, bad))
                rc, _, err = run_main("run", "--scenario-file", str(path), "--duration", "0.05")
                self.assertEqual(rc, 2, err)
                self.assertEqual(err.strip(), f"error: {message}")


if __name__ == "__main__":
    unittest.main()
