"""`vp_apf_plus`'s update: VP-APF (Eq 18–23) towards a reference moving along a plan, with null-space
terms, joint-limit locking, what the plan's watch needs (the progress, the time off the plan, a
pair's closeness), optional circulation, Algorithm 1's disturbance and a velocity damper (the law is
described in `systems/vp_apf_plus.py`)."""

from __future__ import annotations

import math

import numpy as np

from systems.kernels import jit
from systems.kernels.chain import chains_geometry
from systems.kernels.command import command
from systems.kernels.disturbance import disturbance, mark_disturbed
from systems.kernels.field import (PINV, arm_modes, arm_speeds2, attraction_speed, goal_distance_coefficients,
                                   map_into, pair_repulsions, select_pairs, stalled_arms)
from systems.kernels.layout import LawKernels, law_tables, read_vp_apf_plus, state_parts, write_telemetry
from systems.kernels.linalg import add_damped_pinv, dot, dot_n, mat_mat_into, mat_vec, norm, null_space_projector

# plan_status / memory layout (discrete state), then the circulation axes, 3 per (left row, right row).
# Written here: S and SPEED (the progress along the plan and its speed), CLOSE (a repelling pair
# within d + p1), OFF_PLAN (how long the measured posture has been track_error or more from the
# reference, s) and GOALS (the goals of the last update, 6, for their speed). Written by the
# planning events, never here: the watchdog's window (WINDOW_T0 its start, s; WINDOW_S0 the progress
# then; WINDOW_E0 the arms' goal distances then, 2, inf: not yet taken), PLANNING_TIME (the plans'
# wall time so far, s), ARRIVAL (when the plan being made takes over, s; inf: none pending), TAKEN (1
# from that update until the next supervisory event installs it), OVER_BUDGET (plans whose wall time
# exceeded plan_budget_s), WORST_PLAN (the longest plan's wall time, s), REQUEST (the planner worker's
# request being waited for, −1: none), ASKED_AT (when it was asked for, s) and WATCH_REPLANS (the
# replans the plan's watch asked for, 2: off the plan, blocked).
(S, WINDOW_T0, WINDOW_S0, YIELDING, YIELDED, REPLANS, YIELD_T0, CLOSE, SPEED, PLANNING_TIME, ARRIVAL, TAKEN,
 OVER_BUDGET, WORST_PLAN, REQUEST, ASKED_AT, OFF_PLAN, WATCH_REPLANS) = range(18)
WINDOW_E0 = WATCH_REPLANS + 2  # each slot from here on holds 2 (the arms, or the watch's reasons) or 6
GOALS = WINDOW_E0 + 2
MEMORY = GOALS + 6


@jit
def path_reference(W, E, T, V, targets, shift, q, mem_old, mem, track_error, acceleration, dt):
    """The reference at progress s along the plan (W: waypoints, E: end-effector positions, T:
    segment times, V: the largest-joint speed allowed at each waypoint, `corner_speeds`), and the
    progress's next value (in mem). `shift` (2, 3) is how far each arm's goal has moved since the plan
    was made: the end-effector path is shifted by it in proportion to the progress (none at the
    start, all at the end), so that a moved goal is followed from the next update on, without a new
    plan.

    s advances at the segment's speed times the tracking gate (1 − e/track_error), e the largest
    joint error of the measured posture q (the plan's progress follows the arms, not the command;
    OFF_PLAN counts how long e ≥ track_error, the reference stopped), within the path's
    acceleration: ramped up from the last speed and down so that it reaches the next waypoint no
    faster than V there (no velocity steps: it stops at the end, and turns a corner slowly enough).
    Returns (q_ref, p_ref, q̇_ff, on_path); at the end q_ref is the last waypoint, p_ref the targets
    and q̇_ff zero."""
    s, K = mem_old[S], W.shape[0]
    if K > 1 and s < K - 1:
        i = int(s)
        f = s - i
        q_ref = W[i] + f * (W[i + 1] - W[i])
        p_ref = E[i] + f * (E[i + 1] - E[i]) + (s / (K - 1.0)) * shift
        error = 0.0  # the largest joint error of the measured posture
        step = 0.0  # this segment's largest joint step [rad]
        for j in range(len(q_ref)):
            error = max(error, abs(q_ref[j] - q[j]))
            step = max(step, abs(W[i + 1, j] - W[i, j]))
        gate = max(0.0, 1.0 - error / track_error)
        mem[OFF_PLAN] = mem_old[OFF_PLAN] + dt if gate == 0.0 else 0.0
        speed = min(gate * step / T[i], mem_old[SPEED] + acceleration * dt,
                    braking_speed(V[i + 1], (1.0 - f) * step, acceleration, dt))
        mem[SPEED] = speed
        s_dot = speed / max(step, 1e-12)
        mem[S] = min(s + s_dot * dt, K - 1.0)
        return q_ref, p_ref, s_dot * (W[i + 1] - W[i]), True
    mem[SPEED] = mem[OFF_PLAN] = 0.0
    return W[K - 1].copy(), targets + shift, np.zeros(W.shape[1]), False


