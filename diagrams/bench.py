"""The randomized safety benchmark: seeded dual-arm tasks in three families, every method on every task.

Families (each task is checked before it is used):
  free        — both goal configurations hold together with clearance ≥ d (a sampled witness), and the
                quintic's straight joint-space path to the IK goal keeps clearance ≥ d all along;
  crossing    — the same witness exists, but that straight path collides (signed distance < 0);
  conflicting — the goals are closer than d + 2r: at any configuration that reaches both, the two tool
                capsules (radius r, ending at the goal points) are less than d apart, so no safe goal
                configuration exists (a proof, not a search); both goals are reachable (IK).

Every task is a pure function of (seed, family, index, methods, parameters), so results do not depend
on what runs it — the local process pool (the default), a Dask cluster (`dask`), the worker count or a
resume (timings and memory aside). A grid (`grid`) runs every combination of parameter values on the
same tasks. Workers are recycled (the pool's `maxtasksperchild`, a Dask worker's lifetime) so that a
long benchmark's memory stays bounded; each record carries its worker's RSS after the task.
"""

from __future__ import annotations

import contextlib
import itertools
import json
import math
import os
from dataclasses import replace

import numpy as np

import yaml

from diagrams.scenario import Scenario, ScenarioError, overlay, validate
from systems.quintic import quintic_blend

FAMILIES = ("free", "crossing", "conflicting")
BENCH_METHODS = ("quintic", "t_apf", "vp_apf", "vp_apf_plus", "diffik_qp")
SAFETY_DISTANCE = 0.05
MARGIN = 0.02
# The paper arm's end-effector workspace shared by both arms (robot frame): in front of the torso,
# around the midline. Another robot's is its robot file's `workspace_*`, or `derived_workspace`.
WORKSPACE = (np.array([0.25, -0.45, -0.5]), np.array([0.85, 0.45, 0.15]))
WORKSPACE_SAMPLES = 4000  # random configurations per arm (fixed seed) that `derived_workspace` reads
WORKSPACE_PERCENTILES = (10.0, 90.0)  # of each arm's reachable points, per axis
TASKS_PER_WORKER = 100  # a pool worker is replaced after this many tasks (bounded memory)
DASK_WORKER_LIFETIME = "20 minutes"  # a Dask worker of `--dask local` is restarted after this


class _Sampler:
    """Plant, SceneGraph and IK for one worker process, built once."""

    def __init__(self, base: Scenario):
        from diagrams.feasibility import GoalFeasibility
        self.base = base
        self.f = GoalFeasibility(base)
        self.plant, self.arms = self.f.plant, self.f.arms
        self.ctx = self.f.plant_context
        self.radius = _capsule_radius(self.f)
        self.table_top = _table_top(base)
        self.workspace = workspace(base, self)

    def ee(self, q):
        self.plant.SetPositions(self.ctx, q)
        return [a.ee_frame.CalcPoseInWorld(self.ctx).translation() for a in self.arms]

    def base_position(self, arm) -> np.ndarray:
        """Where the arm's first joint's parent body is (its base) in the robot frame."""
        joint = next(self.plant.get_joint(j) for j in self.plant.GetJointIndices(arm.instance)
                     if self.plant.get_joint(j).velocity_start() == arm.v_indices[0])
        return joint.parent_body().body_frame().CalcPoseInWorld(self.ctx).translation()

    def random_config(self, rng, tries=20000):
        """Joint angles with both end-effectors inside the shared workspace."""
        lo = np.concatenate([a.q_lower for a in self.arms])
        hi = np.concatenate([a.q_upper for a in self.arms])
        for _ in range(tries):
            q = rng.uniform(lo, hi)
            if all(np.all(p >= self.workspace[0]) and np.all(p <= self.workspace[1]) for p in self.ee(q)):
                return q
        raise RuntimeError("no configuration found in the workspace")

    def safe_config(self, rng, d):
        while True:
            q = self.random_config(rng)
            if self.f.distance(q) >= d + MARGIN:
                return q

    def straight_path_min_distance(self, q0, q1, n=40):
        s = np.linspace(0.0, 1.0, n)
        return min(self.f.distance(q0 + quintic_blend(u)[0] * (q1 - q0)) for u in s)

    def ik_goal(self, q0, goals):
        """The goal configuration the quintic will use: the same IK, seeds and generator as
        `diagrams.simulation.check_goals`, so a task it accepts is one every run accepts."""
        from diagrams.simulation import solve_goals_ik
        solutions = solve_goals_ik(self.plant, self.arms, q0, goals, self.base.seed)
        if any(sol is None for sol in solutions.values()):
            return None
        q = q0.copy()
        for arm in self.arms:
            q[arm.q_indices] = solutions[arm.name]
        return q


def workspace(base: Scenario, sampler: "_Sampler") -> tuple:
    """The box (lower, upper) [m] in the robot frame that both end-effectors of a task lie in: the
    paper arm's WORKSPACE, a robot file's `workspace_lower/upper`, or `derived_workspace`."""
    from models.robot import is_robot_file, load_robot
    if not is_robot_file(base.robot):
        return WORKSPACE if base.robot == Scenario().robot else derived_workspace(sampler)
    robot = load_robot(base.robot)
    if robot.workspace_lower:
        return np.array(robot.workspace_lower), np.array(robot.workspace_upper)
    return derived_workspace(sampler)


