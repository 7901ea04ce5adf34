"""No input ends in a traceback: settings that cannot work are refused with the reason, output paths
are checked before anything runs, and a property test draws scenario files from the schema (valid
and corrupted values, corrupted YAML) and runs `run_sim.main()` in-process: exit 0 or 2, and on 2
one line on stderr."""

import dataclasses
import json
import math
import tempfile
import unittest
from pathlib import Path

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from in_process import run_main as main
from diagrams.scenario import METHODS, Scenario


class TestRefusedSettings(unittest.TestCase):
    def _file(self, d, text):
        p = Path(d) / "s.yaml"
        p.write_text(text)
        return str(p)

    def assertOneLineError(self, args, needle):
        rc, _, err = main(*args)
        self.assertEqual(rc, 2, err)
        self.assertEqual(len(err.strip().splitlines()), 1, err)
        self.assertTrue(err.startswith("error: "), err)
        self.assertIn(needle, err)

    def test_unstable_pid_step_is_refused_with_the_bound(self):
        with tempfile.TemporaryDirectory() as d:
            for text in ("plant_config: {time_step: 0.5}\ncontrol_period: 0.5\n", "pid: {bandwidth: 5000.0}\n"):
                with self.subTest(text):
                    self.assertOneLineError(["--scenario-file", self._file(d, text)], "joint PIDs unstable")
            rc, _, err = main("--scenario-file", self._file(d, "plant_config: {time_step: 0.002}\ncontrol_period: 0.004\n"),
                              "--duration", "0.05", "--method", "hold")
            self.assertEqual(rc, 0, err)  # below the bound (3.4 ms at the paper's start pose)

    def test_pid_bound_matches_the_discrete_loop(self):
        """The bound against the scalar loop it is derived from: stable just below, unstable above."""
        import numpy as np

        from diagrams.station import pid_time_step_bound
        w, z = 60.0, 2.0
        for lam in (0.7, 1.0, 2.4):
            h_max = pid_time_step_bound(np.eye(1) / lam, np.ones(1), w, z)  # M⁻¹ diag(m) = λ
            for h, stable in ((0.98 * h_max, True), (1.02 * h_max, False)):
                q, v = 1.0, 0.0
                for _ in range(20000):
                    v += h * -lam * (w * w * q + 2 * z * w * v)
                    q += h * v
                with self.subTest(lam=lam, h=h):
                    self.assertEqual(abs(q) < 1.0, stable)

    def test_too_many_updates_is_refused(self):
        with tempfile.TemporaryDirectory() as d:
            self.assertOneLineError(["--scenario-file", self._file(d, "control_period: 1.0e-7\nplant_config: {time_step: 1.0e-7}\n")],
                                    "more than 1e+06")

    def test_unwritable_outputs_are_refused_before_the_run(self):
        with tempfile.TemporaryDirectory() as d:
            blocker = Path(d) / "a_file"
            blocker.write_text("keep me")
            for option in ("--json", "--record"):
                with self.subTest(option):
                    self.assertOneLineError(["--duration", "0.05", option, str(blocker / "x")], "is a file, not a folder")
            self.assertOneLineError(["--duration", "0.05", "--plots", str(blocker / "plots")], "is a file")
            self.assertOneLineError(["--duration", "0.05", "--json", d], "is a folder")
            self.assertEqual(blocker.read_text(), "keep me")  # nothing already written is lost
            self.assertOneLineError(["bench", "--json", str(blocker / "b.json")], "is a file")
            self.assertOneLineError(["bench", "--seed", "-1"], "--seed")
            self.assertOneLineError(["bench", "--duration", "inf"], "duration")
            self.assertOneLineError(["perf", "--json", str(blocker / "p.json")], "is a file")
        for args in (["--json", "-"], ["--record", "-"], ["bench", "--json", "-"], ["compare", "--plots", "-"]):
            with self.subTest(args=args):  # not a file named "-" in the current folder
                self.assertOneLineError(args, f"{args[-2]} '-': give a path")

    @unittest.skipUnless(Path("/proc/self").is_dir(), "needs Linux's /proc")
    def test_a_folder_that_takes_no_files_is_refused_before_the_run(self):
        """/proc is a folder that os.access calls writable for root and in which no file can be made
        (like a read-only mount): refused at the start, for every command that writes."""
        for args in (["--duration", "0.05", "--record", "/proc/x.html"], ["--duration", "0.05", "--json", "/proc/x.json"],
                     ["bench", "--json", "/proc/b.json"], ["perf", "--json", "/proc/p.json"]):
            with self.subTest(args):
                self.assertOneLineError(args, "cannot write into folder '/proc'")

    def test_a_write_that_fails_after_the_checks_is_one_line(self):
        from unittest import mock
        with tempfile.TemporaryDirectory() as d:
            out = Path(d) / "m.json"
            out.write_text('{"earlier": true}\n')
            full = OSError(28, "No space left on device", str(out) + ".tmp")
            with mock.patch("pathlib.Path.write_text", side_effect=full):
                rc, _, err = main("--duration", "0.05", "--method", "hold", "--json", str(out))
            self.assertEqual(rc, 1, err)
            self.assertEqual(err.strip(), f"error: {out}.tmp: No space left on device")
            self.assertEqual(json.loads(out.read_text()), {"earlier": True})  # nothing already written is lost

    def test_a_scenario_file_that_is_a_folder_or_empty_is_named_so(self):
        with tempfile.TemporaryDirectory() as d:
            self.assertOneLineError(["--scenario-file", d], "is a folder, not a file")
            for text in ("", "\n# a comment only\n  \n"):
                with self.subTest(text=text):
                    self.assertOneLineError(["--scenario-file", self._file(d, text)], "s.yaml holds no settings")
            self.assertOneLineError(["--scenario-file", self._file(d, "method: hold\nbogus: 1\n")], "bogus")

    def test_a_value_of_the_wrong_shape_is_named(self):
        """The error names the field with its block and index, where yaml_load_typed's own message
        names only the last key, or nothing at all (the bare value "3", or one character of a word:
        "could not convert string to float: 'a'")."""
        cases = {"vp_apf: 3\n": "vp_apf must be a mapping of its fields (such as zeta: 6.0), got 3",
                 "vp_apf:\n": "vp_apf must be a mapping of its fields",
                 "vp_apf_plus: [1, 2]\n": "vp_apf_plus must be a mapping of its fields",
                 "vp_apf: {zeta: abc}\n": "vp_apf.zeta must be a number, got 'abc'",
                 "pid: {bandwidth: fast}\n": "pid.bandwidth must be a number, got 'fast'",
                 "seed: abc\n": "seed must be an integer, got 'abc'",
                 "goal_left: abc\n": "goal_left must be a list of numbers, got 'abc'",
                 "goal_left: 3\n": "goal_left must be a list of numbers, got 3",
                 "q0_right:\n": "q0_right must be a list of numbers, got nothing",
                 "goal_right: [0.1, abc, 0.2]\n": "goal_right[1] must be a number, got 'abc'",
                 "goal_right: [0.1, [0.2], 0.3]\n": "goal_right[1] must be a number, got [0.2]",
                 "goal_right: [0.1, true, 0.3]\n": "goal_right[1] must be a number, got true",
                 "safety_distance: [0.4]\n": "safety_distance must be a number, got [0.4]",
                 "vp_apf: {zeta: true}\n": "vp_apf.zeta must be a number, got true",
                 "vp_apf: {zeta: }\n": "vp_apf.zeta must be a number, got nothing",
                 "seed: 1.5\n": "seed must be an integer, got 1.5",
                 "vp_apf_plus: {plan: 1}\n": "vp_apf_plus.plan must be true or false, got 1",
                 "vp_apf_plus: {leader: [left]}\n": "vp_apf_plus.leader must be a string, got ['left']",
                 "description: 3\n": "description must be a string, got 3",
                 "vp_apf: {zetaa: 1.0}\n": "vp_apf has no key 'zetaa' (did you mean zeta?)",
                 "goal_lft: [0.1, 0.2, 0.3]\n": "unknown key 'goal_lft' (did you mean goal_left?)",
                 "1: 2\n": "the key 1 is not a name",
                 "[1, 2]: 3\n": "found unhashable key at line 1, column 1",
                 "vp_apf: {zeta: 1.0}\nmethod: hold\nvp_apf: {p0: 0.1}\n": "the key 'vp_apf' is given twice at line 3",
                 "vp_apf:\n  zeta: 1.0\n  zeta: 2.0\n": "the key 'zeta' is given twice at line 3, column 3",
                 "- method: hold\n": "it holds [{'method': 'hold'}], not keys with values",
                 "goal_left: [1, 2\nmethod: hold\n": "expected ',' or ']', but got ':' at line 2, column 7"}
        with tempfile.TemporaryDirectory() as d:
            for text, needle in cases.items():
                with self.subTest(text=text):
                    self.assertOneLineError(["--scenario-file", self._file(d, text)], f"s.yaml: {needle}")
            # What yaml_load_typed takes stays taken: numbers written as strings, an integral float.
            rc, out, err = main("--scenario-file", self._file(d, 'vp_apf: {zeta: "6.0"}\nseed: "3"\nmethod: hold\n'
                                                                 "vp_apf_plus: {ik_iterations: 50.0}\n"),
                                "--duration", "0.02")
            self.assertEqual(rc, 0, err)
            # Drake's YAML templates: a root key that begins with "_", an anchor merged and overridden.
            rc, out, err = main("--scenario-file", self._file(d, "_base: &base {zeta: 7.0, p1: 0.12}\n"
                                                                 "vp_apf: {<<: *base, zeta: 8.0}\nmethod: hold\n"),
                                "--duration", "0.02", "--format", "json")
            self.assertEqual(rc, 0, err)

    @pytest.mark.slow
    def test_an_infinite_gain_is_refused_before_the_run(self):
        """An infinite gain made the first command NaN (exit 1, "NaN in the actuation input port"); it is
        bad input. The two parameters where .inf has a meaning still take it."""
        with tempfile.TemporaryDirectory() as d:
            for text, needle in (("vp_apf: {zeta: .inf}\n", "vp_apf.zeta is not finite"),
                                 ("method: t_apf\nt_apf: {transpose_gain: .inf}\n", "t_apf.transpose_gain is not finite"),
                                 ("vp_apf_plus: {n: .inf}\n", "vp_apf_plus.n is not finite"),
                                 ("diffik_qp: {k_vx: .inf}\n", "diffik_qp.k_vx is not finite")):
                with self.subTest(text=text):
                    self.assertOneLineError(["--scenario-file", self._file(d, text)], needle)
            self.assertOneLineError(["bench", "--n", "1", "--set", "vp_apf.eta=inf"], "vp_apf.eta is not finite")
            for text in ("vp_apf: {pair_band: .inf, goal_factor_cap: .inf}\n",
                         "method: vp_apf_plus\nvp_apf_plus: {pair_band: .inf}\n"):
                with self.subTest(text=text):
                    rc, out, err = main("--scenario-file", self._file(d, text), "--duration", "0.05")
                    self.assertEqual(rc, 0, err)

    def test_a_remote_package_is_refused_not_downloaded(self):
        """pydrake's default package map fetches package://drake_models from the network on first use
        (a slow failure offline, and a download at run time otherwise): refused, as a URL or inside a
        model file, with no download tried."""
        with tempfile.TemporaryDirectory() as d:
            urdf = Path(d) / "r.urdf"
            urdf.write_text('<?xml version="1.0"?>\n<robot name="r"><link name="a"><visual><geometry><mesh '
                            'filename="package://drake_models/iiwa_description/meshes/x.obj"/></geometry></visual>'
                            '</link></robot>\n')
            for robot in ("package://drake_models/iiwa_description/urdf/iiwa14_no_collision.urdf", str(urdf)):
                with self.subTest(robot=robot):
                    rc, _, err = main("--scenario-file", self._file(d, f"robot: {robot}\n"))
                    self.assertEqual(rc, 2, err)
                    self.assertEqual(len(err.strip().splitlines()), 1, err)  # no "Downloading ..." line
                    self.assertIn("package://drake_models is downloaded by Drake on first use", err)

    def test_a_start_outside_the_joint_limits_names_the_joint(self):
        with tempfile.TemporaryDirectory() as d:
            self.assertOneLineError(["--scenario-file", self._file(d, "q0_right: [0, 0, 3.5, 0, 0, 0]\n")],
                                    "q0_right [0.0, 0.0, 3.5, 0.0, 0.0, 0.0] is outside the joint limits: joint 3 at "
                                    "3.5 rad, limits [")

    def test_an_empty_robot_is_refused(self):
        with tempfile.TemporaryDirectory() as d:
            self.assertOneLineError(["--scenario-file", self._file(d, 'robot: " "\n')], "robot is empty")

    def test_one_model_for_both_arms_is_refused(self):
        from diagrams.scenario import ScenarioError, validate
        with self.assertRaisesRegex(ScenarioError, "left_model and right_model are both 'right'"):
            validate(Scenario(left_model="right"))  # it ran into SceneGraph's queries on one arm's own pairs

    def test_a_failed_run_keeps_an_earlier_json(self):
        with tempfile.TemporaryDirectory() as d:
            out = Path(d) / "m.json"
            out.write_text('{"earlier": true}\n')
            self.assertOneLineError(["--method", "fly", "--json", str(out)], "unknown method")
            self.assertEqual(json.loads(out.read_text()), {"earlier": True})


