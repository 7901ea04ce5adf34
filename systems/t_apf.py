"""TApfController: the traditional APF (Eq 9–14), forces through the Jacobian transpose (Khatib)."""

from __future__ import annotations

from systems.apf_common import ApfLawBase
from systems.apf_params import TApfParams
from systems.kernels.layout import TApfRecord
from systems.kernels.t_apf import T_APF


class TApfController(ApfLawBase):
    """The paper's baseline, with the same ports, geometry, pairs and clearance as `VpApfController`.

      Eq 10: F_a = ζ (p_goal − p_E)                      (proportional, not saturated)
      Eq 12: F_r = η (1/ρ − 1/p1) (1/ρ²) n̂,  ρ ≤ p1      (no goal-distance factor)
      Khatib: q̇ = k (J_Eᵀ F_a + Σ_pairs J_mᵀ F_r)        (transpose, not inverse; no disturbance)

    The same joint velocity and position limits apply (ApfLawBase).
    """

    def __init__(self, *, plant, arms, goals, safety_distance, control_period, goal_tolerance, q0,
                 params: TApfParams, inspector, goals_input: bool = False, diagram=None, scene_graph=None):
        params.validate()
        super().__init__(plant=plant, arms=arms, goals=goals, safety_distance=safety_distance,
                         influence_distance=params.p1, control_period=control_period,
                         goal_tolerance=goal_tolerance, q0=q0, backend=params.backend, inspector=inspector,
                         goals_input=goals_input, diagram=diagram, scene_graph=scene_graph)
        # Eq 9–14 (kernels.t_apf.t_apf_law):
        self._set_law(T_APF, TApfRecord(zeta=params.zeta, eta=params.eta, p1=params.p1, gain=params.transpose_gain,
                                        floor=params.clearance_floor, band=params.pair_band, d=self._d,
                                        tol=self._tol))