def derived_workspace(sampler: "_Sampler") -> tuple:
    """The part of space both arms reach: each arm's end-effector over WORKSPACE_SAMPLES
    configurations uniform within its joint limits (forward kinematics, a fixed seed); a point of one
    arm is shared where its distance from the other arm's base lies within the other's sampled reach
    (its WORKSPACE_PERCENTILES of distance); the box is the WORKSPACE_PERCENTILES of the shared points
    per axis, above the robot's table (`torso`) where it has one."""
    rng = np.random.default_rng(0)
    lo = np.concatenate([a.q_lower for a in sampler.arms])
    hi = np.concatenate([a.q_upper for a in sampler.arms])
    points = np.array([sampler.ee(rng.uniform(lo, hi)) for _ in range(WORKSPACE_SAMPLES)])  # (N, 2, 3)
    bases = [sampler.base_position(a) for a in sampler.arms]
    shared = []
    for me, other in ((0, 1), (1, 0)):
        reach = np.linalg.norm(points[:, other] - bases[other], axis=1)
        r_lo, r_hi = np.percentile(reach, WORKSPACE_PERCENTILES)
        mine = np.linalg.norm(points[:, me] - bases[other], axis=1)
        shared.append(points[(mine >= r_lo) & (mine <= r_hi), me])
    shared = np.concatenate(shared)
    if len(shared) < 100:
        raise RuntimeError("the two arms share almost no workspace: give the robot file's workspace_lower and "
                           "workspace_upper")
    low, high = np.percentile(shared, WORKSPACE_PERCENTILES, axis=0)
    low[2] = max(low[2], sampler.table_top)
    if not np.all(low < high):
        raise RuntimeError("the two arms share no workspace above the table: give the robot file's workspace_lower "
                           "and workspace_upper")
    return low, high


def _table_top(base: Scenario) -> float:
    """The height of a robot file's table (`torso`) top [m], -inf where there is none."""
    from models.robot import is_robot_file, load_robot
    torso = load_robot(base.robot).torso if is_robot_file(base.robot) else None
    return -math.inf if torso is None else torso.center[2] + 0.5 * torso.size[2]


def _capsule_radius(f) -> float:
    """The radius r of the capsule that ends at each arm's end-effector point (the conflicting family's
    proof): the proximity geometry of the end-effector's body, or of the nearest body above it that
    has one; the larger of the two arms'."""
    from diagrams.station import parent_joints
    plant, inspector = f.plant, f.scene_graph.model_inspector()
    parent = parent_joints(plant)
    radii = []
    for arm in f.arms:
        body = arm.ee_frame.body()
        while body is not None and not plant.GetCollisionGeometriesForBody(body):
            joint = parent.get(body.index())
            body = None if joint is None else joint.parent_body()
        if body is not None:
            radii += [float(inspector.GetShape(g).radius()) for g in plant.GetCollisionGeometriesForBody(body)
                      if hasattr(inspector.GetShape(g), "radius")]
    if not radii:
        raise RuntimeError("robot has no collision geometry at its end-effectors")
    return max(radii)


def make_task(sampler: _Sampler, seed: int, family: str, index: int, max_tries: int = 400) -> dict:
    """One checked task of `family`; deterministic in (seed, family, index)."""
    rng = np.random.default_rng([seed, FAMILIES.index(family), index])
    d = SAFETY_DISTANCE
    nq = sampler.plant.num_positions()
    for _ in range(max_tries):
        q0 = sampler.safe_config(rng, d)
        if family == "conflicting":
            g_left = sampler.ee(sampler.random_config(rng))[0]
            u = rng.normal(size=3)
            gap = rng.uniform(0.3, 0.9) * (d + 2 * sampler.radius)  # < d + 2r: provably conflicting
            g_right = g_left + gap * u / np.linalg.norm(u)
            goals = [g_left, g_right]
            if sampler.ik_goal(q0, goals) is None:
                continue  # a goal out of reach
            witness = None
        else:
            witness = sampler.safe_config(rng, d)  # a safe goal configuration: feasibility witness
            goals = sampler.ee(witness)
            q_ik = sampler.ik_goal(q0, goals)  # the quintic's own goal configuration: its path is checked
            if q_ik is None:
                continue
            m = sampler.straight_path_min_distance(q0, q_ik)
            if family == "free" and m < d:
                continue
            if family == "crossing" and m >= 0.0:
                continue
        arms = sampler.arms
        return {"family": family, "index": index, "safety_distance": d,
                "q0_left": q0[arms[0].q_indices].tolist(), "q0_right": q0[arms[1].q_indices].tolist(),
                "goal_left": np.asarray(goals[0]).tolist(), "goal_right": np.asarray(goals[1]).tolist(),
                "witness": None if witness is None else witness.tolist(), "nq": nq}
    raise RuntimeError(f"no {family} task found for index {index}")


def task_scenario(base: Scenario, task: dict, method: str) -> Scenario:
    return replace(base, description=f"bench_{task['family']}_{task['index']}", method=method,
                   q0_left=task["q0_left"], q0_right=task["q0_right"], goal_left=task["goal_left"],
                   goal_right=task["goal_right"], safety_distance=task["safety_distance"])


MOVING_SPEED = 0.01  # [m/s], an end-effector faster than this is moving (smoothness's span)