# -- the property test: scenario files drawn from the schema ----------------------------------------
BAD_NUMBERS = [0.0, -1.0, 1e300, math.nan, math.inf, -math.inf, "abc", [1.0, 2.0], {"x": 1}, True]


def _good(name, default):
    """A valid value for a field (or at least a plausible one: the law's own checks may still refuse it)."""
    if isinstance(default, bool):
        return st.booleans()
    if isinstance(default, int):
        return st.integers(0, 50)
    if isinstance(default, float):
        if name == "duration":
            return st.floats(0.01, 0.05)
        if name in ("control_period", "time_step"):
            return st.sampled_from([0.001, 0.002])
        return st.floats(0.7, 1.5).map(lambda f: default * f) if default else st.just(default)
    if isinstance(default, str):
        return st.sampled_from({"method": list(METHODS), "backend": ["auto", "compiled", "scene_graph"],
                                "leader": ["auto", "left", "right"]}.get(name, [default]))
    if isinstance(default, list):
        n = len(default)
        return st.lists(st.floats(-0.05, 0.05), min_size=n, max_size=n).map(
            lambda xs: [a + b for a, b in zip(default, xs)])
    return st.just(default)


def _bad(default):
    """A corrupted value for a field of this default's type."""
    if isinstance(default, list):
        n = len(default)
        return st.sampled_from([default[:-1], default + [0.0], [math.nan] * n, [math.inf] * n, ["a"] * n, 1.0, {}])
    if isinstance(default, str):
        return st.sampled_from(["nonsense", 1.0, [1], {"a": 1}])
    if isinstance(default, bool):
        return st.sampled_from(["maybe", 3, [True]])
    if isinstance(default, int):
        return st.sampled_from([-1, 2**70, "x", 1.5, math.nan])
    return st.sampled_from(BAD_NUMBERS + [1e-12])


