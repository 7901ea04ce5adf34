"""VpApfPlusController: `vp_apf_plus`, our law on top of the paper's VP-APF (Eq 18–23), for arms that
must pass each other. Every component is a switch of `VpApfPlusParams` (README: ablation table).

For arm k with end-effector E, in every control period:

  reference   q_ref(s), p_ref(s): a point s along the plan (a collision-free joint-space path to a
              goal posture that holds both goals d + plan_margin apart, `DualArmPlanner`), and the
              end-effector positions along it; s advances at the path's speed times
              (1 − e/track_error), e the largest joint error of the commanded posture, so the
              reference waits for arms held back by the repulsion. Without a plan, q_ref is the goal
              posture and p_ref the goal.
  Eq 18       v_att = ζ-saturated attraction towards p_ref (a moving goal);
  Eq 19–20    v_rep at every repelling pair, with the goal distance of Eq 15 measured to the final
              target (so the repulsion fades near the goal as in VP-APF, not near the moving one);
  circulation v_c = κ |v_rep| t̂ at the left witness and −κ |v_rep| t̂ at the right one (mirror
              images), t̂ ⊥ n̂ from the axis a = n̂ × t̂₀ fixed when the pair came into range, t̂₀ the
              tangential part of the nominal relative attraction v_att,L − v_att,R (Becker et al. 2021);
  Eq 21–23    q̇ = q̇_ff + J_E⁺ v_att + N_E (K (q_ref − q) + q̇_limits)
                 + Σ_{witness on E's link} J_m⁺ (v_rep + v_c)
                 + Σ_{other witnesses} [β (J_m N_E)⁺ + (1 − β) J_m⁺] (v_rep + v_c),
              N_E = I − J_E⁺ J_E the end-effector task's null-space projector (exact pseudo-inverse:
              Jᵀ(J Jᵀ)⁻¹, the SVD near a singularity), β = min(1, ρ/critical_clearance): task
              priority (Maciejewski & Klein 1985) away from d, Eq 22's full repulsion close to it;
              q̇_ff the path's velocity. A joint at its limit that q̇ pushes further is taken out of
              every Jacobian and term and q̇ re-solved (saturation in the null space, Flacco et al.
              2012); q̇_limits pushes joints out of limit_band, never past the reference posture.
  watchdog    both arms commanded slower than watchdog_speed, not at their targets, for
              watchdog_time: if they are closer than d + p1, the leader keeps its goal and the
              follower yields (the plan is remade to the posture nearest its goal that keeps
              d + plan_margin) for at most yield_time, then both replan to their own goals from where
              they are; if they are not (an arm stuck in a bad posture), both replan at once.
  Algorithm 1 VP-APF's random disturbance, as in `vp_apf`, once the path is done.
  damper      last, q̇ is projected so that no repelling pair closes faster than γ ρ (ḋ ≥ −γ ρ).

Conflicting goals (no posture holds both d + plan_margin apart) are planned as a yield from the
start: the leader (`leader`: auto = the arm nearer its goal) reaches, the follower stops at the
posture nearest its goal. Plans are made in an initialization event and in a 10 Hz supervisory
unrestricted update, and live in the Context (abstract state), as do the progress s, the watchdog's
timer and the circulation axes (discrete state). Ports as `ApfLawBase`, plus `plan_status`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector

from systems.apf_common import _KV, ApfLawBase
from systems.apf_params import VpApfPlusParams
from systems.vp_apf import VpApfController

# plan_status / memory layout (discrete state).
S, TIMER, FLAG, YIELDING, YIELDED, REPLANS, YIELD_T0, CLOSE, SPEED = range(9)
MEMORY = 9  # then the circulation axes, 3 per (left row, right row) pair
SUPERVISE_PERIOD = 0.1  # [s], the watchdog's and re-planner's rate
_MAX_SEGMENT = 0.05  # [rad], the dense path's largest joint step


def _inverse_3x3(A):
    """A⁻¹ of a symmetric 3×3 matrix by its adjugate (on floats: cheaper than numpy's solve for one
    3×3 system), or None where A is near singular (det ≤ 1e-9 · trace³)."""
    (a, b, c), (_, d, e), (_, _, f) = A.tolist()
    c00, c01, c02 = d * f - e * e, c * e - b * f, b * e - c * d
    c11, c12, c22 = a * f - c * c, b * c - a * e, a * d - b * b
    det = a * c00 + b * c01 + c * c02
    if not det > 1e-9 * (a + d + f) ** 3:
        return None
    return np.array(((c00, c01, c02), (c01, c11, c12), (c02, c12, c22))) / det


@dataclass(frozen=True)
class Plan:
    """A plan (immutable; replaced, never edited): dense waypoints W (K, nq), end-effector positions
    along them E (K, 2, 3), segment durations T (K − 1,), the largest-joint distance left at each
    waypoint D (K,), the final end-effector targets (2, 3), the goals it was made for, the arm that
    yields (−1: none), whether the goals provably conflict, and which path was found (straight,
    arm_by_arm, rrt; posture: none found, the goal posture is pulled directly; none: no goal
    posture either, VP-APF's attraction to the goals)."""

    W: np.ndarray
    E: np.ndarray
    T: np.ndarray
    D: np.ndarray
    targets: np.ndarray
    goals: np.ndarray
    yielding: int
    conflict: bool
    kind: str


class VpApfPlusController(VpApfController):
    """See module docstring.

    Args: as `VpApfController`, plus `planner`, a `DualArmPlanner` of the same robot (its own plant).
    """

    def __init__(self, plant, arms, goals, safety_distance, control_period, goal_tolerance, q0,
                 params: VpApfPlusParams, seed: int = 0, planner=None):
        params.validate()
        super().__init__(plant, arms, goals, safety_distance, control_period, goal_tolerance, q0, params, seed=seed)
        self._P = params
        self._planner = planner
        self._q0 = np.asarray(q0, dtype=float)
        self._ctx_plan = plant.CreateDefaultContext()  # scratch for the plan's end-effector positions
        self._blocks = [(c, c) if isinstance(c, slice) else np.ix_(c, c) for c in self._cols]
        n_rows = 2 + sum(len(plant.GetCollisionGeometriesForBody(plant.get_body(b)))
                         for a in arms for b in a.body_indices)
        self._n_rows = n_rows
        memory = np.zeros(MEMORY + 3 * n_rows * n_rows)
        memory[[YIELDING, YIELDED]] = -1.0
        self._mem_index = self.DeclareDiscreteState(BasicVector(memory))
        self._plan_index = self.DeclareAbstractState(AbstractValue.Make(self._direct_plan(self._q0, self._goals)))
        self.DeclareInitializationUnrestrictedUpdateEvent(self._initialize)
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_sec=SUPERVISE_PERIOD, offset_sec=SUPERVISE_PERIOD,
                                                    update=self._supervise)
        self.DeclareStateOutputPort("plan_status", self._mem_index)

    def bind_geometry(self, inspector) -> None:
        super().bind_geometry(inspector)
        # A witness is on the end-effector's link when every joint of its arm moves it (the link
        # the end-effector frame is welded to).
        mask = self._mask[:, 0, :]
        self._on_ee = np.array([True, True] + [mask[r].sum() >= len(self._arms[0].v_indices)
                                                for r in range(2, len(mask))], dtype=bool)

    # -- plans (in events, never per step) --------------------------------------------------------
    def _ee_positions(self, q) -> np.ndarray:
        self._plant.SetPositions(self._ctx_plan, q)
        return np.concatenate([self._plant.CalcPointsPositions(self._ctx_plan, f, self._zero3, self._world)
                               for f in self._ee], axis=1).T

    def _timed(self, W, targets, goals, yielding, conflict, kind) -> Plan:
        """Densify the waypoints and give each segment the time of the path's speeds."""
        P = self._P
        dense = [W[0]]
        for a, b in zip(W[:-1], W[1:]):
            n = max(1, int(math.ceil(np.abs(b - a).max() / _MAX_SEGMENT)))
            dense += [a + (b - a) * (i / n) for i in range(1, n + 1)]
        W = np.array(dense)
        E = np.array([self._ee_positions(q) for q in W])
        dq = np.abs(np.diff(W, axis=0)).max(axis=1) if len(W) > 1 else np.zeros(0)
        dx = np.linalg.norm(np.diff(E, axis=0), axis=2).max(axis=1) if len(W) > 1 else np.zeros(0)
        # The end-effector speed: path_speed near the other arm, path_speed_far where both ends of a
        # segment are beyond the influence distance (SceneGraph's distance at each waypoint).
        if len(W) > 1 and self._planner is not None:
            far = np.array([self._planner.distance(q) > self._d + self._p1 for q in W])
            v_ee = np.where(far[:-1] & far[1:], P.path_speed_far, P.path_speed)
        else:
            v_ee = P.path_speed
        T = np.maximum(np.maximum(dq / P.path_joint_speed, dx / v_ee), 1e-6)
        D = np.r_[np.cumsum(dq[::-1])[::-1], 0.0]  # remaining largest-joint distance at each waypoint
        return Plan(W, E, T, D, np.asarray(targets, dtype=float), np.asarray(goals, dtype=float), yielding,
                    conflict, kind)

    def _direct_plan(self, q, goals) -> Plan:
        """No posture, no path: the goals themselves (VP-APF's attraction)."""
        return Plan(np.array([q]), self._ee_positions(q)[None], np.zeros(0), np.zeros(1), np.asarray(goals, dtype=float),
                    np.asarray(goals, dtype=float), -1, False, "none")

    def _leader(self, q, goals) -> int:
        if self._P.leader != "auto":
            return 0 if self._P.leader == "left" else 1
        err = np.linalg.norm(self._ee_positions(q) - goals, axis=1)
        return int(err[1] < err[0])  # the arm nearer its goal leads (left on a tie)

    def _make_plan(self, q, goals, attempt: int, yield_leader: int | None = None) -> Plan:
        """The goal posture and the path from q (deterministic in (seed, attempt))."""
        P, planner = self._P, self._planner
        goals = np.asarray(goals, dtype=float)
        if planner is None or not (P.goal_posture or P.plan or P.watchdog):
            return self._direct_plan(q, goals)
        rng = np.random.default_rng((self._seed, attempt))
        q_goal, conflict, yielding = None, False, -1
        margins = (P.plan_margin, 0.5 * P.plan_margin)
        if yield_leader is None:
            proven = planner.goals_conflict(goals, self._d)
            if not proven:
                for margin in margins:
                    planner.set_margin(margin)
                    q_goal = planner.goal_configuration(q, goals, rng, seeds=3)
                    if q_goal is not None:
                        break
            if q_goal is None:
                # Proven: no posture holds both goals d apart; else none was found, and a yield
                # ends like a watchdog's (the plan for both goals is tried again).
                conflict, yield_leader = proven, self._leader(q, goals)
        if q_goal is None:
            # The follower keeps one plan_margin more from the leader's goal posture than the path
            # needs, so that the leader's last centimetres are not fought by the repulsion. A leader
            # that cannot reach its goal with the follower d away (its base is too near the other
            # arm's) hands the lead to the other arm.
            # A yield posture the path cannot reach hands the lead over too (the first posture found
            # is kept if neither leader has a path).
            first = None
            for leader in (yield_leader, 1 - yield_leader):
                for margin in (2.0 * P.plan_margin, P.plan_margin, 0.5 * P.plan_margin):
                    planner.set_margin(margin)
                    q_goal = planner.goal_configuration(q, goals, rng, leader=leader, seeds=4)
                    if q_goal is not None:
                        break
                if q_goal is None:
                    continue
                if first is None:
                    first = (q_goal, leader)
                if not P.plan:
                    break
                planner.set_margin(P.plan_margin)
                path = planner.path(q, q_goal, rng)
                if path is not None:
                    return self._planned(path, q, q_goal, goals, 1 - leader, conflict)
            if first is None:
                return self._direct_plan(q, goals)
            q_goal, leader = first
            yielding = 1 - leader
        if q_goal is None:
            return self._direct_plan(q, goals)
        if yielding >= 0:
            planner.set_margin(P.plan_margin)
        path = planner.path(q, q_goal, rng) if P.plan else None
        return self._planned(path, q, q_goal, goals, yielding, conflict)

    def _planned(self, path, q, q_goal, goals, yielding, conflict) -> Plan:
        targets = goals.copy()
        if yielding >= 0:
            targets[yielding] = self._ee_positions(q_goal)[yielding]
        if path is None:
            return self._timed(np.array([q_goal]), targets, goals, yielding, conflict, "posture")
        kind = "rrt" if len(path) > 3 else ("straight" if len(path) == 2 else "arm_by_arm")
        return self._timed(path, targets, goals, yielding, conflict, kind)

    def _goals_now(self, context) -> np.ndarray:
        return self._goal_port.Eval(context).reshape(2, 3) if self._goal_port.HasValue(context) else self._goals

    def _initialize(self, context, state):
        q = self._state_port.Eval(context)[:self._nq]
        plan = self._make_plan(q, self._goals_now(context), attempt=0)
        state.get_mutable_abstract_state(self._plan_index).set_value(plan)
        mem = state.get_mutable_discrete_state(self._mem_index).get_mutable_value()
        mem[:] = 0.0
        mem[YIELDING] = mem[YIELDED] = plan.yielding

    def _supervise(self, context, state):
        """10 Hz: replan when the goals moved, when the watchdog fired, or when a yield is over."""
        P = self._P
        plan = context.get_abstract_state(self._plan_index).get_value()
        mem = state.get_mutable_discrete_state(self._mem_index).get_mutable_value()
        goals = self._goals_now(context)
        q = self._state_port.Eval(context)[:self._nq]
        t = context.get_time()
        new, leader = None, None
        if np.abs(goals - plan.goals).max() > 0.01:
            new = "goals"
        elif P.watchdog and mem[FLAG] > 0.0:
            new = "deadlock"
            if plan.yielding < 0 and not plan.conflict and mem[CLOSE] > 0.0:
                leader = self._leader(q, goals)  # arms stuck in front of each other: one yields
        elif plan.yielding >= 0 and not plan.conflict:
            lead = 1 - plan.yielding
            at_goal = np.linalg.norm(self._ee_positions(q)[lead] - goals[lead]) < self._tol
            if at_goal or t - mem[YIELD_T0] >= P.yield_time:
                new = "resume"
        if new is None:
            return
        mem[REPLANS] += 1.0
        plan = self._make_plan(q, goals, attempt=int(mem[REPLANS]), yield_leader=leader)
        state.get_mutable_abstract_state(self._plan_index).set_value(plan)
        mem[S] = mem[TIMER] = mem[FLAG] = 0.0
        mem[YIELDING] = plan.yielding
        if plan.yielding >= 0:
            mem[YIELDED] = plan.yielding
            mem[YIELD_T0] = t

    # -- the update -------------------------------------------------------------------------------
    def _null_space(self, J_E) -> np.ndarray:
        """(nv, nv) block-diagonal projector onto the null space of both end-effectors' position tasks:
        N_k = I − J_kᵀ (J_k J_kᵀ)⁻¹ J_k on arm k's joints (the exact pseudo-inverse); where J_k J_kᵀ is
        near singular (a stretched arm), from J_k's SVD instead."""
        N = np.eye(self._nv)
        for k, c in enumerate(self._cols):
            J = J_E[k, 3:, c]
            inv = _inverse_3x3(J @ J.T)
            if inv is not None:
                block = J.T @ (inv @ J)
            else:
                _, sv, Vt = np.linalg.svd(J)
                V = Vt[:int(np.sum(sv > 1e-9 * max(sv[0], 1e-300)))]
                block = V.T @ V
            N[self._blocks[k]] -= block
        return N

    def _limits(self, q, q_ref) -> np.ndarray:
        """Joint-limit avoidance speed: limit_gain × depth inside the limit band, away from the limit;
        the band is narrowed to the reference posture's own distance to the limit (a goal posture
        near a limit is not fought)."""
        P = self._P
        if P.limit_gain == 0.0 or P.limit_band == 0.0:
            return np.zeros(self._nv)
        band_lo = np.minimum(P.limit_band, np.maximum(q_ref - self._q_lower, 0.0))
        band_hi = np.minimum(P.limit_band, np.maximum(self._q_upper - q_ref, 0.0))
        lo = np.maximum(0.0, band_lo - (q - self._q_lower))
        hi = np.maximum(0.0, band_hi - (self._q_upper - q))
        return P.limit_gain * (lo - hi)

    def _joint_velocity(self, J_E, J_w, V_att, V_w, beta, posture, qd_ff, free):
        """Eq 21–23 with the null-space terms: q̇ = q̇_ff + Σ J_E⁺ v_att + N (posture + limits)
        + Σ_witnesses [β (J_m N)⁺ + (1 − β) J_m⁺] v_w, the joints outside `free` (None: all) taken
        out of every Jacobian and term."""
        if free is not None:
            J_E = J_E * free
            J_w = None if J_w is None else J_w * free
            posture = posture * free
            qd_ff = None if qd_ff is None else qd_ff * free
        P = self._P
        N = self._null_space(J_E) if P.null_space else None
        qd = np.zeros(self._nv) if qd_ff is None else qd_ff.copy()
        qd += posture if N is None else N @ posture
        J_rows, V_rows = J_E[:, 3:], V_att
        if J_w is not None:
            if beta is None:
                J_rows, V_rows = np.concatenate((J_rows, J_w)), np.concatenate((V_rows, V_w))
            else:
                full, null = beta < 1.0, beta > 0.0
                J_rows = np.concatenate((J_rows, J_w[full], J_w[null] @ N))
                V_rows = np.concatenate((V_rows, (1.0 - beta[full])[:, None] * V_w[full],
                                         beta[null][:, None] * V_w[null]))
        return qd + self._map(J_rows, V_rows)                      # Eq 21–23, damped inverses

    def _update(self, context, discrete_state):
        t0 = time.perf_counter()
        P = self._P
        x = self._state_port.Eval(context)
        query = self._query_port.Eval(context)
        plan = context.get_abstract_state(self._plan_index).get_value()
        mem_old = context.get_discrete_state(self._mem_index).get_value()
        mem = discrete_state.get_mutable_value(self._mem_index)
        q = x[:self._nq]
        q_des = context.get_discrete_state(self._desired_index).get_value()[:self._nq]
        dt = self._dt

        # The reference along the plan, and its progress.
        s, K = mem_old[S], len(plan.W)
        if K > 1 and s < K - 1:
            i = int(s)
            f = s - i
            q_ref = plan.W[i] + f * (plan.W[i + 1] - plan.W[i])
            p_ref = plan.E[i] + f * (plan.E[i + 1] - plan.E[i])
            gate = max(0.0, 1.0 - np.abs(q_ref - q_des).max() / P.track_error)
            # The reference's joint speed, within the path's acceleration: ramped up from the last
            # one, and down so that it can stop at the path's end (no velocity steps: no jerk).
            step = plan.D[i] - plan.D[i + 1]  # this segment's largest joint step [rad]
            speed = min(gate * step / plan.T[i], mem_old[SPEED] + P.path_acceleration * dt,
                        math.sqrt(2.0 * P.path_acceleration * (plan.D[i] - f * step)))
            mem[SPEED] = speed
            s_dot = speed / max(step, 1e-12)
            qd_ff = s_dot * (plan.W[i + 1] - plan.W[i])
            mem[S] = min(s + s_dot * dt, K - 1)
        else:
            q_ref, p_ref, qd_ff = plan.W[-1], plan.targets, None
            mem[SPEED] = 0.0
        if K == 1 or s >= K - 1:
            p_ref = plan.targets

        plant, ctx, W, z3 = self._plant, self._ctx, self._world, self._zero3
        ee_l, ee_r = self._ee
        plant.SetPositions(ctx, q)
        J_E = np.array((plant.CalcJacobianSpatialVelocity(ctx, _KV, ee_l, z3, W, W),
                        plant.CalcJacobianSpatialVelocity(ctx, _KV, ee_r, z3, W, W)))
        p_E = np.concatenate((plant.CalcPointsPositions(ctx, ee_l, z3, W),
                              plant.CalcPointsPositions(ctx, ee_r, z3, W)), axis=1).T
        e = p_ref - p_E
        en_ref = np.sqrt((e * e).sum(axis=1))
        g = plan.targets - p_E
        en = np.sqrt((g * g).sum(axis=1))  # to the final targets: Eq 15's goal distance
        V_att = e * np.array([[self._attraction_gain(en_ref[0])], [self._attraction_gain(en_ref[1])]])

        d_min, dist, weights, rows, n_l, p_l, p_r = self._pairs_scene_graph(query)
        m = len(dist)
        use_posture = P.goal_posture and plan.kind != "none"  # "none": no goal posture was found
        posture = (P.posture_gain * (q_ref - q) if use_posture else np.zeros(self._nv)) + self._limits(q, q_ref)

        # The repulsions (+ circulation) at the witnesses, and how much of each goes to the null space.
        J_w = V_w = beta = None
        if m:
            Jw = self._row_jacobians(J_E, p_E, rows, p_l, p_r)
            J_w = Jw[2:]
            s_l, s_r = self._repulsion_speeds(dist, weights, en[0], en[1])
            V_w = np.concatenate((np.array(s_l)[:, None] * n_l, np.array(s_r)[:, None] * n_l))  # left, right
            if P.circulation > 0.0:
                mem[MEMORY:] = self._circulate(V_w, mem_old[MEMORY:], rows, n_l, s_l, s_r, V_att, m)
            elif mem_old[MEMORY:].any():
                mem[MEMORY:] = 0.0
            if P.null_space:
                rho = np.asarray(dist) - self._d
                beta = np.minimum(np.maximum(rho, 0.0) * (1.0 / max(P.critical_clearance, 1e-12)), 1.0)
                beta = np.concatenate((beta, beta))
                beta[self._on_ee[rows[2:]]] = 0.0
            V_l, V_r = V_w[:m], V_w[m:]
        elif mem_old[MEMORY:].any():
            mem[MEMORY:] = 0.0
        qd = self._joint_velocity(J_E, J_w, V_att, V_w, beta, posture, qd_ff, None)
        # A joint at its limit that the command pushes further is taken out of every task and the
        # rest re-solved (saturation in the null space, Flacco, De Luca & Khatib 2012): else the
        # clamp at the limit eats the end-effector's motion and the arm stalls short of its goal.
        locked = ((q_des <= self._q_lower + 1e-9) & (qd < 0.0)) | ((q_des >= self._q_upper - 1e-9) & (qd > 0.0))
        if locked.any():
            qd = self._joint_velocity(J_E, J_w, V_att, V_w, beta, posture, qd_ff, ~locked)

        # Watchdog (undisturbed command), then Algorithm 1's disturbance as in VP-APF.
        c_l, c_r = self._cols
        slow = max(qd[c_l] @ qd[c_l], qd[c_r] @ qd[c_r]) < P.watchdog_speed ** 2
        # Away from the targets; on conflicting goals only the leader's counts (the follower stops
        # where d allows, which is the end of the task, not a deadlock).
        away = (en[1 - plan.yielding] if plan.conflict and plan.yielding >= 0 else en.max()) >= self._tol
        close = m > 0 and d_min - self._d < self._p1
        mem[TIMER] = mem_old[TIMER] + dt if (slow and away) else 0.0
        mem[CLOSE] = float(close)
        mem[FLAG] = 1.0 if (P.watchdog and mem[TIMER] >= P.watchdog_time) else mem_old[FLAG]
        modes = []
        # Algorithm 1's disturbance only once the path is done: an arm that waits for its turn on
        # the path is slow on purpose.
        finish = super()._finish if qd_ff is None else ApfLawBase._finish.__get__(self)
        for k, c in enumerate(self._cols):
            qk, mode = finish(k, qd[c], en[k], m > 0, context)
            qd[c] = qk
            modes.append(mode)
        if m and P.damper_rate > 0.0:
            qd = self._damp(qd, Jw, n_l, dist, m)
        self._command(discrete_state, qd)

        tel = [d_min, d_min - self._d]
        if m:
            i = dist.index(d_min)
            tel += p_l[i].tolist() + p_r[i].tolist() + V_att.ravel().tolist() + V_l[i].tolist() + V_r[i].tolist()
        else:
            tel += [0.0] * 6 + V_att.ravel().tolist() + [0.0] * 6
        tel += [modes[0], modes[1], en[0], en[1], m]
        discrete_state.get_mutable_value(self._telemetry_index)[:] = tel
        self.step_times_us.append((time.perf_counter() - t0) * 1e6)

    def _circulate(self, V_w, axes_old, rows, n_l, s_l, s_r, V_att, m):
        """Add the circulation speeds to the witness rows V_w (left then right) in place; returns the
        new axis memory: each pair in range keeps the axis it was given when it came into range."""
        P = self._P
        axes = axes_old.reshape(self._n_rows, self._n_rows, 3)
        new_axes = np.zeros_like(axes)
        for j in range(m):
            rl, rr = rows[2 + j], rows[2 + m + j]
            a = axes[rl, rr]
            if not a.any():
                a = self._circulation_axis(n_l[j], V_att[0] - V_att[1])
            new_axes[rl, rr] = a
            t_hat = np.cross(a, n_l[j])
            nt = np.linalg.norm(t_hat)
            if nt > 1e-9:
                t_hat /= nt
                V_w[j] += P.circulation * abs(s_l[j]) * t_hat
                V_w[m + j] -= P.circulation * abs(s_r[j]) * t_hat
        return new_axes.ravel()

    def _damp(self, qd, Jw, n_l, dist, m, passes: int = 3):
        """The velocity damper: for each repelling pair, ḋ = n̂ᵀ (J_left − J_right) q̇ ≥ −γ ρ, with
        ρ = max(d_i − d, 0); a violated row is met by the least-norm change of q̇ along its
        gradient, over a few passes (the rows are few and nearly independent)."""
        G = np.einsum("jk,jkn->jn", n_l, Jw[2:2 + m] - Jw[2 + m:2 + 2 * m])  # ∂d_i/∂q, (m, nv)
        bound = -self._P.damper_rate * np.maximum(np.asarray(dist) - self._d, 0.0)
        if (G @ qd >= bound).all():
            return qd
        for _ in range(passes):
            rate = G @ qd
            worst = int(np.argmin(rate - bound))
            if rate[worst] >= bound[worst] - 1e-12:
                break
            g = G[worst]
            qd = qd + g * ((bound[worst] - rate[worst]) / max(g @ g, 1e-12))
        return qd

    @staticmethod
    def _circulation_axis(n_hat, v_rel) -> np.ndarray:
        """The rotation axis a = n̂ × t̂₀ of a pair's circulation, t̂₀ the part of the nominal relative
        motion (left minus right attraction) perpendicular to n̂; head-on, the world z axis's
        right-hand turn about n̂ (then x)."""
        t = v_rel - (v_rel @ n_hat) * n_hat
        if np.linalg.norm(t) < 1e-6:
            ref = np.array([0.0, 0.0, 1.0]) if abs(n_hat[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
            t = np.cross(ref, n_hat)
        a = np.cross(n_hat, t)
        return a / np.linalg.norm(a)

    def summary(self, root_context) -> dict:
        """What the run's JSON reports of this law: the arm that yielded (or None), the replans and
        the kind of the last plan."""
        ctx = self.GetMyContextFromRoot(root_context)
        mem = ctx.get_discrete_state(self._mem_index).get_value()
        plan = ctx.get_abstract_state(self._plan_index).get_value()
        yielded = int(mem[YIELDED])
        return {"yielded": None if yielded < 0 else self._arms[yielded].name, "replans": int(mem[REPLANS]),
                "plan": plan.kind}