def log_dimensionless_jerk(p: np.ndarray, dt: float) -> float | None:
    """The smoothness of one end-effector's motion p (N, 3), sampled every dt: the log dimensionless
    jerk −ln(∫‖p⃛‖² dt · T⁵ / L²) over the span T in which it moves faster than MOVING_SPEED, L its
    path length there (Hogan & Sternad 2009; Balasubramanian et al. 2015). Independent of how far and
    how long the arm moves: the closer to its largest value (about −ln(360) ≈ −5.9, a minimum-jerk
    point-to-point move), the smoother. None for an arm that does not move."""
    v = np.diff(p, axis=0) / dt
    moving = np.flatnonzero(np.linalg.norm(v, axis=1) > MOVING_SPEED)
    if len(moving) < 4:
        return None
    span = slice(moving[0], moving[-1] + 2)
    q = p[span]
    T = (len(q) - 1) * dt
    L = float(np.linalg.norm(np.diff(q, axis=0), axis=1).sum())
    jerk = np.diff(q, n=3, axis=0) / dt**3
    dj = float((jerk**2).sum() * dt) * T**5 / L**2
    return -math.log(dj) if dj > 0.0 else None


def _record(sim, metrics: dict, task: dict) -> dict:
    """Per-run record: the run's metrics plus path length, chatter (raw and dimensionless) and
    deadlock."""
    logs = sim.logs()
    plant = sim.station.plant
    nq = plant.num_positions()
    x = logs["state"].data()
    t = logs["state"].sample_times()
    dt = sim.scenario.control_period
    ee = sim.ee_positions()
    path = float(sum(np.linalg.norm(np.diff(p, axis=0), axis=1).sum() for p in ee.values()))
    v = x[nq:]
    jerk = np.diff(v, n=2, axis=1) / dt**2
    chatter = float((jerk**2).sum() * dt)  # ∫ ‖joint jerk‖² dt [rad²/s⁵]
    ldlj = [log_dimensionless_jerk(p, dt) for p in ee.values()]
    ldlj = [x for x in ldlj if x is not None]
    reached = metrics["reached"]["left"] and metrics["reached"]["right"]
    last = t >= t[-1] - 1.0
    moved = max(np.linalg.norm(p[last][-1] - p[last][0]) for p in ee.values())
    ttg = metrics["time_to_goal_s"]
    return {"family": task["family"], "index": task["index"], "method": metrics["method"],
            "min_distance_m": metrics["min_distance_m"], "collided": metrics["collided"],
            "safety_violated": metrics["safety_violated"], "reached": bool(reached),
            "one_reached": bool(metrics["reached"]["left"] or metrics["reached"]["right"]),
            "settled": bool(moved < 0.01), "yielded": metrics["yielded"],
            "replans": metrics.get("replans"), "watch_replans": metrics.get("watch_replans"),
            "plan": metrics.get("plan"),
            "deadlock": bool(not reached and moved < 0.01),
            "time_to_goal_s": max(ttg.values()) if reached and None not in ttg.values() else None,
            "path_length_m": round(path, 6), "chatter": round(chatter, 3),
            "ldlj": round(min(ldlj), 4) if ldlj else None,  # the rougher arm's
            "qp_failure_steps": metrics["qp_failure_steps"], "controller_step_us": metrics["controller_step_us"],
            "control_period_s": sim.scenario.control_period, "thread_switches": metrics["thread_switches"],
            "command_limit_violations": metrics["command_limit_violations"],
            "planning_time_s": metrics.get("planning_time_s"),
            "plans_over_budget": metrics.get("plans_over_budget"), "longest_plan_s": metrics.get("longest_plan_s"),
            "backend": metrics.get("backend"),
            "pid_unstable": metrics["pid_unstable"],
            "goal_error_m": metrics["goal_error_m"],
            **({"missed_control_periods": metrics["missed_control_periods"],
                "worst_lateness_s": metrics["worst_lateness_s"], "planner_worker": metrics.get("planner_worker"),
                "paced_on": metrics.get("paced_on")}
               if metrics.get("realtime_rate") else {})}


_SAMPLERS = {}


PARAMETER_BLOCKS = ("vp_apf", "vp_apf_plus", "t_apf", "diffik_qp")


SCENARIO_SETTINGS = ("command_filter", "state_delay_s", "state_prediction")  # set for every run as FIELD=VALUE


def setting_key(block: str, name: str) -> str:
    """BLOCK.FIELD, or FIELD for a scenario's own setting (block "")."""
    return f"{block}.{name}" if block else name