SKIPPED = ("robot", "left_model", "right_model", "ee_frame", "description")


def _names(obj) -> list:
    """The field names of a dataclass or of one of Drake's config structs (`__fields__`)."""
    if dataclasses.is_dataclass(obj):
        return [f.name for f in dataclasses.fields(obj)]
    return [f.name for f in getattr(type(obj), "__fields__", ())]


def _fields(obj, prefix=()):
    """(path, default) of every leaf field of the dataclass or Drake config struct `obj`."""
    for name in _names(obj):
        default = getattr(obj, name)
        if name in SKIPPED:
            continue
        if _names(default):
            yield from _fields(default, prefix + (name,))
        else:
            yield prefix + (name,), default


FIELDS = list(_fields(Scenario()))


@st.composite
def scenario_documents(draw):
    """A scenario file: some fields with valid values, then none, one or two of them corrupted (a bad
    value, an unknown key, a nested block that is not a mapping)."""
    doc = {}
    chosen = draw(st.lists(st.sampled_from(range(len(FIELDS))), max_size=6, unique=True))
    for i in chosen:
        path, default = FIELDS[i]
        node = doc
        for key in path[:-1]:
            node = node.setdefault(key, {})
        node[path[-1]] = draw(_good(path[-1], default))
    for _ in range(draw(st.integers(0, 2))):
        kind = draw(st.sampled_from(["value", "value", "value", "unknown key", "block"]))
        path, default = FIELDS[draw(st.integers(0, len(FIELDS) - 1))]
        node = doc
        for key in path[:-1]:
            node = node.setdefault(key, {}) if isinstance(node.get(key, {}), dict) else {}
        if kind == "value":
            node[path[-1]] = draw(_bad(default))
        elif kind == "unknown key":
            node["no_such_key"] = 1.0
        elif path[:-1]:
            doc[path[0]] = draw(st.sampled_from([1.0, [1.0], "abc"]))
    return doc


