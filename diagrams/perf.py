"""The speed benchmark (`python run_sim.py perf [--robot R]`): every method on `paper` (or on a
robot's crossing task, `scenario_of`), in one process, after a warm-up, repeated; medians with their spread, and the ratios the project's speed targets name:

  1. the update (time inside the update callback) of vp_apf, t_apf and vp_apf_plus: median ≤ 25 µs,
     p99 ≤ 100 µs;
  2. the law's share of the loop: wall(vp_apf) ≤ 1.1 × wall(replay[vp_apf]);
  3. vp_apf's update ≤ 0.15 × diffik_qp's (Drake's QP peer);
  4. vp_apf_plus's update ≤ 1.5 × vp_apf's (its components cost at most half of the law again);
  5. with `--robot`: each law's update on the robot ≤ 1.5 × the same law's on the paper arm, both on
     the benchmark's crossing task 0 of seed 0 of their own workspace, timed in the same repeats
     (`paper_arm[...]`), the paper arm's joints driven by the controller the robot's task runs
     (`pid_mode`, `paper_arm_pid_mode`). The joint controller between two updates sets how cold the
     caches are when one starts: on this machine computed torque (Drake's InverseDynamicsController,
     every Panda task's) makes the same update on the same arm 1.5× slower than the apparent-inertia
     PIDs do, which is the station's cost and not the law's. `split.step_vp_apf_over_paper_arm_own_pid`
     (not a target) is the ratio against the paper arm on its own PIDs (`paper_arm_own_pid[vp_apf]`);
  6. vp_apf_plus's first plan on the benchmark's crossing and conflicting tasks (`diagrams.plan_timing`,
     on the robot's own workspace with `--robot`): median ≤ 20 ms, p99 ≤ 100 ms; with `--ompl`, our
     RRT-Connect against OMPL's on the same postures.

Each target's verdict is from the medians over the repeats; `best_runs_value` gives the same from
each method's best repeat (interference only adds time: on a VM whose speed drifts, the two differ),
and `split.hold_wall_max_over_min` how much the machine drifted during the run.

Two VP-APF variants are timed alongside: every pair inside p1 repelling (`pair_band: .inf`) and the
SceneGraph geometry backend (`backend: scene_graph`, the path for robots the compiled one cannot
represent). And one baseline: `replay[vp_apf]`, the station alone following vp_apf's recorded desired
state through a C++ TrajectorySource, i.e. the plant's cost for the motion the law produces (its arms
move and come close, `hold`'s stand still), so that wall(vp_apf) − wall(replay) is what the law
itself costs the loop. And `floor[vp_apf]`: an instrument in vp_apf's place that reads its ports and
writes its state as vp_apf does, and computes nothing (it replays vp_apf's recorded desired state):
the least any Python LeafSystem with a periodic update costs here (`split.wall_floor_over_replay`,
target 2's floor).

Timings are measurements of this machine and are never asserted in a test.
"""

from __future__ import annotations

import copy
import math
import os
import platform

import numpy as np

from diagrams.scenario import load_scenario
from systems.update_clock import update_started, write_update_time
from systems.vp_apf import VpApfController

PERF_METHODS = ("hold", "vp_apf", "t_apf", "vp_apf_plus", "diffik_qp")
# VP-APF variants timed alongside (not targets): every pair repels, and the SceneGraph geometry.
VARIANTS = {"vp_apf[pair_band=.inf]": ("vp_apf", "pair_band", math.inf),
            "vp_apf[backend=scene_graph]": ("vp_apf", "backend", "scene_graph")}
REPLAY = "replay[vp_apf]"
FLOOR = "floor[vp_apf]"
RUNS = PERF_METHODS + tuple(VARIANTS) + (REPLAY, FLOOR)
# With `--robot`: the laws on the paper arm's own crossing task 0 of seed 0, timed in the same repeats
# (the robot's update cost against the paper arm's, on the same task family and the same machine state).
PAPER_ARM = {f"paper_arm[{m}]": m for m in ("vp_apf", "t_apf", "vp_apf_plus")}
PAPER_ARM_OWN_PID = "paper_arm_own_pid[vp_apf]"  # where the robot's joint controller is not the paper arm's