def parse_settings(items) -> tuple:
    """`BLOCK.FIELD=VALUE` strings (e.g. `vp_apf_plus.plan=false`), or `FIELD=VALUE` for one of
    SCENARIO_SETTINGS (e.g. `command_filter=ruckig`), as ((block, field, value), ...) (block "" for
    the latter), each value read as the YAML `BLOCK: {FIELD: VALUE}` (`FIELD: VALUE`) over the
    defaults (`scenario.overlay`, the scenario files' own parser) and validated; raises ValueError
    naming a block, field or value that does not exist."""
    import dataclasses
    out = []
    for item in items or ():
        key, sep, text = item.partition("=")
        block, dot, name = key.partition(".")
        if sep and not dot and key in SCENARIO_SETTINGS:
            if any(setting_key(b, f) == key for b, f, _ in out):
                raise ValueError(f"--set {item!r}: {key} is already set")
            try:
                scenario = overlay(Scenario(), f"{key}: {text}\n")
                validate(scenario)
            except (ValueError, ScenarioError) as e:
                raise ValueError(f"--set {item!r}: {e}") from None
            out.append(("", key, getattr(scenario, key)))
            continue
        if not sep or not dot:
            raise ValueError(f"--set {item!r}: expected BLOCK.FIELD=VALUE (or FIELD=VALUE for one of "
                             f"{', '.join(SCENARIO_SETTINGS)})")
        if any(setting_key(b, f) == key for b, f, _ in out):
            raise ValueError(f"--set {item!r}: {key} is already set")
        if block not in PARAMETER_BLOCKS:
            raise ValueError(f"--set {item!r}: no parameter block {block!r} (one of {', '.join(PARAMETER_BLOCKS)})")
        if name not in [f.name for f in dataclasses.fields(getattr(Scenario(), block))]:
            raise ValueError(f"--set {item!r}: {block} has no field {name!r}")
        try:
            params = getattr(overlay(Scenario(), f"{block}:\n  {name}: {text}\n"), block)
            params.validate(prefix=block)
        except ValueError as e:
            raise ValueError(f"--set {item!r}: {e}") from None
        out.append((block, name, getattr(params, name)))
    return tuple(out)


def apply_settings(scenario: Scenario, settings) -> Scenario:
    """`scenario` with the parsed `settings` on top, as a YAML overlay (`scenario.overlay`)."""
    blocks = {}
    for block, name, value in settings:
        if block:
            blocks.setdefault(block, {})[name] = value
        else:
            blocks[name] = value
    return overlay(scenario, yaml.safe_dump(blocks)) if blocks else scenario


def _error_text(e: BaseException) -> str:
    text = str(e).strip().splitlines()
    return f"{type(e).__name__}: {text[0] if text else ''}".rstrip(": ")


def bench_base(robot: str | None, duration: float) -> Scenario:
    """The scenario every task of a benchmark starts from: the paper's pair, or `robot` (a built-in
    robot's name or a robot file, `models.robot`; or model directives)."""
    return Scenario(duration=duration) if robot is None else Scenario(duration=duration, robot=robot)


def run_task(job) -> list[dict]:
    """Worker: build the task (family, index) and run every method on it. A run that fails, for any
    reason, is recorded with its error (`error`) instead of its metrics; the other runs go on."""
    import logging
    from diagrams.simulation import run
    # A worker prints no Drake warning: the table counts what they report (errors, QP fails), and
    # bench's output is the table (the "QP failed" warning is filtered in every process, diffik_qp.py).
    logging.getLogger("drake").setLevel(logging.ERROR)
    seed, family, index, methods, duration, settings, robot, realtime = job
    base = apply_settings(bench_base(robot, duration), settings)
    if realtime:  # paced by the wall clock; vp_apf_plus plans in its worker process
        base.simulator_config.target_realtime_rate = 1.0
    try:
        if robot not in _SAMPLERS:  # one per robot and worker process, built once
            _SAMPLERS[robot] = _Sampler(base)
        task = make_task(_SAMPLERS[robot], seed, family, index)
    except Exception as e:  # no task: every method's run fails with the same error
        return [{"family": family, "index": index, "method": m, "error": _error_text(e)} for m in methods]
    out = []
    for method in methods:
        try:
            out.append(run(task_scenario(base, task, method), check_reach=method == "quintic",
                           then=lambda sim, metrics: _record(sim, metrics, task)))  # then the diagram is freed
        except Exception as e:
            out.append({"family": family, "index": index, "method": method, "error": _error_text(e)})
    rss = worker_rss_mib()
    for r in out:
        r["worker_rss_mib"] = rss
    return out


def worker_rss_mib() -> float | None:
    """This process's resident memory now [MiB] (None where /proc is not there)."""
    try:
        with open("/proc/self/statm") as f:
            return round(int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20, 1)
    except OSError:
        return None


def _dist(values) -> dict | None:
    a = np.asarray([v for v in values if v is not None], dtype=float)
    if a.size == 0:
        return None
    return {"median": round(float(np.median(a)), 6), "p5": round(float(np.percentile(a, 5)), 6),
            "p95": round(float(np.percentile(a, 95)), 6)}


