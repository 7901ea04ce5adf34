"""The metrics of one run, computed from the station's logs after the simulation."""

from __future__ import annotations

import numpy as np


MEASURED = ("wall_time_s", "controller_step_us", "thread_switches", "planning_time_s", "longest_plan_s",
            "plans_over_budget")
"""A run's keys that the machine decides (its clocks and scheduler, and what counts them): two runs of
one scenario agree on every other key."""


def ee_positions(plant, arms, q_samples: np.ndarray) -> dict:
    """End-effector positions [m] of each arm for every column of q_samples (nq × N)."""
    ctx = plant.CreateDefaultContext()
    out = {arm.name: np.empty((q_samples.shape[1], 3)) for arm in arms}
    for k in range(q_samples.shape[1]):
        plant.SetPositions(ctx, q_samples[:, k])
        for arm in arms:
            out[arm.name][k] = arm.ee_frame.CalcPoseInWorld(ctx).translation()
    return out


def _round(x, nd=6):
    return None if x is None else float(round(float(x), nd))


def update_times_us(logs: dict):
    """The controller's updates as a 2 × N array [µs]: row 0 each update's wall time, row 1 its CPU
    time where the wall time passed `update_clock.CPU_READ_AFTER_US` (else the wall time, which bounds
    it); from its logged state (the APF laws' `update_time_us`, `update_cpu_us` telemetry columns, the
    other controllers' `update_time_us` port). None for a method without updates (`hold`). A sample
    logged before the first update (0) is dropped."""
    if "telemetry" in logs:
        from systems.apf_common import TELEMETRY
        i = TELEMETRY.index("update_time_us")
        a = logs["telemetry"].data()[i:i + 2]
    elif "update_time" in logs:
        a = logs["update_time"].data()
    else:
        return None
    return a[:, a[0] > 0.0]


def _kernels(controller):
    """How the law's kernels ran (`systems.kernels.MODE`: compiled or python); None for a method
    without them."""
    if getattr(controller, "backend", None) is None:
        return None
    from systems import kernels
    return kernels.MODE


def _realtime(sim) -> dict:
    """A run paced at a real-time rate: `realtime_rate` and its `RealtimeMonitor`'s summary."""
    monitor = sim.station.realtime_monitor
    if monitor is None:
        return {"realtime_rate": None, "missed_control_periods": None, "worst_lateness_s": None}
    return {"realtime_rate": sim.scenario.simulator_config.target_realtime_rate,
            **monitor.summary(sim.simulator.get_context()), "paced_on": sim.paced_on}


def _law_summary(sim) -> dict:
    """`yielded` (the arm that yielded, or None), and for vp_apf_plus its replans, plan kind and
    planning time."""
    summary = getattr(sim.controller, "summary", None)
    if summary is None:
        return {"yielded": None}
    return summary(sim.simulator.get_context())


def pid_stability(sim, t: np.ndarray, q_samples: np.ndarray) -> dict:
    """Per arm, the least stable plant step of its joint PIDs over the run's logged configurations
    (`station.pid_step_bounds`) and the first time it fell to the plant's step or below (None: never):
    from there on the discrete PID loop diverges and its torques chatter between the effort limits."""
    from diagrams.station import _step_bound, pid_step_bounds
    station, pid, h = sim.station, sim.scenario.pid, sim.scenario.plant_config.time_step
    if station.pid_mode == "inverse_dynamics":  # computed torque: M⁻¹ M = I, every mode λ = 1 at every pose
        bounds = {a.name: _step_bound(np.ones(q_samples.shape[1]), pid.bandwidth, pid.damping_ratio) for a in station.arms}
    else:
        bounds = pid_step_bounds(station.plant, station.arms, station.pid_inertia, pid.bandwidth, pid.damping_ratio,
                                 q_samples)
    bound, unstable_from = {}, {}
    for name, b in bounds.items():
        bad = np.flatnonzero(b <= h)
        bound[name] = _round(b.min(), 7)
        unstable_from[name] = float(t[bad[0]]) if bad.size else None
    return {"pid_mode": station.pid_mode, "pid_mode_reason": station.pid_mode_reason,
            "pid_gain_scale": {k: _round(c, 4) for k, c in station.pid_gain_scale.items()},
            "pid_step_bound_s": bound, "pid_unstable_from_s": unstable_from,
            "pid_unstable": any(v is not None for v in unstable_from.values())}


