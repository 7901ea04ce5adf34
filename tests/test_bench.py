"""The benchmark: generated tasks really are what their family claims; a short run's JSON shape;
worker count does not change results."""

import json
import subprocess
import sys
import tempfile
import unittest
from pathlib import Path

import pytest
import numpy as np

from diagrams import bench
from diagrams.metrics import MEASURED
from diagrams.scenario import Scenario

ROOT = Path(__file__).resolve().parent.parent
METRICS = {"n", "collision_rate", "safety_violation_rate", "reach_rate", "one_reached_rate", "settled_rate",
           "deadlock_rate", "pid_unstable_rate", "min_distance_m",
           "time_to_goal_s", "path_length_m", "chatter", "qp_failure_steps", "controller_step_us"}


class TestTaskGenerator(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.sampler = bench._Sampler(Scenario())

    def test_families_are_what_they_claim(self):
        s, d = self.sampler, bench.SAFETY_DISTANCE
        for fam in bench.FAMILIES:
            for i in range(3):
                with self.subTest(fam, i=i):
                    task = bench.make_task(s, 7, fam, i)
                    q0 = np.r_[task["q0_left"], task["q0_right"]]
                    self.assertGreaterEqual(s.f.distance(q0), d)  # the start is safe
                    goals = [np.array(task["goal_left"]), np.array(task["goal_right"])]
                    q_ik = s.ik_goal(q0, goals)
                    self.assertIsNotNone(q_ik)  # both goals reachable, by the runs' own check
                    for p, g in zip(s.ee(q_ik), goals):
                        np.testing.assert_allclose(p, g, atol=2e-4)
                    if fam == "conflicting":
                        self.assertLess(np.linalg.norm(goals[0] - goals[1]), d + 2 * s.radius)
                        self.assertIsNone(task["witness"])
                        continue
                    witness = np.array(task["witness"])
                    self.assertGreaterEqual(s.f.distance(witness), d)  # a safe goal configuration exists
                    for p, g in zip(s.ee(witness), goals):
                        np.testing.assert_allclose(p, g, atol=1e-9)
                    m = s.straight_path_min_distance(q0, q_ik)
                    if fam == "free":
                        self.assertGreaterEqual(m, d)
                    else:
                        self.assertLess(m, 0.0)

    def test_tasks_are_deterministic(self):
        a = bench.make_task(self.sampler, 3, "crossing", 1)
        b = bench.make_task(bench._Sampler(Scenario()), 3, "crossing", 1)
        self.assertEqual(a, b)


class TestRobotTasks(unittest.TestCase):
    """bench --robot: the families' definitions on another robot's own workspace (the Panda pair's,
    derived), deterministic per seed; the paper's pair keeps its own box."""

    @classmethod
    def setUpClass(cls):
        cls.sampler = bench._Sampler(bench.bench_base("panda_pair", 10.0))

    def test_the_paper_keeps_its_workspace_and_the_panda_derives_one(self):
        np.testing.assert_array_equal(bench._Sampler(Scenario()).workspace[0], bench.WORKSPACE[0])
        low, high = self.sampler.workspace
        self.assertGreaterEqual(low[2], 0.0)  # above the table top
        self.assertTrue(np.all(high - low > 0.2))  # [m]: a box both arms reach, not a sliver
        self.assertEqual(self.sampler.radius, 0.045)  # the Panda's wrist capsule ends at E

    def test_robot_tasks_are_what_they_claim_and_deterministic(self):
        s, d = self.sampler, bench.SAFETY_DISTANCE
        for fam in bench.FAMILIES:
            with self.subTest(fam):
                task = bench.make_task(s, 5, fam, 0)
                self.assertEqual(len(task["q0_left"]), 7)
                q0 = np.r_[task["q0_left"], task["q0_right"]]
                self.assertGreaterEqual(s.f.distance(q0), d)
                goals = [np.array(task["goal_left"]), np.array(task["goal_right"])]
                if fam == "conflicting":
                    self.assertLess(np.linalg.norm(goals[0] - goals[1]), d + 2 * s.radius)
                else:
                    for g in goals:
                        self.assertTrue(np.all(g >= s.workspace[0]) and np.all(g <= s.workspace[1]))
                    m = s.straight_path_min_distance(q0, s.ik_goal(q0, goals))
                    self.assertGreaterEqual(m, d) if fam == "free" else self.assertLess(m, 0.0)
                self.assertEqual(task, bench.make_task(bench._Sampler(bench.bench_base("panda_pair", 10.0)), 5, fam, 0))

    def test_a_bad_robot_is_one_line(self):
        r = subprocess.run([sys.executable, str(ROOT / "run_sim.py"), "bench", "--robot", "no_such_pair", "--n", "1"],
                           capture_output=True, text=True, timeout=120)
        self.assertEqual(r.returncode, 2)
        self.assertEqual(r.stderr.strip(), "error: --robot 'no_such_pair': neither a built-in robot (panda_pair, "
                                           "ur5e_pair) nor a file")


class TestSettings(unittest.TestCase):
    def test_settings_are_typed_and_checked(self):
        s = bench.parse_settings(["vp_apf_plus.plan=false", "vp_apf_plus.circulation=0.5", "vp_apf_plus.leader=left"])
        self.assertEqual(s, (("vp_apf_plus", "plan", False), ("vp_apf_plus", "circulation", 0.5),
                             ("vp_apf_plus", "leader", "left")))
        sc = bench.apply_settings(Scenario(), s)
        self.assertFalse(sc.vp_apf_plus.plan)
        self.assertTrue(Scenario().vp_apf_plus.plan)  # the defaults are not touched
        for bad in ("vp_apf_plus.nope=1", "nope.plan=1", "vp_apf_plus.plan=maybe", "vp_apf_plus.zeta=-1",
                    "vp_apf_plus.zeta", "zeta=1"):
            with self.subTest(bad), self.assertRaises(ValueError):
                bench.parse_settings([bad])

    def test_bad_setting_is_a_one_line_error(self):
        r = subprocess.run([sys.executable, str(ROOT / "run_sim.py"), "bench", "--set", "vp_apf_plus.nope=1"],
                           capture_output=True, text=True, cwd=ROOT, timeout=120)
        self.assertEqual(r.returncode, 2)
        self.assertEqual(len(r.stderr.strip().splitlines()), 1, r.stderr)
        self.assertIn("nope", r.stderr)


class TestBenchRun(unittest.TestCase):
    @pytest.mark.slow
    def test_short_run_json_shape_and_worker_independence(self):
        out = {}
        with tempfile.TemporaryDirectory() as d:
            for workers in (1, 2):
                path = Path(d) / f"b{workers}.json"
                r = subprocess.run([sys.executable, str(ROOT / "run_sim.py"), "bench", "--n", "4", "--seed", "7",
                                    "--duration", "1.5", "--workers", str(workers), "--json", str(path)],
                                   capture_output=True, text=True, cwd=ROOT, timeout=900)
                self.assertEqual(r.returncode, 0, r.stderr[-2000:])
                out[workers] = json.loads(path.read_text())
        data = out[1]
        self.assertEqual(set(data["methods"]), set(bench.BENCH_METHODS))
        for m, fams in data["methods"].items():
            self.assertEqual(set(fams), set(bench.FAMILIES))
            for fam, metrics in fams.items():
                self.assertLessEqual(METRICS, set(metrics), (m, fam))
        self.assertEqual(len(data["tasks"]), 4 * len(bench.FAMILIES) * len(bench.BENCH_METHODS))
        self.assertEqual(strip(out[1]), strip(out[2]))


class TestRealtimeBench(unittest.TestCase):
    @pytest.mark.slow
    def test_a_paced_bench_counts_late_periods_and_moves_as_the_simulation(self):
        """`bench --realtime --families crossing`: every record says how late its updates started and
        that vp_apf_plus planned in its worker; the outcome equals the simulation's on the same task."""
        args = dict(n=1, seed=0, workers=1, methods=("vp_apf_plus",), duration=3.0, progress=False,
                    families=("crossing",))
        paced = bench.run_bench(**args, realtime=True)
        simulated = bench.run_bench(**args)
        self.assertEqual(len(paced["tasks"]), 1)
        r, s = paced["tasks"][0], simulated["tasks"][0]
        self.assertIsInstance(r["missed_control_periods"], int)
        self.assertTrue(r["planner_worker"])
        self.assertIn("scheduler", r["paced_on"])  # where it ran (diagrams.realtime)
        self.assertNotIn("missed_control_periods", s)
        self.assertEqual(set(paced["methods"]["vp_apf_plus"]), {"crossing"})
        self.assertIsNotNone(paced["methods"]["vp_apf_plus"]["crossing"]["missed_control_periods"])
        self.assertIn("control periods started late", bench.markdown(paced))
        if r["plans_over_budget"] == 0:  # every plan back within its budget: the same run
            for key in ("collided", "safety_violated", "reached", "min_distance_m", "time_to_goal_s"):
                self.assertEqual(r[key], s[key], key)


def strip(d):
    """A bench JSON without its measurements (timings, what counts them, memory), executor and resume
    count: everything else must match whatever ran it."""
    d = json.loads(json.dumps(d))
    for key in ("resumed_tasks", "executor", "max_worker_rss_mib"):
        d.pop(key, None)
    blocks = [d["methods"]] if "methods" in d else [b["methods"] for b in d["grid"]["combinations"]]
    for methods in blocks:
        for fams in methods.values():
            for metrics in fams.values():
                for key in ("controller_step_us", "longest_plan_s", "plans_over_budget",  # wall-clock ones
                            "over_period_runs", "waited_runs"):
                    metrics.pop(key, None)
    for t in d["tasks"]:
        for key in (*MEASURED, "worker_rss_mib"):
            t.pop(key, None)
    return d


def _run(*args, timeout=900):
    return subprocess.run([sys.executable, str(ROOT / "run_sim.py"), *args], capture_output=True, text=True,
                          cwd=ROOT, timeout=timeout)


class TestDaskAndGrid(unittest.TestCase):
    """`--dask local` gives the pool's table; a grid runs every combination on the same tasks."""

    ARGS = ["bench", "--n", "1", "--seed", "3", "--methods", "quintic", "vp_apf", "--duration", "1.0",
            "--workers", "2", "--grid", "vp_apf.zeta=3,12", "--grid", "vp_apf.p1=0.05,0.1"]

    @pytest.mark.slow
    def test_dask_local_equals_the_pool_and_the_grid_is_complete(self):
        with tempfile.TemporaryDirectory() as d:
            out = {}
            for name, extra in (("pool", []), ("dask", ["--dask", "local"])):
                path = Path(d) / f"{name}.json"
                r = _run(*self.ARGS, *extra, "--json", str(path), "--plots", str(Path(d) / name))
                self.assertEqual(r.returncode, 0, r.stderr[-3000:])
                out[name] = json.loads(path.read_text())
                self.assertTrue((Path(d) / name / "bench_grid.png").stat().st_size > 10_000)
            self.assertEqual((out["pool"]["executor"], out["dask"]["executor"]), ("pool", "dask"))
            self.assertEqual(strip(out["pool"]), strip(out["dask"]))
            self.assertIn("**vp_apf.zeta = 12.0, vp_apf.p1 = 0.1**", r.stdout)  # one row group per combination
        data = out["pool"]
        blocks = data["grid"]["combinations"]
        self.assertEqual([b["values"] for b in blocks],
                         [{"vp_apf.zeta": z, "vp_apf.p1": p} for z in (3.0, 12.0) for p in (0.05, 0.1)])
        self.assertEqual(len(data["tasks"]), 4 * len(bench.FAMILIES) * 2)
        # the same tasks in every combination: the quintic ignores vp_apf's parameters, so its runs agree
        quintic = {}
        for t in data["tasks"]:
            if t["method"] == "quintic":
                quintic.setdefault((t["family"], t["index"]), set()).add(t["min_distance_m"])
        self.assertTrue(all(len(v) == 1 for v in quintic.values()), quintic)
        # and the swept parameter reached the law: ζ changes vp_apf's runs
        vp = {(t["combo"], t["family"]): t["path_length_m"] for t in data["tasks"] if t["method"] == "vp_apf"}
        self.assertNotEqual(vp[(0, "free")], vp[(2, "free")])
        self.assertIsNotNone(data["max_worker_rss_mib"])

    @pytest.mark.slow
    def test_dask_resumes_the_pools_tasks_file(self):
        """One tasks file whatever runs the tasks: the pool's n = 1 file, resumed to n = 2 on Dask,
        gives the table of a pool run with n = 2 (a grid of 2, so lines carry their combination)."""
        args = ["bench", "--seed", "4", "--methods", "quintic", "--duration", "0.5", "--workers", "2",
                "--grid", "vp_apf.zeta=3,12"]
        with tempfile.TemporaryDirectory() as d:
            part, full = Path(d) / "part.json", Path(d) / "full.json"
            for extra in (["--n", "1", "--json", str(part)], ["--n", "2", "--json", str(full)]):
                r = _run(*args, *extra)
                self.assertEqual(r.returncode, 0, r.stderr[-3000:])
            r = _run(*args, "--n", "2", "--json", str(part), "--dask", "local", "--resume")
            self.assertEqual(r.returncode, 0, r.stderr[-3000:])
            self.assertIn("resumed: 6 tasks", r.stdout)  # 3 families × 2 combinations
            self.assertEqual(strip(json.loads(part.read_text())), strip(json.loads(full.read_text())))

    @pytest.mark.slow
    def test_bad_grid_and_dask_are_one_line_errors_before_anything_runs(self):
        with tempfile.TemporaryDirectory() as d:
            path = Path(d) / "b.json"
            for extra, needle in ((["--grid", "vp_apf.nosuch=1,2"], "vp_apf has no field 'nosuch'"),
                                  (["--grid", "vp_apf.zeta=3,x"], "vp_apf.zeta must be a number, got 'x'"),
                                  (["--set", "vp_apf_plus.ik_iterations=2.5"], "ik_iterations must be an integer, got 2.5"),
                                  (["--set", "vp_apf_plus.plan=maybe"], "plan must be true or false, got 'maybe'"),
                                  (["--grid", "vp_apf.zeta=3,-1"], "zeta"),
                                  (["--grid", "nosuch.zeta=1"], "no parameter block 'nosuch'"),
                                  (["--grid", "vp_apf.zeta"], "expected BLOCK.FIELD=V1,V2"),
                                  (["--set", "vp_apf.zeta=3", "--grid", "vp_apf.zeta=1,2"], "already swept or set"),
                                  (["--grid", "vp_apf.zeta=1,2,1.0"], "the value 1.0 is given more than once"),
                                  (["--set", "vp_apf.zeta=1", "--set", "vp_apf.zeta=2"], "vp_apf.zeta is already set"),
                                  (["--methods", "t_apf", "quintic", "t_apf"], "--methods names t_apf more than once"),
                                  (["--dask", "nowhere"], "expected `local` or a scheduler address"),
                                  (["--dask", "tcp://127.0.0.1:9"], "cannot reach the scheduler")):
                with self.subTest(extra):
                    r = _run("bench", "--n", "1", "--methods", "quintic", *extra, "--json", str(path), timeout=120)
                    self.assertEqual(r.returncode, 2, r.stderr)
                    self.assertEqual(len(r.stderr.strip().splitlines()), 1, r.stderr)
                    self.assertIn(needle, r.stderr)
                    self.assertFalse(bench.tasks_file_for(path).exists())  # nothing ran


class TestBenchLosesNothing(unittest.TestCase):
    """Killed mid-run (SIGINT, SIGKILL) and resumed, `bench` gives the table of an uninterrupted run."""

    ARGS = ["bench", "--n", "3", "--seed", "5", "--methods", "quintic", "t_apf", "--duration", "1.0"]

    def _bench(self, json_path, *extra, workers=1):
        return [sys.executable, str(ROOT / "run_sim.py"), *self.ARGS, "--workers", str(workers),
                "--json", str(json_path), *extra]

    def _interrupted(self, json_path, sig, workers):
        """Start the bench, wait for two finished tasks in its tasks file, send `sig`. The bench gets
        SIGINT's default disposition, as a terminal gives it: a test run started in the background
        by a non-interactive shell (`cmd &`, nohup) inherits SIGINT ignored, Python then installs no
        KeyboardInterrupt handler, and the bench would rightly run to its end."""
        import signal
        import time
        tasks = bench.tasks_file_for(json_path)
        p = subprocess.Popen(self._bench(json_path, workers=workers), cwd=ROOT, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True,
                             preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and p.poll() is None:
            if tasks.exists() and len(tasks.read_text().splitlines()) >= 3:  # header + two tasks
                break
            time.sleep(0.05)
        self.assertIsNone(p.poll(), "the bench ended before it could be interrupted")
        p.send_signal(sig)
        out, err = p.communicate(timeout=120)
        if sig == signal.SIGINT:
            self.assertEqual(p.returncode, 130, err[-2000:])
            self.assertNotIn("Traceback", err)
            self.assertIn(str(tasks), err)
            self.assertIn("--resume", err)
        self.assertFalse(json_path.exists())  # nothing pretends to be the full result
        done = len(tasks.read_text().splitlines()) - 1
        self.assertGreaterEqual(done, 2)
        self.assertLess(done, 9)
        return done

    @pytest.mark.slow
    def test_interrupt_and_resume(self):
        import signal
        with tempfile.TemporaryDirectory() as d:
            full = Path(d) / "full.json"
            r = subprocess.run(self._bench(full), capture_output=True, text=True, cwd=ROOT, timeout=600)
            self.assertEqual(r.returncode, 0, r.stderr[-2000:])
            expected = strip(json.loads(full.read_text()))
            for sig, workers in ((signal.SIGINT, 2), (signal.SIGKILL, 1)):
                with self.subTest(sig.name):
                    path = Path(d) / f"{sig.name}.json"
                    done = self._interrupted(path, sig, workers)
                    r = subprocess.run(self._bench(path, "--resume"), capture_output=True, text=True, cwd=ROOT,
                                       timeout=600)
                    self.assertEqual(r.returncode, 0, r.stderr[-2000:])
                    self.assertIn(f"resumed: {done} tasks", r.stdout)
                    self.assertEqual(strip(json.loads(path.read_text())), expected)

    def test_a_fresh_start_does_not_overwrite_an_interrupted_benchmark(self):
        """Without --resume, a tasks file whose benchmark finished (its last line `COMPLETE`) is
        started over; one that did not finish is refused, left as it was, and --resume continues it."""
        with tempfile.TemporaryDirectory() as d:
            tasks = Path(d) / "b.tasks.jsonl"
            args = dict(n=1, seed=5, workers=1, methods=["quintic"], duration=0.2, progress=False, tasks_file=str(tasks))
            first = bench.run_bench(**args)
            self.assertEqual(json.loads(tasks.read_text().splitlines()[-1]), bench.COMPLETE)
            self.assertEqual(strip(bench.run_bench(**args)), strip(first))  # a finished one: started over
            interrupted = "\n".join(tasks.read_text().splitlines()[:2]) + "\n"  # the header and one task
            tasks.write_text(interrupted)
            with self.assertRaisesRegex(bench.ResumeError, "holds 1 finished task of a benchmark that did not finish"):
                bench.run_bench(**args)
            self.assertEqual(tasks.read_text(), interrupted)  # nothing already written is lost
            resumed = bench.run_bench(**args, resume=True)
            self.assertEqual(resumed["resumed_tasks"], 1)
            self.assertEqual(strip(resumed), strip(first))
            self.assertEqual(json.loads(tasks.read_text().splitlines()[-1]), bench.COMPLETE)

    def test_resume_refuses_another_benchmark(self):
        with tempfile.TemporaryDirectory() as d:
            path = Path(d) / "b.json"
            bench.tasks_file_for(path).write_text(json.dumps(bench.bench_header(9, ["quintic"], 1.0, ())) + "\n")
            r = subprocess.run(self._bench(path, "--resume"), capture_output=True, text=True, cwd=ROOT, timeout=300)
            self.assertEqual(r.returncode, 2)
            self.assertEqual(len(r.stderr.strip().splitlines()), 1, r.stderr)
            self.assertIn("another benchmark", r.stderr)


class TestFailedRuns(unittest.TestCase):
    def test_a_failing_run_is_recorded_and_counted(self):
        records = [{"family": "free", "index": 0, "method": "vp_apf", "error": "RuntimeError: boom"},
                   {"family": "free", "index": 1, "method": "vp_apf", "min_distance_m": 0.1, "collided": False,
                    "safety_violated": False, "reached": True, "one_reached": True, "settled": True,
                    "deadlock": False, "time_to_goal_s": 2.0, "path_length_m": 1.0, "chatter": 1.0,
                    "qp_failure_steps": None, "controller_step_us": None}]
        s = bench.summarize(records, ["vp_apf"])["vp_apf"]["free"]
        self.assertEqual(s["n"], 2)
        self.assertEqual(s["error_rate"], 0.5)
        self.assertEqual(s["reach_rate"], 1.0)  # over the runs that completed
        self.assertIn("| 2 | 0.50 |", bench.markdown({"methods": {"vp_apf": {"free": s}}}))

    def test_updates_past_a_period_are_counted_by_both_clocks(self):
        def run(i, wall, cpu, waited):
            return {"family": "free", "index": i, "method": "vp_apf", "min_distance_m": 0.1, "collided": False,
                    "safety_violated": False, "reached": True, "one_reached": True, "settled": True,
                    "deadlock": False, "time_to_goal_s": 2.0, "path_length_m": 1.0, "chatter": 1.0,
                    "qp_failure_steps": None, "control_period_s": 0.005,
                    "controller_step_us": {"median": 20.0, "p99": 50.0, "max": wall, "max_cpu": cpu},
                    "thread_switches": {"waited": waited, "preempted": 3}}
        # preempted for 6 ms; computed for 5.5 ms; waited (a voluntary switch) inside 0.1 ms
        records = [run(0, 6000.0, 300.0, 0), run(1, 5600.0, 5500.0, 0), run(2, 100.0, 100.0, 1)]
        s = bench.summarize(records, ["vp_apf"])["vp_apf"]["free"]
        self.assertEqual(s["over_period_runs"], {"wall": 2, "cpu": 1})
        self.assertEqual(s["waited_runs"], 1)
        self.assertEqual(s["controller_step_us"]["max"], 6000.0)
        self.assertEqual(s["controller_step_us"]["max_cpu"], 5500.0)
        table = bench.markdown({"methods": {"vp_apf": {"free": s}}})
        self.assertIn("| 20/50/6000 (5500) |", table)
        self.assertIn("vp_apf: in 2 of 3 runs by the wall clock, 1 by their own CPU time; runs whose thread "
                      "waited: 1", table)

    def test_run_task_records_the_error(self):
        from unittest import mock
        with mock.patch("diagrams.simulation.build_simulation", side_effect=RuntimeError("FCL failed\nmore")):
            out = bench.run_task((3, "free", 0, ("quintic", "t_apf"), 0.1, (), None, False))
        self.assertEqual([r["method"] for r in out], ["quintic", "t_apf"])
        self.assertEqual(out[0]["error"], "RuntimeError: FCL failed")
