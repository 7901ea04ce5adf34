"""The planner's compiled geometry: goal postures by prioritised damped least squares, and the arms'
clearance along a joint-space edge, on the same serial chains and capsules as the laws' step
(`chain.serial_chain_geometry`).

`goal_posture` answers what `DualArmPlanner`'s inverse kinematics asks: a configuration near q_start
with the constrained end-effectors on their goals and every left-right capsule pair at least
`clearance` apart, inside the joint bounds; with a leader, only the leader's end-effector is
constrained and the follower's is pulled towards its goal as far as the clearance allows. It iterates
the closed-loop inverse kinematics of a task stack (Siciliano & Slotine 1991; the clearance rows as in
Kanoun et al. 2011's inequality tasks, active within `ACTIVE` of the bound):

  1. the constrained end-effectors' errors (3 rows each, clamped to STEP_M): the goals are hard;
  2. in the null space of 1, the clearance as an inequality (an active set): a pair closer than
     clearance + LIFT, or one within ACTIVE of it that the step would bring closer than that, is a row
     that asks for clearance + LIFT (the distance's gradient n̂ᵀ (J_l − J_r)); the arms' redundancy,
     and the follower, make the room;
  3. in the null space of 1 and 2, the follower's end-effector error (a leader given);
  4. in the null space of all three, the posture pull −POSTURE_GAIN (q − q_start),

each level solved with the damped pseudo-inverse, and a joint that the step would take past its
bound held at it and the step re-solved without it (saturation in the null space, Flacco et al.
2012). The step is scaled to a trust radius (STEP_RAD at most) that halves when the violation of
levels 1–2 (the constrained end-effectors' error plus the pairs' shortfall below the clearance) grew
and grows back when it fell. The iteration ends when the step is below CONVERGED, or when that
violation has not fallen for STALL iterations (no posture from this guess). A joint that no
end-effector task moves (a held finger) stays at q_start. Every number is deterministic in its
inputs.
"""

from __future__ import annotations

import math

import numpy as np

from systems.kernels import jit
from systems.kernels.chain import serial_chain_geometry
from systems.kernels.field import witness_jacobian_into

ACTIVE = 0.01      # [m] a pair this close to the clearance is a candidate row of level 2
LIFT = 0.002       # [m] such a row asks for this much more than the clearance (Drake's IK: + 2 mm)
STEP_M = 0.05      # [m] the largest end-effector correction one iteration asks for
STEP_RAD = 0.2     # [rad] the largest joint step of one iteration (the trust radius' largest)
POSTURE_GAIN = 0.3  # of the distance to q_start, per iteration, in the tasks' null space
DAMPING = 0.1     # λ of each level's damped pseudo-inverse (a near-singular task moves slower, never far)
RANK_TOL = 1e-6    # singular values below this share of the largest are outside a task's row space
CONVERGED = 1e-4   # [rad] a step this small ends the iteration
STALL = 25         # iterations without a smaller violation end it


@jit
def _damped_pinv_and_projector(A):
    """From A's SVD: the damped pseudo-inverse Σ vᵢ σᵢ/(σᵢ² + λ²) uᵢᵀ (n × r) and the exact projector
    Σ vᵢ vᵢᵀ onto A's row space (σᵢ above RANK_TOL of the largest), for an r × n A (r may be 0)."""
    n = A.shape[1]
    X, P = np.zeros((n, A.shape[0])), np.zeros((n, n))
    if A.shape[0] == 0 or not np.any(A):
        return X, P
    U, sv, Vt = np.linalg.svd(A, full_matrices=False)
    for i in range(len(sv)):
        if sv[i] <= RANK_TOL * sv[0]:
            break
        w = sv[i] / (sv[i] * sv[i] + DAMPING * DAMPING)
        for a in range(n):
            for c in range(A.shape[0]):
                X[a, c] += Vt[i, a] * U[c, i] * w
            for c in range(n):
                P[a, c] += Vt[i, a] * Vt[i, c]
    return X, P


@jit
def _clamp_norm(e, limit):
    n = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
    return e * (limit / n) if n > limit else e


@jit
def _rows(q, goals, leader, clearance, chain, mask):
    """The task stack at q: levels 1–3 (A1, b1), (Ac, bc), (A2, b2), the least pair distance and each
    end-effector's error norm."""
    nv = len(q)
    with_pairs = clearance >= 0.0
    g = serial_chain_geometry(q, chain, clearance + ACTIVE if with_pairs else -1.0)
    n_ee = 2 if leader < 0 else 1
    m = len(g.dist) if with_pairs else 0
    A1, b1 = np.zeros((3 * n_ee, nv)), np.zeros(3 * n_ee)
    Ac, bc = np.zeros((m, nv)), np.zeros(m)
    A2, b2 = np.zeros((0 if leader < 0 else 3, nv)), np.zeros(0 if leader < 0 else 3)
    err = np.zeros(2)
    r = 0
    for k in range(2):
        e = goals[k] - g.p_E[k]
        err[k] = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
        e = _clamp_norm(e, STEP_M)
        if leader < 0 or k == leader:
            A1[r:r + 3] = g.J_E[k, 3:]
            b1[r:r + 3] = e
            r += 3
        else:
            A2[:] = g.J_E[k, 3:]
            b2[:] = e
    d_min = math.inf
    J_l, J_r = np.zeros((3, nv)), np.zeros((3, nv))
    for i in range(m):
        d_min = min(d_min, g.dist[i])
        witness_jacobian_into(J_l, g.J_E, g.p_E, 0, g.p_l[i], mask[g.row_l[i]])
        witness_jacobian_into(J_r, g.J_E, g.p_E, 1, g.p_r[i], mask[g.row_r[i]])
        for j in range(nv):  # the distance's gradient: n̂ᵀ (J_l − J_r), n̂ from right to left
            Ac[i, j] = (g.n_l[i, 0] * (J_l[0, j] - J_r[0, j]) + g.n_l[i, 1] * (J_l[1, j] - J_r[1, j])
                        + g.n_l[i, 2] * (J_l[2, j] - J_r[2, j]))
        bc[i] = min(clearance + LIFT - g.dist[i], STEP_M)
    return A1, b1, Ac, bc, A2, b2, d_min, err


