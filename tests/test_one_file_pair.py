"""One URDF holding both arms, the way bimanual robots ship: each arm given by its base and
end-effector frames, a torso joint and a finger joint per arm held by their PIDs and left out of the
laws, no transmissions anywhere; and the refusals of a bad arm description, one line each."""

import json
import re
import tempfile
import unittest
from pathlib import Path

import numpy as np
import pytest

from diagrams.scenario import Scenario
from diagrams.station import arm_handles, held_joints, make_plant
from models.dh import default_dual_arm
from models.generate import arm_urdf
from tests.in_process import run_main


def both_arms_urdf() -> str:
    """The paper's arm twice in one URDF: `waist` (revolute, to be held) carries `chest`, each arm's
    `S_link0` is welded to the chest at its shoulder, and a prismatic finger (`S_finger`) hangs on
    each arm's link 6. No transmissions: Drake adds no actuators."""
    spec = default_dual_arm()
    body = []
    for side in ("left", "right"):
        text = arm_urdf(spec.arm)
        text = re.sub(r'<transmission.*?</transmission>\n', "", text, flags=re.S)
        text = re.sub(r'(link|joint)(\d)', rf'{side}_\1\2', text)
        text = text.replace('joint name="tool"', f'joint name="{side}_tool"')
        inner = text[text.index("<link"):text.rindex("</robot>")]
        X = spec.X_RB(side)
        yaw = float(np.arctan2(X[1, 0], X[0, 0]))
        body.append(inner + f'  <joint name="{side}_mount" type="fixed"><parent link="chest"/><child link="{side}_link0"/>'
                    f'<origin xyz="{X[0, 3]} {X[1, 3]} {X[2, 3]}" rpy="0 0 {yaw}"/></joint>\n'
                    f'  <link name="{side}_finger"><inertial><mass value="0.05"/><inertia ixx="1e-5" ixy="0" ixz="0" '
                    f'iyy="1e-5" iyz="0" izz="1e-5"/></inertial></link>\n'
                    f'  <joint name="{side}_finger_joint" type="prismatic"><parent link="{side}_link6"/>'
                    f'<child link="{side}_finger"/><axis xyz="0 1 0"/><limit lower="0" upper="0.04" velocity="0.1" '
                    f'effort="20"/></joint>\n')
    return ('<?xml version="1.0"?>\n<robot name="both">\n  <link name="base"/>\n'
            '  <link name="chest"><inertial><mass value="10"/><inertia ixx="0.5" ixy="0" ixz="0" iyy="0.5" iyz="0" '
            'izz="0.5"/></inertial></link>\n'
            '  <joint name="waist" type="revolute"><parent link="base"/><child link="chest"/><axis xyz="0 0 1"/>'
            '<limit lower="-1" upper="1" velocity="1" effort="200"/></joint>\n' + "".join(body) + "</robot>\n")


TASK = """robot: both.urdf
left_model: both
right_model: both
left_base_frame: left_link0
right_base_frame: right_link0
left_ee_frame: left_link7
right_ee_frame: right_link7
q0_left: [0, 0, 0, 0, 0, 0]
q0_right: [0, 0, 0, 0, 0, 0]
goal_left: [0.5, 0.35, -0.3]
goal_right: [0.5, -0.35, -0.3]
safety_distance: 0.1
duration: 3.0
"""



class TestOneFileWithBothArms(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory()
        cls.dir = Path(cls.tmp.name)
        (cls.dir / "both.urdf").write_text(both_arms_urdf())
        (cls.dir / "both.dmd.yaml").write_text("directives:\n- add_model:\n    name: both\n"
                                               f"    file: file://{cls.dir / 'both.urdf'}\n"
                                               "- add_weld:\n    parent: world\n    child: both::base\n")
        cls.task = cls.dir / "task.yaml"
        cls.task.write_text(TASK.replace("both.urdf", "both.dmd.yaml"))

    @classmethod
    def tearDownClass(cls):
        cls.tmp.cleanup()

    def scenario(self, **changes):
        return Scenario(robot=str(self.dir / "both.dmd.yaml"), left_model="both", right_model="both",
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
