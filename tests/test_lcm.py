"""The law over LCM (`diagrams/lcm_robot.py`): the driver and the controller in lockstep on one
in-memory bus (memq), each fault the split must survive, and the two processes on this machine's
loopback (udpm, ttl 0)."""

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import unittest
from pathlib import Path

import numpy as np
import pytest
from drake import lcmt_panda_status
from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from diagrams.lcm_robot import build_control, build_driver, control_metrics
from diagrams.scenario import load_scenario
from diagrams.simulation import run

ROOT = Path(__file__).resolve().parent.parent


class Lockstep:
    """Driver and controller on one memq bus, advanced in turns, every plant step."""

    def __init__(self, method="vp_apf", duration=3.0):
        self.sc = load_scenario("crossing")
        self.sc.method, self.sc.duration = method, duration
        self.lcm = DrakeLcm("memq://")
        b = DiagramBuilder()
        self.station = build_driver(b, self.sc, self.lcm)
        self.driver = Simulator(b.Build())
        plant = self.station.plant
        plant.SetPositions(plant.GetMyMutableContextFromRoot(self.driver.get_mutable_context()), self.station.q0)
        b = DiagramBuilder()
        self.ctl = build_control(b, self.sc, self.lcm)
        self.control = Simulator(b.Build())
        self.driver.Initialize()
        self.control.Initialize()
        self.t = 0.0

    def advance(self, t, driver=True, control=True):
        while self.t < t - 1e-9:
            self.t = round(self.t + 0.001, 9)
            if driver:
                self.driver.AdvanceTo(self.t)
            self.lcm.HandleSubscriptions(0)
            if control:
                self.control.AdvanceTo(self.t)
            self.lcm.HandleSubscriptions(0)

    def port(self, simulator, system, name):
        return system.GetOutputPort(name).Eval(system.GetMyContextFromRoot(simulator.get_context()))


class TestPacing(unittest.TestCase):
    def test_a_received_message_is_decoded_once_and_shared_by_its_copies(self):
        import copy

        from diagrams.lcm_robot import received
        m = lcmt_panda_status()
        m.utime, m.num_joints = 7, 2
        for f in ("joint_position", "joint_velocity", "joint_position_desired", "joint_velocity_desired",
                  "joint_acceleration_desired", "joint_torque", "joint_torque_desired", "joint_torque_external"):
            setattr(m, f, [0.5, -1.0])
        got = received(lcmt_panda_status).decode(m.encode())
        self.assertIsInstance(got, lcmt_panda_status)
        self.assertEqual((got.utime, list(got.joint_position)), (7, [0.5, -1.0]))
        self.assertIs(copy.deepcopy(got), got)  # the framework's copies of the subscriber's value
        self.assertIsNot(copy.deepcopy(m), m)  # where a plain message is copied field by field

    def test_fresh_means_every_arm_has_a_new_message(self):
        from diagrams.lcm_robot import MessageMeter
        lcm = DrakeLcm("memq://")
        meter = MessageMeter(lcm, {"left": "S_LEFT", "right": "S_RIGHT"})
        status = lcmt_panda_status()

        def send(ch, utime):
            status.utime = utime
            lcm.Publish(ch, status.encode())
            lcm.HandleSubscriptions(0)
        self.assertFalse(meter.take_fresh())
        send("S_LEFT", 1)
        self.assertFalse(meter.take_fresh())  # the right arm's is not in yet
        send("S_RIGHT", 1)
        self.assertTrue(meter.take_fresh())
        self.assertFalse(meter.take_fresh())  # taken
        send("S_RIGHT", 2)
        send("S_LEFT", 2)
        self.assertTrue(meter.take_fresh())

    def test_steps_follow_the_statuses_within_a_period_of_their_instant(self):
        """advance_paced with `fresh`: a step runs when its statuses are in, never more than a period
        before its instant (statuses always in: the run ends a period early), and with none it keeps
        the clock (a period late at most)."""
        from pydrake.systems.primitives import ConstantVectorSource

        from diagrams.lcm_robot import advance_paced
        period, duration = 0.05, 0.5
        for name, fresh, lo, hi in (("always", lambda: True, duration - period, duration - 0.5 * period),
                                    ("never", lambda: False, duration, None)):
            with self.subTest(name):
                b = DiagramBuilder()
                b.AddSystem(ConstantVectorSource([0.0]))
                simulator = Simulator(b.Build())
                simulator.Initialize()
                t0 = time.perf_counter()
                advance_paced(simulator, DrakeLcm("memq://"), duration, period, fresh=fresh)
                wall = time.perf_counter() - t0
                self.assertAlmostEqual(simulator.get_context().get_time(), duration, delta=1e-12)
                self.assertGreaterEqual(wall, lo - 1e-3)
                if hi is not None:  # ahead of the clock by the window: its statuses were in
                    self.assertLess(wall, hi)


