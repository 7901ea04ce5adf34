"""The potential-field laws' per-step arithmetic, compiled with numba: written once, as plain loops.

Two halves, one contract. The *geometry* of one step is
  p_E (2, 3)          both end-effector positions in the world,
  J_E (2, 6, nv)      their spatial Jacobians [J_ω; J_v] (all nv columns: the other arm's are zero),
  the pairs           every left-right capsule pair within d + p1: distance (m,), n̂ (m, 3) from the
                      right witness to the left one, both witnesses p_l, p_r (m, 3) and their rows
                      (row_l, row_r: which collision geometry, so which joints move it, `mask`);
and either half makes it: `serial_chain_geometry` here (the compiled path: forward kinematics of each
arm's serial chain read from the MultibodyPlant, Section 3.1's segment distance over every capsule
pair), or Drake (the SceneGraph path, `ApfLawBase`: SceneGraph's signed distances, the plant's
Jacobians). The *laws* (`t_apf_law`, `vp_apf_law`, `vp_apf_plus_law`) read only that geometry, so
T-APF, VP-APF and `vp_apf_plus` exist once, whichever half measured the robot.

Hand-written, as the paper defines it: Section 3.1's segment distance (Eq 3–8), Eq 9–14 (T-APF),
Eq 18–23 (VP-APF). Everything else a robotics library would give (the chain's kinematics) is checked
against Drake's own answers when a law is built (`systems/serial_chain.py`).

`NUMBA_DISABLE_JIT=1` runs all of it as plain Python (tests, debugging, coverage). `cache=True`:
the machine code is kept in `__pycache__`, so only the first run on a checkout compiles.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

jit = njit(cache=True)

MODE_FREE, MODE_REPULSING, MODE_DISTURBED, MODE_REACHED = 0.0, 1.0, 2.0, 3.0
TELEMETRY_SIZE = 27  # the columns of apf_common.TELEMETRY; these two are read back here:
TEL_MODE, TEL_GOAL_ERROR = 20, 22  # mode_left (then _right), goal_error_left (then _right)
TEL_FALLBACK = 25  # distance_fallback: written by ApfLawBase's SceneGraph path, never by the kernels
TEL_UPDATE_TIME = 26  # update_time_us: written by the LeafSystem's update (a wall-clock timing), never here


# -- small vector helpers ---------------------------------------------------------------------------
@jit
def _dot(x, y):
    return x[0] * y[0] + x[1] * y[1] + x[2] * y[2]


@jit
def _sub(x, y):
    """x − y of two 3-vectors, as a tuple (no allocation)."""
    return (x[0] - y[0], x[1] - y[1], x[2] - y[2])


@jit
def add_transpose(qd, J, F, gain):
    """q̇ += gain Jᵀ F (Khatib's mapping of a Cartesian force, Eq 14)."""
    for c in range(J.shape[1]):
        qd[c] += gain * (J[0, c] * F[0] + J[1, c] * F[1] + J[2, c] * F[2])


@jit
def _norm(x):
    return math.sqrt(_dot(x, x))


@jit
def cholesky_solve3(a00, a10, a20, a11, a21, a22, b0, b1, b2):
    """x with A x = b for a symmetric positive definite 3×3 A (its lower triangle given), by its
    Cholesky factor A = L Lᵀ (forward then back substitution); scalars in, a tuple out."""
    l00 = math.sqrt(a00)
    l10 = a10 / l00
    l20 = a20 / l00
    l11 = math.sqrt(a11 - l10 * l10)
    l21 = (a21 - l20 * l10) / l11
    l22 = math.sqrt(a22 - l20 * l20 - l21 * l21)
    y0 = b0 / l00                                                # L y = b
    y1 = (b1 - l10 * y0) / l11
    y2 = (b2 - l20 * y0 - l21 * y1) / l22
    x2 = y2 / l22                                                # Lᵀ x = y
    x1 = (y1 - l21 * x2) / l11
    x0 = (y0 - l10 * x1 - l20 * x2) / l00
    return x0, x1, x2


@jit
def _compose_into(X_AC, X_AB, X_BC):
    """X_AC = X_AB X_BC for 4×4 poses, written into X_AC (plain loops: no temporaries)."""
    for i in range(3):
        for j in range(4):
            X_AC[i, j] = X_AB[i, 0] * X_BC[0, j] + X_AB[i, 1] * X_BC[1, j] + X_AB[i, 2] * X_BC[2, j]
        X_AC[i, 3] += X_AB[i, 3]
    X_AC[3, :3] = 0.0
    X_AC[3, 3] = 1.0


@jit
def _axis_rotation_into(X, axis, theta):
    """X = the rotation by theta about the unit axis (Rodrigues), as a 4×4 pose."""
    x, y, z = axis[0], axis[1], axis[2]
    c, s = math.cos(theta), math.sin(theta)
    t = 1.0 - c
    X[0, 0], X[0, 1], X[0, 2] = t * x * x + c, t * x * y - s * z, t * x * z + s * y
    X[1, 0], X[1, 1], X[1, 2] = t * x * y + s * z, t * y * y + c, t * y * z - s * x
    X[2, 0], X[2, 1], X[2, 2] = t * x * z - s * y, t * y * z + s * x, t * z * z + c
    X[:3, 3] = 0.0
    X[3, :3] = 0.0
    X[3, 3] = 1.0


@jit
def chain_kinematics(q, parent, q_index, X_PF, X_MC, axis, X_WB, a_W, o_W):
    """Forward kinematics of the chains' elements (a joint and the body it carries), parents first:
    X_WB = X_WP X_PF R(axis, q) X_MC (a weld: no R), and each revolute joint's axis a_W and origin
    o_W in the world (for its Jacobian column a × (p − o))."""
    X_WF, X_WM, R = np.empty((4, 4)), np.empty((4, 4)), np.empty((4, 4))
    for e in range(len(parent)):
        if parent[e] < 0:
            X_WF[:] = X_PF[e]
        else:
            _compose_into(X_WF, X_WB[parent[e]], X_PF[e])
        if q_index[e] >= 0:
            for i in range(3):
                a_W[e, i] = X_WF[i, 0] * axis[e, 0] + X_WF[i, 1] * axis[e, 1] + X_WF[i, 2] * axis[e, 2]
                o_W[e, i] = X_WF[i, 3]
            _axis_rotation_into(R, axis[e], q[q_index[e]])
            _compose_into(X_WM, X_WF, R)
            _compose_into(X_WB[e], X_WM, X_MC[e])
        else:
            _compose_into(X_WB[e], X_WF, X_MC[e])


@jit
def end_effector_jacobians(X_WB, a_W, o_W, v_index, ancestors, ee_element, p_BE, nv):
    """p_E (2, 3) and J_E (2, 6, nv) = [J_ω; J_v] of both end-effectors: column j of a revolute joint
    j that moves E is (a_j, a_j × (p_E − o_j))."""
    p_E = np.zeros((2, 3))
    J_E = np.zeros((2, 6, nv))
    for k in range(2):
        X = X_WB[ee_element[k]]
        for i in range(3):
            p_E[k, i] = X[i, 0] * p_BE[k, 0] + X[i, 1] * p_BE[k, 1] + X[i, 2] * p_BE[k, 2] + X[i, 3]
        for e in range(len(v_index)):
            if v_index[e] >= 0 and ancestors[ee_element[k], e]:
                a, j = a_W[e], v_index[e]
                r0, r1, r2 = p_E[k, 0] - o_W[e, 0], p_E[k, 1] - o_W[e, 1], p_E[k, 2] - o_W[e, 2]
                J_E[k, 0, j], J_E[k, 1, j], J_E[k, 2, j] = a[0], a[1], a[2]
                J_E[k, 3, j] = a[1] * r2 - a[2] * r1                           # a × (p_E − o)
                J_E[k, 4, j] = a[2] * r0 - a[0] * r2
                J_E[k, 5, j] = a[0] * r1 - a[1] * r0
    return p_E, J_E


@jit
def _gap(w, u, v, k1, k2):
    """‖MN‖ = ‖w + k1 u − k2 v‖ (Eq 5), w = A − C."""
    x, y, z = w[0] + k1 * u[0] - k2 * v[0], w[1] + k1 * u[1] - k2 * v[1], w[2] + k1 * u[2] - k2 * v[2]
    return math.sqrt(x * x + y * y + z * z)


@jit
def segment_closest(A, B, C, D):
    """Section 3.1: the closest points M = A + k1 (B − A), N = C + k2 (D − C) of segments AB, CD
    (Eq 3–4), minimising f = ‖MN‖² (Eq 5–7). Returns (‖MN‖, k1, k2).

    Case 1: the stationary point of Eq 8 when it lies inside both segments; otherwise the minimum
    lies on the border: cases 2–3, each end point against the other segment (its foot, clamped to
    the nearer end point). Parallel segments (Eq 8 singular) and points go straight to cases 2–3."""
    u, v, w = _sub(B, A), _sub(D, C), _sub(A, C)
    a, b, c, d, e = _dot(u, u), _dot(u, v), _dot(v, v), _dot(u, w), _dot(v, w)
    det = a * c - b * b                                                  # Eq 8's determinant
    if det > 1e-12 * max(a * c, 1e-300):
        k1, k2 = (b * e - c * d) / det, (a * e - b * d) / det            # case 1
        if 0.0 <= k1 <= 1.0 and 0.0 <= k2 <= 1.0:
            return _gap(w, u, v, k1, k2), k1, k2
    best, k1_best, k2_best = math.inf, 0.0, 0.0
    for k1 in (0.0, 1.0):                                                # A, B against CD
        k2 = min(max((e + k1 * b) / c, 0.0), 1.0) if c > 0.0 else 0.0
        dist = _gap(w, u, v, k1, k2)
        if dist < best:
            best, k1_best, k2_best = dist, k1, k2
    for k2 in (0.0, 1.0):                                                # C, D against AB
        k1 = min(max((k2 * b - d) / a, 0.0), 1.0) if a > 0.0 else 0.0
        dist = _gap(w, u, v, k1, k2)
        if dist < best:
            best, k1_best, k2_best = dist, k1, k2
    return best, k1_best, k2_best


@jit
def capsule_pairs(X_WB, cap_element, X_BG, radius, half_length, n_left, max_distance):
    """Every (left capsule, right capsule) pair within max_distance: (distance, n̂ from right to left,
    p_left, p_right, left capsule, right capsule), the witnesses on the surfaces along MN."""
    nc = len(cap_element)
    ends = np.zeros((nc, 2, 3))
    X = np.empty((4, 4))
    for i in range(nc):
        _compose_into(X, X_WB[cap_element[i]], X_BG[i])  # the capsule's axis is its frame's z
        for c in range(3):
            ends[i, 0, c] = X[c, 3] - half_length[i] * X[c, 2]
            ends[i, 1, c] = X[c, 3] + half_length[i] * X[c, 2]
    m_max = n_left * (nc - n_left)
    dist, n_l = np.zeros(m_max), np.zeros((m_max, 3))
    p_l, p_r = np.zeros((m_max, 3)), np.zeros((m_max, 3))
    left, right = np.zeros(m_max, np.int64), np.zeros(m_max, np.int64)
    m = 0
    for i in range(n_left):
        for j in range(n_left, nc):
            # Broad phase: the segments are at least ‖c_i − c_j‖ − h_i − h_j apart (c the midpoints).
            gap = 0.0
            for c in range(3):
                x = 0.5 * (ends[i, 0, c] + ends[i, 1, c] - ends[j, 0, c] - ends[j, 1, c])
                gap += x * x
            if math.sqrt(gap) - half_length[i] - half_length[j] - radius[i] - radius[j] > max_distance:
                continue
            axis_distance, k1, k2 = segment_closest(ends[i, 0], ends[i, 1], ends[j, 0], ends[j, 1])
            signed = axis_distance - radius[i] - radius[j]
            if signed > max_distance:
                continue
            for c in range(3):  # M = A + k1 (B − A), N = C + k2 (D − C); n̂ = MN / ‖MN‖ (right to left)
                M = ends[i, 0, c] + k1 * (ends[i, 1, c] - ends[i, 0, c])
                N = ends[j, 0, c] + k2 * (ends[j, 1, c] - ends[j, 0, c])
                n_l[m, c] = (M - N) / axis_distance if axis_distance > 1e-12 else (1.0 if c == 2 else 0.0)
                p_l[m, c] = M - radius[i] * n_l[m, c]
                p_r[m, c] = N + radius[j] * n_l[m, c]
            dist[m], left[m], right[m] = signed, i, j
            m += 1
    return dist[:m], n_l[:m], p_l[:m], p_r[:m], left[:m], right[:m]


@jit
def chain_tables(floats, ints):
    """`SerialChains`' named arrays, as views of its two packed buffers (`SerialChains.arrays`, in
    the order of its fields)."""
    ne, nc, n_left, nv = ints[0], ints[1], ints[2], ints[3]
    i = 4
    parent, q_index, v_index = ints[i:i + ne], ints[i + ne:i + 2 * ne], ints[i + 2 * ne:i + 3 * ne]
    i += 3 * ne
    ancestors = ints[i:i + ne * ne].reshape((ne, ne))
    i += ne * ne
    ee_element = ints[i:i + 2]
    cap_element, cap_row = ints[i + 2:i + 2 + nc], ints[i + 2 + nc:i + 2 + 2 * nc]
    j = 0
    X_PF = floats[j:j + 16 * ne].reshape((ne, 4, 4))
    X_MC = floats[j + 16 * ne:j + 32 * ne].reshape((ne, 4, 4))
    j += 32 * ne
    axis = floats[j:j + 3 * ne].reshape((ne, 3))
    p_BE = floats[j + 3 * ne:j + 3 * ne + 6].reshape((2, 3))
    j += 3 * ne + 6
    X_BG = floats[j:j + 16 * nc].reshape((nc, 4, 4))
    radius, half_length = floats[j + 16 * nc:j + 17 * nc], floats[j + 17 * nc:j + 18 * nc]
    return (parent, q_index, v_index, X_PF, X_MC, axis, ancestors, ee_element, p_BE, cap_element, cap_row, X_BG,
            radius, half_length, n_left, nv)


@jit
def serial_chain_geometry(q, chain, max_distance):
    """The compiled path's geometry of one step (module docstring): p_E, J_E and the pairs within
    max_distance, with their geometry rows; `chain` is `SerialChains.arrays`."""
    (parent, q_index, v_index, X_PF, X_MC, axis, ancestors, ee_element, p_BE, cap_element, cap_row, X_BG, radius,
     half_length, n_left, nv) = chain_tables(chain[0], chain[1])
    ne = len(parent)
    X_WB, a_W, o_W = np.zeros((ne, 4, 4)), np.zeros((ne, 3)), np.zeros((ne, 3))
    chain_kinematics(q, parent, q_index, X_PF, X_MC, axis, X_WB, a_W, o_W)
    p_E, J_E = end_effector_jacobians(X_WB, a_W, o_W, v_index, ancestors, ee_element, p_BE, nv)
    dist, n_l, p_l, p_r, left, right = capsule_pairs(X_WB, cap_element, X_BG, radius, half_length, n_left,
                                                     max_distance)
    return p_E, J_E, dist, n_l, p_l, p_r, cap_row[left], cap_row[right]


# -- what the laws share ------------------------------------------------------------------------------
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
def repulsion_speed(rho, w, c1, c2, floor, p1):
    """Eq 19–20 (Eq 12 with c2 = 0): w a (c1/ρ² + c2 a), a = 1/ρ − 1/p1 (≥ 0), ρ ≥ floor."""
    rho = max(rho, floor)
    a = max(1.0 / rho - 1.0 / p1, 0.0)
    return w * a * (c1 / (rho * rho) + c2 * a)


@jit
def gram_lower(J):
    """The lower triangle (a00, a10, a20, a11, a21, a22) of J Jᵀ for a 3 × n matrix, as scalars."""
    a00 = a10 = a20 = a11 = a21 = a22 = 0.0
    for c in range(J.shape[1]):
        a00 += J[0, c] * J[0, c]
        a10 += J[0, c] * J[1, c]
        a20 += J[0, c] * J[2, c]
        a11 += J[1, c] * J[1, c]
        a21 += J[1, c] * J[2, c]
        a22 += J[2, c] * J[2, c]
    return a00, a10, a20, a11, a21, a22


@jit
def gram(J):
    """J Jᵀ of a 3 × n matrix."""
    a00, a10, a20, a11, a21, a22 = gram_lower(J)
    return np.array(((a00, a10, a20), (a10, a11, a21), (a20, a21, a22)))


@jit
def add_damped_pinv(qd, J, v, damping, scale=1.0):
    """q̇ += J⁺ (scale v) with the damped least-squares inverse J⁺ = Jᵀ (J Jᵀ + λ² I)⁻¹ (Eq 21–22;
    finite at singular poses). This runs at every repelling witness, so J Jᵀ and its solve stay in
    scalars: a heap array per call cost more than the arithmetic."""
    a00, a10, a20, a11, a21, a22 = gram_lower(J)
    lam2 = damping * damping
    x0, x1, x2 = cholesky_solve3(a00 + lam2, a10, a20, a11 + lam2, a21, a22 + lam2,
                                 scale * v[0], scale * v[1], scale * v[2])
    for c in range(J.shape[1]):
        qd[c] += J[0, c] * x0 + J[1, c] * x1 + J[2, c] * x2


@jit
def vp_apf_attraction(e, zeta, p0):
    """Eq 18, saturated (Algorithm 2): v_att = ζ e inside p0, ζ p0 e/‖e‖ outside."""
    en = _norm(e)
    return zeta * e if en < p0 else zeta * p0 * e / en


@jit
def vp_apf_coefficients(en, eta, n, cap):
    """Eq 20 as v_rep1 + v_rep2 = a (c1/ρ² + c2 a): c1 = η gⁿ, c2 = (n/2) η gⁿ⁻¹, with the goal
    distance g = min(‖e‖, cap) (Algorithm 2's lf0 = min(‖e‖, p0))."""
    g = min(en, cap)
    return eta * g ** n, (0.5 * n * eta * g ** (n - 1.0) if g > 0.0 else 0.0)


@jit
def telemetry(tel, d_min, d, i, p_l, p_r, v_att, v_rep_l, v_rep_r, modes, en, m):
    """One row of the `telemetry` port (apf_common.TELEMETRY), i the closest pair (−1: none)."""
    tel[0], tel[1] = d_min, d_min - d
    tel[2:20] = 0.0
    if i >= 0:
        tel[2:5], tel[5:8] = p_l[i], p_r[i]
        tel[14:17], tel[17:20] = v_rep_l, v_rep_r
    tel[8:11], tel[11:14] = v_att[0], v_att[1]
    tel[TEL_MODE], tel[TEL_MODE + 1] = modes[0], modes[1]
    tel[TEL_GOAL_ERROR], tel[TEL_GOAL_ERROR + 1] = en[0], en[1]
    tel[24] = m


@jit
def command(desired, qd, arm_of_v, v_limit, q_lower, q_upper, dt, nq):
    """Limit q̇ to the joint velocity limits (per arm, direction kept; rarely active) and integrate it
    into the desired state [q; v] (in place), within the position limits."""
    for k in range(2):
        s = 1.0
        for j in range(len(qd)):
            if arm_of_v[j] == k:
                s = max(s, abs(qd[j]) / v_limit[j])
        if s > 1.0:
            for j in range(len(qd)):
                if arm_of_v[j] == k:
                    qd[j] /= s
    for j in range(nq):
        q_new = min(max(desired[j] + qd[j] * dt, q_lower[j]), q_upper[j])
        desired[nq + j] = (q_new - desired[j]) / dt
        desired[j] = q_new


@jit
def stalled(qd, arm_of_v, k, stall_speed):
    """Algorithm 1's test: ‖q̇_k‖ < stall_speed."""
    s = 0.0
    for j in range(len(qd)):
        if arm_of_v[j] == k:
            s += qd[j] * qd[j]
    return s < stall_speed * stall_speed


# -- the laws' constant tables and one update's entries ---------------------------------------------------
def pack_limits(arm_of_v, v_limit, q_lower, q_upper, dt, nq) -> tuple:
    """The joint limits as the kernels' `limits` tables: two flat buffers (floats, integers), which
    `limit_tables` unpacks."""
    floats = np.concatenate([[dt], v_limit, q_lower, q_upper]).astype(float)
    ints = np.concatenate([[nq, len(arm_of_v)], arm_of_v]).astype(np.int64)
    return floats, ints


@jit
def limit_tables(limits):
    """(arm of each v, velocity limits, q lower, q upper, dt, nq) from `pack_limits`' buffers (views)."""
    floats, ints = limits
    nq, nv = ints[0], ints[1]
    arm_of_v, v_limit = ints[2:2 + nv], floats[1:1 + nv]
    q_lower, q_upper = floats[1 + nv:1 + nv + nq], floats[1 + nv + nq:1 + nv + 2 * nq]
    return arm_of_v, v_limit, q_lower, q_upper, floats[0], nq


@jit
def command_with(desired, qd, limits):
    """`command` with the packed limits (`pack_limits`)."""
    arm_of_v, v_limit, q_lower, q_upper, dt, nq = limit_tables(limits)
    command(desired, qd, arm_of_v, v_limit, q_lower, q_upper, dt, nq)


def pack_law_tables(chain, mask, prm, limits, max_distance, on_ee=None) -> tuple:
    """Everything a law's update reads that is fixed when the law is built, as two flat buffers
    (floats, integers) that `law_tables` unpacks inside compiled code: the serial chains
    (`SerialChains.arrays`, or none on the SceneGraph path), the geometry rows' joint masks, the
    law's parameters, the joint limits (`pack_limits`), d + p1 and vp_apf_plus's rows on the
    end-effector's link. Numba unboxes every array argument of a call from Python, and in the
    closed loop (cold caches after the plant's step) that costs about a microsecond per array:
    one update passes five arrays, not fourteen."""
    chain_f, chain_i = chain if chain is not None else (np.zeros(0), np.zeros(0, np.int64))
    on_ee = np.zeros(len(mask), np.int64) if on_ee is None else np.asarray(on_ee, np.int64)
    float_parts = [chain_f, np.ravel(mask), prm, limits[0], [max_distance]]
    int_parts = [chain_i, limits[1], list(np.shape(mask)), on_ee]
    head = 2 + len(float_parts) + 1 + len(int_parts) + 1  # counts, then both parts' offsets
    f_offsets = np.cumsum([0] + [len(a) for a in float_parts])
    i_offsets = head + np.cumsum([0] + [len(a) for a in int_parts])
    floats = np.concatenate([np.asarray(a, dtype=float) for a in float_parts])
    ints = np.concatenate([[len(float_parts), len(int_parts)], f_offsets, i_offsets]
                          + [np.asarray(a, dtype=np.int64) for a in int_parts]).astype(np.int64)
    return floats, ints


@jit
def law_tables(floats, ints):
    """(chain, mask, prm, limits, max_distance, on_ee) from `pack_law_tables`' buffers (views)."""
    nf = ints[0]
    f, i = ints[2:3 + nf], ints[3 + nf:]  # the float parts' offsets, then the integer parts'
    chain = (floats[f[0]:f[1]], ints[i[0]:i[1]])
    rows, nv = ints[i[2]], ints[i[2] + 1]
    mask = floats[f[1]:f[2]].reshape((rows, nv))
    limits = (floats[f[3]:f[4]], ints[i[1]:i[2]])
    return chain, mask, floats[f[2]:f[3]], limits, floats[f[4]], ints[i[3]:i[4]]


@jit
def state_parts(x, nq):
    """The law's discrete state's parts (views): desired state [q; v], telemetry, memory."""
    return x[:2 * nq], x[2 * nq:2 * nq + TELEMETRY_SIZE], x[2 * nq + TELEMETRY_SIZE:]


@jit
def stalled_arms(qd, tel, arm_of_v, stall_speed, disturbance_speed, tol):
    """Algorithm 1's test (with its disturbance on): the arms away from their goals slower than
    stall_speed, as bits (bit k: arm k; 0: none)."""
    bits = 0
    if disturbance_speed > 0.0:
        for k in range(2):
            if tel[TEL_GOAL_ERROR + k] >= tol and stalled(qd, arm_of_v, k, stall_speed):
                bits |= 1 << k
    return bits


@jit
def mark_disturbed(tel, stalled):
    """The stalled arms' (bit k: arm k) mode is `disturbed`."""
    for k in range(2):
        if stalled >> k & 1:
            tel[TEL_MODE + k] = MODE_DISTURBED


@jit
def disturb(qd, u, stalled, tel):
    """Algorithm 1, step 6: q̇ += u, the caller's random joint speeds for the stalled arms."""
    for j in range(len(qd)):
        qd[j] += u[j]
    mark_disturbed(tel, stalled)


# Each law has three entries, all of them `(..., x, floats, ints)` with x the law's whole discrete
# state (written in place) and (floats, ints) its `pack_law_tables`, returning the stalled arms:
#   *_step(state, inputs, geometry, x, floats, ints, u)  the law on a step's geometry, either path's;
#   *_update(state, inputs, x, floats, ints)             the compiled path's one call per step;
#   *_update_disturbed(..., u)                           its retry with Algorithm 1's speeds u
#                                                        (VP-APF and vp_apf_plus: T-APF has none).
# A step that finds an arm stalled and has no u commands nothing and leaves x's memory as it was:
# the caller draws u and asks again (every output is a function of the inputs). `inputs` is the
# goals (2, 3) for T-APF and VP-APF.
@jit
def t_apf_step(state, goals, p_E, J_E, dist, n_l, p_l, p_r, row_l, row_r, x, floats, ints, u):
    """T-APF (Eq 9–14) and the command; T-APF has no disturbance, so nothing is ever stalled."""
    _, mask, prm, limits, _, _ = law_tables(floats, ints)
    _, _, _, _, _, nq = limit_tables(limits)
    desired, tel, _ = state_parts(x, nq)
    qd = t_apf_law(goals, p_E, J_E, dist, n_l, p_l, p_r, row_l, row_r, mask, prm, tel)
    command_with(desired, qd, limits)
    return 0


@jit
def chains_geometry(state, floats, ints):
    """The compiled path's geometry of this step (`serial_chain_geometry` of the tables' chains)."""
    chain, _, _, limits, max_distance, _ = law_tables(floats, ints)
    _, _, _, _, _, nq = limit_tables(limits)
    return serial_chain_geometry(state[:nq], chain, max_distance)


@jit
def t_apf_update(state, goals, x, floats, ints):
    """The compiled path's T-APF update: the serial chains' geometry, then `t_apf_step`."""
    p_E, J_E, dist, n_l, p_l, p_r, row_l, row_r = chains_geometry(state, floats, ints)
    return t_apf_step(state, goals, p_E, J_E, dist, n_l, p_l, p_r, row_l, row_r, x, floats, ints, None)


@jit
def vp_apf_step(state, goals, p_E, J_E, dist, n_l, p_l, p_r, row_l, row_r, x, floats, ints, u):
    """VP-APF (Eq 18–23), Algorithm 1's test and the command (see the entries above)."""
    _, mask, prm, limits, _, _ = law_tables(floats, ints)
    arm_of_v, _, _, _, _, nq = limit_tables(limits)
    desired, tel, _ = state_parts(x, nq)
    qd = vp_apf_law(goals, p_E, J_E, dist, n_l, p_l, p_r, row_l, row_r, mask, prm, tel)
    stalled = stalled_arms(qd, tel, arm_of_v, prm[11], prm[12], prm[10])
    if stalled:
        if u is None:
            return stalled
        disturb(qd, u, stalled, tel)
    command_with(desired, qd, limits)
    return stalled


@jit
def vp_apf_update(state, goals, x, floats, ints):
    """The compiled path's VP-APF update: the serial chains' geometry, then `vp_apf_step`."""
    return vp_apf_update_disturbed(state, goals, x, floats, ints, None)


@jit
def vp_apf_update_disturbed(state, goals, x, floats, ints, u):
    """`vp_apf_update` asked again with Algorithm 1's speeds u."""
    p_E, J_E, dist, n_l, p_l, p_r, row_l, row_r = chains_geometry(state, floats, ints)
    return vp_apf_step(state, goals, p_E, J_E, dist, n_l, p_l, p_r, row_l, row_r, x, floats, ints, u)


class LawKernels(NamedTuple):
    """A law's three entries (see above)."""
    step: object
    update: object
    update_disturbed: object  # None: the law has no disturbance


T_APF = LawKernels(t_apf_step, t_apf_update, None)
VP_APF = LawKernels(vp_apf_step, vp_apf_update, vp_apf_update_disturbed)


# -- the laws -----------------------------------------------------------------------------------------
@jit
def t_apf_law(goals, p_E, J_E, dist, n_l, p_l, p_r, row_l, row_r, mask, prm, tel):
    """The traditional APF (Eq 9–14) through the Jacobian transpose (Khatib):
         F_a = ζ (p_goal − p_E)                              Eq 10
         F_r = w η (1/ρ − 1/p1)/ρ² n̂,  ρ = d_i − d ≤ p1      Eq 12 (− n̂ at the right witness)
         q̇ = k (Σ_arms J_Eᵀ F_a + Σ_pairs J_mᵀ F_r)          Eq 14
    Returns q̇ (nv,); prm = (ζ, η, p1, k, floor, band, d, tol)."""
    zeta, eta, p1, gain, floor, band, d, tol = prm[0], prm[1], prm[2], prm[3], prm[4], prm[5], prm[6], prm[7]
    qd = np.zeros(J_E.shape[2])
    F_a, en = np.zeros((2, 3)), np.zeros(2)
    # Inside d (ρ < 0), where Eq 11–12 are undefined, the attraction waits: the repulsion alone moves
    # the arms apart first (README, how we read the paper).
    inside = len(dist) > 0 and dist.min() < d
    for k in range(2):
        F_a[k] = zeta * (goals[k] - p_E[k])                              # Eq 10
        en[k] = _norm(goals[k] - p_E[k])
        if inside:
            F_a[k] = 0.0  # withheld (and reported so in the telemetry)
        add_transpose(qd, J_E[k, 3:], F_a[k], gain)
    closest, d_min, n_kept = -1, math.inf, 0
    F_l, F_r = np.zeros(3), np.zeros(3)
    J_l, J_r = np.empty((3, J_E.shape[2])), np.empty((3, J_E.shape[2]))  # the witnesses' J_v
    if len(dist):
        d_min, keep, weights = select_pairs(dist, band)
        n_kept = len(keep)
        for t in range(len(keep)):
            i = keep[t]
            F = repulsion_speed(dist[i] - d, weights[t], eta, 0.0, floor, p1) * n_l[i]   # Eq 12
            witness_jacobian_into(J_l, J_E, p_E, 0, p_l[i], mask[row_l[i]])
            witness_jacobian_into(J_r, J_E, p_E, 1, p_r[i], mask[row_r[i]])
            add_transpose(qd, J_l, F, gain)
            add_transpose(qd, J_r, -F, gain)
            if dist[i] == d_min and closest < 0:
                closest, F_l, F_r = i, F, -F
    modes = np.zeros(2)
    for k in range(2):
        modes[k] = MODE_REACHED if en[k] < tol else (MODE_REPULSING if len(dist) else MODE_FREE)
    telemetry(tel, d_min, d, closest, p_l, p_r, F_a, F_l, F_r, modes, en, n_kept)
    return qd


@jit
def vp_apf_law(goals, p_E, J_E, dist, n_l, p_l, p_r, row_l, row_r, mask, prm, tel):
    """VP-APF (Section 3.3), both arms:
         v_att = Eq 18 (saturated)
         v_rep = w (v_rep1 + v_rep2) n̂ at each repelling pair's left witness, −… at the right
                 (Eq 19–20 with the goal distance of each arm)
         q̇ = Σ_arms J_E⁺ v_att + Σ_pairs J_m⁺ v_rep                Eq 21–23 (damped J⁺)
    Returns q̇ (nv,) before Algorithm 1's disturbance (`stalled`, then ApfLawBase);
    prm = (ζ, p0, η, n, p1, cap, λ, floor, band, d, tol)."""
    zeta, p0, eta, n, p1, cap = prm[0], prm[1], prm[2], prm[3], prm[4], prm[5]
    damping, floor, band, d, tol = prm[6], prm[7], prm[8], prm[9], prm[10]
    qd = np.zeros(J_E.shape[2])
    v_att, en = np.zeros((2, 3)), np.zeros(2)
    for k in range(2):
        v_att[k] = vp_apf_attraction(goals[k] - p_E[k], zeta, p0)               # Eq 18
        en[k] = _norm(goals[k] - p_E[k])
        add_damped_pinv(qd, J_E[k, 3:], v_att[k], damping)                      # Eq 21
    closest, d_min, n_kept = -1, math.inf, 0
    v_l, v_r = np.zeros(3), np.zeros(3)
    J_l, J_r = np.empty((3, J_E.shape[2])), np.empty((3, J_E.shape[2]))  # the witnesses' J_v
    if len(dist):
        c1l, c2l = vp_apf_coefficients(en[0], eta, n, cap)
        c1r, c2r = vp_apf_coefficients(en[1], eta, n, cap)
        d_min, keep, weights = select_pairs(dist, band)
        n_kept = len(keep)
        for t in range(len(keep)):
            i = keep[t]
            s_l = repulsion_speed(dist[i] - d, weights[t], c1l, c2l, floor, p1)  # Eq 19–20
            s_r = repulsion_speed(dist[i] - d, weights[t], c1r, c2r, floor, p1)
            witness_jacobian_into(J_l, J_E, p_E, 0, p_l[i], mask[row_l[i]])
            witness_jacobian_into(J_r, J_E, p_E, 1, p_r[i], mask[row_r[i]])
            add_damped_pinv(qd, J_l, s_l * n_l[i], damping)                     # Eq 22
            add_damped_pinv(qd, J_r, -s_r * n_l[i], damping)
            if dist[i] == d_min and closest < 0:
                closest, v_l, v_r = i, s_l * n_l[i], -s_r * n_l[i]
    modes = np.zeros(2)
    for k in range(2):
        modes[k] = MODE_REACHED if en[k] < tol else (MODE_REPULSING if len(dist) else MODE_FREE)
    telemetry(tel, d_min, d, closest, p_l, p_r, v_att, v_l, v_r, modes, en, n_kept)
    return qd                                                                   # Eq 23: the sum
