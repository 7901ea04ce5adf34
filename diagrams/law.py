"""Put a potential-field law into a diagram of your own: `add_avoidance_law`.

    law, ports = add_avoidance_law(builder, plant=plant, scene_graph=scene_graph, method="vp_apf",
                                   goals=[[0.5, 0.35, -0.3], [0.5, -0.35, -0.3]], safety_distance=0.1, q0=q0)
    builder.Connect(ports["desired_state"], my_joint_controller.get_input_port_desired_state())

The plant must be finalized and hold the two arms as model instances (`left_model`, `right_model`), each
a serial chain of single-DOF joints from its base to the end-effector frame `ee_frame`.
"""

from __future__ import annotations

import numpy as np

from diagrams.scenario import Scenario
from diagrams.station import arm_handles, filter_all_but_inter_arm_pairs
from systems.apf_common import add_law_outputs

LAWS = ("t_apf", "vp_apf")


def add_avoidance_law(builder, *, plant, scene_graph, method: str = "vp_apf", goals, safety_distance: float,
                      q0, params=None, left_model: str = "left", right_model: str = "right",
                      ee_frame: str = "", control_period: float = 0.005, goal_tolerance: float = 0.005,
                      seed: int = 0, name: str | None = None):
    """Add `method`'s LeafSystem to `builder`, connected to the plant's state and SceneGraph's query
    object; returns (law, {output name: OutputPort}).

    Args:
        builder: the DiagramBuilder that holds `plant` and `scene_graph`.
        plant, scene_graph: a finalized MultibodyPlant and its SceneGraph.
        method: t_apf or vp_apf (vp_apf_plus plans on a collision checker of its own: use the station).
        goals: (2, 3) the left and right end-effector goals [m] in the world frame.
        safety_distance: d [m]; q0: the plant's initial positions (the law's first desired state).
        params: the method's parameters (`TApfParams`, `VpApfParams`; None: the defaults).
        left_model, right_model, ee_frame: the arms' model instances and end-effector frame.
    Every geometry pair inside one arm is filtered in SceneGraph (each arm is the other's obstacle).

    Ports of the returned dict: `desired_state` ([q; v] for the joint controller, the plant's order),
    `telemetry` (`systems.apf_common.TELEMETRY`). The law has inputs `estimated_state` and
    `query_object`, connected here.
    """
    from systems.apf_params import TApfParams, VpApfParams
    from systems.t_apf import TApfController
    from systems.vp_apf import VpApfController
    if method not in LAWS:
        raise ValueError(f"method must be one of {', '.join(LAWS)}, got {method!r}")
    arms = arm_handles(plant, Scenario(left_model=left_model, right_model=right_model, ee_frame=ee_frame))
    filter_all_but_inter_arm_pairs(plant, scene_graph, arms)
    cls, default = (TApfController, TApfParams) if method == "t_apf" else (VpApfController, VpApfParams)
    extra = {} if method == "t_apf" else {"seed": seed}
    law = cls(plant=plant, arms=arms, goals=np.asarray(goals, dtype=float), safety_distance=safety_distance,
              control_period=control_period, goal_tolerance=goal_tolerance, q0=np.asarray(q0, dtype=float),
              params=params or default(), inspector=scene_graph.model_inspector(), **extra)
    builder.AddNamedSystem(name or method, law)
    law.compile_kernels()
    builder.Connect(plant.get_state_output_port(), law.GetInputPort("estimated_state"))
    builder.Connect(scene_graph.get_query_output_port(), law.GetInputPort("query_object"))
    return law, add_law_outputs(builder, law)