@jit
def braking_speed(v_end, x, acceleration, dt):
    """The largest speed now from which speeds falling by a·dt per period cover at most x before
    they are down to v_end: (v − v_end)(v + v_end + a·dt) = 2 a x (the discrete-time form of
    v² = v_end² + 2 a x, so that the last period before a stop or a corner is no step)."""
    h = 0.5 * acceleration * dt
    return math.sqrt((v_end + h) * (v_end + h) + 2.0 * acceleration * x) - h


def corner_speeds(W, acceleration, dt) -> np.ndarray:
    """The largest-joint speed allowed at each of the path's waypoints (K,), for `path_reference`:
    zero at the end; at a corner, the speed whose change of direction (the step in q̇, largest joint)
    is one control period's acceleration, a·dt / ‖u_out − u_in‖_∞, u a segment's direction scaled to
    a largest joint step of 1; and no faster than braking at `acceleration` (`braking_speed`) allows
    for what follows. Since the waypoint is passed within a period, at a speed up to a·dt above V
    there, q̇ steps by at most 3 a·dt at a corner (tests/test_vp_apf_plus.py), and by a·dt elsewhere."""
    K = W.shape[0]
    V = np.zeros(K)
    if K < 2:
        return V
    dW = np.diff(W, axis=0)
    steps = np.maximum(np.abs(dW).max(axis=1), 1e-12)
    u = dW / steps[:, None]
    for i in range(K - 2, -1, -1):
        braking = braking_speed(V[i + 1], steps[i], acceleration, dt)
        turn = np.abs(u[i] - u[i - 1]).max() if i > 0 else 0.0
        V[i] = min(braking, acceleration * dt / turn) if turn > 1e-9 else braking
    return V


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
    qd = qd_ff * free + mat_vec(N, posture * free)
    for k in range(2):
        map_into(qd, J_E[k, 3:], V_att[k], PINV, damping)                             # Eq 21
    JN = np.empty((3, nv))
    for r in range(J_w.shape[0]):
        b = beta[r] if null_space else 0.0
        if b < 1.0:
            add_damped_pinv(qd, J_w[r], V_w[r], damping, 1.0 - b)                      # Eq 22
        if b > 0.0:
            mat_mat_into(JN, J_w[r], N)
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
    t = v_rel - dot(v_rel, n_hat) * n_hat
    if norm(t) < 1e-6:
        ref = np.array((0.0, 0.0, 1.0)) if abs(n_hat[2]) < 0.9 else np.array((1.0, 0.0, 0.0))
        t = np.cross(ref, n_hat)
    a = np.cross(n_hat, t)
    return a / norm(a)


@jit
def velocity_damper(qd, G, bound, passes):
    """The velocity damper: G q̇ ≥ bound row by row (G_i = ∂d_i/∂q of a repelling pair, bound_i =
    −γ ρ_i: no pair closes faster than γ times its clearance, the form of NEO, mink and pink's
    barrier). A violated row is met by the least-norm change of q̇ along its gradient, over a few
    passes (the rows are few and nearly independent). Changes qd in place."""
    for _ in range(passes):
        worst, gap = -1, -1e-12
        for t in range(len(bound)):
            g = dot_n(G[t], qd) - bound[t]
            if g < gap:
                worst, gap = t, g
        if worst < 0:
            return
        qd -= G[worst] * (gap / max(dot_n(G[worst], G[worst]), 1e-12))


