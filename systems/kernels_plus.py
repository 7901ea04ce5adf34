"""`vp_apf_plus`'s per-step arithmetic, compiled with numba (the law is described in
`systems/vp_apf_plus.py`; the geometry contract in `systems/kernels.py`).

One update is `vp_apf_plus_law` (the reference along the plan, Eq 18–23 with the null-space terms,
the joint-limit locking, the watchdog's timers, the circulation axes, Algorithm 1's disturbance
drawn by the caller, the velocity damper), then `kernels.command` (`vp_apf_plus_step`), entered as
`kernels`' laws are (`VP_APF_PLUS`, with the plan's table as the step's input).
"""

from __future__ import annotations

import math

import numpy as np

from systems.kernels import (MODE_FREE, MODE_REACHED, MODE_REPULSING, LawKernels, _dot, _norm, add_damped_pinv,
                             chains_geometry, cholesky_solve3, command_with, gram, jit, law_tables, limit_tables,
                             mark_disturbed, repulsion_speed, select_pairs, state_parts, telemetry,
                             vp_apf_attraction, vp_apf_coefficients, witness_jacobian_into)

# plan_status / memory layout (discrete state), then the circulation axes, 3 per (left row, right row).
# PLANNING_TIME (the wall time of the plans so far, s) is written by the planning events, never here.
S, TIMER, FLAG, YIELDING, YIELDED, REPLANS, YIELD_T0, CLOSE, SPEED, PLANNING_TIME = range(10)
MEMORY = 10


@jit
def path_reference(W, E, T, D, targets, q_des, mem_old, mem, track_error, acceleration, dt):
    """The reference at progress s along the plan (W: waypoints, E: end-effector positions, T:
    segment times, D: largest-joint distance left), and the progress's next value (in mem).

    s advances at the segment's speed times the tracking gate (1 − e/track_error), e the largest
    joint error of the commanded posture, within the path's acceleration: ramped up from the last
    speed and down so that it can stop at the end (no velocity steps). Returns (q_ref, p_ref,
    q̇_ff, on_path); at the end q_ref is the last waypoint, p_ref the targets and q̇_ff zero."""
    s, K = mem_old[S], W.shape[0]
    if K > 1 and s < K - 1:
        i = int(s)
        f = s - i
        q_ref = W[i] + f * (W[i + 1] - W[i])
        p_ref = E[i] + f * (E[i + 1] - E[i])
        error = 0.0  # the largest joint error of the commanded posture
        for j in range(len(q_ref)):
            error = max(error, abs(q_ref[j] - q_des[j]))
        gate = max(0.0, 1.0 - error / track_error)
        step = D[i] - D[i + 1]  # this segment's largest joint step [rad]
        speed = min(gate * step / T[i], mem_old[SPEED] + acceleration * dt,
                    math.sqrt(max(2.0 * acceleration * (D[i] - f * step), 0.0)))
        mem[SPEED] = speed
        s_dot = speed / max(step, 1e-12)
        mem[S] = min(s + s_dot * dt, K - 1.0)
        return q_ref, p_ref, s_dot * (W[i + 1] - W[i]), True
    mem[SPEED] = 0.0
    return W[K - 1].copy(), targets.copy(), np.zeros(W.shape[1]), False


@jit
def _det3(A):
    return (A[0, 0] * (A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1]) - A[0, 1] * (A[1, 0] * A[2, 2] - A[1, 2] * A[2, 0])
            + A[0, 2] * (A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]))


@jit
def null_space_projector(J_E, arm_of_v):
    """(nv, nv) block-diagonal projector onto the null space of both end-effectors' position tasks:
    N_k = I − J_k⁺ J_k on arm k's joints, J_k⁺ = J_kᵀ (J_k J_kᵀ)⁻¹ (the exact pseudo-inverse); where
    J_k J_kᵀ is near singular (a stretched arm), from J_k's SVD instead."""
    nv = J_E.shape[2]
    N = np.eye(nv)
    for k in range(2):
        J = J_E[k, 3:]
        A = gram(J)
        if _det3(A) > 1e-9 * (A[0, 0] + A[1, 1] + A[2, 2]) ** 3:
            A_inv = np.zeros((3, 3))
            for i in range(3):  # column i solves A x = e_i
                A_inv[0, i], A_inv[1, i], A_inv[2, i] = cholesky_solve3(
                    A[0, 0], A[1, 0], A[2, 0], A[1, 1], A[2, 1], A[2, 2], 1.0 if i == 0 else 0.0,
                    1.0 if i == 1 else 0.0, 1.0 if i == 2 else 0.0)
            for a in range(nv):
                if arm_of_v[a] != k:
                    continue
                for b in range(nv):
                    if arm_of_v[b] != k:
                        continue
                    s = 0.0
                    for i in range(3):
                        for j in range(3):
                            s += J[i, a] * A_inv[i, j] * J[j, b]
                    N[a, b] -= s                                  # N = I − Jᵀ (J Jᵀ)⁻¹ J
        else:
            cols = np.flatnonzero(arm_of_v == k)
            _, sv, Vt = np.linalg.svd(np.ascontiguousarray(J[:, cols]))
            rank = 0
            for x in sv:
                if x > 1e-9 * max(sv[0], 1e-300):
                    rank += 1
            for a in range(len(cols)):
                for b in range(len(cols)):
                    for r in range(rank):
                        N[cols[a], cols[b]] -= Vt[r, a] * Vt[r, b]      # N = I − V Vᵀ, V the row space
    return N