def summarize(records: list[dict], methods) -> dict:
    out = {}
    for m in methods:
        out[m] = {}
        for fam in FAMILIES:
            runs = [r for r in records if r["method"] == m and r["family"] == fam]
            if not runs:
                continue
            rs = [r for r in runs if "error" not in r]  # the rates are over the runs that completed
            n = max(len(rs), 1)
            steps = [r["controller_step_us"] for r in rs if r["controller_step_us"]]
            paced = [r for r in rs if "missed_control_periods" in r]  # `--realtime` runs
            out[m][fam] = {
                "n": len(runs),
                "error_rate": (len(runs) - len(rs)) / len(runs),
                "collision_rate": sum(r["collided"] for r in rs) / n,
                "safety_violation_rate": sum(r["safety_violated"] for r in rs) / n,
                "reach_rate": sum(r["reached"] for r in rs) / n,
                "one_reached_rate": sum(r["one_reached"] for r in rs) / n,
                "settled_rate": sum(r["settled"] for r in rs) / n,
                "deadlock_rate": sum(r["deadlock"] for r in rs) / n,
                "pid_unstable_rate": sum(r.get("pid_unstable", False) for r in rs) / n,
                "min_distance_m": _dist(r["min_distance_m"] for r in rs),
                "time_to_goal_s": _dist(r["time_to_goal_s"] for r in rs),
                "path_length_m": _dist(r["path_length_m"] for r in rs),
                "chatter": _dist(r["chatter"] for r in rs),
                "ldlj": _dist(r.get("ldlj") for r in rs),
                "qp_failure_steps": (sum(r["qp_failure_steps"] for r in rs) if m == "diffik_qp" else None),
                # runs whose commanded trajectory passed a joint limit (position, velocity, acceleration, jerk)
                "limit_violation_rate": sum(any((r.get("command_limit_violations") or {}).values()) for r in rs) / n,
                "controller_step_us": ({"median": round(float(np.median([s["median"] for s in steps])), 2),
                                        "p99": round(float(np.median([s["p99"] for s in steps])), 2),
                                        "max": round(float(max(s.get("max", s["p99"]) for s in steps)), 2),
                                        "max_cpu": round(float(max(s.get("max_cpu", s.get("max", s["p99"]))
                                                                   for s in steps)), 2)}
                                       if steps else None),
                **_blocking(rs),
                "plans_over_budget": (sum(r.get("plans_over_budget") or 0 for r in rs)
                                      if any(r.get("plans_over_budget") is not None for r in rs) else None),
                "longest_plan_s": _dist(r.get("longest_plan_s") for r in rs),
                # paced runs (`--realtime`): control periods started late, and the runs with any
                "missed_control_periods": sum(r["missed_control_periods"] for r in paced) if paced else None,
                "late_run_rate": sum(r["missed_control_periods"] > 0 for r in paced) / n if paced else None,
                "worst_lateness_s": max(r["worst_lateness_s"] for r in paced) if paced else None,
            }
    return out


def _blocking(rs: list[dict]) -> dict:
    """Whether any update of these runs blocked: `over_period_runs {wall, cpu}`, the runs with an
    update longer than a control period by the wall clock and by its own CPU time, and
    `waited_runs`, the unpaced runs whose thread gave the CPU up to wait at all (`thread_switches`;
    a paced run sleeps every period by design). None without the records' timings."""
    timed = [r for r in rs if r.get("controller_step_us") and r.get("control_period_s")]
    unpaced = [r for r in rs if r.get("thread_switches") and "missed_control_periods" not in r]
    return {"over_period_runs": {name: sum(r["controller_step_us"].get(k, r["controller_step_us"]["max"])
                                           > r["control_period_s"] * 1e6 for r in timed)
                                 for name, k in (("wall", "max"), ("cpu", "max_cpu"))} if timed else None,
            "waited_runs": sum(r["thread_switches"]["waited"] > 0 for r in unpaced) if unpaced else None}


def parse_grid(items, settings=()) -> tuple:
    """`BLOCK.FIELD=V1,V2,...` strings as ((block, field, (v1, v2, ...)), ...), each value parsed and
    checked as `parse_settings` does; raises ValueError naming a parameter or value that does not exist,
    or one that is also fixed by `settings` (--set)."""
    out, seen = [], {setting_key(b, f) for b, f, _ in settings}
    for item in items or ():
        key, sep, text = item.partition("=")
        values = [v.strip() for v in text.split(",")]
        if not sep or not all(values):
            raise ValueError(f"--grid {item!r}: expected BLOCK.FIELD=V1,V2,...")
        if key in seen:
            raise ValueError(f"--grid {item!r}: {key} is already swept or set")
        seen.add(key)
        try:
            parsed = [parse_settings([f"{key}={v}"])[0] for v in values]
        except ValueError as e:
            raise ValueError(str(e).replace("--set", "--grid", 1)) from None
        swept = tuple(p[2] for p in parsed)
        twice = [text for i, (v, text) in enumerate(zip(swept, values)) if v in swept[:i]]
        if twice:
            raise ValueError(f"--grid {item!r}: the value {twice[0]} is given more than once")
        out.append((parsed[0][0], parsed[0][1], swept))
    return tuple(out)


def combinations(settings, grid) -> list[tuple]:
    """The settings of every grid combination (the base `settings`, then one value per swept
    parameter), in the grid's order; one combination, `settings`, without a grid."""
    if not grid:
        return [tuple(settings)]
    return [tuple(settings) + tuple((b, f, v) for (b, f, _), v in zip(grid, values))
            for values in itertools.product(*(vs for _, _, vs in grid))]


def task_key(record: dict, combo: int = 0) -> tuple:
    return combo, FAMILIES.index(record["family"]), record["index"]


def tasks_file_for(json_path) -> "Path":
    """Where `bench` appends each finished task (one JSON line each): next to --json, or out/."""
    from pathlib import Path
    if json_path is None:
        return Path("out") / "bench.tasks.jsonl"
    json_path = Path(json_path)
    return json_path.with_name(json_path.stem + ".tasks.jsonl")


class ResumeError(ValueError):
    """A tasks file that --resume cannot continue (written by another benchmark)."""


class DaskUnavailable(ValueError):
    """--dask without Dask's distributed package, or with a scheduler that cannot be reached."""


