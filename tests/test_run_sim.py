"""run_sim.py: listing, JSON metrics, and one-line errors with exit code 2 on bad input."""

import json
import subprocess
import sys
import unittest
from pathlib import Path

import pytest

import run_sim
from diagrams.metrics import MEASURED
from in_process import run_main as _main

ROOT = Path(__file__).resolve().parent.parent
KEYS = {"scenario", "method", "seed", "sim_time_s", "wall_time_s", "safety_distance_m", "min_distance_m",
        "final_distance_m", "collided", "safety_violated", "goal_tolerance_m", "goal_error_m", "reached",
        "time_to_goal_s", "iterations", "controller_step_us", "max_joint_speed_rad_s", "max_joint_torque_nm",
        "yielded", "backend", "thread_switches"}


def cli(*args):
    return subprocess.run([sys.executable, str(ROOT / "run_sim.py"), *args], capture_output=True, text=True,
                          cwd=ROOT, timeout=600)


class TestCli(unittest.TestCase):
    def test_list_names_paper(self):
        r = cli("--list")
        self.assertEqual(r.returncode, 0)
        self.assertIn("paper", r.stdout)

    def test_hold_json_has_every_key(self):
        import tempfile
        with tempfile.TemporaryDirectory() as d:
            out = Path(d) / "out.json"
            self.assertEqual(run_sim.main(["paper", "--method", "hold", "--duration", "0.5", "--json", str(out)]), 0)
            m = json.loads(out.read_text())
        self.assertLessEqual(KEYS, set(m))
        self.assertEqual(m["method"], "hold")
        self.assertAlmostEqual(m["sim_time_s"], 0.5, delta=1e-9)
        self.assertAlmostEqual(m["min_distance_m"], 0.5, delta=1e-3)
        self.assertFalse(m["collided"])
        self.assertFalse(m["safety_violated"])
        self.assertEqual(set(m["goal_error_m"]), {"left", "right"})
        self.assertGreater(m["goal_error_m"]["left"], 0.5)
        self.assertEqual(m["iterations"], 100)

    @pytest.mark.slow
    def test_a_run_prints_a_summary_and_json_on_request(self):
        r = cli("crossing", "--method", "vp_apf", "--duration", "3")
        self.assertEqual(r.returncode, 0, r.stderr)
        import re
        lines = dict(re.split(r"\s{2,}", line, maxsplit=1) for line in r.stdout.strip().splitlines())
        self.assertIn("crossing, method vp_apf (compiled geometry)", lines["scenario"])
        self.assertRegex(lines["min distance"], r"^0\.1\d{3} m against d = 0\.100 m: kept$")
        self.assertRegex(lines["left arm"], r"^reached its goal at \d+\.\d\d s$")
        r = cli("crossing", "--method", "hold", "--duration", "0.2", "--format", "json")
        self.assertEqual(r.returncode, 0, r.stderr)
        m = json.loads(r.stdout)
        self.assertEqual(m["method"], "hold")
        self.assertIsNone(m["backend"])

    @pytest.mark.slow
    def test_same_scenario_and_seed_give_the_same_json(self):
        """Determinism: two runs in one process, timings aside (the bench's worker and resume tests
        cover processes)."""
        import tempfile
        with tempfile.TemporaryDirectory() as d:
            for method in ("vp_apf", "vp_apf_plus", "diffik_qp"):
                runs = []
                for k in range(2):
                    out = Path(d) / f"{method}{k}.json"
                    self.assertEqual(run_sim.main(["crossing", "--method", method, "--duration", "2", "--seed", "4",
                                                   "--json", str(out)]), 0)
                    m = json.loads(out.read_text())
                    for key in MEASURED:
                        m.pop(key)
                    runs.append(m)
                with self.subTest(method):
                    self.assertEqual(runs[0], runs[1])

    @pytest.mark.slow  # plans: seconds where the kernels run as Python
    def test_vp_apf_plus_reports_its_planning_time(self):
        import tempfile
        with tempfile.TemporaryDirectory() as d:
            out = Path(d) / "m.json"
            rc, text, err = _main("crossing", "--method", "vp_apf_plus", "--duration", "0.5", "--json", str(out))
            self.assertEqual(rc, 0, err)
            m = json.loads(out.read_text())
        self.assertGreater(m["planning_time_s"], 0.0)  # the initialization event's plan, outside wall_time_s
        self.assertRegex(text, r"planning \d+\.\d\d s\)")
        rc, text, _ = _main("crossing", "--method", "vp_apf", "--duration", "0.2", "--format", "json")
        self.assertIsNone(json.loads(text)["planning_time_s"])

    def test_summary_marks_a_violation_and_a_collision(self):
        m = {"scenario": "s", "method": "quintic", "seed": 0, "safety_distance_m": 0.1, "min_distance_m": 0.05,
             "collided": False, "safety_violated": True, "reached": {"left": True, "right": False},
             "time_to_goal_s": {"left": 1.5, "right": None}, "goal_error_m": {"left": 0.0, "right": 0.2},
             "iterations": 10, "sim_time_s": 1.0, "wall_time_s": 0.1, "controller_step_us": None, "yielded": None}
        self.assertIn("VIOLATED", run_sim.summary(m))
        self.assertIn("not reached: 0.200 m from its goal", run_sim.summary(m))
        m.update(min_distance_m=-0.01, collided=True)
        self.assertIn("COLLIDED", run_sim.summary(m))
        self.assertIn("10 (1.0 s simulated in 0.10 s)", run_sim.summary(m))
        m.update(sim_time_s=0.05)
        self.assertIn("10 (0.05 s simulated in 0.10 s)", run_sim.summary(m))  # a short run is not rounded up
        self.assertNotIn("joint PIDs", run_sim.summary(m))
        m.update(pid_unstable=True, pid_unstable_from_s={"left": None, "right": 1.27},
                 pid_step_bound_s={"left": 0.0039, "right": 0.00066})
        self.assertRegex(run_sim.summary(m), r"joint PIDs +UNSTABLE, the right arm's from 1\.27 s: .* 0\.66 ms step")

    @pytest.mark.slow
    def test_bad_input_is_one_line_and_exit_2(self):
        import tempfile
        cases = {
            "unknown scenario": (["nope"], "unknown scenario"),
            "unknown method": (["--method", "fly"], "unknown method"),
            "negative duration": (["--duration", "-1"], "duration"),
        }
        files = {
            "unknown key": ("foo: 1\n", "unknown key 'foo'"),
            "malformed yaml": ("goal_left: [1, 2\n", "bad scenario file"),
            "unreachable goal": ("goal_left: [3.0, 3.0, 3.0]\nmethod: hold\n", "out of reach"),
            "nan goal": ("goal_right: [.nan, 0.0, 0.0]\n", "not finite"),
            "negative gain": ("vp_apf: {eta: -1.0}\n", "vp_apf.eta"),
            "wrong length": ("q0_left: [0, 0]\n", "q0_left"),
            "unknown leader": ("vp_apf_plus: {leader: middle}\n", "vp_apf_plus.leader"),
            "negative damper": ("vp_apf_plus: {damper_rate: -1.0}\n", "vp_apf_plus.damper_rate"),
        }
        with tempfile.TemporaryDirectory() as d:
            for name, (text, _) in files.items():
                p = Path(d) / f"{name.replace(' ', '_')}.yaml"
                p.write_text(text)
                cases[name] = (["--scenario-file", str(p)], files[name][1])
            for name, (args, needle) in cases.items():
                with self.subTest(name):
                    r = cli(*args)
                    self.assertEqual(r.returncode, 2, r.stderr)
                    self.assertEqual(len(r.stderr.strip().splitlines()), 1, r.stderr)
                    self.assertIn(needle, r.stderr)
                    self.assertNotIn("Traceback", r.stderr)