def _yaml(value) -> str:
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k}: {_yaml(v)}" for k, v in value.items()) + "}"
    if isinstance(value, list):
        return "[" + ", ".join(_yaml(v) for v in value) + "]"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        if math.isnan(value):
            return ".nan"
        if math.isinf(value):
            return ".inf" if value > 0 else "-.inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    return str(value)


def _document(d: dict) -> str:
    return "".join(f"{k}: {_yaml(v)}\n" for k, v in d.items())


SCENARIO_TEXT = st.one_of(
    scenario_documents().map(_document),
    st.tuples(scenario_documents().map(_document), st.integers(0, 120),
              st.sampled_from(["", "[", ": :", "\t- x", "{a", "\x00"])).map(lambda t: t[0][:t[1]] + t[2]),
    st.text(max_size=40),
)


class TestScenarioFilesProperty(unittest.TestCase):
    @settings(max_examples=150, deadline=None, derandomize=True, database=None,
              suppress_health_check=[HealthCheck.too_slow])
    @pytest.mark.slow
    @given(SCENARIO_TEXT)
    def test_exit_0_or_a_one_line_error(self, text):
        with tempfile.TemporaryDirectory() as d:
            path = Path(d) / "s.yaml"
            path.write_text(text)
            rc, out, err = main("--scenario-file", str(path), "--duration", "0.03", "--json", str(Path(d) / "m.json"))
        event(f"exit {rc}")
        self.assertIn(rc, (0, 2), err)
        if rc == 2:
            lines = err.strip().splitlines()
            self.assertEqual(len(lines), 1, err)
            self.assertTrue(lines[0].startswith("error: "), err)
            for python in ("<class '", "np.float64(", "object has no attribute"):  # a message for people
                self.assertNotIn(python, lines[0])
        else:
            self.assertIn("min distance", out)


