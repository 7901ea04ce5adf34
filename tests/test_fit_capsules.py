"""models.fit_capsules: a mesh robot (the UR5e pair's links written as cylinder meshes a little
larger than their capsules, since no robot mesh can be downloaded here) becomes a capsule robot that
runs on the compiled path, each fitted capsule enclosing every vertex of its link's mesh."""

import json
import tempfile
import unittest
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import trimesh

from models.fit_capsules import fit_capsule, fit_urdf, main
from tests.in_process import run_main

ROOT = Path(__file__).resolve().parent.parent
MESH_MARGIN = 1.05  # the meshes' radius over the capsules'


def mesh_pair(folder: Path) -> Path:
    """The UR5e pair with every collision capsule replaced by an OBJ cylinder (radius 1.05 r, height
    the capsule's length + 2r, 24 sides) at the same origin; returns its model directives."""
    tree = ET.parse(ROOT / "models" / "ur5e_pair" / "arm.urdf")
    (folder / "meshes").mkdir()
    for link in tree.getroot().iter("link"):
        for col in link.findall("collision"):
            cap = col.find("geometry/capsule")
            r, length = float(cap.get("radius")), float(cap.get("length"))
            mesh = trimesh.creation.cylinder(radius=MESH_MARGIN * r, height=length + 2 * r, sections=24)
            mesh.export(folder / "meshes" / f"{link.get('name')}.obj")
            geometry = col.find("geometry")
            geometry.remove(cap)
            ET.SubElement(geometry, "mesh", filename=f"meshes/{link.get('name')}.obj")
    tree.write(folder / "arm.urdf")
    (folder / "torso.urdf").write_text((ROOT / "models" / "ur5e_pair" / "torso.urdf").read_text())
    directives = (ROOT / "models" / "ur5e_pair" / "dual_arm.dmd.yaml").read_text()
    (folder / "pair.dmd.yaml").write_text(directives.replace("package://ur5e_pair/", f"file://{folder}/"))
    return folder / "pair.dmd.yaml"


def task(folder: Path, directives: Path) -> Path:
    text = (ROOT / "models" / "scenarios" / "ur5e_free.yaml").read_text()
    path = folder / f"task_{directives.stem}.yaml"
    path.write_text(text.replace("robot: ur5e_pair", f"robot: {directives}").replace("duration: 10.0", "duration: 0.5"))
    return path


class TestFit(unittest.TestCase):
    def test_the_capsule_encloses_every_point_and_is_tight_on_a_capsule(self):
        rng = np.random.default_rng(0)
        for _ in range(5):
            pts = rng.normal(size=(300, 3)) * [0.3, 0.05, 0.04] + rng.normal(size=3)
            c = fit_capsule(pts)
            self.assertLessEqual(c.distance(pts).max(), c.radius + 1e-12)
        exact = trimesh.creation.capsule(height=0.4, radius=0.05, count=[32, 32]).vertices
        c = fit_capsule(exact)
        self.assertAlmostEqual(c.radius, 0.05, delta=1e-3)  # [m]: a capsule's own vertices give it back
        self.assertAlmostEqual(c.length, 0.4, delta=2e-3)

    def test_a_ball_of_points_gives_a_sphere(self):
        c = fit_capsule(trimesh.creation.icosphere(subdivisions=2, radius=0.1).vertices)
        self.assertLessEqual(c.length, 0.02)
        self.assertAlmostEqual(c.radius, 0.1, delta=0.01)


class TestMeshRobot(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory()
        cls.dir = Path(cls.tmp.name)
        cls.mesh_directives = mesh_pair(cls.dir)

    @classmethod
    def tearDownClass(cls):
        cls.tmp.cleanup()

    def test_fitted_capsules_enclose_the_meshes(self):
        _, fitted = fit_urdf(self.dir / "arm.urdf")
        self.assertEqual(sorted(fitted), ["link2", "link3", "link4", "link5", "link6"])
        for name, c in fitted.items():
            vertices = trimesh.load(self.dir / "meshes" / f"{name}.obj").vertices
            tree = ET.parse(self.dir / "arm.urdf")
            origin = next(link for link in tree.getroot().iter("link") if link.get("name") == name).find("collision/origin")
            from models.fit_capsules import _pose
            X = _pose(origin)
            points = (X[:3, :3] @ vertices.T).T + X[:3, 3]
            self.assertLessEqual(c.distance(points).max(), c.radius + 1e-9, name)

    def test_the_fitted_robot_runs_on_the_compiled_path(self):
        rc, out, err = run_main(str(self.dir / "arm.urdf"), main=main)
        self.assertEqual(rc, 0, err)
        fitted = self.dir / "fitted.dmd.yaml"
        fitted.write_text(self.mesh_directives.read_text().replace("/arm.urdf", "/arm_capsules.urdf"))
        for directives, backend in ((self.mesh_directives, "scene_graph"), (fitted, "compiled")):
            with self.subTest(directives.name):
                rc, out, err = run_main("run", "--scenario-file", str(task(self.dir, directives)), "--method", "vp_apf",
                                        "--format", "json")
                self.assertEqual(rc, 0, err)
                self.assertEqual(json.loads(out)["backend"], backend)

    def test_a_urdf_without_meshes_is_one_line(self):
        rc, _, err = run_main(str(ROOT / "models" / "ur5e_pair" / "arm.urdf"), "--out", str(self.dir / "x.urdf"),
                              main=main)
        self.assertEqual((rc, err.strip()), (2, "error: arm.urdf has no link with a mesh: nothing to fit"))


if __name__ == "__main__":
    unittest.main()
