"""The perf command: its statistics and verdicts follow its own numbers (speed is measured and reported,
never asserted)."""

import unittest

import numpy as np
import pytest

from diagrams import perf


class TestPerf(unittest.TestCase):
    @pytest.mark.slow
    def test_result_has_every_method_and_its_verdicts_follow_the_numbers(self):
        r = perf.run_perf(repeat=2, progress=False, plans=2)
        self.assertEqual(set(r["methods"]), set(perf.RUNS))
        self.assertEqual(set(r["targets"]), {f"{m}_step_{s}_us" for m in ("vp_apf", "t_apf", "vp_apf_plus")
                                             for s in ("median", "p99")}
                         | {"wall_vp_apf_over_replay", "step_vp_apf_over_diffik_qp", "step_vp_apf_plus_over_vp_apf",
                            "plan_median_ms", "plan_p99_ms"})
        planning = r["planning"]
        self.assertEqual(planning["all"]["n"], 2 * 2 * 2)  # 2 tasks × crossing, conflicting × seeds 0, 1
        self.assertEqual(r["targets"]["plan_p99_ms"]["value"], planning["all"]["p99_ms"])
        self.assertLessEqual(planning["all"]["median_ms"], planning["all"]["max_ms"])
        self.assertIn("| vp_apf_plus's first plan |", perf.markdown(r))
        for name, m in r["methods"].items():
            for stat in filter(None, (m["wall_time_s"], m["step_median_us"], m["step_p99_us"])):
                self.assertEqual(len(stat["runs"]), 2, name)
                self.assertLessEqual(stat["min"], stat["median"])
                self.assertLessEqual(stat["median"], stat["max"])
        for name, t in r["targets"].items():
            self.assertEqual(t["met"], t["value"] <= float(t["target"].split()[1]), name)
            if name.endswith("_us"):  # a step time: the best repeat is never slower than the median
                self.assertLessEqual(t["best_runs_value"], t["value"], name)
        vp = r["methods"]["vp_apf"]
        self.assertEqual(r["targets"]["vp_apf_step_median_us"]["value"], vp["step_median_us"]["median"])
        self.assertAlmostEqual(r["targets"]["wall_vp_apf_over_replay"]["value"],
                               vp["wall_time_s"]["median"] / r["methods"][perf.REPLAY]["wall_time_s"]["median"],
                               delta=1e-3)
        self.assertIn(f"| vp_apf | {vp['wall_time_s']['median']:.3f}", perf.markdown(r))

    def test_a_robots_perf_task_is_its_builtin_crossing_scenario(self):
        import numpy as np

        from diagrams.scenario import load_scenario
        for robot, name in (("ur5e_pair", "ur5e_crossing"), ("panda_pair", "panda_crossing")):
            with self.subTest(robot):
                timed, builtin = perf.scenario_of(robot=robot), load_scenario(name)
                self.assertEqual(timed.robot, robot)
                for key in ("q0_left", "q0_right", "goal_left", "goal_right"):
                    np.testing.assert_allclose(getattr(timed, key), getattr(builtin, key), atol=5e-5)  # the file's rounding

    def test_the_paper_arms_reference_runs_the_robots_joint_controller(self):
        # The joint controller between two updates sets how cold the caches are when one starts: a
        # robot's update is compared with the paper arm's on the same controller.
        paper_arm, own = perf.paper_arm_reference("inverse_dynamics")
        self.assertEqual(paper_arm.pid.mode, "inverse_dynamics")
        _, mode = perf._record_vp_apf(paper_arm, duration=0.05)
        self.assertEqual(mode, "inverse_dynamics")
        self.assertIsNotNone(own)
        _, own_mode = perf._record_vp_apf(own, duration=0.05)
        self.assertEqual(own_mode, "apparent_inertia")
        np.testing.assert_array_equal(paper_arm.goal_left, own.goal_left)
        same, none = perf.paper_arm_reference("apparent_inertia")
        self.assertIsNone(none)

    @pytest.mark.slow
    def test_floor_instrument_follows_vp_apfs_motion(self):
        # The floor replays vp_apf's desired state: the same motion, hence the same distances.
        paper = perf.scenario_of("paper")
        rec, _ = perf._record_vp_apf(paper)
        floor = perf._one(paper, perf.FLOOR, duration=2.0, recorded=rec)
        from diagrams.scenario import load_scenario
        from diagrams.simulation import build_simulation
        vp = build_simulation(load_scenario("paper")).run(2.0)
        self.assertAlmostEqual(floor["min_distance_m"], vp["min_distance_m"], delta=1e-6)