def scenario_of(name: str = "paper", robot: str | None = None):
    """The scenario perf times: a built-in scenario, or for `robot` (a built-in robot, a robot file or
    a model file of both arms) the benchmark's crossing task 0 of seed 0 on it (`diagrams.bench`: the
    task the built-in *_crossing scenarios hold)."""
    if robot is None:
        return load_scenario(name)
    return crossing_task_0(robot)


def crossing_task_0(robot: str | None):
    """The benchmark's crossing task 0 of seed 0 on `robot` (None: the paper arm), as a scenario."""
    from diagrams.bench import _Sampler, bench_base, make_task, task_scenario
    base = bench_base(robot, load_scenario("paper").duration)
    task = make_task(_Sampler(base), 0, "crossing", 0)
    return task_scenario(base, task, "vp_apf")


def paper_arm_reference(pid_mode: str):
    """(the paper arm's crossing task 0 of seed 0 with its joints on `pid_mode`, the robot's joint
    controller (target 5's reference); the same task on the paper arm's own controller where that
    differs, else None)."""
    own = crossing_task_0(None)
    _, own_mode = _record_vp_apf(own, duration=0.05)
    paper_arm = copy.deepcopy(own)
    paper_arm.pid.mode = pid_mode
    return paper_arm, (own if own_mode != pid_mode else None)


def _one(scenario, which: str, duration: float | None = None, recorded=None) -> dict:
    """The metrics of one of RUNS (`which`) on `scenario` (a Scenario, not changed)."""
    from diagrams.simulation import build_replay, run
    sc = copy.deepcopy(scenario)
    if which == REPLAY:
        with build_replay(sc, *recorded) as sim:
            return sim.run(duration)
    if which == FLOOR:
        with _build_floor(sc, *recorded) as sim:
            return sim.run(duration)
    method, field, value = VARIANTS.get(which, (which, None, None))
    sc.method = method
    if field is not None:
        setattr(sc.vp_apf, field, value)
    return run(sc, duration=duration)


def _build_floor(sc, times, desired):
    """vp_apf's diagram with `_PortsOnly` in the law's place (see the module docstring)."""
    from pydrake.systems.framework import DiagramBuilder
    from diagrams.controllers import controller_outputs, log_controller_outputs
    from diagrams.simulation import assemble
    from diagrams.station import add_dual_arm_station
    builder = DiagramBuilder()
    station = add_dual_arm_station(builder, sc)
    goals = np.array([sc.goal_left, sc.goal_right])
    law = builder.AddNamedSystem("floor", _PortsOnly(
        desired.T, plant=station.plant, arms=station.arms, goals=goals, safety_distance=sc.safety_distance,
        control_period=sc.control_period, goal_tolerance=sc.goal_tolerance, q0=station.q0, params=sc.vp_apf,
        inspector=station.scene_graph.model_inspector()))
    builder.Connect(station.state_output, law.GetInputPort("estimated_state"))
    builder.Connect(station.query_output, law.GetInputPort("query_object"))
    outputs = controller_outputs(builder, law)
    builder.Connect(outputs["desired_state"], station.desired_state_input)
    log_controller_outputs(builder, station, outputs, sc.control_period)
    return assemble(builder, station, sc, law)


class _PortsOnly(VpApfController):
    """A benchmark instrument, not a controller: the port reads and state writes of one vp_apf
    update, none of its geometry or arithmetic; the desired state is replayed from `recorded`
    (rows per control period)."""

    def __init__(self, recorded, **kwargs):
        super().__init__(**kwargs)
        self._recorded = recorded

    def _update(self, context, discrete_state):
        started = update_started()
        self._state_port.Eval(context)
        self._inputs(context)
        x = discrete_state.get_mutable_value(self._state_index)
        k = min(int(round(context.get_time() / self._dt)) + 1, len(self._recorded) - 1)
        x[:len(self._recorded[k])] = self._recorded[k]
        write_update_time(x, self._update_time, started)


def _stats(xs) -> dict:
    a = np.asarray(xs, dtype=float)
    return {"median": round(float(np.median(a)), 4), "min": round(float(a.min()), 4),
            "max": round(float(a.max()), 4), "runs": [round(float(x), 4) for x in a]}


