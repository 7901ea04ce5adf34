"""The planner's speed (part of `python run_sim.py perf`): the wall time of vp_apf_plus's first plan
(goal posture and path, what its initialization asks for) on the benchmark's crossing and conflicting
tasks of seeds 0 and 1, median and p99; targets: median ≤ 20 ms, p99 ≤ 100 ms.

With `--ompl` (the `ompl` package installed), our RRT-Connect is also timed against OMPL's
(`ompl.geometric.RRTConnect`, the same range and the same compiled collision check through OMPL's
state validity checker at the same resolution) on the same start and goal postures, where the
trivial paths fail: both medians and maxima, and how many each solved. Why we keep ours is in
docs/performance.md.

Timings are measurements of this machine and are never asserted in a test.
"""

from __future__ import annotations

import time

import numpy as np

PLAN_SEEDS = (0, 1)
PLAN_FAMILIES = ("crossing", "conflicting")
RRT_STEP = 0.25  # [rad], both RRTs' range (DualArmPlanner.path's step)


def _law_of(sim):
    from systems.vp_apf_plus import VpApfPlusController
    return next(s for s in sim.diagram.GetSystems() if isinstance(s, VpApfPlusController))


def _tasks(robot: str | None, per_family: int):
    """(family, scenario) of the benchmark's first `per_family` tasks of each family and seed."""
    from diagrams.bench import _Sampler, bench_base, make_task, task_scenario
    base = bench_base(robot, 10.0)
    sampler = _Sampler(base)
    for seed in PLAN_SEEDS:
        for family in PLAN_FAMILIES:
            for i in range(per_family):
                yield family, task_scenario(base, make_task(sampler, seed, family, i), "vp_apf_plus")


def plan_times(robot: str | None = None, per_family: int = 10, ompl: bool = False) -> dict:
    """The first plan's wall time [ms] on each task (see module docstring), and with `ompl` the
    RRT comparison."""
    from diagrams.simulation import build_simulation
    times = {f: [] for f in PLAN_FAMILIES}
    rrt = {"ours_ms": [], "ompl_ms": [], "ours_solved": 0, "ompl_solved": 0}
    for family, scenario in _tasks(robot, per_family):
        with build_simulation(scenario, check_reach=False) as sim:
            law = _law_of(sim)
            q0, goals = sim.station.q0, np.array([scenario.goal_left, scenario.goal_right])
            t0 = time.perf_counter()
            law.make_plan(q0, goals)
            times[family].append((time.perf_counter() - t0) * 1e3)
            if ompl:
                _compare_rrt(law.planner, q0, goals, rrt)
    out = {"tasks_per_family_and_seed": per_family, "seeds": list(PLAN_SEEDS)}
    everything = [t for f in PLAN_FAMILIES for t in times[f]]
    for name, ts in list(times.items()) + [("all", everything)]:
        out[name] = {"median_ms": round(float(np.median(ts)), 2), "p99_ms": round(float(np.percentile(ts, 99)), 2),
                     "max_ms": round(float(np.max(ts)), 2), "n": len(ts)}
    if ompl:
        out["rrt"] = {"tasks": len(rrt["ours_ms"]), "ours_solved": rrt["ours_solved"], "ompl_solved": rrt["ompl_solved"]}
        for name in ("ours", "ompl"):
            ts = rrt[f"{name}_ms"]
            out["rrt"][f"{name}_ms"] = round(float(np.median(ts)), 2) if ts else None
            out["rrt"][f"{name}_max_ms"] = round(float(np.max(ts)), 2) if ts else None
    return out


def _compare_rrt(planner, q0, goals, rrt: dict) -> None:
    """Both RRTs from q0 to the goal posture, where the start keeps the padding and the trivial
    paths (straight, one arm at a time) fail."""
    q_goal = planner.goal_configuration(q0, goals, np.random.default_rng(0), seeds=3)
    if q_goal is None:
        return
    planner.set_clearance()
    if not planner.free(q0) or planner.path(q0, q_goal, np.random.default_rng(1), max_iterations=0) is not None:
        return
    t0 = time.perf_counter()
    ours = planner.path(q0, q_goal, np.random.default_rng(1))
    rrt["ours_ms"].append((time.perf_counter() - t0) * 1e3)
    rrt["ours_solved"] += ours is not None
    t0 = time.perf_counter()
    solved = ompl_rrt_connect(planner, q0, q_goal)
    rrt["ompl_ms"].append((time.perf_counter() - t0) * 1e3)
    rrt["ompl_solved"] += solved


def ompl_rrt_connect(planner, q_start, q_goal, seconds: float = 1.0) -> bool:
    """OMPL's RRT-Connect between two postures on the planner's compiled collision check: a state is
    valid when the arms keep the planner's padding, motions are checked at its edge step. Whether it
    found a path within `seconds` (OMPL's own time limit; its seed is its own)."""
    from ompl import base as ob, geometric as og, util as ou
    ou.setLogLevel(ou.LogLevel.LOG_NONE)
    nq = len(q_start)
    space = ob.RealVectorStateSpace(nq)
    bounds = ob.RealVectorBounds(nq)
    lo, hi = np.maximum(planner.q_lower, -np.pi), np.minimum(planner.q_upper, np.pi)
    for i in range(nq):
        bounds.setLow(i, float(lo[i]))
        bounds.setHigh(i, float(hi[i]))
    space.setBounds(bounds)
    setup = og.SimpleSetup(space)
    setup.setStateValidityChecker(lambda s: planner.free_on_capsules(np.array([s[i] for i in range(nq)])))
    setup.getSpaceInformation().setStateValidityCheckingResolution(planner.edge_step / space.getMaximumExtent())
    start, goal = space.allocState(), space.allocState()
    for i in range(nq):
        start[i], goal[i] = float(q_start[i]), float(q_goal[i])
    setup.setStartAndGoalStates(start, goal)
    rrt = og.RRTConnect(setup.getSpaceInformation())
    rrt.setRange(RRT_STEP)
    setup.setPlanner(rrt)
    return bool(setup.solve(seconds))


def markdown(result: dict) -> list[str]:
    lines = ["", "| vp_apf_plus's first plan | median [ms] | p99 [ms] | max [ms] | plans |", "|---|---|---|---|---|"]
    for name in PLAN_FAMILIES + ("all",):
        r = result[name]
        lines.append(f"| {name} | {r['median_ms']} | {r['p99_ms']} | {r['max_ms']} | {r['n']} |")
    if "rrt" in result:
        r = result["rrt"]
        lines += ["", "| RRT-Connect, where the trivial paths fail | median [ms] | max [ms] | solved |", "|---|---|---|---|",
                  f"| ours (with shortcutting) | {r['ours_ms']} | {r['ours_max_ms']} | {r['ours_solved']}/{r['tasks']} |",
                  f"| OMPL (no simplification) | {r['ompl_ms']} | {r['ompl_max_ms']} | {r['ompl_solved']}/{r['tasks']} |"]
    return lines