@jit
def _dot_n(x, y):
    s = 0.0
    for i in range(len(x)):
        s += x[i] * y[i]
    return s


@jit
def _mat_vec(A, x):
    out = np.zeros(A.shape[0])
    for i in range(A.shape[0]):
        for j in range(A.shape[1]):
            out[i] += A[i, j] * x[j]
    return out


@jit
def _mat_mat_into(out, A, B):
    out[:] = 0.0
    for i in range(A.shape[0]):
        for k in range(A.shape[1]):
            if A[i, k] != 0.0:
                for j in range(B.shape[1]):
                    out[i, j] += A[i, k] * B[k, j]


@jit
def limit_speed(q, q_ref, q_lower, q_upper, band, gain):
    """Joint-limit avoidance: gain × depth inside the limit band, away from the limit; the band is
    narrowed to the reference posture's own distance to the limit (a goal posture near a limit is
    not fought)."""
    out = np.zeros(len(q))
    if gain == 0.0 or band == 0.0:
        return out
    for j in range(len(q)):
        band_lo = min(band, max(q_ref[j] - q_lower[j], 0.0))
        band_hi = min(band, max(q_upper[j] - q_ref[j], 0.0))
        out[j] = gain * (max(0.0, band_lo - (q[j] - q_lower[j])) - max(0.0, band_hi - (q_upper[j] - q[j])))
    return out


@jit
def joint_velocity(J_E, J_w, V_att, V_w, beta, posture, qd_ff, free, null_space, arm_of_v, damping):
    """Eq 21–23 with the null-space terms:
         q̇ = q̇_ff + Σ_arms J_E⁺ v_att + N (posture + limits)
              + Σ_witnesses [β (J_m N)⁺ + (1 − β) J_m⁺] v_w,
    J⁺ the damped inverse (Eq 21–22); the joints outside `free` taken out of every Jacobian and term
    (beta is ignored without the null space: every repulsion acts in full, as Eq 22)."""
    nv = J_E.shape[2]
    if free.min() < 1.0:
        J_E = J_E * free
        J_w = J_w * free
    N = null_space_projector(J_E, arm_of_v) if null_space else np.eye(nv)
    qd = qd_ff * free + _mat_vec(N, posture * free)
    for k in range(2):
        add_damped_pinv(qd, J_E[k, 3:], V_att[k], damping)                            # Eq 21
    JN = np.empty((3, nv))
    for r in range(J_w.shape[0]):
        b = beta[r] if null_space else 0.0
        if b < 1.0:
            add_damped_pinv(qd, J_w[r], V_w[r], damping, 1.0 - b)                      # Eq 22
        if b > 0.0:
            _mat_mat_into(JN, J_w[r], N)
            add_damped_pinv(qd, JN, V_w[r], damping, b)                                # in the null space
    return qd