def _record_vp_apf(scenario, duration: float | None = None):
    """((times, desired states), pid_mode) of one vp_apf run (for `duration`, default the
    scenario's): the motion `replay[vp_apf]` repeats, and the joint controller the station chose."""
    from diagrams.simulation import run
    sc = copy.deepcopy(scenario)
    sc.method = "vp_apf"

    def desired(sim, metrics):
        log = sim.logs()["desired"]
        return (np.array(log.sample_times()), np.array(log.data())), metrics["pid_mode"]
    return run(sc, duration=duration, then=desired)


def run_perf(repeat: int = 5, scenario: str = "paper", progress: bool = True, robot: str | None = None,
             plans: int = 10, ompl: bool = False) -> dict:
    """`scenario` (a built-in name), or `robot`'s crossing task (`scenario_of`), timed; and vp_apf_plus's
    first plan on `plans` tasks of each planned family and seed (0: not timed)."""
    name = scenario if robot is None else f"crossing task 0 of seed 0 on {robot}"
    scenario = scenario_of(scenario, robot)
    recorded, pid_mode = _record_vp_apf(scenario)
    jobs = {m: (scenario, m) for m in RUNS}
    paper_arm_mode = None
    if robot is not None:
        paper_arm, own = paper_arm_reference(pid_mode)
        paper_arm_mode = paper_arm.pid.mode
        jobs.update({label: (paper_arm, m) for label, m in PAPER_ARM.items()})
        if own is not None:
            jobs[PAPER_ARM_OWN_PID] = (own, "vp_apf")
    labels = tuple(jobs)
    for sc, m in jobs.values():  # warm-up: imports, first-call costs, caches
        _one(sc, m, duration=0.5, recorded=recorded)
    runs = {m: [] for m in labels}
    from diagrams.progress import progress as bar
    with bar(repeat * len(labels), "run", progress, desc="perf") as shown:
        for r in range(repeat):
            # Interleaved, and in an order rotated every repeat, so that drifts of the machine (this
            # VM's speed wanders by up to 2× over minutes) hit every method alike.
            for label in labels[r % len(labels):] + labels[:r % len(labels)]:
                shown.set_postfix_str(f"repeat {r + 1}/{repeat} {label}")
                sc, m = jobs[label]
                runs[label].append(_one(sc, m, recorded=recorded))
                shown.update(1)
    out = {"scenario": name, "robot": robot or "paper", "repeat": repeat, "pid_mode": pid_mode,
           "machine": {"cpus": os.cpu_count(), "processor": platform.processor() or platform.machine(),
                       "python": platform.python_version()},
           "methods": {}}
    if paper_arm_mode is not None:
        out["paper_arm_pid_mode"] = paper_arm_mode
    for m, rs in runs.items():
        out["methods"][m] = {
            "wall_time_s": _stats([r["wall_time_s"] for r in rs]),
            "step_median_us": _stats([r["controller_step_us"]["median"] for r in rs]) if rs[0]["controller_step_us"] else None,
            "step_p99_us": _stats([r["controller_step_us"]["p99"] for r in rs]) if rs[0]["controller_step_us"] else None,
        }
    M = out["methods"]
    vp, ta, dq, ho, rp = M["vp_apf"], M["t_apf"], M["diffik_qp"], M["hold"], M[REPLAY]
    plus = M["vp_apf_plus"]
    # Each target from the medians over the repeats (the verdict), and the same from each method's
    # best repeat (`best_runs_value`, not a verdict): interference only ever adds time, so where the
    # two differ much the machine drifted during the run.
    out["targets"] = {}
    for stat, key in (("median", "value"), ("min", "best_runs_value")):
        values = {}
        for name, m in (("vp_apf", vp), ("t_apf", ta), ("vp_apf_plus", plus)):
            values[f"{name}_step_median_us"] = (m["step_median_us"][stat], "<= 25")
            values[f"{name}_step_p99_us"] = (m["step_p99_us"][stat], "<= 100")
        values["wall_vp_apf_over_replay"] = (round(vp["wall_time_s"][stat] / rp["wall_time_s"][stat], 3), "<= 1.1")
        values["step_vp_apf_over_diffik_qp"] = (
            round(vp["step_median_us"][stat] / dq["step_median_us"][stat], 3), "<= 0.15")
        values["step_vp_apf_plus_over_vp_apf"] = (
            round(plus["step_median_us"][stat] / vp["step_median_us"][stat], 3), "<= 1.5")
        for label, m in PAPER_ARM.items():  # a robot's update against the paper arm's (`--robot`)
            if label in M:
                values[f"step_{m}_over_paper_arm"] = (
                    round(M[m]["step_median_us"][stat] / M[label]["step_median_us"][stat], 3), "<= 1.5")
        for name, (value, bound) in values.items():
            out["targets"].setdefault(name, {"target": bound})[key] = value
    if plans:
        from diagrams.plan_timing import plan_times
        out["planning"] = plan_times(robot, plans, ompl=ompl)
        for name, key, bound in (("plan_median_ms", "median_ms", "<= 20"), ("plan_p99_ms", "p99_ms", "<= 100")):
            value = out["planning"]["all"][key]
            out["targets"][name] = {"target": bound, "value": value, "best_runs_value": value}
    for t in out["targets"].values():
        op, bound = t["target"].split()
        t["met"] = bool(t["value"] <= float(bound))
    # Not targets: how the closed loop's wall time splits (per control update of the run).
    n_updates = round(scenario.duration / scenario.control_period)
    out["split"] = {
        "wall_replay_over_hold": round(rp["wall_time_s"]["median"] / ho["wall_time_s"]["median"], 3),
        "wall_vp_apf_over_hold": round(vp["wall_time_s"]["median"] / ho["wall_time_s"]["median"], 3),
        "law_cost_per_update_us": round((vp["wall_time_s"]["median"] - rp["wall_time_s"]["median"]) / n_updates * 1e6, 1),
        "motion_cost_per_update_us": round((rp["wall_time_s"]["median"] - ho["wall_time_s"]["median"]) / n_updates * 1e6, 1),
        "floor_step_median_us": M[FLOOR]["step_median_us"]["median"],
        # Target 2's floor: a Python update that computes nothing, against the same replay (pydrake's
        # dispatch of the update, its ports and its logged state).
        "wall_floor_over_replay": round(M[FLOOR]["wall_time_s"]["median"] / rp["wall_time_s"]["median"], 3),
        # How much the machine drifted: the slowest over the fastest of `hold`'s repeats.
        "hold_wall_max_over_min": round(ho["wall_time_s"]["max"] / ho["wall_time_s"]["min"], 3),
    }
    if PAPER_ARM_OWN_PID in M:  # the robot's update against the paper arm's on its own PIDs (target 5's note)
        out["split"]["step_vp_apf_over_paper_arm_own_pid"] = round(
            vp["step_median_us"]["median"] / M[PAPER_ARM_OWN_PID]["step_median_us"]["median"], 3)
    return out


