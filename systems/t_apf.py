"""TApfController: the traditional APF (Eq 9–14), forces through the Jacobian transpose (Khatib)."""

from __future__ import annotations

import numpy as np

from systems.apf_common import ApfLawBase
from systems.apf_params import TApfParams


class TApfController(ApfLawBase):
    """The paper's baseline, with the same ports, geometry, pairs and clearance as `VpApfController`.

      Eq 10: F_a = ζ (p_goal − p_E)                      (proportional, not saturated)
      Eq 12: F_r = η (1/ρ − 1/p1) (1/ρ²) n̂,  ρ ≤ p1      (no goal-distance factor)
      Khatib: q̇ = k (J_Eᵀ F_a + Σ_pairs J_mᵀ F_r)        (transpose, not inverse; no disturbance)

    The same joint velocity and position limits apply (ApfLawBase).
    """

    def __init__(self, plant, arms, goals, safety_distance, control_period, goal_tolerance, q0,
                 params: TApfParams):
        params.validate()
        super().__init__(plant, arms, goals, safety_distance, params.p1, control_period, goal_tolerance, q0,
                         pair_band=params.pair_band, clearance_floor=params.clearance_floor)
        self._params = params

    def _attraction_gain(self, en):
        return self._params.zeta                                           # Eq 10: F_a = ζ e

    def _repulsion_coefficients(self, en):
        return self._params.eta, 0.0                                       # Eq 12: η (1/ρ − 1/p1)/ρ²

    def _map(self, J, F):
        return self._params.transpose_gain * (F.ravel() @ J.reshape(-1, J.shape[2]))  # Σ J_Eᵀ F_a + J_mᵀ F_r (Eq 14)