@jit
def _level(dq, N, A, b):
    """Task A dq = b in the null space N of the levels above: dq += (A N)⁺ (b − A dq), and N
    narrowed by A N's row space (the recursive null-space projector of Siciliano & Slotine 1991;
    exact, so that no lower level leaks into a higher one)."""
    if A.shape[0] == 0:
        return dq, N
    X, P = _damped_pinv_and_projector(A @ N)
    return dq + X @ (b - A @ dq), N - P


@jit
def _step(q, q_start, A1, b1, Ac, bc, A2, b2, free, active):
    """One prioritised step (levels 1–3, then the posture) over the free joints and the active
    clearance rows."""
    dq, N = _level(np.zeros(len(q)), np.eye(len(q)), A1 * free, b1)
    rows = np.flatnonzero(active)
    Aa, ba = np.zeros((len(rows), len(q))), np.zeros(len(rows))
    for t in range(len(rows)):
        Aa[t], ba[t] = Ac[rows[t]] * free, bc[rows[t]]
    dq, N = _level(dq, N, Aa, ba)
    dq, N = _level(dq, N, A2 * free, b2)
    dq += N @ (free * (-POSTURE_GAIN * (q - q_start)))
    return dq * free


@jit
def _violation(err, leader, bc):
    """How far q is from levels 1–2: the constrained end-effectors' error plus the pairs' shortfall
    below the clearance [m]."""
    v = err[0] + err[1] if leader < 0 else err[leader]
    for r in range(len(bc)):
        v += max(0.0, bc[r] - LIFT)
    return v


@jit
def goal_posture(q_start, guess, goals, leader, clearance, q_lower, q_upper, chain, mask, tol, iterations):
    """See the module docstring. `leader`: −1 both end-effectors constrained, else that arm's only;
    `clearance` < 0: the other arm ignored. Returns (q, feasible, the follower's distance to its goal
    (0 without a leader), the iterations used): feasible when the constrained end-effectors are
    within `tol` [m] of their goals and every pair at least `clearance` apart (q is always inside its
    bounds)."""
    nv = len(q_start)
    q = np.minimum(np.maximum(guess.copy(), q_lower), q_upper)
    J_E = serial_chain_geometry(q, chain, -1.0).J_E
    movable = np.zeros(nv)
    for j in range(nv):
        for k in range(2):
            if abs(J_E[k, 3, j]) + abs(J_E[k, 4, j]) + abs(J_E[k, 5, j]) > 0.0:
                movable[j] = 1.0
        if movable[j] == 0.0:
            q[j] = q_start[j]
    A1, b1, Ac, bc, A2, b2, d_min, err = _rows(q, goals, leader, clearance, chain, mask)
    used, radius = 0, STEP_RAD
    violation = _violation(err, leader, bc)
    best, best_at = violation, 0
    for used in range(1, iterations + 1):
        free, active = movable.copy(), bc > 0.0  # the joints not held at a bound, the pairs held apart
        for _ in range(nv + len(bc)):
            dq = _step(q, q_start, A1, b1, Ac, bc, A2, b2, free, active)
            changed = False
            for j in range(nv):  # saturation: a joint the step takes past its bound is held there
                if free[j] > 0.0 and (q[j] + dq[j] < q_lower[j] or q[j] + dq[j] > q_upper[j]):
                    free[j], changed = 0.0, True
            for r in range(len(bc)):  # a pair the step brings closer than clearance + LIFT
                if not active[r] and np.dot(Ac[r], dq) < bc[r]:
                    active[r], changed = True, True
            if not changed:
                break
        largest = np.abs(dq).max()
        if largest > radius:
            dq *= radius / largest
        q = np.minimum(np.maximum(q + dq, q_lower), q_upper)
        A1, b1, Ac, bc, A2, b2, d_min, err = _rows(q, goals, leader, clearance, chain, mask)
        new = _violation(err, leader, bc)
        radius = max(0.5 * radius, 1e-3) if new > violation + 1e-12 else min(1.5 * radius, STEP_RAD)
        violation = new
        if violation < 0.999 * best:
            best, best_at = violation, used
        if largest < CONVERGED or used - best_at > STALL:
            break
    lead_err = max(err[0], err[1]) if leader < 0 else err[leader]
    feasible = lead_err <= tol and (clearance < 0.0 or d_min >= clearance)
    return q, feasible, 0.0 if leader < 0 else err[1 - leader], used


@jit
def least_distance(q, chain):
    """The least signed distance between the arms' capsules at q [m]."""
    g = serial_chain_geometry(q, chain, math.inf)
    return g.dist.min() if len(g.dist) else math.inf


@jit
def edge_clear(q0, q1, chain, clearance, step):
    """Whether every configuration of the straight edge q0 → q1, sampled at most `step` apart (the
    Euclidean joint-space distance, as Drake's collision checker steps an edge; both ends included),
    keeps the arms at least `clearance` apart."""
    n = max(1, int(math.ceil(np.linalg.norm(q1 - q0) / step)))
    for i in range(n + 1):
        g = serial_chain_geometry(q0 + (q1 - q0) * (i / n), chain, clearance)
        for t in range(len(g.dist)):
            if g.dist[t] < clearance:
                return False
    return True
