"""What a Meshcat view or a recorded HTML replay of a run shows: the two arms in two colours, a marker
at each goal in its arm's colour, the arms' closest pair coloured by clearance (ClosestPairMarker),
and a camera that frames the robot. Meshcat binds to localhost only and is never needed headless."""

from __future__ import annotations

import numpy as np
from pydrake.geometry import (IllustrationProperties, MeshcatVisualizer, MeshcatVisualizerParams, Rgba, Role,
                              RoleAssign, Sphere)
from pydrake.math import RigidTransform

from diagrams.station import DualArmStation, arm_geometry_if_needed
from systems.closest_pair_marker import ClosestPairMarker

ARM_COLOURS = {"left": Rgba(0.15, 0.4, 0.85, 1.0), "right": Rgba(0.9, 0.45, 0.1, 1.0)}
FPS = 32  # the replay's frames per second (the visualizer's and the marker's publish rate)
GOAL_RADIUS = 0.03


def colour_arms(station: DualArmStation) -> None:
    """Give each arm's illustration geometry its arm's colour (SceneGraph's `phong/diffuse`), so that
    whatever colours the robot's files give, the two arms look different. Before the diagram is built."""
    plant, sg = station.plant, station.scene_graph
    inspector = sg.model_inspector()
    for arm in station.arms:
        for b in arm.body_indices:
            frame = plant.GetBodyFrameIdIfExists(b)
            if frame is None:
                continue
            for g in inspector.GetGeometries(frame, Role.kIllustration):
                props = IllustrationProperties(inspector.GetIllustrationProperties(g))  # a copy
                props.UpdateProperty("phong", "diffuse", ARM_COLOURS[arm.name])
                # Remove and assign anew (kReplace would warn about visualizers that do not exist yet).
                sg.RemoveRole(plant.get_source_id(), g, Role.kIllustration)
                sg.AssignRole(plant.get_source_id(), g, props, RoleAssign.kNew)


def frame_camera(meshcat, target, eye) -> None:
    """Point Meshcat's default camera from `eye` at `target` (world frame, z up). Meshcat's
    SetCameraPose sets the camera's scene-tree transform and properties, which a saved HTML replay keeps."""
    meshcat.SetCameraPose(np.asarray(eye, dtype=float), np.asarray(target, dtype=float))


def _influence_distance(scenario) -> float:
    """p1 of the scenario's method (VP-APF's for the methods that have none: hold, quintic)."""
    block = getattr(scenario, scenario.method, None)
    return float(getattr(block, "p1", scenario.vp_apf.p1))


def add_replay(builder, station: DualArmStation, scenario, meshcat) -> MeshcatVisualizer:
    """Add the visualizer and the closest-pair marker to `builder`; draw the goals and frame the camera.
    Returns the visualizer (whose recording `Simulation.run` starts and publishes)."""
    colour_arms(station)
    visualizer = MeshcatVisualizer.AddToBuilder(builder, station.query_output, meshcat,
                                                MeshcatVisualizerParams(publish_period=1 / FPS))
    marker = builder.AddNamedSystem("closest_pair_marker", ClosestPairMarker(
        meshcat, scenario.safety_distance, _influence_distance(scenario), period=1 / FPS,
        arm_geometry=arm_geometry_if_needed(station.plant, station.scene_graph, station.arms)))
    builder.Connect(station.query_output, marker.get_input_port())
    for arm, goal in zip(station.arms, (scenario.goal_left, scenario.goal_right)):
        c = ARM_COLOURS[arm.name]
        meshcat.SetObject(f"/goals/{arm.name}", Sphere(GOAL_RADIUS), Rgba(c.r(), c.g(), c.b(), 0.6))
        meshcat.SetTransform(f"/goals/{arm.name}", RigidTransform(np.asarray(goal, dtype=float)))
    target, eye = camera_framing(station, scenario)
    frame_camera(meshcat, target=target, eye=eye)
    return visualizer


CAMERA_FOV_DEG = 75.0  # Meshcat's default perspective camera's vertical field of view
VIEW_DIRECTION = np.array([1.0, -0.3, 0.4])  # from the front (+x), a little to the right and above


def camera_framing(station: DualArmStation, scenario, margin: float = 1.25):
    """(target, eye) of a camera that sees both arms at their start, both goals and the space between:
    the sphere around them (every arm body's origin at q0, each arm's base, the goals, grown by
    `margin`) fits in the field of view, looked at from the robot's front. Works for any robot."""
    plant = station.plant
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, station.q0)
    points = [np.asarray(g, dtype=float) for g in (scenario.goal_left, scenario.goal_right)]
    for arm in station.arms:
        points += [plant.EvalBodyPoseInWorld(ctx, plant.get_body(b)).translation() for b in arm.body_indices]
    points = np.array(points)
    center = 0.5 * (points.min(axis=0) + points.max(axis=0))
    radius = max(margin * np.linalg.norm(points - center, axis=1).max(), 0.1)
    distance = radius / np.sin(np.radians(CAMERA_FOV_DEG) / 2)
    return center, center + distance * VIEW_DIRECTION / np.linalg.norm(VIEW_DIRECTION)
