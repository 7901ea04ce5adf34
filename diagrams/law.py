"""Put a potential-field law into a diagram of your own: `add_avoidance_law`.

    law, ports = add_avoidance_law(builder, plant=plant, scene_graph=scene_graph, method="vp_apf",
                                   goals=[[0.5, 0.35, -0.3], [0.5, -0.35, -0.3]], safety_distance=0.1, q0=q0)
    builder.Connect(ports["desired_state"], my_joint_controller.get_input_port_desired_state())

The plant must be finalized and hold the two arms: each the chain of single-DOF joints from its base
frame (empty: the world) to its end-effector frame in its model instance (one instance may hold both;
see `Scenario`'s fields of the same names). vp_apf_plus plans on a SceneGraphCollisionChecker of the
same robot: pass one as `collision_checker` (`diagrams.diffik_qp.make_collision_checker(scenario)`
builds it from a Scenario whose `robot` is the model file).
"""

from __future__ import annotations

import numpy as np

from diagrams.scenario import Scenario
from diagrams.station import arm_handles, filter_all_but_inter_arm_pairs
from systems.apf_common import add_law_outputs

LAWS = ("t_apf", "vp_apf", "vp_apf_plus")


def add_avoidance_law(builder, *, plant, scene_graph, method: str = "vp_apf", goals, safety_distance: float,
                      q0, params=None, left_model: str = "left", right_model: str = "right",
                      ee_frame: str = "", left_ee_frame: str = "", right_ee_frame: str = "",
                      left_base_frame: str = "", right_base_frame: str = "", control_period: float = 0.005,
                      goal_tolerance: float = 0.005, seed: int = 0, collision_checker=None, name: str | None = None):
    """Add `method`'s LeafSystem to `builder`, connected to the plant's state and SceneGraph's query
    object; returns (law, {output name: OutputPort}).

    Args:
        builder: the DiagramBuilder that holds `plant` and `scene_graph`.
        plant, scene_graph: a finalized MultibodyPlant and its SceneGraph.
        method: t_apf, vp_apf or vp_apf_plus.
        goals: (2, 3) the left and right end-effector goals [m] in the world frame.
        safety_distance: d [m]; q0: the plant's initial positions (the law's first desired state).
        params: the method's parameters (`TApfParams`, `VpApfParams`, `VpApfPlusParams`; None: the defaults).
        left_model, right_model, ee_frame, left_ee_frame, right_ee_frame, left_base_frame,
            right_base_frame: the arms, as `Scenario`'s fields of the same names.
        collision_checker: vp_apf_plus's planner's SceneGraphCollisionChecker of the same robot, with the
            arms' own pairs filtered (`make_collision_checker` does both); the other laws take none.
    Every geometry pair inside one arm is filtered in SceneGraph (each arm is the other's obstacle).

    Ports of the returned dict: `desired_state` ([q; v] for the joint controller, the plant's order),
    `telemetry` (`systems.apf_common.TELEMETRY`). The law has inputs `estimated_state` and
    `query_object`, connected here.
    """
    from systems.apf_params import TApfParams, VpApfParams, VpApfPlusParams
    from systems.t_apf import TApfController
    from systems.vp_apf import VpApfController
    from systems.vp_apf_plus import VpApfPlusController
    if method not in LAWS:
        raise ValueError(f"method must be one of {', '.join(LAWS)}, got {method!r}")
    if (method == "vp_apf_plus") != (collision_checker is not None):
        raise ValueError("vp_apf_plus, and only it, takes a collision_checker (its planner's)")
    which = Scenario(left_model=left_model, right_model=right_model, ee_frame=ee_frame, left_ee_frame=left_ee_frame,
                     right_ee_frame=right_ee_frame, left_base_frame=left_base_frame, right_base_frame=right_base_frame)
    arms = arm_handles(plant, which)
    filter_all_but_inter_arm_pairs(plant, scene_graph, arms)
    cls, default = {"t_apf": (TApfController, TApfParams), "vp_apf": (VpApfController, VpApfParams),
                    "vp_apf_plus": (VpApfPlusController, VpApfPlusParams)}[method]
    params = params or default()
    extra = {} if method == "t_apf" else {"seed": seed}
    if method == "vp_apf_plus":
        from systems.dual_arm_planner import DualArmPlanner
        extra["planner"] = DualArmPlanner(checker=collision_checker, arms=arm_handles(collision_checker.plant(), which),
                                          safety_distance=safety_distance, margin=params.plan_margin,
                                          joint_margin=params.limit_band, ik_iterations=params.ik_iterations)
    law = cls(plant=plant, arms=arms, goals=np.asarray(goals, dtype=float), safety_distance=safety_distance,
              control_period=control_period, goal_tolerance=goal_tolerance, q0=np.asarray(q0, dtype=float),
              params=params, inspector=scene_graph.model_inspector(), **extra)
    builder.AddNamedSystem(name or method, law)
    law.compile_kernels()
    builder.Connect(plant.get_state_output_port(), law.GetInputPort("estimated_state"))
    builder.Connect(scene_graph.get_query_output_port(), law.GetInputPort("query_object"))
    return law, add_law_outputs(builder, law)
