"""Plug the scenario's method into the station: each method's system reads the plant state (and, for
the avoidance laws, SceneGraph's query object) and drives the station's `desired_state`."""

from __future__ import annotations

import numpy as np
from pydrake.systems.primitives import (ConstantVectorSource, DiscreteTimeDelay, LogVectorOutput, MatrixGain,
                                        ZeroOrderHold)

from diagrams.scenario import Scenario, ScenarioError
from diagrams.station import DualArmStation
from systems.apf_common import ApfLawBase, add_law_outputs
from systems.quintic import QuinticTrajectory
from systems.t_apf import TApfController
from systems.vp_apf import VpApfController


def add_controller(builder, station: DualArmStation, scenario: Scenario, goal_q=None, *, goals_input: bool = False):
    """Add the system of `scenario.method` and connect it; returns it (None for `hold`).

    goals_input: give a potential-field law a `goals` input port (left unconnected here: the caller
    connects its moving goals); otherwise the laws hold the scenario's goals."""
    nv = station.plant.num_velocities()
    if goals_input and scenario.method not in ("vp_apf", "t_apf", "vp_apf_plus"):
        raise ScenarioError(f"method {scenario.method} has no goals input (only the potential-field laws do)")
    if scenario.method == "hold":
        # Desired state = initial state: plant, PIDs and gravity alone (the cost floor of a run).
        hold = builder.AddNamedSystem("hold", ConstantVectorSource(np.r_[station.q0, np.zeros(nv)]))
        builder.Connect(hold.get_output_port(), station.desired_state_input)
        return None
    state = estimated_state(builder, station, scenario)
    if scenario.method == "diffik_qp":
        from diagrams.diffik_qp import add_diffik_qp
        glue = add_diffik_qp(builder, station, scenario, state=state)
        log_controller_outputs(builder, station, controller_outputs(builder, glue), scenario.control_period)
        return glue
    try:
        law = _make_law(station, scenario, goal_q, goals_input)
    except ValueError as e:  # a robot the law cannot drive, or a backend it cannot use
        raise ScenarioError(str(e)) from None
    builder.AddNamedSystem(scenario.method, law)
    if isinstance(law, ApfLawBase):
        law.compile_kernels()  # here, not inside any timed run
    if law.HasInputPort("estimated_state"):
        builder.Connect(state, law.GetInputPort("estimated_state"))
        builder.Connect(station.query_output, law.GetInputPort("query_object"))
    outputs = controller_outputs(builder, law)
    log_controller_outputs(builder, station, outputs, scenario.control_period)
    builder.Connect(filtered(builder, station, scenario, outputs["desired_state"]), station.desired_state_input)
    return law


def command_limits(plant, arms, scenario: Scenario):
    """The joints' limits a command must respect (`systems.command_filter.joint_limits`): the plant's,
    and each arm's jerk limits where the scenario's robot file publishes them."""
    from models.robot import dual_arm_spec, is_robot_file, load_robot
    from systems.command_filter import joint_limits
    jerk = {}
    if is_robot_file(scenario.robot):
        spec = dual_arm_spec(load_robot(scenario.robot))
        for arm in arms:
            limits = spec.arm_of(arm.name).jerk_limits
            if limits:
                jerk.update(zip(arm.q_indices.tolist(), limits))
    try:
        return joint_limits(plant, jerk)
    except ValueError as e:
        raise ScenarioError(str(e)) from None


def filtered(builder, station, scenario: Scenario, desired, offset: float | None = None):
    """`desired` (an output port of [q; v]), or with `command_filter: ruckig` the same command kept
    within the joints' limits (`systems.command_filter.JerkLimitedCommand`), updated `offset` after
    the law (default: the plant's step)."""
    if scenario.command_filter == "none":
        return desired
    from systems.command_filter import JerkLimitedCommand
    limits = command_limits(station.plant, station.arms, scenario)
    f = builder.AddNamedSystem("command_filter", JerkLimitedCommand(
        limits, station.q0, scenario.control_period,
        offset=scenario.plant_config.time_step if offset is None else offset))
    builder.Connect(desired, f.get_input_port())
    return f.get_output_port()