@jit
def vp_apf_plus_law(q, q_des, g, mask, on_ee, W, E, T, V, targets, shift, goal_speed, plan_flags, mem_old, mem, P,
                    limits, seed, first_three, step, tel):
    """One update of `vp_apf_plus` (systems/vp_apf_plus.py's docstring gives the equations).

    g is the step's `Geometry`; plan_flags = (goal posture found, yielding arm or −1, conflict); shift
    each arm's goal move since the plan (`path_reference`), goal_speed (2, 3) the goals' speed (fed
    forward in proportion to the progress, as the shift is); P is a `VpApfPlusRecord`.
    Algorithm 1's disturbance (for an arm whose path is done, away from its target and slower than
    stall_speed) is drawn for this control step and added before the velocity damper. Returns
    (q̇, the disturbed arms as bits)."""
    p_E, J_E, dist, n_l, p_l, p_r, row_l, row_r = g
    has_posture = plan_flags[0] > 0
    null_space = P.null_space > 0.0
    nv = J_E.shape[2]

    q_ref, p_ref, qd_ff, on_path = path_reference(W, E, T, V, targets, shift, q, mem_old, mem, P.track_error,
                                                  P.path_acceleration, P.dt)
    v_att, en = np.zeros((2, 3)), np.zeros(2)
    ramp = min(mem_old[S] / (W.shape[0] - 1.0), 1.0) if W.shape[0] > 1 else 1.0
    for k in range(2):
        v_att[k] = attraction_speed(p_ref[k] - p_E[k], P.zeta, P.p0) + ramp * goal_speed[k]  # Eq 18, moving goal
        en[k] = norm(targets[k] + shift[k] - p_E[k])                          # Eq 15's goal distance
    posture = limit_speed(q, q_ref, limits.q_lower, limits.q_upper, P.limit_band, P.limit_gain)
    if P.goal_posture > 0.0 and has_posture:
        posture += P.posture_gain * (q_ref - q)

    # The repulsions (+ circulation) at the kept pairs' witnesses (left rows, then right rows), and
    # how much of each goes to the null space.
    d_min, keep, weights = math.inf, np.zeros(0, np.int64), np.zeros(0)
    c_left = c_right = (0.0, 0.0)
    if len(dist):
        d_min, keep, weights = select_pairs(dist, P.band)
        c_left = goal_distance_coefficients(en[0], P.eta, P.n, P.cap)          # Eq 15–17, 20
        c_right = goal_distance_coefficients(en[1], P.eta, P.n, P.cap)
    J_w, V_w, s, closest = pair_repulsions(g, mask, keep, weights, c_left, c_right, P.d, P.floor, P.p1)  # Eq 19–20
    m = len(keep)
    beta = np.zeros(2 * m)
    axes_old = mem_old[MEMORY:].reshape(-1, 3)
    axes = mem[MEMORY:].reshape(-1, 3)
    rows = int(math.sqrt(axes.shape[0]))
    axes[:] = 0.0
    for t in range(m):
        i = keep[t]
        if P.circulation > 0.0:
            # Mirror-image tangential speeds about the axis the pair was given when it came into range.
            slot = row_l[i] * rows + row_r[i]
            a = axes_old[slot]
            if not a.any():
                a = circulation_axis(n_l[i], v_att[0] - v_att[1])
            axes[slot] = a
            t_hat = np.cross(a, n_l[i])
            nt = norm(t_hat)
            if nt > 1e-9:
                for c in range(3):
                    V_w[t, c] += P.circulation * s[t] * t_hat[c] / nt
                    V_w[m + t, c] -= P.circulation * s[m + t] * t_hat[c] / nt
        # Task priority away from d, Eq 22's full repulsion inside critical_clearance and on E's link.
        b = min(max(dist[i] - P.d, 0.0) / max(P.critical_clearance, 1e-12), 1.0)
        beta[t] = 0.0 if on_ee[row_l[i]] else b
        beta[m + t] = 0.0 if on_ee[row_r[i]] else b

    qd = joint_velocity_within_limits(J_E, J_w, v_att, V_w, beta, posture, qd_ff, q_des, limits.q_lower,
                                      limits.q_upper, null_space, limits.arm_of_v, P.damping)

    speed2 = arm_speeds2(qd, limits.arm_of_v)
    mem[CLOSE] = 1.0 if (m > 0 and d_min - P.d < P.p1) else 0.0  # for the watchdog (the supervisory event)

    v_l, v_r = (V_w[closest], V_w[m + closest]) if closest >= 0 else (np.zeros(3), np.zeros(3))
    write_telemetry(tel, d_min, P.d, keep[closest] if closest >= 0 else -1, p_l, p_r, v_att, v_l, v_r,
                    arm_modes(en, P.tol, m > 0), en, m)
    # Algorithm 1 only once the path is done: an arm that waits for its turn on the path is slow on purpose.
    stalled = 0 if on_path else stalled_arms(speed2, en, P.tol, P.stall_speed, P.disturbance_speed)
    if stalled:
        qd += disturbance(seed, step, stalled, first_three, nv, P.disturbance_speed)
        mark_disturbed(tel, stalled)
    if P.damper_rate > 0.0 and m:
        # The velocity damper's rows: ḋ_i = G_i q̇ = n̂ᵀ (J_left − J_right) q̇ ≥ −γ ρ_i.
        G, bound = np.zeros((m, nv)), np.zeros(m)
        for t in range(m):
            n = n_l[keep[t]]
            for c in range(nv):
                G[t, c] = (n[0] * (J_w[t, 0, c] - J_w[m + t, 0, c]) + n[1] * (J_w[t, 1, c] - J_w[m + t, 1, c])
                           + n[2] * (J_w[t, 2, c] - J_w[m + t, 2, c]))
            bound[t] = -P.damper_rate * max(dist[keep[t]] - P.d, 0.0)
        velocity_damper(qd, G, bound, 3)
    return qd, stalled


