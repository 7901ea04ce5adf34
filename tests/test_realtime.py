"""Runs paced by the wall clock (`--realtime`): the control periods that start late are counted; an
update's own clocks (wall and CPU) and its thread's waits tell a blocking update from a preempted one."""

import time
import unittest
from unittest import mock

import pytest

from diagrams.scenario import load_scenario
from diagrams.simulation import build_simulation
from systems.vp_apf_plus import VpApfPlusController


def crossing(method, duration):
    sc = load_scenario("crossing")
    sc.method, sc.duration = method, duration
    sc.simulator_config.target_realtime_rate = 1.0
    return sc


class TestRealtime(unittest.TestCase):
    @pytest.mark.slow
    def test_a_paced_run_takes_its_simulated_time_and_reports_lateness(self):
        m = build_simulation(crossing("vp_apf", 1.0)).run()
        self.assertGreaterEqual(m["wall_time_s"], 0.95)
        self.assertEqual(m["realtime_rate"], 1.0)
        self.assertIsInstance(m["missed_control_periods"], int)
        self.assertGreaterEqual(m["worst_lateness_s"], 0.0)
        unpaced = build_simulation(load_scenario("crossing")).run()
        self.assertIsNone(unpaced["missed_control_periods"])

    def test_a_supervisory_event_that_blocks_makes_the_next_periods_late(self):
        """An event that takes 0.2 s of wall time at t = 0.5 s (a plan computed where it is asked
        for): the updates after it start late until the simulator has caught up."""
        real = VpApfPlusController._supervise

        def slow(self, context, state):
            if abs(context.get_time() - 0.5) < 1e-9:
                time.sleep(0.2)
            return real(self, context, state)
        with mock.patch.object(VpApfPlusController, "_supervise", slow):
            m = build_simulation(crossing("vp_apf_plus", 1.0)).run()
        self.assertGreaterEqual(m["worst_lateness_s"], 0.1)  # the pacing had some of it in hand
        self.assertGreaterEqual(m["missed_control_periods"], 10)


class TestPacedLoop(unittest.TestCase):
    def test_the_paced_loop_has_a_cpu_of_its_own_and_says_its_scheduler(self):
        import os

        from diagrams.realtime import control_cpu, other_cpus, paced_loop
        before, cpu = (os.sched_getaffinity(0), os.sched_getscheduler(0)), control_cpu()
        with paced_loop(cpu) as got:
            if cpu is None:  # a machine with one CPU: nothing to pin
                self.assertIsNone(got["cpu"])
            else:
                self.assertEqual(got["cpu"], cpu)
                self.assertEqual(os.sched_getaffinity(0), {cpu})
            if got["scheduler"].startswith("SCHED_FIFO"):  # granted (root): it is what the thread runs at
                self.assertEqual(os.sched_getscheduler(0), os.SCHED_FIFO)
            else:
                self.assertRegex(got["scheduler"], "not permitted|one CPU")
        self.assertEqual((os.sched_getaffinity(0), os.sched_getscheduler(0)), before)
        if control_cpu() is not None:
            self.assertNotIn(control_cpu(), other_cpus())  # the planner worker's

    @pytest.mark.slow
    def test_a_paced_run_reports_where_it_ran(self):
        m = build_simulation(crossing("vp_apf", 0.2)).run()
        self.assertIn("scheduler", m["paced_on"])


class TestUpdateClock(unittest.TestCase):
    """`systems.update_clock` and `diagrams.simulation.thread_switches`."""

    def test_a_short_update_writes_its_wall_time_twice(self):
        from systems.update_clock import update_started, write_update_time
        out = [0.0, 0.0, 0.0]
        write_update_time(out, 1, update_started())
        self.assertGreater(out[1], 0.0)
        self.assertLess(out[1], 1000.0)
        self.assertEqual(out[2], out[1])  # below CPU_READ_AFTER_US the wall time stands for both
        self.assertEqual(out[0], 0.0)

    def test_time_off_the_cpu_is_wall_time_and_not_cpu_time(self):
        from systems.update_clock import update_started, write_update_time
        out = [0.0, 0.0]
        started = update_started()
        time.sleep(0.004)  # an update that waits 4 ms
        write_update_time(out, 0, started)
        self.assertGreaterEqual(out[0], 4000.0)
        self.assertLess(out[1], 500.0)  # a sleep computes nothing: measured < 0.1 ms

    def test_an_update_that_computes_long_shows_it_in_cpu_time(self):
        from systems.update_clock import update_started, write_update_time
        out = [0.0, 0.0]
        started = update_started()
        while time.thread_time_ns() - started[1] < 3_000_000:  # 3 ms of this thread's CPU
            pass
        write_update_time(out, 0, started)
        self.assertGreaterEqual(out[1], 3000.0)
        self.assertLessEqual(out[1], out[0])

    def test_a_wait_is_counted_as_a_voluntary_switch(self):
        import resource

        from diagrams.simulation import thread_switches
        before = resource.getrusage(resource.RUSAGE_THREAD)
        time.sleep(0.002)
        got = thread_switches(before, resource.getrusage(resource.RUSAGE_THREAD))
        self.assertGreaterEqual(got["waited"], 1)
        self.assertGreaterEqual(got["preempted"], 0)


if __name__ == "__main__":
    unittest.main()
