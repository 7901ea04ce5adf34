"""VpApfController: the paper's VP-APF law (Section 3.3, Eq 18–23, Algorithms 1–2) as a LeafSystem."""

from __future__ import annotations

from systems.apf_common import ApfLawBase
from systems.apf_params import VpApfParams
from systems.kernels.layout import VpApfRecord
from systems.kernels.vp_apf import VP_APF


class VpApfController(ApfLawBase):
    """Speed-field APF with the improved (goal-distance-scaled) repulsion, both arms at once.

    For arm k with end-effector E, goal error e = p_goal − p_E and, for each left-right pair inside
    the influence distance, clearance ρ = ‖dj‖ − d (Algorithm 2), in every control period:

      Eq 18 (read as Algorithm 2 implements it, saturated):
          v_att = ζ e              if ‖e‖ < p0
                = ζ p0 e / ‖e‖     otherwise
      Eq 19–20 (with Eq 17's exponents: g^n in v_rep1 and n/2 in v_rep2), while ρ ≤ p1:
          v_rep1 = η (1/ρ − 1/p1) g^n / ρ²
          v_rep2 = (n/2) η (1/ρ − 1/p1)² g^(n−1)
          v_rep  = (v_rep1 + v_rep2) n̂,   n̂ the unit vector from the other arm's witness point to
                                           this arm's (away from the obstacle; Eq 19 as printed
                                           points towards it, docs/paper_to_code.md)
          with the goal distance g = min(‖e‖, goal_factor_cap): Algorithm 2 uses the saturated
          attraction step lf0 = min(‖e‖, p0) there (cap = p0, the default); cap = inf is Eq 20 as
          printed.
      Eq 21–23:  q̇ = J_E⁺ v_att + Σ_pairs J_m⁺ v_rep,  J⁺ the damped least-squares inverse
                 (λ = `damping`), J_m the translational Jacobian at this arm's witness point m.
      Algorithm 1: if ‖q̇‖ < stall_speed while ‖e‖ ≥ goal tolerance, add a random joint speed of size
                 `disturbance_speed` to joints 1–3.

    The law is `kernels.vp_apf.vp_apf_law` (compiled); Algorithm 1's test (`kernels.field.stalled_arms`)
    and its random speeds (`kernels.disturbance`, drawn from (seed, step, arm): `np.random.default_rng((seed,
    step, arm)).normal(size=3)`, so the same seed gives the same run) follow it in the same call. The desired
    state integrates q̇ (limited to the joint velocity limits, direction kept, then to the position
    limits) at the control period. See `ApfLawBase` for ports, state and the geometry backends.
    """

    def __init__(self, *, plant, arms, goals, safety_distance, control_period, goal_tolerance, q0,
                 params: VpApfParams, seed: int = 0, inspector, goals_input: bool = False, memory=None,
                 diagram=None, scene_graph=None):
        params.validate()
        super().__init__(plant=plant, arms=arms, goals=goals, safety_distance=safety_distance,
                         influence_distance=params.p1, control_period=control_period,
                         goal_tolerance=goal_tolerance, q0=q0, backend=params.backend, inspector=inspector,
                         goals_input=goals_input, memory=memory, diagram=diagram, scene_graph=scene_graph)
        self._P = params
        self._seed = int(seed)  # Algorithm 1's draws (and vp_apf_plus's plans) are made from it
        self._set_law(VP_APF, self._record(params), seed=seed)

    def _record(self, params: VpApfParams) -> VpApfRecord:
        """The law's parameter record (`kernels.layout`): Eq 18–23's and Algorithm 1's parameters."""
        return VpApfRecord(zeta=params.zeta, p0=params.p0, eta=params.eta, n=params.n, p1=params.p1,
                           cap=params.goal_factor_cap, damping=params.damping, floor=params.clearance_floor,
                           band=params.pair_band, d=self._d, tol=self._tol, stall_speed=params.stall_speed,
                           disturbance_speed=params.disturbance_speed)