@jit
def joint_velocity_within_limits(J_E, J_w, V_att, V_w, beta, posture, qd_ff, q_des, q_lower, q_upper, null_space,
                                 arm_of_v, damping):
    """`joint_velocity` with the joints at their limits that it pushes further taken out of every
    Jacobian and term, and the rest re-solved (saturation in the null space, Flacco, De Luca & Khatib
    2012), until no free joint is pushed into its limit (at most one solve per joint): else the
    clamp at the limit eats the end-effector's motion, and a joint that only a re-solve pushes into
    its limit would be clamped, freed and clamped again on alternate updates (a limit cycle)."""
    nv = J_E.shape[2]
    free = np.ones(nv)
    qd = joint_velocity(J_E, J_w, V_att, V_w, beta, posture, qd_ff, free, null_space, arm_of_v, damping)
    for _ in range(nv):
        locked = False
        for j in range(nv):
            if free[j] > 0.0 and ((q_des[j] <= q_lower[j] + 1e-9 and qd[j] < 0.0)
                                  or (q_des[j] >= q_upper[j] - 1e-9 and qd[j] > 0.0)):
                free[j] = 0.0
                locked = True
        if not locked:
            break
        qd = joint_velocity(J_E, J_w, V_att, V_w, beta, posture, qd_ff, free, null_space, arm_of_v, damping)
    return qd


@jit
def circulation_axis(n_hat, v_rel):
    """The rotation axis a = n̂ × t̂₀ of a pair's circulation, t̂₀ the part of the nominal relative
    motion (left minus right attraction) perpendicular to n̂; head-on, the world z axis's
    right-hand turn about n̂ (then x)."""
    t = v_rel - _dot(v_rel, n_hat) * n_hat
    if _norm(t) < 1e-6:
        ref = np.array((0.0, 0.0, 1.0)) if abs(n_hat[2]) < 0.9 else np.array((1.0, 0.0, 0.0))
        t = np.cross(ref, n_hat)
    a = np.cross(n_hat, t)
    return a / _norm(a)