def bench_header(seed, methods, duration, settings, grid=(), robot=None, realtime: bool = False,
                 families=FAMILIES) -> dict:
    """The header line of a benchmark's tasks file (what `--resume` must match)."""
    h = {"seed": seed, "methods": list(methods), "duration_s": duration,
         "settings": [f"{b}.{k}={v}" for b, k, v in settings]}
    if robot is not None:
        h["robot"] = robot
    if realtime:
        h["realtime"] = True
    if tuple(families) != FAMILIES:
        h["families"] = list(families)
    if grid:
        h["grid"] = [f"{b}.{k}=" + ",".join(str(v) for v in vs) for b, k, vs in grid]
    return {"bench": h}


def read_tasks_file(path, header: dict) -> dict:
    """The finished tasks of an earlier run of the same benchmark: {(combination, family, index):
    records}. A line cut short by a kill is ignored (that task runs again)."""
    done = {}
    with open(path) as f:
        lines = f.read().splitlines()
    if not lines:
        return done
    try:
        first = json.loads(lines[0])
    except json.JSONDecodeError:
        first = None
    if first != header:
        raise ResumeError(f"--resume: {path} holds another benchmark ({lines[0][:120]}), not {json.dumps(header)}")
    for line in lines[1:]:
        try:
            entry = json.loads(line)
            records, combo = entry["records"], int(entry.get("combo", 0))
        except (json.JSONDecodeError, KeyError, TypeError, ValueError):
            continue
        if records:
            done[task_key(records[0], combo)] = records
    return done


COMPLETE = {"complete": True}  # the tasks file's last line once its benchmark has finished


def unfinished_tasks(path) -> int:
    """How many finished tasks a tasks file holds if its benchmark did not finish (no `COMPLETE`
    line at its end: interrupted, killed, or written before the line existed); 0 if it finished."""
    with open(path) as f:
        lines = [line for line in f.read().splitlines() if line.strip()]
    try:
        if json.loads(lines[-1]) == COMPLETE:
            return 0
    except (IndexError, json.JSONDecodeError):
        pass
    finished = 0
    for line in lines[1:]:
        try:
            finished += bool(json.loads(line).get("records"))
        except (json.JSONDecodeError, AttributeError):
            pass  # a line cut short by a kill
    return finished


def _line(key, records) -> str:
    entry = {"records": records} if key[0] == 0 else {"combo": key[0], "records": records}
    return json.dumps(entry) + "\n"


def _ignore_sigint():
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle


def run_job(item) -> tuple:
    """(combination, job) -> (combination, records): `run_task` for one grid combination."""
    combo, job = item
    return combo, run_task(job)


