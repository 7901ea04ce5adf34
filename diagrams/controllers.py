"""Plug the scenario's method into the station: each method's system reads the plant state (and, for
the avoidance laws, SceneGraph's query object) and drives the station's `desired_state`."""

from __future__ import annotations

import numpy as np
from pydrake.systems.primitives import ConstantVectorSource

from diagrams.scenario import Scenario, ScenarioError
from diagrams.station import DualArmStation


def add_controller(builder, station: DualArmStation, scenario: Scenario, goal_q=None):
    """Add the system of `scenario.method` and connect it; returns it (None for `hold`)."""
    nv = station.plant.num_velocities()
    if scenario.method == "hold":
        # Desired state = initial state: plant, PIDs and gravity alone (the cost floor of a run).
        hold = builder.AddNamedSystem("hold", ConstantVectorSource(np.r_[station.q0, np.zeros(nv)]))
        builder.Connect(hold.get_output_port(), station.desired_state_input)
        return None
    raise ScenarioError(f"method {scenario.method!r} is not implemented")
