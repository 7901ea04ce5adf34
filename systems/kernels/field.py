"""The potential field the three laws share, written once: the attraction (Eq 10, Eq 18), the
repulsion at every repelling pair (Eq 12, Eq 19–20 with Eq 15–17's goal-distance factor) mapped
into joint space (Eq 14's Jᵀ, Eq 21–22's damped J⁺), Algorithm 1's stall test and the arms' modes.

The laws differ only in three choices, which they pass in: the coefficients of the repulsion
(T-APF: c1 = η, c2 = 0; VP-APF: `goal_distance_coefficients`), the mapping (`TRANSPOSE` or `PINV`),
and what vp_apf_plus adds around the same per-pair loop (`pair_repulsions`)."""

from __future__ import annotations

import math

import numpy as np

from systems.kernels import jit
from systems.kernels.layout import MODE_FREE, MODE_REACHED, MODE_REPULSING
from systems.kernels.linalg import add_damped_pinv, add_transpose, norm

TRANSPOSE, PINV = 0, 1  # the mapping of a Cartesian force or speed into joint space: Eq 14, Eq 21–22


@jit
def attraction_speed(e, zeta, p0):
    """Eq 18, saturated (Algorithm 2): v_att = ζ e inside p0, ζ p0 e/‖e‖ outside."""
    en = norm(e)
    return zeta * e if en < p0 else zeta * p0 * e / en


@jit
def goal_distance_coefficients(en, eta, n, cap):
    """Eq 20 (from Eq 15–17's goal-distance factor) as v_rep1 + v_rep2 = a (c1/ρ² + c2 a):
    c1 = η gⁿ, c2 = (n/2) η gⁿ⁻¹, with the goal distance g = min(‖e‖, cap) (Algorithm 2's
    lf0 = min(‖e‖, p0))."""
    g = min(en, cap)
    return eta * g ** n, (0.5 * n * eta * g ** (n - 1.0) if g > 0.0 else 0.0)


@jit
def repulsion_magnitude(rho, w, c1, c2, floor, p1):
    """Eq 19–20 (Eq 12 with c2 = 0): w a (c1/ρ² + c2 a), a = 1/ρ − 1/p1 (≥ 0), ρ ≥ floor > 0."""
    rho = max(rho, floor)
    a = max(1.0 / rho - 1.0 / p1, 0.0)
    return w * a * (c1 / (rho * rho) + c2 * a)


@jit
def select_pairs(dist, band):
    """Which pairs repel, and their weights: those within `band` of the closest pair's distance,
    w = 1 − (d_i − d_min)/band (0: the single closest pair, Eq 19's p_j; inf: all, w = 1)."""
    d_min = dist.min()
    keep, weights = np.empty(len(dist), np.int64), np.empty(len(dist))
    m = 0
    for i in range(len(dist)):
        if band == 0.0:
            if dist[i] == d_min and m == 0:
                keep[m], weights[m] = i, 1.0
                m += 1
        elif band == math.inf:
            keep[m], weights[m] = i, 1.0
            m += 1
        elif dist[i] < d_min + band:
            keep[m], weights[m] = i, 1.0 - (dist[i] - d_min) / band
            m += 1
    return d_min, keep[:m], weights[:m]


@jit
def witness_jacobian_into(J, J_E, p_E, k, p, mask_row):
    """J = J_v at point p of arm k, by the rigid-body shift of its end-effector's Jacobian:
    J_v(p) = (J_v(E) − [p − p_E]× J_ω) ⊙ mask, mask the joints that move p's body."""
    r0, r1, r2 = p[0] - p_E[k, 0], p[1] - p_E[k, 1], p[2] - p_E[k, 2]
    for j in range(J_E.shape[2]):
        if mask_row[j] > 0.0:
            w0, w1, w2 = J_E[k, 0, j], J_E[k, 1, j], J_E[k, 2, j]     # J_ω's column; r × it:
            J[0, j] = J_E[k, 3, j] - (r1 * w2 - r2 * w1)
            J[1, j] = J_E[k, 4, j] - (r2 * w0 - r0 * w2)
            J[2, j] = J_E[k, 5, j] - (r0 * w1 - r1 * w0)
        else:
            J[0, j] = J[1, j] = J[2, j] = 0.0


