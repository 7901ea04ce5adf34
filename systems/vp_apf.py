"""VpApfController: the paper's VP-APF law (Section 3.3, Eq 18–23, Algorithms 1–2) as a LeafSystem."""

from __future__ import annotations

import numpy as np

from systems.apf_common import (MODE_DISTURBED, MODE_FREE, MODE_REACHED, MODE_REPULSING, ApfLawBase,
                                damped_pinv_apply)
from systems.apf_params import VpApfParams


class VpApfController(ApfLawBase):
    """Speed-field APF with the improved (goal-distance-scaled) repulsion, both arms at once.

    For arm k with end-effector E, goal error e = p_goal − p_E and clearance ρ = ‖dj‖ − d to the
    other arm (Algorithm 2), in every control period:

      Eq 18 (read as Algorithm 2 implements it, saturated):
          v_att = ζ e              if ‖e‖ < p0
                = ζ p0 e / ‖e‖     otherwise
      Eq 19–20 (with Eq 17's exponents: ‖e‖^n in v_rep1 and n/2 in v_rep2), while ρ ≤ p1:
          v_rep1 = η (1/ρ − 1/p1) ‖e‖^n / ρ²
          v_rep2 = (n/2) η (1/ρ − 1/p1)² ‖e‖^(n−1)
          v_rep  = (v_rep1 + v_rep2) n̂,   n̂ the unit vector from the other arm's closest point
                                           to this arm's (away from the obstacle; Eq 19 as printed
                                           points towards it, see README)
      Eq 21–23:  q̇ = J_E⁺ v_att + J_m⁺ v_rep,  J⁺ the damped least-squares inverse (λ = `damping`),
                 J_m the translational Jacobian at this arm's closest point m.
      Algorithm 1: if ‖q̇‖ < stall_speed while ‖e‖ ≥ goal tolerance, add a random joint speed of size
                 `disturbance_speed` to joints 1–3 (seeded: the same seed gives the same run).

    The desired state integrates q̇ (limited to the joint velocity limits, direction kept, then to
    the position limits) at the control period. See `ApfLawBase` for ports and state.
    """

    def __init__(self, plant, arms, goals, safety_distance, control_period, goal_tolerance, q0,
                 params: VpApfParams, seed: int = 0):
        params.validate()
        super().__init__(plant, arms, goals, safety_distance, params.p1, control_period, goal_tolerance, q0)
        self._params = params
        self._seed = int(seed)
        self._step = 0

    def _update(self, context, discrete_state):
        self._step = int(round(context.get_time() / self._dt))
        super()._update(context, discrete_state)

    def _arm_velocity(self, k, e, J_E, rho, rep):
        P = self._params
        en = float(np.linalg.norm(e))
        v_att = P.zeta * (e if en < P.p0 else (P.p0 / en) * e)          # Eq 18, saturated
        qd = damped_pinv_apply(J_E, v_att, P.damping)                     # Eq 21
        v_rep = self._zero3
        mode = MODE_FREE
        if rep is not None:
            J_m, n_hat = rep
            r = max(rho, P.clearance_floor)
            a = 1.0 / r - 1.0 / P.p1
            v1 = P.eta * a * en ** P.n / (r * r)                          # Eq 20, v_rep1
            v2 = 0.5 * P.n * P.eta * a * a * en ** (P.n - 1.0) if en > 0 else 0.0   # Eq 20, v_rep2
            v_rep = (v1 + v2) * n_hat                                     # Eq 19
            qd = qd + damped_pinv_apply(J_m, v_rep, P.damping)            # Eq 22–23
            mode = MODE_REPULSING
        if en < self._tol:
            mode = MODE_REACHED
        elif P.disturbance_speed > 0 and np.linalg.norm(qd) < P.stall_speed:
            # Algorithm 1, step 6: escape a local minimum with a random disturbance on joints 1–3.
            rng = np.random.default_rng((self._seed, self._step, k))
            u = rng.normal(size=3)
            qd = qd.copy()
            qd[:3] += P.disturbance_speed * u / np.linalg.norm(u)
            mode = MODE_DISTURBED
        return qd, v_att, v_rep, mode
