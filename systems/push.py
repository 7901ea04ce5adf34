"""PushSource: external forces on the arms' end-effectors (the scenario's `pushes`), as the plant's
`applied_spatial_force` input."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import Value
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce_
from pydrake.systems.framework import LeafSystem

_Force = ExternallyAppliedSpatialForce_[float]


class PushSource(LeafSystem):
    """Each push (body, point in the body, force in the world, start, duration) applied while
    start ≤ t < start + duration.

    .. pydrake_system::

        name: PushSource
        output_ports:
        - applied_spatial_force

    Args:
        pushes: (body_index, p_BoBq_B (3,), f_W (3,), start_s, duration_s) per push.
    """

    def __init__(self, pushes):
        super().__init__()
        self._pushes = tuple((b, np.asarray(p, dtype=float), np.asarray(f, dtype=float), float(t0), float(T))
                             for b, p, f, t0, T in pushes)
        self.DeclareAbstractOutputPort("applied_spatial_force", lambda: Value[list[_Force]]([]), self._calc)

    def _calc(self, context, output):
        t = context.get_time()
        forces = []
        for body, p_B, f_W, t0, T in self._pushes:
            if t0 <= t < t0 + T:
                F = _Force()
                F.body_index, F.p_BoBq_B, F.F_Bq_W = body, p_B, SpatialForce(np.zeros(3), f_W)
                forces.append(F)
        output.set_value(forces)