class TestSubcommands(unittest.TestCase):
    def test_run_is_the_default_command(self):
        """`run SCENARIO ...` and the old `SCENARIO ...` give the same metrics (timings aside)."""
        import tempfile
        with tempfile.TemporaryDirectory() as d:
            runs = []
            for head in (["run", "crossing"], ["crossing"]):
                path = Path(d) / f"{len(runs)}.json"
                rc, out, err = _main(*head, "--method", "hold", "--duration", "0.2", "--json", str(path))
                self.assertEqual(rc, 0, err)
                self.assertIn("crossing, method hold", out)
                m = json.loads(path.read_text())
                runs.append({k: v for k, v in m.items() if k not in MEASURED})
            self.assertEqual(runs[0], runs[1])

    def test_list_and_its_old_spelling(self):
        new, old = _main("list"), _main("--list")
        self.assertEqual(new[0], 0)
        self.assertEqual(new, old)
        self.assertIn("vp_apf_plus", new[1])

    def test_a_scenario_may_be_named_like_a_command(self):
        rc, _, err = _main("run", "bench")  # looked up as a scenario, not run as the benchmark
        self.assertEqual((rc, err.strip()), (2, "error: unknown scenario 'bench' (built-in: crossing, panda_crossing, "
                                                 "panda_free, paper, ur5e_crossing, ur5e_free)"))

    def test_help_is_the_module_docstring(self):
        rc, out, _ = _main("--help")
        self.assertEqual(rc, 0)
        self.assertIn("python run_sim.py compare [SCENARIO]", out)
        for command in run_sim.COMMANDS:
            rc, out, _ = _main(command, "--help")
            self.assertEqual(rc, 0, command)
            self.assertIn(f"usage: run_sim.py {command}", out)

    def test_argument_errors_are_one_line_with_exit_2(self):
        for args, needle in ((["run", "--duration", "abc"], "--duration: invalid float value"),
                             (["bench", "--n", "x"], "--n: invalid int value"),
                             (["compare", "--method", "vp_apf"], "unrecognized arguments: --method"),
                             (["perf", "--repeat"], "--repeat: expected one argument"),
                             (["run", "--format", "xml"], "--format: invalid choice")):
            with self.subTest(args):
                rc, _, err = _main(*args)
                self.assertEqual(rc, 2, err)
                self.assertEqual(len(err.strip().splitlines()), 1, err)
                self.assertTrue(err.startswith("error: ") and needle in err, err)


