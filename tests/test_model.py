"""The generated robot description: no drift, loadable through PackageMap, Table 3 mass properties."""

import unittest
from pathlib import Path

import numpy as np
from pydrake.multibody.parsing import PackageMap, Parser
from pydrake.multibody.plant import MultibodyPlant

from models.dh import default_dual_arm, paper_arm
from models.generate import PACKAGE_DIR, arm_urdf, generate_files


class TestModel(unittest.TestCase):
    def test_checked_in_files_match_the_generator(self):
        for name, text in generate_files().items():
            with self.subTest(file=name):
                self.assertEqual((PACKAGE_DIR / name).read_text(), text,
                                 f"{name} drifted: run `python -m models.generate`")

    def test_package_map_finds_the_package(self):
        pm = PackageMap()
        pm.AddPackageXml(str(PACKAGE_DIR / "package.xml"))
        self.assertTrue(pm.Contains("vp_apf_dual_arm"))
        plant = MultibodyPlant(0.0)
        parser = Parser(plant)
        parser.package_map().AddPackageXml(str(PACKAGE_DIR / "package.xml"))
        parser.AddModelsFromUrl("package://vp_apf_dual_arm/dual_arm.dmd.yaml")
        plant.Finalize()
        self.assertEqual(plant.num_positions(), 12)
        self.assertEqual(plant.num_actuators(), 12)
        for side in ("left", "right"):
            self.assertTrue(plant.HasBodyNamed("link7", plant.GetModelInstanceByName(side)))

    def test_table3_masses_and_corrected_inertia(self):
        plant = MultibodyPlant(0.0)
        Parser(plant).AddModelsFromString(arm_urdf(paper_arm()), "urdf")
        plant.Finalize()
        masses = [plant.GetBodyByName(f"link{i}").default_mass() for i in range(1, 6)]
        np.testing.assert_allclose(masses, [4.18, 3.29, 7.67, 3.29, 7.67])
        M5 = plant.GetBodyByName("link5").default_spatial_inertia()
        I5 = M5.Shift(M5.get_com()).CalcRotationalInertia().get_moments()
        np.testing.assert_allclose(sorted(I5), sorted([0.0654, 0.0634, 0.0352]), atol=1e-12)

    def test_one_capsule_per_link_of_nonzero_length(self):
        text = arm_urdf(paper_arm(capsule_radius=0.07))
        self.assertEqual(text.count("<collision"), 4)  # links 1, 3, 5 and the tool link 6
        self.assertEqual(text.count('capsule radius="0.07"'), 8)  # visual + collision

    def test_the_generator_refuses_bad_input_in_one_line(self):
        import contextlib
        import io
        import tempfile
        from models.generate import main
        with tempfile.TemporaryDirectory() as d:
            blocker = Path(d) / "a_file"
            blocker.write_text("keep me")
            for args, needle in ((["--out", str(blocker)], "is a file, not a folder"),
                                 (["--out", str(blocker / "sub")], f"{str(blocker)!r} is a file, not a folder"),
                                 (["--out", d, "--package", "my arm/x"], "a package name is lowercase letters"),
                                 (["--out", d, "--package", ""], "a package name is lowercase letters")):
                with self.subTest(args=args):
                    err = io.StringIO()
                    with contextlib.redirect_stderr(err):
                        rc = main(args)
                    self.assertEqual(rc, 2)
                    self.assertEqual(len(err.getvalue().strip().splitlines()), 1, err.getvalue())
                    self.assertIn(needle, err.getvalue())
            self.assertEqual(blocker.read_text(), "keep me")
            out = io.StringIO()
            with contextlib.redirect_stdout(out):
                self.assertEqual(main(["--out", str(Path(d) / "robot"), "--package", "my_arm2"]), 0)
            self.assertIn("package://my_arm2/", (Path(d) / "robot" / "dual_arm.dmd.yaml").read_text())

    def test_a_wrong_table_is_detected(self):
        spec = default_dual_arm()
        spec.arm.dh[3].a += 0.01
        self.assertNotEqual(generate_files(spec)["arm.urdf"], (PACKAGE_DIR / "arm.urdf").read_text())