def estimated_state(builder, station: DualArmStation, scenario: Scenario):
    """The state the controller reads: the plant's, or with `state_delay_s` the plant's of that long
    ago (Drake's DiscreteTimeDelay at the plant's step), predicted forward by the delay where
    `state_prediction` (q + delay · v: a MatrixGain, no Python)."""
    if scenario.state_delay_s == 0.0:
        return station.state_output
    nq, nv = station.plant.num_positions(), station.plant.num_velocities()
    h = scenario.plant_config.time_step
    n = round(scenario.state_delay_s / h)
    # Sampled at the plant's step, read by an update at t before the sampler's own update at t (Drake
    # updates simultaneous events from the same state): one step of the delay is the sampling itself.
    delay = builder.AddNamedSystem("state_delay", ZeroOrderHold(h, nq + nv) if n == 1 else DiscreteTimeDelay(
        update_sec=h, delay_time_steps=n - 1, vector_size=nq + nv))
    builder.Connect(station.state_output, delay.get_input_port())
    if not scenario.state_prediction:
        return delay.get_output_port()
    predict = np.eye(nq + nv)
    predict[:nq, nq:] = scenario.state_delay_s * np.eye(nq, nv)  # q̇ = v (the laws' robots: revolute joints)
    predictor = builder.AddNamedSystem("state_predictor", MatrixGain(predict))
    builder.Connect(delay.get_output_port(), predictor.get_input_port())
    return predictor.get_output_port()


def controller_outputs(builder, system) -> dict:
    """{name: OutputPort} of a controller: the potential-field laws' one state split into its named
    parts (`add_law_outputs`), the other systems' own ports."""
    if isinstance(system, ApfLawBase):
        return add_law_outputs(builder, system)
    return {system.get_output_port(i).get_name(): system.get_output_port(i) for i in range(system.num_output_ports())}


# Controller output port -> the station's log of it (`Simulation.logs()` key).
_LOGGED = {"telemetry": "telemetry", "plan_status": "plan_status", "update_time_us": "update_time"}


def log_controller_outputs(builder, station: DualArmStation, outputs: dict, period: float) -> None:
    """Log every one of the controller's `outputs` (`controller_outputs`) in `_LOGGED`, every control
    period."""
    for port, key in _LOGGED.items():
        if port in outputs:
            station.loggers[key] = LogVectorOutput(outputs[port], builder, period)


def planner_worker_wanted(scenario: Scenario) -> bool:
    """Whether vp_apf_plus's plans are made in a worker process (`systems.planner_worker`): where the
    wall clock paces the run, so that no update waits for a plan."""
    return scenario.simulator_config.target_realtime_rate > 0.0


def _make_law(station: DualArmStation, scenario: Scenario, goal_q, goals_input: bool = False,
              planner_worker: bool | None = None):
    """The LeafSystem of an avoiding or trajectory method (the laws bind the station's geometry when
    built); `planner_worker`: vp_apf_plus plans in a worker process (None: `planner_worker_wanted`)."""
    goals = np.array([scenario.goal_left, scenario.goal_right])
    inspector = station.scene_graph.model_inspector()
    if scenario.method == "quintic":
        qf = station.q0.copy()
        for arm in station.arms:
            qf[arm.q_indices] = goal_q[arm.name]
        law = QuinticTrajectory(q0=station.q0, qf=qf, move_time=scenario.quintic_move_time,
                                control_period=scenario.control_period)
    elif scenario.method in ("vp_apf", "t_apf", "vp_apf_plus"):
        common = dict(plant=station.plant, arms=station.arms, goals=goals, safety_distance=scenario.safety_distance,
                      control_period=scenario.control_period, goal_tolerance=scenario.goal_tolerance, q0=station.q0,
                      params=getattr(scenario, scenario.method), inspector=inspector, goals_input=goals_input,
                      diagram=station.diagram, scene_graph=station.scene_graph)
        if scenario.method == "t_apf":
            law = TApfController(**common)
        elif scenario.method == "vp_apf":
            law = VpApfController(**common, seed=scenario.seed)
        else:
            from diagrams.diffik_qp import make_collision_checker
            from systems.dual_arm_planner import DualArmPlanner
            from systems.vp_apf_plus import VpApfPlusController
            P = scenario.vp_apf_plus
            checker, arms = make_collision_checker(scenario)
            planner = DualArmPlanner(checker=checker, arms=arms, safety_distance=scenario.safety_distance,
                                     margin=P.plan_margin, joint_margin=P.limit_band, ik_iterations=P.ik_iterations)
            worker = None
            if planner_worker if planner_worker is not None else planner_worker_wanted(scenario):
                from pydrake.common.yaml import yaml_dump_typed
                from systems.planner_worker import PlannerWorker, PlannerWorkerError
                try:
                    worker = PlannerWorker(yaml_dump_typed(scenario))
                except PlannerWorkerError as e:
                    raise ScenarioError(str(e)) from None
            law = VpApfPlusController(**common, seed=scenario.seed, planner=planner, planner_worker=worker)
    else:
        raise ScenarioError(f"unknown method {scenario.method!r}")
    return law
