"""ArmClearanceMonitor: the minimum signed distance between the two arms, from SceneGraph."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem


class ArmClearanceMonitor(LeafSystem):
    """Reports min over all unfiltered geometry pairs of the signed distance [m].

    The station filters every pair inside one arm, so on a robot whose only collision geometry is
    the arms' every pair SceneGraph still reports is one left-arm geometry against one right-arm
    geometry. Where other geometry exists (a torso or a table with collision shapes), pass the arms'
    geometry ids as `arm_geometry` and only pairs with both ids in it count.

    Input ports: `query_object` (SceneGraph's). Output ports: `min_distance` (1).
    The output is meant to be sampled (by a logger's publish period), never per integrator stage.
    """

    def __init__(self, max_distance: float = np.inf, arm_geometry=None):
        super().__init__()
        self._max_distance = float(max_distance)
        self._arm_geometry = None if arm_geometry is None else frozenset(arm_geometry)
        self._query_port = self.DeclareAbstractInputPort("query_object", self._query_model())
        self.DeclareVectorOutputPort("min_distance", 1, self._calc_min_distance)

    @staticmethod
    def _query_model():
        from pydrake.common.value import AbstractValue
        from pydrake.geometry import QueryObject
        return AbstractValue.Make(QueryObject())

    def _calc_min_distance(self, context, output):
        query = self._query_port.Eval(context)
        pairs = query.ComputeSignedDistancePairwiseClosestPoints(self._max_distance)
        if self._arm_geometry is not None:
            arms = self._arm_geometry
            pairs = [p for p in pairs if p.id_A in arms and p.id_B in arms]
        output.SetAtIndex(0, min((p.distance for p in pairs), default=self._max_distance))