def pack_plan(W, E, T, V, targets, goals, flags) -> np.ndarray:
    """A plan's tables as the kernels' `plan` argument: one flat buffer (K, nq and the three flags,
    small integers held exactly as floats, then W, E, T, V, the targets and the goals the plan was
    made for), which `plan_tables` unpacks."""
    return np.concatenate([[W.shape[0], W.shape[1]], flags, W.ravel(), E.ravel(), T, V,
                           targets.ravel(), goals.ravel()]).astype(float)


@jit
def plan_tables(plan):
    """(W, E, T, V, targets, goals, flags) from `pack_plan`'s buffer (views, and the flags as integers;
    see `Plan`)."""
    K, nq = int(plan[0]), int(plan[1])
    flags = (int(plan[2]), int(plan[3]), int(plan[4]))
    i = 5
    W = plan[i:i + K * nq].reshape((K, nq))
    i += K * nq
    E = plan[i:i + 6 * K].reshape((K, 2, 3))
    i += 6 * K
    T = plan[i:i + K - 1]
    i += K - 1
    V = plan[i:i + K]
    i += K
    return W, E, T, V, plan[i:i + 6].reshape((2, 3)), plan[i + 6:i + 12].reshape((2, 3)), flags


@jit
def vp_apf_plus_step(state, plan, goals, geometry, x, floats, ints, step):
    """`vp_apf_plus_law` and the command on a step's geometry. x's memory holds its current values on
    entry (Drake's discrete update starts from a copy of the state) and its next ones on return;
    `plan` is `Plan.table` (`pack_plan`), `goals` (2, 3) this step's goals. Returns the disturbed arms
    (bit k: arm k)."""
    tables = law_tables(floats, ints)
    desired, tel, mem = state_parts(x, tables.limits.nq)
    W, E, T, V, targets, plan_goals, plan_flags = plan_tables(plan)
    P = read_vp_apf_plus(tables.prm)
    shift = goals - plan_goals  # the goals' move since the plan: followed at once (`path_reference`)
    goal_speed = np.zeros((2, 3))
    for k in range(2):  # a goal that moves no faster than the path: its speed fed forward; a jump: not
        for c in range(3):
            goal_speed[k, c] = (goals[k, c] - mem[GOALS + 3 * k + c]) / P.dt
            mem[GOALS + 3 * k + c] = goals[k, c]
        if norm(goal_speed[k]) > P.path_speed:
            goal_speed[k] = 0.0
    if plan_flags[1] >= 0:
        shift[plan_flags[1]] = 0.0  # a yielding arm keeps the posture it yields to
        goal_speed[plan_flags[1]] = 0.0
    nq = tables.limits.nq
    qd, stalled = vp_apf_plus_law(state[:nq], desired[:nq], geometry, tables.mask, tables.on_ee, W, E, T, V, targets,
                                  shift, goal_speed, plan_flags, mem.copy(), mem, P, tables.limits, tables.seed,
                                  tables.first_three, step, tel)
    command(desired, qd, tables.limits)
    return stalled


@jit
def vp_apf_plus_update(state, plan, goals, x, floats, ints, step):
    """The compiled path's vp_apf_plus update: the serial chains' geometry, then `vp_apf_plus_step`."""
    return vp_apf_plus_step(state, plan, goals, chains_geometry(state, floats, ints), x, floats, ints, step)


VP_APF_PLUS = LawKernels(vp_apf_plus_step, vp_apf_plus_update)
