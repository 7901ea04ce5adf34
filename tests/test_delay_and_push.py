"""A controller that sees the state late (`state_delay_s`, Drake's DiscreteTimeDelay, predicted
forward by the delay) and an arm pushed by an external force (`pushes`) on the crossing task
(d = 0.1 m)."""

import unittest

import numpy as np
import pytest

from diagrams.scenario import Push, ScenarioError, load_scenario, validate
from diagrams.simulation import build_simulation


def crossing(method="vp_apf_plus", **fields):
    sc = load_scenario("crossing")
    sc.method = method
    for k, v in fields.items():
        setattr(sc, k, v)
    return sc


class TestDelayAndPush(unittest.TestCase):
    @pytest.mark.slow
    def test_a_50_ms_late_state_and_a_250_N_push_keep_d(self):
        """50 ms late, predicted forward: d kept with no push; with a 250 N push (0.1 s) of the left
        end-effector towards the other arm at three moments of the crossing, at least d − 5 mm and
        every goal reached; the prediction never costs clearance (within 1 mm of the run without it:
        on this crossing both keep d, 0.1022 m either way)."""
        d = 0.1
        m = build_simulation(crossing(state_delay_s=0.05)).run()
        self.assertGreaterEqual(m["min_distance_m"], d)
        least = {}
        for prediction in (True, False):
            runs = []
            for t0 in (0.6, 0.7, 0.9):
                sc = crossing(state_delay_s=0.05, state_prediction=prediction,
                              pushes=[Push(arm="left", force=[0.0, -250.0, 0.0], start_s=t0, duration_s=0.1)])
                runs.append(build_simulation(sc).run())
            least[prediction] = min(r["min_distance_m"] for r in runs)
            if prediction:
                self.assertGreaterEqual(least[prediction], d - 0.005)
                self.assertTrue(all(r["reached"]["left"] and r["reached"]["right"] for r in runs))
        self.assertGreater(least[True], least[False] - 0.001)

    def test_the_push_moves_the_arm(self):
        """A push on the left end-effector of an arm that holds still moves it along the force."""
        runs = {}
        for f in (0.0, 100.0):
            sc = crossing(method="hold", duration=0.3,
                          pushes=[Push(arm="left", force=[0.0, 0.0, f], start_s=0.1, duration_s=0.1)])
            sim = build_simulation(sc)
            sim.run()
            runs[f] = sim.ee_positions()["left"]
        lift = runs[100.0][:, 2] - runs[0.0][:, 2]
        self.assertGreater(lift.max(), 1e-3)  # up, the force's direction
        self.assertLess(np.abs(runs[100.0][:, :2] - runs[0.0][:, :2]).max(), lift.max())

    def test_the_delayed_state_is_the_plant_state_of_then(self):
        """With prediction off, what the law reads at t (before its update there) is the plant's state
        of t − delay, for a delay of one plant step and of twenty."""
        for delay in (0.001, 0.02):
            with self.subTest(delay=delay):
                sc = crossing(method="vp_apf", duration=0.1, state_delay_s=delay, state_prediction=False)
                sim = build_simulation(sc)
                sim.simulator.Initialize()
                plant, law = sim.station.plant, sim.controller
                past = {}
                for k in range(101):
                    sim.simulator.AdvanceTo(k * 0.001)
                    root = sim.simulator.get_context()
                    past[k] = plant.get_state_output_port().Eval(plant.GetMyContextFromRoot(root)).copy()
                seen = law.GetInputPort("estimated_state").Eval(law.GetMyContextFromRoot(root))
                np.testing.assert_array_equal(seen, past[100 - round(delay / 0.001)])
                self.assertGreater(np.abs(seen - past[100]).max(), 1e-4)  # the arms moved meanwhile

    def test_bad_delays_and_pushes_are_one_line(self):
        for fields, words in (({"state_delay_s": -0.01}, "state_delay_s"),
                              ({"state_delay_s": 0.0005}, "whole number of plant steps"),
                              ({"pushes": [Push(arm="middle")]}, "pushes[0].arm"),
                              ({"pushes": [Push(duration_s=0.0)]}, "pushes[0].duration_s")):
            with self.subTest(**{k: str(v) for k, v in fields.items()}):
                with self.assertRaises(ScenarioError) as e:
                    validate(crossing(**fields))
                self.assertIn(words, str(e.exception))


if __name__ == "__main__":
    unittest.main()
