"""The replay: arm colours, goal markers, the closest pair coloured by clearance (against SceneGraph),
one replay per method from `compare --record`, and the recorded HTML in headless Chromium."""

import tempfile
import unittest
from pathlib import Path

import pytest
import numpy as np
from pydrake.geometry import Meshcat, MeshcatParams, Role

import run_sim
from in_process import run_main as _main
from diagrams.browser import inspect_replay, unavailable
from diagrams.replay import ARM_COLOURS, FPS
from diagrams.scenario import load_scenario
from diagrams.simulation import build_simulation
from systems.closest_pair_marker import BANDS, PATH, band, closest_pair

ROOT = Path(__file__).resolve().parent.parent
ARTEFACTS = ROOT / "out" / "test-artifacts"  # ignored by git (out/)


class TestBand(unittest.TestCase):
    def test_bands_split_at_d_and_d_plus_p1(self):
        d, p1 = 0.1, 0.05
        for s, want in ((0.0, "inside_d"), (0.0999, "inside_d"), (0.1, "inside_p1"), (0.15, "inside_p1"),
                        (0.1501, "outside_p1"), (1.0, "outside_p1")):
            self.assertEqual(band(s, d, p1), want, s)


class TestReplayScene(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        sc = load_scenario("crossing")
        sc.method = "vp_apf"
        cls.sc = sc
        cls.meshcat = Meshcat(MeshcatParams(host="localhost", port=0))
        cls.sim = build_simulation(sc, meshcat=cls.meshcat)
        cls.sim.run(0.6)

    def test_arms_have_their_colours(self):
        plant, inspector = self.sim.station.plant, self.sim.station.scene_graph.model_inspector()
        for arm in self.sim.station.arms:
            want = ARM_COLOURS[arm.name]
            seen = 0
            for b in arm.body_indices:
                frame = plant.GetBodyFrameIdIfExists(b)
                for g in inspector.GetGeometries(frame, Role.kIllustration) if frame else []:
                    rgba = inspector.GetIllustrationProperties(g).GetProperty("phong", "diffuse")
                    np.testing.assert_allclose(rgba.rgba, want.rgba)
                    seen += 1
            self.assertGreater(seen, 0, arm.name)
        self.assertFalse(np.allclose(ARM_COLOURS["left"].rgba, ARM_COLOURS["right"].rgba))

    def test_camera_sees_both_arms_and_both_goals(self):
        # Every arm body at the start, and the goals, inside the view cone with room to spare; for the
        # stretched start of `paper` (arms 2.5 m from tip to tip) as for `crossing`'s.
        from diagrams.replay import CAMERA_FOV_DEG, camera_framing
        from diagrams.station import add_dual_arm_station
        from pydrake.systems.framework import DiagramBuilder
        for name in ("crossing", "paper"):
            sc = load_scenario(name)
            station = add_dual_arm_station(DiagramBuilder(), sc)
            target, eye = camera_framing(station, sc)
            plant = station.plant
            ctx = plant.CreateDefaultContext()
            plant.SetPositions(ctx, station.q0)
            points = [np.asarray(g) for g in (sc.goal_left, sc.goal_right)]
            points += [plant.EvalBodyPoseInWorld(ctx, plant.get_body(b)).translation()
                       for arm in station.arms for b in arm.body_indices]
            axis = (target - eye) / np.linalg.norm(target - eye)
            for p in points:
                ray = (p - eye) / np.linalg.norm(p - eye)
                self.assertLess(np.degrees(np.arccos(np.clip(ray @ axis, -1, 1))), 0.8 * CAMERA_FOV_DEG / 2, name)
            self.assertLess(np.linalg.norm(eye - target), 4.0, name)  # not farther than it needs

    def test_scene_has_goals_and_marker(self):
        for path in ("/goals/left", "/goals/right", PATH, *(f"{PATH}/{b}/bar/segment" for b in BANDS)):
            self.assertTrue(self.meshcat.HasPath(path), path)

    def test_segment_joins_scene_graphs_witness_points_in_its_band(self):
        """The segment starts at SceneGraph's witness point on A and reaches the one on B (1e-9 m), in
        its distance's band; the distance is the clearance monitor's (what the metrics report)."""
        sim = self.sim
        root = sim.simulator.get_context()
        marker = sim.diagram.GetSubsystemByName("closest_pair_marker")
        sg = sim.station.scene_graph
        query = sg.get_query_output_port().Eval(sg.GetMyContextFromRoot(root))
        distance, p_A, p_B, _ = closest_pair(query)
        X, length, shown = marker.segment(query)
        np.testing.assert_allclose(X.translation(), p_A, atol=1e-9)
        np.testing.assert_allclose(X.rotation().col(2) * length, p_B - p_A, atol=1e-9)
        self.assertEqual(shown, band(distance, self.sc.safety_distance, self.sc.vp_apf.p1))
        monitor = sim.station.diagram.GetSubsystemByName("clearance_monitor")
        self.assertAlmostEqual(distance, monitor.get_output_port().Eval(monitor.GetMyContextFromRoot(root))[0],
                               delta=1e-12)
        marker.ForcedPublish(marker.GetMyContextFromRoot(root))  # publishes without error


class TestCompareRecord(unittest.TestCase):
    @pytest.mark.slow
    def test_one_replay_per_method(self):
        with tempfile.TemporaryDirectory() as d:
            rc, out, err = _main("compare", "paper", "--duration", "0.1", "--plots", str(Path(d) / "plots"),
                                 "--record", str(Path(d) / "replays"))
            self.assertEqual(rc, 0, err)
            files = sorted(p.name for p in (Path(d) / "replays").iterdir())
            self.assertEqual(files, sorted(f"{m}.html" for m in run_sim.COMPARE_METHODS))
            for f in files:
                self.assertIn(f"wrote {Path(d) / 'replays' / f}", out)
                self.assertGreater((Path(d) / "replays" / f).stat().st_size, 100_000)


@unittest.skipIf(unavailable(), f"no headless browser: {unavailable()}")
class TestReplayInChromium(unittest.TestCase):
    """The recorded HTML in headless Chromium: no JavaScript errors, every animated track has the
    recording's frames, and the screenshot is not blank and shows both arms' colours."""

    DURATION = 2.0

    @pytest.mark.slow
    def test_recorded_replay_loads_animates_and_shows_both_arms(self):
        ARTEFACTS.mkdir(parents=True, exist_ok=True)
        html, png = ARTEFACTS / "replay.html", ARTEFACTS / "replay.png"
        rc, _, err = _main("run", "crossing", "--duration", str(self.DURATION), "--record", str(html))
        self.assertEqual(rc, 0, err)
        r = inspect_replay(html, png, at=1.0)
        self.assertEqual(r["errors"], [])
        frames = round(self.DURATION * FPS) + 1  # one frame per publish, t = 0 included
        names = {name for name, _ in r["tracks"]}
        self.assertIn("closest_pair.position", names)  # the marker is animated, not only the arms
        self.assertTrue(any(n.endswith(".visible") for n in names))
        self.assertEqual({n for _, n in r["tracks"]}, {frames}, r["tracks"][:4])
        import matplotlib.image
        img = matplotlib.image.imread(str(png))[:, :, :3]
        self.assertGreater(img.std(), 0.05, "the screenshot is blank")
        r_, g_, b_ = img[..., 0], img[..., 1], img[..., 2]
        blue = (b_ > r_ + 0.25) & (b_ > g_ + 0.1)   # the left arm (and its goal)
        orange = (r_ > b_ + 0.25) & (r_ > g_ + 0.1)  # the right arm (and its goal)
        self.assertGreater(int(blue.sum()), 1000, "no left-arm colour in the screenshot")
        self.assertGreater(int(orange.sum()), 1000, "no right-arm colour in the screenshot")


class TestToolsRefuseBadInput(unittest.TestCase):
    """`python -m diagrams.browser` and `python -m diagrams.feasibility`: a one-line error with exit 2,
    before any browser or solver starts."""

    def _one_line(self, main, args, needle):
        import contextlib
        import io
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            rc = main(args)
        self.assertEqual(rc, 2, err.getvalue())
        self.assertEqual(len(err.getvalue().strip().splitlines()), 1, err.getvalue())
        self.assertIn(needle, err.getvalue())

    def test_browser(self):
        import tempfile
        from diagrams.browser import main
        with tempfile.TemporaryDirectory() as d:
            page, other = Path(d) / "r.html", Path(d) / "notes.txt"
            page.write_text("<html><script>/* meshcat */</script></html>")
            other.write_text("not a replay")
            png = str(Path(d) / "s.png")
            for args, needle in (([str(Path(d) / "none.html"), png], "no replay"),
                                 ([str(other), png], "is not a Meshcat replay"),
                                 ([str(page), png, "--at", "-1"], "--at must be a time >= 0 s"),
                                 ([str(page), png, "--at", "nan"], "--at must be a time >= 0 s"),
                                 ([str(page), str(other / "s.png")], "is a folder or under a file"),
                                 ([str(page), d], "is a folder or under a file")):
                with self.subTest(args=args[1:]):
                    self._one_line(main, args, needle)

    def test_feasibility(self):
        from diagrams.feasibility import main
        self._one_line(main, ["nope"], "unknown scenario 'nope'")
        self._one_line(main, ["paper", "--restarts", "0"], "--restarts must be at least 1")
        self._one_line(main, ["--scenario-file", "/nonexistent/mine.yaml"], "does not exist")

    @pytest.mark.slow
    def test_feasibility_of_a_scenario_file(self):
        # A file of one's own, as run_sim.py's --scenario-file: its goals are the ones checked.
        import contextlib
        import io
        import tempfile
        from diagrams.feasibility import main
        with tempfile.TemporaryDirectory() as d:
            path = Path(d) / "mine.yaml"
            path.write_text("goal_left: [0.75, 0.04, -0.2]\ngoal_right: [0.35, -0.04, -0.2]\nsafety_distance: 0.2\n")
            out = io.StringIO()
            with contextlib.redirect_stdout(out):
                rc = main(["--scenario-file", str(path), "--restarts", "2"])
        self.assertEqual(rc, 0, out.getvalue())
        self.assertIn("mine.yaml: both goals held", out.getvalue())
        self.assertIn("feasible at the safety distance", out.getvalue())
        self.assertNotIn("infeasible", out.getvalue())


class TestBrowserSkipReason(unittest.TestCase):
    def test_reason_names_what_is_missing(self):
        from unittest import mock

        import diagrams.browser as browser
        with mock.patch.object(browser.shutil, "which", lambda name: None):
            reason = browser.unavailable()
        self.assertIsNotNone(reason)
        self.assertRegex(reason, "selenium|Chromium")


if __name__ == "__main__":
    unittest.main()
