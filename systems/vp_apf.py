"""VpApfController: the paper's VP-APF law (Section 3.3, Eq 18–23, Algorithms 1–2) as a LeafSystem."""

from __future__ import annotations

import numpy as np

from systems import kernels, kernels_random
from systems.apf_common import ApfLawBase
from systems.apf_params import VpApfParams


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
                                           points towards it, see README)
          with the goal distance g = min(‖e‖, goal_factor_cap): Algorithm 2 uses the saturated
          attraction step lf0 = min(‖e‖, p0) there (cap = p0, the default); cap = inf is Eq 20 as
          printed.
      Eq 21–23:  q̇ = J_E⁺ v_att + Σ_pairs J_m⁺ v_rep,  J⁺ the damped least-squares inverse
                 (λ = `damping`), J_m the translational Jacobian at this arm's witness point m.
      Algorithm 1: if ‖q̇‖ < stall_speed while ‖e‖ ≥ goal tolerance, add a random joint speed of size
                 `disturbance_speed` to joints 1–3 (seeded: the same seed gives the same run).

    The law is `kernels.vp_apf_law` (compiled), Algorithm 1's test `kernels.stalled_arms` and its
    random speeds `_disturbance` (drawn here, for the arms the kernel says are stalled). The desired
    state integrates q̇ (limited to the joint velocity limits, direction kept, then to the position
    limits) at the control period. See `ApfLawBase` for ports, state and the geometry backends.
    """

    def __init__(self, plant, arms, goals, safety_distance, control_period, goal_tolerance, q0,
                 params: VpApfParams, seed: int = 0, *, inspector, goals_input: bool = False, memory=None):
        params.validate()
        super().__init__(plant, arms, goals, safety_distance, params.p1, control_period, goal_tolerance, q0,
                         backend=params.backend, inspector=inspector, goals_input=goals_input, memory=memory)
        self._P = params
        self._seed = int(seed)
        # Eq 18–23 (kernels.vp_apf_law), then Algorithm 1's test (kernels.stalled_arms):
        self._set_law(kernels.VP_APF, [params.zeta, params.p0, params.eta, params.n, params.p1, params.goal_factor_cap,
                                       params.damping, params.clearance_floor, params.pair_band, self._d, self._tol,
                                       params.stall_speed, params.disturbance_speed])
        self._first_three = np.array([a.v_indices[:3] for a in self._arms], dtype=np.int64)  # (2, 3)

    def _disturbance(self, context, stalled: int) -> np.ndarray:
        """Algorithm 1, step 6: escape a local minimum with a random joint speed of size
        `disturbance_speed` on joints 1–3 of each stalled arm k (bit k of `stalled`), drawn from
        (seed, step, arm) so that a run is reproducible: `np.random.default_rng((seed, step,
        arm)).normal(size=3)`, drawn compiled (`kernels_random`)."""
        step = int(round(context.get_time() / self._dt))
        return kernels_random.disturbance(self._seed, step, stalled, self._first_three, self._nv,
                                          self._P.disturbance_speed)