@jit
def vp_apf_plus_law(q, q_des, p_E, J_E, dist, n_l, p_l, p_r, row_l, row_r, mask, on_ee,
                    W, E, T, D, targets, plan_flags, mem_old, mem, prm, q_lower, q_upper, arm_of_v, u, tel):
    """One update of `vp_apf_plus` (systems/vp_apf_plus.py's docstring gives the equations).

    plan_flags = (goal posture found, yielding arm or −1, conflict); prm: see VpApfPlusController;
    u: Algorithm 1's disturbance (joint speeds, zero unless the caller drew one for a stalled arm),
    added before the velocity damper. Returns (q̇, stalled_left, stalled_right): an arm is stalled
    where the path is done, its disturbance is on, and it is slower than stall_speed away from its
    target (the caller then draws u and calls again: every output is a function of the inputs)."""
    (zeta, p0, eta, n, p1, cap, damping, floor, band, d, tol) = (prm[0], prm[1], prm[2], prm[3], prm[4], prm[5],
                                                                 prm[6], prm[7], prm[8], prm[9], prm[10])
    (posture_gain, track_error, acceleration, critical, limit_band, limit_gain, circulation, watchdog_speed,
     watchdog_time, stall_speed, disturbance, dt) = (prm[11], prm[12], prm[13], prm[14], prm[15], prm[16],
                                                     prm[17], prm[18], prm[19], prm[20], prm[21], prm[22])
    use_goal_posture, null_space, watchdog, damper_rate = prm[23] > 0.0, prm[24] > 0.0, prm[25] > 0.0, prm[26]
    has_posture, yielding, conflict = plan_flags[0] > 0, plan_flags[1], plan_flags[2] > 0
    nv = J_E.shape[2]

    q_ref, p_ref, qd_ff, on_path = path_reference(W, E, T, D, targets, q_des, mem_old, mem, track_error,
                                                  acceleration, dt)
    v_att, en = np.zeros((2, 3)), np.zeros(2)
    for k in range(2):
        v_att[k] = vp_apf_attraction(p_ref[k] - p_E[k], zeta, p0)              # Eq 18, moving goal
        en[k] = _norm(targets[k] - p_E[k])                                     # Eq 15's goal distance
    posture = limit_speed(q, q_ref, q_lower, q_upper, limit_band, limit_gain)
    if use_goal_posture and has_posture:
        posture += posture_gain * (q_ref - q)

    # The repulsions (+ circulation) at the kept pairs' witnesses (left rows, then right rows), and
    # how much of each goes to the null space.
    m, d_min, closest = 0, math.inf, -1
    keep, weights = np.zeros(0, np.int64), np.zeros(0)
    c1l = c2l = c1r = c2r = 0.0
    if len(dist):
        d_min, keep, weights = select_pairs(dist, band)
        m = len(keep)
    J_w, V_w, beta = np.zeros((2 * m, 3, nv)), np.zeros((2 * m, 3)), np.zeros(2 * m)
    axes_old = mem_old[MEMORY:].reshape(-1, 3)
    axes = mem[MEMORY:].reshape(-1, 3)
    rows = int(math.sqrt(axes.shape[0]))
    axes[:] = 0.0
    if m:
        c1l, c2l = vp_apf_coefficients(en[0], eta, n, cap)
        c1r, c2r = vp_apf_coefficients(en[1], eta, n, cap)
    for t in range(m):
        i = keep[t]
        if closest < 0 and dist[i] == d_min:
            closest = t
        s_l = repulsion_speed(dist[i] - d, weights[t], c1l, c2l, floor, p1)           # Eq 19–20
        s_r = repulsion_speed(dist[i] - d, weights[t], c1r, c2r, floor, p1)
        witness_jacobian_into(J_w[t], J_E, p_E, 0, p_l[i], mask[row_l[i]])
        witness_jacobian_into(J_w[m + t], J_E, p_E, 1, p_r[i], mask[row_r[i]])
        for c in range(3):
            V_w[t, c], V_w[m + t, c] = s_l * n_l[i, c], -s_r * n_l[i, c]
        if circulation > 0.0:
            # Mirror-image tangential speeds about the axis the pair was given when it came into range.
            slot = row_l[i] * rows + row_r[i]
            a = axes_old[slot]
            if not a.any():
                a = circulation_axis(n_l[i], v_att[0] - v_att[1])
            axes[slot] = a
            t_hat = np.cross(a, n_l[i])
            nt = _norm(t_hat)
            if nt > 1e-9:
                for c in range(3):
                    V_w[t, c] += circulation * abs(s_l) * t_hat[c] / nt
                    V_w[m + t, c] -= circulation * abs(s_r) * t_hat[c] / nt
        # Task priority away from d, Eq 22's full repulsion inside critical_clearance and on E's link.
        b = min(max(dist[i] - d, 0.0) / max(critical, 1e-12), 1.0)
        beta[t] = 0.0 if on_ee[row_l[i]] else b
        beta[m + t] = 0.0 if on_ee[row_r[i]] else b

    qd = joint_velocity_within_limits(J_E, J_w, v_att, V_w, beta, posture, qd_ff, q_des, q_lower, q_upper,
                                      null_space, arm_of_v, damping)

    # The watchdog (on the undisturbed command): both arms slow, away from their targets (on
    # conflicting goals only the leader's counts: the follower stops where d allows).
    speed2 = np.zeros(2)
    for j in range(nv):
        if arm_of_v[j] >= 0:
            speed2[arm_of_v[j]] += qd[j] * qd[j]
    slow = max(speed2[0], speed2[1]) < watchdog_speed * watchdog_speed
    away = (en[1 - yielding] if conflict and yielding >= 0 else max(en[0], en[1])) >= tol
    mem[TIMER] = mem_old[TIMER] + dt if (slow and away) else 0.0
    mem[CLOSE] = 1.0 if (m > 0 and d_min - d < p1) else 0.0
    mem[FLAG] = 1.0 if (watchdog and mem[TIMER] >= watchdog_time) else mem_old[FLAG]

    # Algorithm 1's disturbance only once the path is done: an arm that waits for its turn on the
    # path is slow on purpose.
    modes = np.zeros(2)
    stalled = np.zeros(2, np.bool_)
    for k in range(2):
        modes[k] = MODE_REACHED if en[k] < tol else (MODE_REPULSING if m > 0 else MODE_FREE)
        stalled[k] = (not on_path) and disturbance > 0.0 and en[k] >= tol and speed2[k] < stall_speed * stall_speed
    v_l, v_r = np.zeros(3), np.zeros(3)
    if closest >= 0:
        v_l, v_r = V_w[closest], V_w[m + closest]
    telemetry(tel, d_min, d, keep[closest] if closest >= 0 else -1, p_l, p_r, v_att, v_l, v_r, modes, en, m)
    qd += u
    if damper_rate > 0.0 and m:
        # The velocity damper's rows: ḋ_i = G_i q̇ = n̂ᵀ (J_left − J_right) q̇ ≥ −γ ρ_i.
        G, bound = np.zeros((m, nv)), np.zeros(m)
        for t in range(m):
            n = n_l[keep[t]]
            for c in range(nv):
                G[t, c] = (n[0] * (J_w[t, 0, c] - J_w[m + t, 0, c]) + n[1] * (J_w[t, 1, c] - J_w[m + t, 1, c])
                           + n[2] * (J_w[t, 2, c] - J_w[m + t, 2, c]))
            bound[t] = -damper_rate * max(dist[keep[t]] - d, 0.0)
        velocity_damper(qd, G, bound, 3)
    return qd, stalled[0], stalled[1]