def markdown(result: dict) -> str:
    lines = ["| method | wall time [s] median (min–max) | step median [µs] (min–max) | step p99 [µs] median |",
             "|---|---|---|---|"]
    for m, s in result["methods"].items():
        w = s["wall_time_s"]
        st, p = s["step_median_us"], s["step_p99_us"]
        lines.append(f"| {m} | {w['median']:.3f} ({w['min']:.3f}–{w['max']:.3f}) | "
                     + (f"{st['median']:.0f} ({st['min']:.0f}–{st['max']:.0f}) | {p['median']:.0f} |" if st else "– | – |"))
    lines += ["", "| target | value (medians) | bound | met | from the best repeats |", "|---|---|---|---|---|"]
    for name, t in result["targets"].items():
        lines.append(f"| {name} | {t['value']} | {t['target']} | {'yes' if t['met'] else 'no'} | "
                     f"{t.get('best_runs_value', '–')} |")
    if "planning" in result:
        from diagrams.plan_timing import markdown as plan_markdown
        lines += plan_markdown(result["planning"])
    if "split" in result:
        lines += ["", "| split of the closed loop (not a target) | value |", "|---|---|"]
        lines += [f"| {name} | {v} |" for name, v in result["split"].items()]
    return "\n".join(lines) + "\n"