def dask_client(address: str, workers: int):
    """A Dask client: `local` starts a LocalCluster of `workers` single-threaded processes on localhost
    (restarted every DASK_WORKER_LIFETIME, bounded memory), any other address is a running scheduler
    (e.g. tcp://HOST:8786, whose workers have this project installed). Returns (client, cluster)."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise DaskUnavailable("--dask needs Dask's distributed package: pip install -e '.[dask]'") from None
    if address == "local":
        import logging
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                               dashboard_address=None, silence_logs=logging.ERROR,
                               lifetime=DASK_WORKER_LIFETIME, lifetime_stagger="2 minutes", lifetime_restart=True)
        return Client(cluster), cluster
    try:
        return Client(address, timeout="5s"), None
    except (OSError, TimeoutError, ValueError) as e:
        raise DaskUnavailable(f"--dask {address!r}: cannot reach the scheduler ({type(e).__name__}: {e})") from None


@contextlib.contextmanager
def _results(items, workers: int, dask: str | None):
    """An iterator of `run_job`'s results as they finish: in this process, on a local process pool
    (spawned, recycled every TASKS_PER_WORKER tasks), or on a Dask cluster (`dask_client`)."""
    if dask is not None:
        from distributed import as_completed
        client, cluster = dask_client(dask, workers)
        try:
            futures = client.map(run_job, items, key=[f"bench-{c}-{j[1]}-{j[2]}" for c, j in items])
            yield (f.result() for f in as_completed(futures))
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
        return
    if workers <= 1 or len(items) <= 1:
        yield map(run_job, items)
        return
    import multiprocessing as mp
    pool = mp.get_context("spawn").Pool(min(workers, len(items)), initializer=_ignore_sigint,
                                        maxtasksperchild=TASKS_PER_WORKER)
    try:
        yield pool.imap_unordered(run_job, items)
    except BaseException:
        pool.terminate()
        raise
    else:
        pool.close()
    finally:
        pool.join()


def finished_tasks(tasks_file, resume: bool, header: dict) -> dict:
    """The tasks `tasks_file` already holds of the benchmark `header` names, where `resume`; raises
    ResumeError for a file of another benchmark, or, without `resume`, of an unfinished one (its
    work is not overwritten by a fresh start)."""
    if tasks_file is None or not os.path.exists(tasks_file):
        return {}
    if resume:
        return read_tasks_file(tasks_file, header)
    left = unfinished_tasks(tasks_file)
    if left:
        raise ResumeError(f"{tasks_file} holds {left} finished task{'s' if left > 1 else ''} of a benchmark that "
                          "did not finish: the same command with --resume continues it; remove the file to start over")
    return {}


def run_bench(n: int, seed: int, workers: int, methods, duration: float, progress=True, settings=(),
              tasks_file=None, resume: bool = False, grid=(), dask: str | None = None, robot: str | None = None,
              realtime: bool = False, families=FAMILIES) -> dict:
    """Every method on n tasks of each of `families`, for every grid combination (`combinations`). Each
    finished task is appended to `tasks_file` (one JSON line, after a header line naming the
    benchmark) as it completes; with `resume`, the tasks already there are not run again. The result
    does not depend on workers, the executor (`dask`) or resumes (timings and memory aside); with
    `realtime` every run is paced at real-time rate 1 (its late control periods in its record)."""
    header = bench_header(seed, methods, duration, settings, grid, robot, realtime, families)
    combos = combinations(settings, grid)
    done = finished_tasks(tasks_file, resume, header)
    keys = [(c, FAMILIES.index(fam), i) for c in range(len(combos)) for fam in families for i in range(n)]
    kept = dict(done)  # the file keeps every task it had, also those beyond this n
    done = {k: done[k] for k in keys if k in done}
    items = [(c, (seed, FAMILIES[f], i, tuple(methods), duration, combos[c], robot, realtime))
             for c, f, i in keys if (c, f, i) not in done]
    results = dict(done)
    from diagrams.progress import progress as bar
    with _results(items, workers, dask) as finished:  # first: a cluster that cannot be had changes nothing
        sink = None
        if tasks_file is not None:
            os.makedirs(os.path.dirname(os.path.abspath(tasks_file)), exist_ok=True)
            sink = open(tasks_file, "w")
            sink.write(json.dumps(header) + "\n")
            for k in sorted(kept):  # rewritten whole: a line cut short by a kill is dropped
                sink.write(_line(k, kept[k]))
            sink.flush()
        try:
            with bar(len(keys), "task", progress, desc="bench", initial=len(done)) as shown:
                for combo, records in finished:
                    key = task_key(records[0], combo)
                    results[key] = records
                    if sink is not None:
                        sink.write(_line(key, records))
                        sink.flush()
                    shown.update(1)
            if sink is not None:
                sink.write(json.dumps(COMPLETE) + "\n")
        finally:
            if sink is not None:
                sink.close()
    rss = [r.get("worker_rss_mib") for k in results for r in results[k] if r.get("worker_rss_mib") is not None]
    out = {"n_per_family": n, "seed": seed, "duration_s": duration, "safety_distance_m": SAFETY_DISTANCE,
           "robot": robot or "paper",
           "settings": header["bench"]["settings"], "resumed_tasks": len(done),
           "executor": "dask" if dask else ("pool" if workers > 1 and len(items) > 1 else "process"),
           "max_worker_rss_mib": max(rss) if rss else None}
    if not grid:
        records = [r for k in sorted(results) for r in results[k]]
        return {**out, "methods": summarize(records, methods), "tasks": records}
    blocks, records = [], []
    for c, combo in enumerate(combos):
        rs = [dict(r, combo=c) for k in sorted(results) if k[0] == c for r in results[k]]
        records += rs
        swept = combo[len(settings):]
        blocks.append({"values": {setting_key(b, f): v for b, f, v in swept},
                       "settings": [f"{setting_key(b, f)}={v}" for b, f, v in combo], "methods": summarize(rs, methods)})
    return {**out, "grid": {"parameters": header["bench"]["grid"], "combinations": blocks}, "tasks": records}


_COLUMNS = ["method", "family", "n", "errors", "collision", "violation", "reach", "one reached", "settled", "deadlock",
            "min dist [m] p5/med", "time to goal [s] med", "path [m] med", "chatter med", "LDLJ med", "past limits", "QP fails",
            "step µs med/p99/max (CPU max)"]


def _rows(methods: dict) -> list[str]:
    lines = []
    for m, fams in methods.items():
        for fam, s in fams.items():
            md, tg, pl, ch, st = (s["min_distance_m"], s["time_to_goal_s"], s["path_length_m"], s["chatter"],
                                  s["controller_step_us"])
            lines.append("| " + " | ".join([
                m, fam, str(s["n"]), f"{s['error_rate']:.2f}", f"{s['collision_rate']:.2f}", f"{s['safety_violation_rate']:.2f}",
                f"{s['reach_rate']:.2f}", f"{s['one_reached_rate']:.2f}", f"{s['settled_rate']:.2f}",
                f"{s['deadlock_rate']:.2f}",
                f"{md['p5']:.3f}/{md['median']:.3f}" if md else "-", f"{tg['median']:.2f}" if tg else "-",
                f"{pl['median']:.2f}" if pl else "-", f"{ch['median']:.3g}" if ch else "-",
                f"{s['ldlj']['median']:.1f}" if s.get("ldlj") else "-",
                f"{s['limit_violation_rate']:.2f}" if "limit_violation_rate" in s else "-",
                "-" if s["qp_failure_steps"] is None else str(s["qp_failure_steps"]),
                (f"{st['median']:.0f}/{st['p99']:.0f}/{st.get('max', st['p99']):.0f}"
                 f" ({st.get('max_cpu', st.get('max', st['p99'])):.0f})") if st else "-"]) + " |")
    return lines


def _blocking_lines(methods: dict) -> list[str]:
    """Each method's runs with an update longer than a control period (wall clock, CPU time) and its
    unpaced runs whose thread waited, over all families."""
    lines = []
    for m, fams in methods.items():
        over = [st["over_period_runs"] for st in fams.values() if st.get("over_period_runs")]
        waited = [st["waited_runs"] for st in fams.values() if st.get("waited_runs") is not None]
        if over:
            n = sum(st["n"] for st in fams.values())
            lines.append(f"updates past a control period, {m}: in {sum(o['wall'] for o in over)} of {n} runs by the "
                         f"wall clock, {sum(o['cpu'] for o in over)} by their own CPU time"
                         + (f"; runs whose thread waited: {sum(waited)}" if waited else ""))
    return [""] + lines if lines else []


def _realtime_lines(methods: dict) -> list[str]:
    """Under `--realtime`: each method's late control periods per family."""
    lines = []
    for m, fams in methods.items():
        for fam, st in fams.items():
            if st.get("missed_control_periods") is not None:
                lines.append(f"real time, {m}, {fam}: {st['missed_control_periods']} control periods started late "
                             f"in {st['late_run_rate'] * st['n']:.0f} of {st['n']} runs "
                             f"(worst {st['worst_lateness_s'] * 1e3:.1f} ms)")
    return [""] + lines if lines else []