class TestMeshcat(unittest.TestCase):
    @pytest.mark.slow
    def test_record_writes_a_self_contained_replay_from_localhost(self):
        import tempfile
        with tempfile.TemporaryDirectory() as d:
            out = Path(d) / "replay.html"
            r = cli("paper", "--method", "hold", "--duration", "0.2", "--record", str(out))
            self.assertEqual(r.returncode, 0, r.stderr[-1500:])
            html = out.read_text()
        self.assertIn("meshcat", html.lower())
        self.assertGreater(len(html), 100_000)
        # Not Drake's "Meshcat listening for connections at ..." (a first run's compile notice aside).
        self.assertEqual([l for l in r.stderr.splitlines() if l.strip() and not l.startswith("compiling the ")], [])

    def test_the_replay_server_listens_on_localhost_only(self):
        import socket
        import run_sim
        meshcat = run_sim._replay_meshcat()
        url = meshcat.web_url()
        self.assertRegex(url, r"^http://localhost:\d+$")
        port = int(url.rsplit(":", 1)[1])
        socket.create_connection(("127.0.0.1", port), timeout=2).close()
        probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            probe.connect(("10.255.255.255", 1))  # no packet is sent: this only picks the outward address
            outward = probe.getsockname()[0]
        except OSError:
            outward = None
        finally:
            probe.close()
        if outward and not outward.startswith("127."):
            with self.assertRaises(OSError):
                socket.create_connection((outward, port), timeout=2).close()
