"""The QP peer, `diffik_qp`: Drake's own DifferentialInverseKinematicsSystem (pydrake 1.51) with a
least-squares cost on both end-effectors' positions, joint centering, joint velocity limits and its
CollisionConstraint through a SceneGraphCollisionChecker over both arms. Only glue is written here."""

from __future__ import annotations

import logging

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.inverse_kinematics import DifferentialInverseKinematicsSystem as DiffIk
from pydrake.multibody.math import SpatialVelocity
from pydrake.planning import DofMask, JointLimits, RobotDiagramBuilder, SceneGraphCollisionChecker
from pydrake.systems.framework import BusValue
from pydrake.systems.primitives import ConstantValueSource, ConstantVectorSource, MatrixGain

from diagrams.drake_log import drake_info_hidden
from diagrams.scenario import Scenario
from diagrams.station import DualArmStation, load_dual_arm, selection
from systems.diffik_integrator import DiffIkIntegrator

POSITION_ONLY = np.array([0.0, 0.0, 0.0, 1.0, 1.0, 1.0])  # [rotation; translation] mask


def make_collision_checker(scenario: Scenario):
    """A SceneGraphCollisionChecker over both arms, with the station's filters (left-vs-right only)."""
    rb = RobotDiagramBuilder(time_step=0.0)
    arms = load_dual_arm(rb.plant(), rb.scene_graph(), scenario)
    model = rb.Build()
    with drake_info_hidden():
        checker = SceneGraphCollisionChecker(model=model, robot_model_instances=list(dict.fromkeys(a.instance for a in arms)),
                                             edge_step_size=0.05, env_collision_padding=0.0,
                                             self_collision_padding=0.0)
    return checker, arms


class _QpFailedCounted(logging.Filter):
    """Drops Drake's "QP failed to solve, returning zero velocity; the violated constraints were ..."
    warning, a line of a kilobyte or more at every update where the QP is infeasible (2000 lines in a
    10 s run that starts inside d). `DiffIkIntegrator` counts those updates (`qp_failure_steps`, in the
    run's JSON, the summary and the bench's table)."""

    def filter(self, record: logging.LogRecord) -> bool:
        return not record.getMessage().startswith("QP failed to solve")


_QP_FAILED = _QpFailedCounted()


def add_diffik_qp(builder, station: DualArmStation, scenario: Scenario, state=None) -> DiffIkIntegrator:
    log = logging.getLogger("drake")
    if _QP_FAILED not in log.filters:
        log.addFilter(_QP_FAILED)
    P = scenario.diffik_qp
    checker, arms = make_collision_checker(scenario)
    plant = checker.plant()
    ee = {f"{plant.GetModelInstanceName(a.instance)}::{a.ee_frame.name()}": a for a in arms}
    masks = {name: POSITION_ONLY for name in ee}
    recipe = DiffIk.Recipe()
    recipe.AddIngredient(DiffIk.LeastSquaresCost(DiffIk.LeastSquaresCost.Config(
        cartesian_qp_weight=P.cartesian_qp_weight, cartesian_axis_masks=masks)))
    recipe.AddIngredient(DiffIk.JointCenteringCost(DiffIk.JointCenteringCost.Config(
        posture_gain=P.posture_gain, cartesian_axis_masks=masks)))
    recipe.AddIngredient(DiffIk.CollisionConstraint(DiffIk.CollisionConstraint.Config(
        safety_distance=scenario.safety_distance + P.margin,
        influence_distance=scenario.safety_distance + P.margin + P.p1)))
    nq, nv = plant.num_positions(), plant.num_velocities()
    active = np.zeros(nv, dtype=bool)  # the arms' joints; held ones (fingers, a torso joint) stay put
    active[np.concatenate([a.v_indices for a in arms])] = True
    mask = DofMask(active.tolist())
    recipe.AddIngredient(DiffIk.JointVelocityLimitConstraint(DiffIk.JointVelocityLimitConstraint.Config(),
                                                             JointLimits(plant, mask)))
    dik = builder.AddNamedSystem("diffik_qp_solver", DiffIk(
        recipe, "world", checker, mask, scenario.control_period, P.k_vx,
        SpatialVelocity(np.full(3, 10.0), np.full(3, P.max_speed))))
    bus = BusValue()
    for name, goal in zip(ee, (scenario.goal_left, scenario.goal_right)):
        bus.Set(name, AbstractValue.Make(RigidTransform(np.asarray(goal, dtype=float))))
    goals = builder.AddNamedSystem("diffik_qp_goals", ConstantValueSource(AbstractValue.Make(bus)))
    posture = builder.AddNamedSystem("diffik_qp_posture", ConstantVectorSource(station.q0))
    positions = builder.AddNamedSystem("diffik_qp_positions", MatrixGain(selection(np.arange(nq), nq + nv)))
    builder.Connect(station.state_output if state is None else state, positions.get_input_port())
    builder.Connect(positions.get_output_port(), dik.get_input_port_position())
    builder.Connect(posture.get_output_port(), dik.get_input_port_nominal_posture())
    builder.Connect(goals.get_output_port(), dik.get_input_port_desired_cartesian_poses())
    lower = np.concatenate([a.q_lower for a in station.arms])
    upper = np.concatenate([a.q_upper for a in station.arms])
    order = np.concatenate([a.q_indices for a in station.arms])
    q_lower, q_upper = station.q0.copy(), station.q0.copy()  # a held joint stays at its start
    q_lower[order], q_upper[order] = lower, upper
    glue = builder.AddNamedSystem("diffik_qp", DiffIkIntegrator(q0=station.q0, q_lower=q_lower, q_upper=q_upper,
                                                                  control_period=scenario.control_period))
    if active.all():
        builder.Connect(dik.get_output_port_commanded_velocity(), glue.get_input_port())
    else:  # the solver answers for the active joints only: the held ones get zero velocity
        spread = builder.AddNamedSystem("diffik_qp_active_joints", MatrixGain(selection(np.flatnonzero(active), nv).T))
        builder.Connect(dik.get_output_port_commanded_velocity(), spread.get_input_port())
        builder.Connect(spread.get_output_port(), glue.get_input_port())
    from diagrams.controllers import filtered
    builder.Connect(filtered(builder, station, scenario, glue.GetOutputPort("desired_state")), station.desired_state_input)
    return glue