@jit
def pair_repulsions(g, mask, keep, weights, c_left, c_right, d, floor, p1):
    """The repulsion at every repelling pair (Eq 12 / Eq 19–20), the one per-pair loop of all laws:
    for kept pair t of the step's `Geometry` g (`select_pairs`), row t is its left witness and row m + t
    its right one, with
         J_w[r]  the witness's translational Jacobian (`witness_jacobian_into`),
         s[r]    the repulsion's magnitude, from that arm's coefficients (c1, c2) = c_left / c_right,
         V_w[r]  s n̂ at the left witness, −s n̂ at the right one (each arm pushed from the other).
    Returns (J_w, V_w, s, closest): closest the first kept pair at the smallest distance (−1: none)."""
    m, nv = len(keep), g.J_E.shape[2]
    J_w, V_w, s = np.zeros((2 * m, 3, nv)), np.zeros((2 * m, 3)), np.zeros(2 * m)
    closest = -1
    d_min = g.dist.min() if len(g.dist) else math.inf
    for t in range(m):
        i = keep[t]
        if closest < 0 and g.dist[i] == d_min:
            closest = t
        s[t] = repulsion_magnitude(g.dist[i] - d, weights[t], c_left[0], c_left[1], floor, p1)
        s[m + t] = repulsion_magnitude(g.dist[i] - d, weights[t], c_right[0], c_right[1], floor, p1)
        witness_jacobian_into(J_w[t], g.J_E, g.p_E, 0, g.p_l[i], mask[g.row_l[i]])
        witness_jacobian_into(J_w[m + t], g.J_E, g.p_E, 1, g.p_r[i], mask[g.row_r[i]])
        for c in range(3):
            V_w[t, c], V_w[m + t, c] = s[t] * g.n_l[i, c], -s[m + t] * g.n_l[i, c]
    return J_w, V_w, s, closest


@jit
def map_into(qd, J, v, mapping, k):
    """q̇ += the joint speeds of Cartesian v at a point of Jacobian J: k Jᵀ v (T-APF: the total force
    of Eq 13–14 mapped through the transpose, k the gain) or J⁺ v (Eq 21–22, k the damping λ of the
    least-squares inverse)."""
    if mapping == TRANSPOSE:
        add_transpose(qd, J, v, k)
    else:
        add_damped_pinv(qd, J, v, k)


@jit
def map_repulsions(qd, J_w, V_w, mapping, k):
    """Σ over the witnesses of `pair_repulsions`, left and right of each pair in turn (Eq 14 / Eq 22)."""
    m = len(V_w) // 2
    for t in range(m):
        map_into(qd, J_w[t], V_w[t], mapping, k)
        map_into(qd, J_w[m + t], V_w[m + t], mapping, k)


@jit
def arm_modes(en, tol, repelling):
    """Each arm's mode for the telemetry: reached (within tol of its goal), repulsing or free."""
    modes = np.zeros(2)
    for k in range(2):
        modes[k] = MODE_REACHED if en[k] < tol else (MODE_REPULSING if repelling else MODE_FREE)
    return modes


@jit
def arm_speeds2(qd, arm_of_v):
    """‖q̇_k‖² of each arm's joints."""
    speed2 = np.zeros(2)
    for j in range(len(qd)):
        if arm_of_v[j] >= 0:
            speed2[arm_of_v[j]] += qd[j] * qd[j]
    return speed2


@jit
def stalled_arms(speed2, en, tol, stall_speed, disturbance_speed):
    """Algorithm 1's test: the arms (bit k: arm k) away from their goals (‖e‖ ≥ tol) whose command
    is slower than stall_speed, where the disturbance is on (0: none)."""
    bits = 0
    if disturbance_speed > 0.0:
        for k in range(2):
            if en[k] >= tol and speed2[k] < stall_speed * stall_speed:
                bits |= 1 << k
    return bits
