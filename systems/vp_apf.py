"""VpApfController: the paper's VP-APF law (Section 3.3, Eq 18–23, Algorithms 1–2) as a LeafSystem."""

from __future__ import annotations

import numpy as np

from systems.apf_common import MODE_DISTURBED, ApfLawBase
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

    The desired state integrates q̇ (limited to the joint velocity limits, direction kept, then to
    the position limits) at the control period. See `ApfLawBase` for ports and state.
    """

    def __init__(self, plant, arms, goals, safety_distance, control_period, goal_tolerance, q0,
                 params: VpApfParams, seed: int = 0):
        params.validate()
        super().__init__(plant, arms, goals, safety_distance, params.p1, control_period, goal_tolerance, q0,
                         pair_band=params.pair_band, clearance_floor=params.clearance_floor)
        self._params = params
        self._seed = int(seed)
        self._l2 = params.damping ** 2

    def _attraction_gain(self, en):
        P = self._params
        return P.zeta if en < P.p0 else P.zeta * P.p0 / en                # Eq 18, saturated: v_att = gain·e

    def _repulsion_coefficients(self, en):
        # Eq 20 as v_rep1 + v_rep2 = a (c1/ρ² + c2 a), a = 1/ρ − 1/p1, with the goal distance
        # g = min(‖e‖, cap) (Algorithm 2: lf0 = min(‖e‖, p0)): c1 = η gⁿ, c2 = (n/2) η gⁿ⁻¹.
        P = self._params
        g = min(en, P.goal_factor_cap)
        return P.eta * g ** P.n, (0.5 * P.n * P.eta * g ** (P.n - 1.0) if g > 0.0 else 0.0)

    def _map(self, J, V):
        # Eq 21–23: Σ_rows J⁺ v with J⁺ v = Jᵀ (J Jᵀ + λ² I)⁻¹ v (as `damped_pinv_apply`); each 3×3
        # system in closed form on Python floats (adjugate over determinant; J Jᵀ + λ² I is symmetric
        # positive definite, det ≥ λ⁶): for a step's 2–20 rows cheaper than numpy.linalg.solve in the
        # closed loop (measured), then one product for the sum.
        l2 = self._l2
        y = []
        for ((a, b, c), (_, d, e), (_, _, f)), (v0, v1, v2) in zip((J @ J.transpose(0, 2, 1)).tolist(), V.tolist()):
            a += l2
            d += l2
            f += l2
            c00, c01, c02 = d * f - e * e, c * e - b * f, b * e - c * d
            c11, c12, c22 = a * f - c * c, b * c - a * e, a * d - b * b
            det = a * c00 + b * c01 + c * c02
            y += ((c00 * v0 + c01 * v1 + c02 * v2) / det, (c01 * v0 + c11 * v1 + c12 * v2) / det,
                  (c02 * v0 + c12 * v1 + c22 * v2) / det)
        return np.array(y) @ J.reshape(-1, J.shape[2])

    def _finish(self, k, qd, en, repulsing, context):
        P = self._params
        if en >= self._tol and P.disturbance_speed > 0 and qd @ qd < P.stall_speed * P.stall_speed:
            # Algorithm 1, step 6: escape a local minimum with a random disturbance on joints 1–3,
            # drawn from (seed, step, arm) so that a run is reproducible.
            step = int(round(context.get_time() / self._dt))
            u = np.random.default_rng((self._seed, step, k)).normal(size=3)
            qd = qd.copy()
            qd[:3] += P.disturbance_speed * u / np.linalg.norm(u)
            return qd, MODE_DISTURBED
        return super()._finish(k, qd, en, repulsing, context)