def pack_plan(W, E, T, D, targets, flags) -> np.ndarray:
    """A plan's tables as the kernels' `plan` argument: one flat buffer (K, nq and the three flags,
    small integers held exactly as floats, then W, E, T, D and the targets): numba unboxes every
    array argument of a call, about a microsecond each in the closed loop (`plan_tables` unpacks it)."""
    return np.concatenate([[W.shape[0], W.shape[1]], flags, W.ravel(), E.ravel(), T, D,
                           targets.ravel()]).astype(float)


@jit
def plan_tables(plan):
    """(W, E, T, D, targets, flags) from `pack_plan`'s buffer (views, and the flags as integers; see
    `Plan`)."""
    K, nq = int(plan[0]), int(plan[1])
    flags = (int(plan[2]), int(plan[3]), int(plan[4]))
    i = 5
    W = plan[i:i + K * nq].reshape((K, nq))
    i += K * nq
    E = plan[i:i + 6 * K].reshape((K, 2, 3))
    i += 6 * K
    T = plan[i:i + K - 1]
    i += K - 1
    D = plan[i:i + K]
    i += K
    return W, E, T, D, plan[i:i + 6].reshape((2, 3)), flags


@jit
def vp_apf_plus_step(state, plan, p_E, J_E, dist, n_l, p_l, p_r, row_l, row_r, x, floats, ints, u):
    """`vp_apf_plus_law` and the command, with `kernels.vp_apf_step`'s contract: an arm stalled and no
    disturbance u yet, nothing is commanded and the memory is left as it was (the caller draws u
    and asks again). x's memory holds its current values on entry (Drake's discrete update starts
    from a copy of the state) and its next ones on return; `plan` is `Plan.table`
    (`pack_plan`). Returns the stalled arms (bit k: arm k)."""
    _, mask, prm, limits, _, on_ee = law_tables(floats, ints)
    arm_of_v, _, q_lower, q_upper, _, nq = limit_tables(limits)
    desired, tel, mem = state_parts(x, nq)
    W, E, T, D, targets, plan_flags = plan_tables(plan)
    mem_old = mem.copy()
    qd, stalled_l, stalled_r = vp_apf_plus_law(state[:nq], desired[:nq], p_E, J_E, dist, n_l, p_l, p_r, row_l,
                                               row_r, mask, on_ee, W, E, T, D, targets, plan_flags, mem_old, mem,
                                               prm, q_lower, q_upper, arm_of_v,
                                               np.zeros(len(arm_of_v)) if u is None else u, tel)
    stalled = (1 if stalled_l else 0) | (2 if stalled_r else 0)
    if stalled:
        if u is None:
            mem[:] = mem_old
            return stalled
        mark_disturbed(tel, stalled)
    command_with(desired, qd, limits)
    return stalled


@jit
def vp_apf_plus_update(state, plan, x, floats, ints):
    """The compiled path's vp_apf_plus update: the serial chains' geometry, then `vp_apf_plus_step`."""
    return vp_apf_plus_update_disturbed(state, plan, x, floats, ints, None)


@jit
def vp_apf_plus_update_disturbed(state, plan, x, floats, ints, u):
    """`vp_apf_plus_update` asked again with Algorithm 1's speeds u."""
    p_E, J_E, dist, n_l, p_l, p_r, row_l, row_r = chains_geometry(state, floats, ints)
    return vp_apf_plus_step(state, plan, p_E, J_E, dist, n_l, p_l, p_r, row_l, row_r, x, floats, ints, u)


VP_APF_PLUS = LawKernels(vp_apf_plus_step, vp_apf_plus_update, vp_apf_plus_update_disturbed)


@jit
def velocity_damper(qd, G, bound, passes):
    """The velocity damper: G q̇ ≥ bound row by row (G_i = ∂d_i/∂q of a repelling pair, bound_i =
    −γ ρ_i: no pair closes faster than γ times its clearance, the form of NEO, mink and pink's
    barrier). A violated row is met by the least-norm change of q̇ along its gradient, over a few
    passes (the rows are few and nearly independent). Changes qd in place."""
    for _ in range(passes):
        worst, gap = -1, -1e-12
        for t in range(len(bound)):
            g = _dot_n(G[t], qd) - bound[t]
            if g < gap:
                worst, gap = t, g
        if worst < 0:
            return
        qd -= G[worst] * (gap / max(_dot_n(G[worst], G[worst]), 1e-12))