def markdown(summary: dict) -> str:
    """The summary table; with a grid, one row group per combination (a bold row naming its values)."""
    lines = ["| " + " | ".join(_COLUMNS) + " |", "|" + "---|" * len(_COLUMNS)]
    if "grid" not in summary:
        return "\n".join(lines + _rows(summary["methods"]) + _blocking_lines(summary["methods"])
                         + _realtime_lines(summary["methods"])) + "\n"
    for block in summary["grid"]["combinations"]:
        name = ", ".join(f"{k} = {v}" for k, v in block["values"].items())
        lines.append(f"| **{name}** |" + " |" * (len(_COLUMNS) - 1))
        lines += _rows(block["methods"])
    return "\n".join(lines) + "\n"


def plot(summary: dict, out_dir) -> list:
    """The min-distance and time-to-goal box plots per family (with a grid: `plot_grid`)."""
    if "grid" in summary:
        return [plot_grid(summary, out_dir)]
    from pathlib import Path
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    files = []
    methods = list(summary["methods"])
    for key, label, fname in (("min_distance_m", "minimum distance between the arms [m]", "bench_min_distance.png"),
                              ("time_to_goal_s", "time to goal [s] (runs that reached)", "bench_time_to_goal.png")):
        fig, axes = plt.subplots(1, len(FAMILIES), figsize=(13, 4), sharey=True)
        for ax, fam in zip(axes, FAMILIES):
            runs = [[r for r in summary["tasks"] if r["method"] == m and r["family"] == fam] for m in methods]
            data = [[r[key] for r in rs if r.get(key) is not None] for rs in runs]
            # Under each box, how many of the method's runs it holds: "0/6" is a method that never
            # reached, not a missing one.
            ticks = [f"{m}\n{len(d)}/{len(rs)}" for m, d, rs in zip(methods, data, runs)]
            ax.boxplot([d if d else [math.nan] for d in data], tick_labels=ticks)
            if key == "min_distance_m":
                ax.axhline(summary["safety_distance_m"], color="k", ls="--", lw=1, label="safety distance d")
                ax.axhline(0.0, color="r", ls=":", lw=1, label="contact")
            ax.set_title(fam)
            ax.tick_params(axis="x", rotation=30)
            ax.grid(alpha=0.3)
        axes[0].set_ylabel(label)
        if key == "min_distance_m":
            axes[-1].legend(fontsize=8, loc="upper right")
        fig.tight_layout()
        fig.savefig(out_dir / fname, dpi=110)
        plt.close(fig)
        files.append(out_dir / fname)
    return files


def plot_grid(summary: dict, out_dir) -> "Path":
    """bench_grid.png: reach rate, safety-violation rate and median time to goal (all families'
    completed runs) against each swept parameter, one line per method; where several parameters
    are swept, each point pools the runs of every combination with that value."""
    from pathlib import Path
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    blocks = summary["grid"]["combinations"]
    params = list(blocks[0]["values"])
    methods = list(blocks[0]["methods"])
    runs = [r for r in summary["tasks"] if "error" not in r]
    rows = (("reach rate", lambda rs: float(np.mean([r["reached"] for r in rs]))),
            ("safety violation rate", lambda rs: float(np.mean([r["safety_violated"] for r in rs]))),
            ("time to goal [s], median", lambda rs: float(np.median(
                [r["time_to_goal_s"] for r in rs if r["time_to_goal_s"] is not None] or [math.nan]))))
    fig, axes = plt.subplots(len(rows), len(params), figsize=(4.2 * len(params), 8), squeeze=False, sharex="col")
    for j, p in enumerate(params):
        values = sorted({b["values"][p] for b in blocks})
        for m in methods:
            per_value = []
            for v in values:
                combos = {c for c, b in enumerate(blocks) if b["values"][p] == v}
                per_value.append([r for r in runs if r["method"] == m and r["combo"] in combos])
            for i, (label, f) in enumerate(rows):
                axes[i][j].plot(values, [f(rs) if rs else math.nan for rs in per_value], "o-", label=m)
        for i, (label, _) in enumerate(rows):
            axes[i][j].set_ylabel(label if j == 0 else "")
            axes[i][j].grid(alpha=0.3)
        axes[-1][j].set_xlabel(p)
    axes[0][0].legend(fontsize=8)
    fig.suptitle(f"bench grid: n = {summary['n_per_family']} per family, seed {summary['seed']}")
    fig.tight_layout()
    path = out_dir / "bench_grid.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
