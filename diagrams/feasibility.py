"""Can both goals be held at once, and how far apart? Drake's InverseKinematics with a minimum-distance
constraint over both arms (only left-vs-right pairs, by the station's collision filters).

    python -m diagrams.feasibility [SCENARIO] [--scenario-file PATH] [--restarts N] [--seed N]

prints the largest clearance found over all joint configurations that put both end-effectors on their
goals, e.g. for `paper` whether any goal configuration keeps the arms d = 0.4 m apart.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.solvers import Solve

from diagrams.scenario import Scenario, ScenarioError, load_scenario
from diagrams.station import make_plant


class GoalFeasibility:
    """IK over both arms of one robot, built once and reused for many goal pairs."""

    def __init__(self, scenario: Scenario):
        self.plant, self.scene_graph, self.diagram, self.arms = make_plant(scenario)
        self._root = self.diagram.CreateDefaultContext()
        self.plant_context = self.plant.GetMyMutableContextFromRoot(self._root)  # the one this object's IK and distances use
        self._sg_ctx = self.scene_graph.GetMyContextFromRoot(self._root)
        self._lower = np.concatenate([a.q_lower for a in self.arms])
        self._upper = np.concatenate([a.q_upper for a in self.arms])

    def distance(self, q) -> float:
        """Minimum signed distance between the arms at plant positions q."""
        self.plant.SetPositions(self.plant_context, q)
        query = self.scene_graph.get_query_output_port().Eval(self._sg_ctx)
        return min(p.distance for p in query.ComputeSignedDistancePairwiseClosestPoints(np.inf))

    def solve(self, goals, clearance: float | None, q_seed, tol: float = 1e-4):
        """Plant positions with both end-effectors within tol of their goals and (if given) the arms at
        least `clearance` apart, from one seed; None when the solver fails."""
        ik = InverseKinematics(self.plant, self.plant_context)
        for arm, goal in zip(self.arms, goals):
            g = np.asarray(goal, dtype=float)
            ik.AddPositionConstraint(arm.ee_frame, np.zeros(3), self.plant.world_frame(), g - tol, g + tol)
        if clearance is not None:
            ik.AddMinimumDistanceLowerBoundConstraint(clearance, 0.05)
        ik.prog().SetInitialGuess(ik.q(), q_seed)
        result = Solve(ik.prog())
        if not result.is_success():
            return None
        q = result.GetSolution(ik.q())
        if clearance is not None and self.distance(q) < clearance - 1e-4:
            return None
        return q

    def best_clearance(self, goals, rng, restarts: int = 20, bounds=(0.5, 0.4, 0.3, 0.25, 0.2, 0.15, 0.1, 0.05, 0.0)):
        """The largest of `bounds` for which some seed gives a goal configuration that far apart, the
        best distance actually found at that bound, and its configuration; (None, None, None) if none."""
        seeds = [rng.uniform(self._lower, self._upper) for _ in range(restarts)]
        for b in bounds:
            best = None
            for s in seeds:
                q = self.solve(goals, b, s)
                if q is not None:
                    d = self.distance(q)
                    if best is None or d > best[0]:
                        best = (d, q)
            if best is not None:
                return b, best[0], best[1]
        return None, None, None


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("scenario", nargs="?", default="paper", help="built-in scenario name (default: paper)")
    p.add_argument("--scenario-file", type=Path, help="a scenario YAML file of your own instead (as run_sim.py's)")
    p.add_argument("--restarts", type=int, default=20, help="IK seeds tried at each clearance bound (default: 20)")
    p.add_argument("--seed", type=int, default=0, help="seed of the IK seeds (default: 0)")
    args = p.parse_args(argv)
    if args.restarts < 1 or args.seed < 0:
        print(f"error: --restarts must be at least 1 and --seed non-negative, got {args.restarts} and {args.seed}",
              file=sys.stderr)
        return 2
    try:
        sc = load_scenario(args.scenario, path=args.scenario_file)  # the file, where one is given
        f = GoalFeasibility(sc)
    except ScenarioError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    name = str(args.scenario_file) if args.scenario_file else args.scenario
    try:
        bound, d, q = f.best_clearance([sc.goal_left, sc.goal_right], np.random.default_rng(args.seed), args.restarts)
    except RuntimeError as e:  # SNOPT or SceneGraph's distance query gave up (e.g. goals that coincide)
        print(f"error: {name}: the search failed: {str(e).strip().splitlines()[-1].strip()}", file=sys.stderr)
        return 1
    if bound is None:
        print(f"{name}: no configuration reaches both goals")
        return 1
    print(f"{name}: both goals held with the arms {d:.3f} m apart at best "
          f"(largest bound met: {bound} m; safety distance {sc.safety_distance} m; "
          f"{'feasible' if d >= sc.safety_distance else 'infeasible'} at the safety distance)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