class TestLockstep(unittest.TestCase):
    @pytest.mark.slow
    def test_the_crossing_task_over_lcm_has_the_closed_loops_outcome(self):
        """vp_apf through the LCM split reaches both goals and keeps d, as in the closed simulation
        (the statuses one control period older than the plant's state there)."""
        run_ = Lockstep("vp_apf", 3.0)
        run_.advance(3.0)
        m = control_metrics(run_.ctl, run_.control.get_context(), run_.sc)
        closed = run(load_scenario("crossing"))
        self.assertEqual(m["reached"], closed["reached"])
        self.assertGreaterEqual(m["min_distance_m"], run_.sc.safety_distance)
        self.assertEqual(m["statuses"]["left"]["refused"], 0)
        for side in ("left", "right"):
            self.assertAlmostEqual(m["time_to_goal_s"][side], closed["time_to_goal_s"][side], delta=0.2)

    def test_without_statuses_the_controller_commands_hold(self):
        """The driver stops (killed): within the 50 ms timeout the controller's command is the last
        position it saw, at zero velocity."""
        r = Lockstep("vp_apf", 2.0)
        r.advance(0.8)
        self.assertEqual(r.port(r.control, r.ctl.statuses, "healthy")[0], 1.0)
        r.advance(0.9, driver=False)
        self.assertEqual(r.port(r.control, r.ctl.statuses, "healthy")[0], 0.0)
        seen = r.port(r.control, r.ctl.statuses, "estimated_state").copy()
        nq = len(seen) // 2
        self.assertGreater(np.abs(seen[nq:]).max(), 0.01)  # the arms were moving when the statuses stopped
        for _ in range(2):
            command = r.port(r.control, r.ctl.gate, "command")
            np.testing.assert_array_equal(command[:nq], seen[:nq])
            np.testing.assert_array_equal(command[nq:], 0.0)
            r.advance(r.t + 0.1, driver=False)

    def test_without_commands_the_driver_holds(self):
        """The controller stops: within the 50 ms timeout the driver holds its arms where they are
        (zero velocity), and they come to rest."""
        r = Lockstep("vp_apf", 2.0)
        r.advance(0.6)
        r.advance(1.2, control=False)
        station = r.station
        ctx = station.plant.GetMyContextFromRoot(r.driver.get_context())
        v = station.plant.GetVelocities(ctx)
        self.assertLess(np.abs(v).max(), 0.05)
        desired = r.driver.get_system().GetSubsystemByName("command_input").get_output_port().Eval(
            r.driver.get_system().GetSubsystemByName("command_input").GetMyContextFromRoot(r.driver.get_context()))
        np.testing.assert_array_equal(desired[len(desired) // 2:], 0.0)

    def test_a_status_with_nans_or_the_wrong_joint_count_is_refused(self):
        r = Lockstep("vp_apf", 1.0)
        r.advance(0.3)
        for q in ([math.nan] * 6, [0.0] * 5):
            msg = lcmt_panda_status()
            msg.utime, msg.num_joints = 10**12 + len(q), len(q)
            msg.joint_position, msg.joint_velocity = list(q), [0.0] * len(q)
            msg.joint_position_desired = msg.joint_velocity_desired = msg.joint_acceleration_desired = [0.0] * len(q)
            msg.joint_torque = msg.joint_torque_desired = msg.joint_torque_external = [0.0] * len(q)
            r.lcm.Publish(r.sc.lcm.status_channel.format(arm="LEFT"), msg.encode())
            r.lcm.HandleSubscriptions(0)
            r.advance(r.t + 0.012, driver=False)  # the subscriber takes it at its next event, the input at its next update
        counts = r.ctl.statuses.counts(r.control.get_context())
        self.assertEqual(counts["left"]["refused"], 2)
        self.assertTrue(np.isfinite(r.port(r.control, r.ctl.statuses, "estimated_state")).all())


GROUP = "239.255.76.67"  # the default bus's multicast group (lcm.url)


def loopback_route() -> str | None:
    """None where the LCM group is routed to this machine's loopback (routing it there as root where
    no route exists), else why not: the two-process tests never send to another interface."""
    def route():
        r = subprocess.run(["ip", "route", "get", GROUP], capture_output=True, text=True)
        return r.stdout if r.returncode == 0 else ""
    if shutil.which("ip") is None:
        return "no `ip` command to check the route of the LCM group"
    if " dev lo" not in route() and os.geteuid() == 0:
        subprocess.run(["ip", "route", "add", f"{GROUP}/32", "dev", "lo"], capture_output=True)
    return None if " dev lo" in route() else f"{GROUP} is not routed to lo (as root: ip route add {GROUP}/32 dev lo)"


def start(role, *args, duration):
    """`run_sim.py ROLE crossing`, in a process group of its own (a terminal's Ctrl-C reaches the group:
    the controller and its planner worker), with SIGINT's default disposition, as a terminal gives it
    (a test run started in the background, `cmd &` or nohup, would pass SIGINT on ignored)."""
    return subprocess.Popen([sys.executable, str(ROOT / "run_sim.py"), role, "crossing", "--duration", str(duration),
                             *args], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            process_group=0, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


class TestTwoProcesses(unittest.TestCase):
    def setUp(self):
        why = loopback_route()
        if why:
            self.skipTest(why)

    @pytest.mark.slow
    def test_driver_and_control_over_udpm_on_this_machine(self):
        """`run_sim.py driver` and `run_sim.py control` as two processes for 3.5 s each, on the
        default bus (udpm, ttl 0: it never leaves this machine): the controller reaches both goals
        of `crossing` and keeps d; both write their JSON (latency, lost messages, late periods)."""
        with tempfile.TemporaryDirectory() as d:
            out, out_driver = Path(d) / "control.json", Path(d) / "driver.json"
            driver = start("driver", "--json", str(out_driver), duration=4.5)
            control = start("control", "--method", "vp_apf", "--json", str(out), duration=3.5)
            _, err = control.communicate(timeout=120)
            _, err_driver = driver.communicate(timeout=120)
            self.assertEqual(control.returncode, 0, err)
            self.assertEqual(driver.returncode, 0, err_driver)
            m, md = json.loads(out.read_text()), json.loads(out_driver.read_text())
        self.assertTrue(m["reached"]["left"] and m["reached"]["right"], m)
        self.assertGreaterEqual(m["min_distance_m"], 0.1)
        lat = m["latency_ms"]
        self.assertGreater(lat["commands"], 500)  # one per control period heard from both arms
        self.assertGreater(lat["median"], 0.0)
        self.assertLessEqual(lat["median"], lat["p99"])
        self.assertEqual(set(m["statuses_lost"]), {"left", "right"})
        self.assertEqual(set(md["commands"]), {"left", "right"})
        self.assertGreater(md["commands"]["left"]["received"], 500)
        self.assertIsInstance(md["missed_control_periods"], int)

    @pytest.mark.slow
    def test_ctrl_c_stops_both_with_one_line_and_their_json(self):
        """SIGINT (Ctrl-C) to each process group mid-run (the controller runs vp_apf_plus, whose planner
        worker is in its group): exit 130, the summary says so, no traceback, and the JSON is
        written."""
        with tempfile.TemporaryDirectory() as d:
            out, out_driver = Path(d) / "control.json", Path(d) / "driver.json"
            driver = start("driver", "--json", str(out_driver), duration=60)
            control = start("control", "--method", "vp_apf_plus", "--json", str(out), duration=60)
            time.sleep(12.0)  # past the imports, the worker's start and the law's compile check: inside the run
            for p in (control, driver):
                os.killpg(p.pid, signal.SIGINT)
            results = [p.communicate(timeout=60) for p in (control, driver)]
            for p, (stdout, stderr) in zip((control, driver), results):
                self.assertEqual(p.returncode, 130, stderr)
                self.assertIn("stopped by Ctrl-C", stdout)
                self.assertNotIn("Traceback", stderr)
            m = json.loads(out.read_text())
            self.assertTrue(m["stopped"])
            self.assertTrue(m["planner_worker"])
            self.assertTrue(json.loads(out_driver.read_text())["stopped"])


if __name__ == "__main__":
    unittest.main()