def command_limit_violations(sim) -> dict:
    """Samples × joints of the commanded trajectory (the station's desired state, every control
    period) outside each joint limit: position, velocity, acceleration, jerk
    (`systems.command_filter.limit_violations`; a limit the robot does not publish is not counted)."""
    from diagrams.controllers import command_limits
    from systems.command_filter import limit_violations
    station, sc = sim.station, sim.scenario
    limits = command_limits(station.plant, station.arms, sc)
    return limit_violations(sim.logs()["desired"].data(), limits, sc.control_period)


def compute_metrics(sim, wall_time_s: float, duration: float) -> dict:
    """The `--json` record of a run (its keys: docs/metrics.md)."""
    sc, station = sim.scenario, sim.station
    plant = station.plant
    logs = sim.logs()
    t = logs["state"].sample_times()
    x = logs["state"].data()
    nq = plant.num_positions()
    ee = sim.ee_positions()
    goals = {"left": np.asarray(sc.goal_left), "right": np.asarray(sc.goal_right)}
    err = {s: np.linalg.norm(ee[s] - goals[s], axis=1) for s in goals}
    tol = sc.goal_tolerance
    time_to_goal = {}
    for s, e in err.items():
        hit = np.flatnonzero(e < tol)
        time_to_goal[s] = float(t[hit[0]]) if hit.size else None
    reached = {s: bool(err[s][-1] < tol) for s in err}
    n_updates = int(round(duration / sc.control_period))
    if all(time_to_goal[s] is not None for s in time_to_goal):
        iterations = int(np.ceil(max(time_to_goal.values()) / sc.control_period - 1e-9))
    else:
        iterations = n_updates
    d = logs["min_distance"].data()[0]
    # Samples (clearance monitor) and updates (a law's SceneGraph path) where SceneGraph's distance query
    # threw and Section 3.1's capsule distance stood in.
    fallbacks = {"clearance_monitor": int(logs["min_distance"].data()[1].sum())}
    if "telemetry" in logs:
        from systems.apf_common import TELEMETRY
        fallbacks["law"] = int(logs["telemetry"].data()[TELEMETRY.index("distance_fallback")].sum())
    tau = logs["torque"].data()
    step_us = None
    steps = update_times_us(logs)
    if steps is not None and steps.shape[1]:
        wall, cpu = steps
        step_us = {"median": _round(np.median(wall), 2), "p99": _round(np.percentile(wall, 99), 2),
                   "max": _round(wall.max(), 2), "max_cpu": _round(cpu.max(), 2)}
    min_d = float(d.min())
    return {
        "scenario": sc.description or "custom",
        "method": sc.method,
        "seed": sc.seed,
        "sim_time_s": _round(t[-1]),
        "wall_time_s": _round(wall_time_s, 4),
        "safety_distance_m": sc.safety_distance,
        "min_distance_m": _round(min_d),
        "distance_fallbacks": fallbacks,
        "final_distance_m": _round(d[-1]),
        "start_distance_m": _round(d[0]),
        "collided": bool(min_d < 0.0),
        # From a start inside d, a law can only be asked not to come closer than it started.
        "safety_violated": bool(min_d < min(sc.safety_distance, d[0]) - 1e-3),
        "goal_tolerance_m": tol,
        "goal_error_m": {s: _round(err[s][-1]) for s in err},
        "reached": reached,
        "time_to_goal_s": time_to_goal,
        "iterations": iterations,
        "controller_step_us": step_us,
        "thread_switches": sim.switches,
        "planning_time_s": None,  # vp_apf_plus's, from its plan_status (`_law_summary`)
        "plan_latency": None,
        "plans_over_budget": None,
        "longest_plan_s": None,
        "qp_failure_steps": (sim.controller.qp_failure_steps(sim.controller.GetMyContextFromRoot(
            sim.simulator.get_context())) if hasattr(sim.controller, "qp_failure_steps") else None),
        "backend": getattr(sim.controller, "backend", None),
        "backend_reason": getattr(sim.controller, "backend_reason", None),
        "kernels": _kernels(sim.controller),
        **_law_summary(sim),
        **_realtime(sim),
        "command_filter": sc.command_filter,
        "command_limit_violations": command_limit_violations(sim),
        "max_joint_speed_rad_s": _round(np.abs(x[nq:]).max()),
        "max_joint_torque_nm": _round(np.abs(tau).max()),
        **pid_stability(sim, t, x[:nq]),
    }
