"""ClosestPairMarker: draws the two arms' current closest pair in Meshcat, coloured by clearance."""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Cylinder, QueryObject, Rgba, Sphere
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import LeafSystem

# The segment's colour by the pair's distance s: outside the influence band (s > d + p1), inside it
# (d ≤ s ≤ d + p1: the laws repel), inside the safety distance (s < d).
BANDS = ("outside_p1", "inside_p1", "inside_d")
BAND_COLOURS = {"outside_p1": Rgba(0.2, 0.75, 0.3, 1.0), "inside_p1": Rgba(0.95, 0.7, 0.1, 1.0),
                "inside_d": Rgba(0.9, 0.1, 0.1, 1.0)}
PATH = "/clearance/closest_pair"


def band(distance: float, safety_distance: float, influence_distance: float) -> str:
    """Which of BANDS a pair at `distance` is in."""
    if distance < safety_distance:
        return "inside_d"
    return "inside_p1" if distance <= safety_distance + influence_distance else "outside_p1"


def closest_pair(query, arm_geometry=None):
    """(distance, p_A, p_B): SceneGraph's closest left–right pair and its witness points in the
    world, or None where there is no pair (or SceneGraph's query fails: the run's clearance monitor
    reports that, the marker keeps its last frame)."""
    try:
        pairs = query.ComputeSignedDistancePairwiseClosestPoints(math.inf)
    except RuntimeError:
        return None
    if arm_geometry is not None:
        pairs = [p for p in pairs if p.id_A in arm_geometry and p.id_B in arm_geometry]
    if not pairs:
        return None
    p = min(pairs, key=lambda x: x.distance)
    p_A = query.GetPoseInWorld(p.id_A).multiply(p.p_ACa)
    p_B = query.GetPoseInWorld(p.id_B).multiply(p.p_BCb)
    return p.distance, p_A, p_B, p.nhat_BA_W


class ClosestPairMarker(LeafSystem):
    """Publishes, every `period` seconds, the closest pair of the arms as a segment between its
    witness points, in one of three colours (BANDS), to Meshcat — live, and into Meshcat's recording
    (transform, length as the `scale` property, and each colour's `visible` property, all with the
    publish time) so that a saved HTML replay shows it too.

    Input: `query_object` (SceneGraph's). No outputs and no state: what it draws is a function of the
    query alone.
    """

    def __init__(self, meshcat, safety_distance: float, influence_distance: float, period: float = 1 / 32,
                 arm_geometry=None, radius: float = 0.006):
        super().__init__()
        self._meshcat = meshcat
        self._d, self._p1 = float(safety_distance), float(influence_distance)
        self._arm_geometry = None if arm_geometry is None else frozenset(arm_geometry)
        self._query_port = self.DeclareAbstractInputPort("query_object", AbstractValue.Make(QueryObject()))
        # PATH is posed at the witness on A with +z towards B; per colour, `bar` is scaled along z to
        # the pair's length and holds a unit cylinder from z = 0 to 1; `a` and `b` mark the witnesses.
        for name in BANDS:
            colour = BAND_COLOURS[name]
            meshcat.SetObject(f"{PATH}/{name}/bar/segment", Cylinder(radius, 1.0), colour)
            meshcat.SetTransform(f"{PATH}/{name}/bar/segment", RigidTransform([0.0, 0.0, 0.5]))
            meshcat.SetObject(f"{PATH}/{name}/a", Sphere(2.0 * radius), colour)
            meshcat.SetObject(f"{PATH}/{name}/b", Sphere(2.0 * radius), colour)
        self.DeclarePeriodicPublishEvent(period_sec=period, offset_sec=0.0, publish=self._publish)
        self.DeclareForcedPublishEvent(self._publish)

    def segment(self, query):
        """(X_WS, length, band) of the segment to draw for `query`: S at the witness point on A with
        +z towards the one on B, or None where there is no pair (see `closest_pair`)."""
        found = closest_pair(query, self._arm_geometry)
        if found is None:
            return None
        distance, p_A, p_B, n = found
        u = p_B - p_A
        length = float(np.linalg.norm(u))
        if length < 1e-9:  # touching: any direction, zero length
            u = -n if np.all(np.isfinite(n)) else np.array([0.0, 0.0, 1.0])
        R = RotationMatrix.MakeFromOneVector(u / np.linalg.norm(u), 2)
        return RigidTransform(R, p_A), length, band(distance, self._d, self._p1)

    def _publish(self, context):
        drawn = self.segment(self._query_port.Eval(context))
        if drawn is None:
            return
        X, length, shown = drawn
        t, mc = context.get_time(), self._meshcat
        mc.SetTransform(PATH, X, t)
        for name in BANDS:
            mc.SetProperty(f"{PATH}/{name}", "visible", name == shown, t)
            mc.SetProperty(f"{PATH}/{name}/bar", "scale", [1.0, 1.0, max(length, 1e-6)], t)
            mc.SetTransform(f"{PATH}/{name}/b", RigidTransform([0.0, 0.0, length]), t)
