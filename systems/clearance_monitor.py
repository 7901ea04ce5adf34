"""ArmClearanceMonitor: the minimum signed distance between the two arms, from SceneGraph."""

from __future__ import annotations

import math

import numpy as np
from pydrake.geometry import Capsule, Role
from pydrake.systems.framework import LeafSystem

from systems.kernels.chain import capsule_ends
from systems.kernels.segment import segment_closest


def candidate_pairs(inspector, arm_geometry=None) -> list[tuple]:
    """Every pair of proximity geometries SceneGraph's signed-distance query considers (not filtered),
    restricted to `arm_geometry` where given."""
    ids = sorted(inspector.GetAllGeometryIds(Role.kProximity), key=lambda g: g.get_value())
    if arm_geometry is not None:
        ids = [g for g in ids if g in arm_geometry]
    return [(a, b) for i, a in enumerate(ids) for b in ids[i + 1:] if not inspector.CollisionFiltered(a, b)]


def failing_pairs(query, inspector, pairs) -> list[str]:
    """The names of the pairs whose signed distance SceneGraph cannot compute now (it throws)."""
    out = []
    for a, b in pairs:
        try:
            query.ComputeSignedDistancePairClosestPoints(a, b)
        except RuntimeError:
            out.append(f"{inspector.GetName(a)} – {inspector.GetName(b)}")
    return out


class ArmClearanceMonitor(LeafSystem):
    """Reports the min over all unfiltered geometry pairs of the signed distance [m].

    The station filters every pair inside one arm, so on a robot whose only collision geometry is
    the arms' every pair SceneGraph still reports is one left-arm geometry against one right-arm
    geometry. Where other geometry exists (a torso or a table with collision shapes), pass the arms'
    geometry ids as `arm_geometry` and only pairs with both ids in it count.

    SceneGraph's capsule–capsule distance (FCL's GJK/EPA) can throw for touching capsules that lie in
    one plane (Drake issue 18704). Then this sample is Section 3.1's exact segment distance between the
    capsules' axes minus their radii, over the same pairs, and the output's second entry is 1. Where a
    shape is not a capsule there is no such fallback and the error names the failing pairs and the time.

    Input ports: `query_object` (SceneGraph's). Output ports: `min_distance` (2: the distance, and 1.0
    where the sample came from the fallback, else 0.0).
    The output is meant to be sampled (by a logger's publish period), never per integrator stage.
    """

    def __init__(self, inspector, max_distance: float = np.inf, arm_geometry=None):
        super().__init__()
        self._max_distance = float(max_distance)
        self._arm_geometry = None if arm_geometry is None else frozenset(arm_geometry)
        self._inspector = inspector
        self._pairs = candidate_pairs(inspector, self._arm_geometry)
        # Each geometry's capsule (radius, half length), None for other shapes: the fallback's data.
        capsules = {}
        for pair in self._pairs:
            for g in pair:
                shape = inspector.GetShape(g)
                capsules[g] = (shape.radius(), 0.5 * shape.length()) if isinstance(shape, Capsule) else None
        self._capsules = capsules
        self._query_port = self.DeclareAbstractInputPort("query_object", self._query_model())
        self.DeclareVectorOutputPort("min_distance", 2, self._calc_min_distance)

    @staticmethod
    def _query_model():
        from pydrake.common.value import AbstractValue
        from pydrake.geometry import QueryObject
        return AbstractValue.Make(QueryObject())

    def _calc_min_distance(self, context, output):
        query = self._query_port.Eval(context)
        try:
            pairs = query.ComputeSignedDistancePairwiseClosestPoints(self._max_distance)
        except RuntimeError as e:
            output.SetAtIndex(0, self.section_3_1_distance(query, context, e))
            output.SetAtIndex(1, 1.0)
            return
        if self._arm_geometry is not None:
            arms = self._arm_geometry
            pairs = [p for p in pairs if p.id_A in arms and p.id_B in arms]
        output.SetAtIndex(0, min([p.distance for p in pairs], default=self._max_distance))
        output.SetAtIndex(1, 0.0)

    def section_3_1_distance(self, query, context, error: Exception) -> float:
        """The min signed distance over the pairs from Section 3.1 (capsules only)."""
        best = self._max_distance
        for a, b in self._pairs:
            ca, cb = self._capsules[a], self._capsules[b]
            if ca is None or cb is None:
                names = ", ".join(failing_pairs(query, self._inspector, self._pairs)) or "unknown"
                raise RuntimeError(f"SceneGraph's signed distance failed at t = {context.get_time():.4f} s "
                                   f"(pairs {names}), and only capsules have an exact fallback: "
                                   f"{str(error).strip().splitlines()[-1].strip()}") from None
            ends = np.zeros((2, 2, 3))
            for e, (g, (_, h)) in enumerate(((a, ca), (b, cb))):
                capsule_ends(query.GetPoseInWorld(g).GetAsMatrix4(), h, ends[e])
            axis_distance = segment_closest(ends[0, 0], ends[0, 1], ends[1, 0], ends[1, 1])[0]
            best = min(best, axis_distance - ca[0] - cb[0])
        return best if math.isfinite(best) else self._max_distance
