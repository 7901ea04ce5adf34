"""The perf command's output shape (speed is measured and reported, never asserted)."""

import pytest
import unittest

from diagrams import perf


class TestPerf(unittest.TestCase):
    @pytest.mark.slow
    def test_result_has_every_method_and_target(self):
        r = perf.run_perf(repeat=1, progress=False)
        self.assertEqual(set(r["methods"]), set(perf.RUNS))
        self.assertEqual(set(r["targets"]), {f"{m}_step_{s}_us" for m in ("vp_apf", "t_apf", "vp_apf_plus")
                                             for s in ("median", "p99")}
                         | {"wall_vp_apf_over_replay", "step_vp_apf_over_diffik_qp", "step_vp_apf_plus_over_vp_apf"})
        for t in r["targets"].values():
            self.assertGreater(t["value"], 0.0)
            self.assertIsInstance(t["met"], bool)
            self.assertEqual(t["best_runs_value"], t["value"])  # one repeat: the best is the median
        self.assertIn("| vp_apf |", perf.markdown(r))
        # The replay baseline follows vp_apf's own motion: the plant's share of the closed loop.
        self.assertEqual(set(r["split"]), {"wall_replay_over_hold", "wall_vp_apf_over_hold",
                                           "law_cost_per_update_us", "motion_cost_per_update_us",
                                           "floor_step_median_us", "wall_floor_over_replay",
                                           "hold_wall_max_over_min"})
        self.assertGreater(r["split"]["wall_floor_over_replay"], 0.0)
        self.assertEqual(r["split"]["hold_wall_max_over_min"], 1.0)
        self.assertGreater(r["split"]["wall_vp_apf_over_hold"], 0.0)

    @pytest.mark.slow
    def test_floor_instrument_follows_vp_apfs_motion(self):
        # The floor replays vp_apf's desired state: the same motion, hence the same distances.
        rec = perf._record_vp_apf("paper")
        floor = perf._one("paper", perf.FLOOR, duration=2.0, recorded=rec)
        from diagrams.scenario import load_scenario
        from diagrams.simulation import build_simulation
        vp = build_simulation(load_scenario("paper")).run(2.0)
        self.assertAlmostEqual(floor["min_distance_m"], vp["min_distance_m"], delta=1e-6)