if __name__ == "__main__":
    unittest.main()


class TestOverlappingStart(unittest.TestCase):
    """A start with the arms overlapping is refused before the run, naming the pair; a start inside d
    that does not overlap still runs."""

    def test_overlapping_start_is_one_line_naming_the_pair(self):
        text = (Path(__file__).resolve().parent.parent / "models" / "scenarios" / "crossing.yaml").read_text()
        text = text.replace("q0_left: [-0.6739, -0.1032, 1.6818, -0.6883, -0.8204, 0.2519]",
                            "q0_left: [-1.728, 1.315, 2.852, 0.279, -0.88, -0.551]")
        text = text.replace("q0_right: [1.1868, 0.3537, -0.7778, -0.2406, 0.3718, 0.0684]",
                            "q0_right: [2.092, 1.624, -1.479, -0.124, 0.2, 1.361]")
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "overlap.yaml"
            path.write_text(text)
            rc, out, err = main("run", "--scenario-file", str(path), "--method", "hold", "--duration", "0.1")
        self.assertEqual(rc, 2, err)
        self.assertEqual(len(err.strip().splitlines()), 1, err)
        self.assertRegex(err, r"error: the arms overlap at the start: \S+ and \S+ are 0\.0\d+ m deep")

    def test_a_start_inside_d_that_does_not_overlap_runs(self):
        text = (Path(__file__).resolve().parent.parent / "models" / "scenarios" / "crossing.yaml").read_text()
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "inside.yaml"
            path.write_text(text.replace("safety_distance: 0.1", "safety_distance: 0.3"))  # start 0.27 m apart
            rc, out, err = main("run", "--scenario-file", str(path), "--method", "hold", "--duration", "0.05",
                                "--format", "json")
        self.assertEqual(rc, 0, err)
        self.assertLess(json.loads(out)["start_distance_m"], 0.3)
