"""VpApfPlusController: `vp_apf_plus`, our law on top of the paper's VP-APF (Eq 18–23), for arms that
must pass each other. Every component is a switch of `VpApfPlusParams` (docs/vp_apf_plus.md: ablation).

For arm k with end-effector E, in every control period:

  reference   q_ref(s), p_ref(s): a point s along the plan (a collision-free joint-space path to a
              goal posture that holds both goals d + plan_margin apart, `DualArmPlanner`), and the
              end-effector positions along it; s advances at the path's speed times
              (1 − e/track_error), e the largest joint error of the measured posture, so the
              reference waits for arms held back by the repulsion or lagging behind it (its
              progress follows the arms, not the command). Without a plan, q_ref is the goal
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
              every Jacobian and term and q̇ re-solved, until no free joint is pushed into its limit
              (saturation in the null space, Flacco et al. 2012); q̇_limits pushes joints out of
              limit_band, never past the reference posture.
  watchdog    no progress over a window of watchdog_time while an arm (on conflicting goals: the
              leader) is away from its target: the reference did not advance by watchdog_speed ×
              watchdog_time and no arm away from its target came watchdog_progress (or half its
              distance) nearer it (`made_progress`); if the arms are closer than d + p1,
              the leader keeps its goal and the follower yields (the plan is remade to the posture
              nearest its goal that keeps d + plan_margin) for at most yield_time, then both replan
              to their own goals from where they are; if they are not (an arm stuck in a bad
              posture), both replan at once.
  watch       the plan's progress follows the measured posture (above); a replan from where the
              arms are is asked for when they have been track_error or more from the reference for
              off_plan_time, or when the next WATCH_AHEAD waypoints, moved by the arms' deviation
              from the reference, come closer than d where the plan kept d (`plan_broken`).
  Algorithm 1 VP-APF's random disturbance, as in `vp_apf`, once the path is done.
  damper      last, q̇ is projected so that no repelling pair closes faster than γ ρ (ḋ ≥ −γ ρ).

Conflicting goals (no posture holds both d + plan_margin apart) are planned as a yield from the
start: the leader (`leader`: auto = the arm nearer its goal) reaches, the follower stops at the
posture nearest its goal. Plans are asked for in an initialization event and in a 10 Hz supervisory
unrestricted update; a plan takes over `plan_latency` later (`budget`: plan_budget_s after it was
asked for, at the first update from then on), and until then the law goes on with the plan it has.
With a `PlannerWorker` (where the wall clock matters: `--realtime`, `control` over LCM) the plan is
made in the worker's process instead, and the supervisory event collects it: a plan asked for at t
takes over at the first tick at or after both its answer and t + plan_budget_s (`budget`), or at the
first tick after its answer; no update waits for it.
Goals are read at every update: a move within replan_distance of the plan's goal shifts the plan's
end-effector path at once (in the kernel); a farther one asks for a new plan. The current and the
pending plan live in the Context (abstract state), as do the progress s, the watchdog's timer, the
pending plan's arrival and the circulation axes (discrete state: the `plan_status` part of
`ApfLawBase`'s state).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue

from systems.apf_params import VpApfPlusParams
from systems.kernels.layout import TEL_GOAL_ERROR, VpApfPlusRecord
from systems.kernels.vp_apf_plus import (ARRIVAL, ASKED_AT, CLOSE, GOALS, MEMORY, OFF_PLAN, OVER_BUDGET,  # noqa: F401
                                         PLANNING_TIME, REPLANS, REQUEST, SPEED, TAKEN, VP_APF_PLUS, WATCH_REPLANS,
                                         WINDOW_E0, WINDOW_S0, WINDOW_T0, WORST_PLAN, YIELD_T0, YIELDED, YIELDING,
                                         S, corner_speeds, pack_plan)
from systems.vp_apf import VpApfController

SUPERVISE_PERIOD = 0.1  # [s], the watchdog's and re-planner's rate
WATCH_AHEAD = 10  # waypoints of the plan's next segment that the watch checks (≤ 0.5 rad of path)
WATCH_REASONS = ("off_plan", "blocked")  # why the watch asks for a replan (`plan_broken`), as counted
_MAX_SEGMENT = 0.05  # [rad], the dense path's largest joint step


@dataclass(frozen=True)
class Plan:
    """A plan (immutable; replaced, never edited): dense waypoints W (K, nq), end-effector positions
    along them E (K, 2, 3), segment durations T (K − 1,), the largest-joint speed allowed at each
    waypoint V (K,) (`corner_speeds`: a stop at the end, corners turned within the path's
    acceleration), the final end-effector targets (2, 3), the goals it was made for, the arm that
    yields (−1: none), whether the goals provably conflict, and which path was found (straight,
    arm_by_arm, rrt; posture: none found, the goal posture is pulled directly; none: no goal
    posture either, VP-APF's attraction to the goals); and the arms' distance at each waypoint
    (K,; None for a plan of one waypoint), which the watch compares with (`plan_broken`)."""

    W: np.ndarray
    E: np.ndarray
    T: np.ndarray
    V: np.ndarray
    targets: np.ndarray
    goals: np.ndarray
    yielding: int
    conflict: bool
    kind: str
    clearance: np.ndarray | None = None

    table: np.ndarray = field(init=False, repr=False)  # derived: the compiled update's `plan` (pack_plan)

    def __post_init__(self):
        flags = (self.kind != "none", self.yielding, self.conflict)  # goal posture found, yielding arm, conflict
        object.__setattr__(self, "table", pack_plan(self.W, self.E, self.T, self.V, self.targets, self.goals, flags))


class VpApfPlusController(VpApfController):
    """See module docstring.

    Args: as `VpApfController`, plus `planner`, a `DualArmPlanner` of the same robot (its own plant),
    and `planner_worker`, a `systems.planner_worker.PlannerWorker` of the same law that makes the plans
    in its own process (None: they are made in the events that ask for them).
    """

    def __init__(self, *, plant, arms, goals, safety_distance, control_period, goal_tolerance, q0,
                 params: VpApfPlusParams, seed: int = 0, planner=None, inspector, goals_input: bool = False,
                 diagram=None, scene_graph=None, planner_worker=None):
        params.validate()
        n_rows = 2 + sum(len(plant.GetCollisionGeometriesForBody(plant.get_body(b)))
                         for a in arms for b in a.body_indices)
        memory = np.zeros(MEMORY + 3 * n_rows * n_rows)  # plan_status: the progress, the watchdog, the axes
        memory[[YIELDING, YIELDED, REQUEST]] = -1.0
        memory[[ARRIVAL, WINDOW_E0, WINDOW_E0 + 1]] = math.inf
        memory[GOALS:GOALS + 6] = np.asarray(goals, dtype=float).ravel()
        super().__init__(plant=plant, arms=arms, goals=goals, safety_distance=safety_distance,
                         control_period=control_period, goal_tolerance=goal_tolerance, q0=q0, params=params,
                         seed=seed, inspector=inspector, goals_input=goals_input, memory=memory, diagram=diagram,
                         scene_graph=scene_graph)
        # A witness is on the end-effector's link when every joint of its arm moves it (the link
        # the end-effector frame is welded to).
        mask = self._mask
        self._on_ee = np.array([True, True] + [mask[r].sum() >= len(self._arms[0 if self._is_left[r] else 1].v_indices)
                                                for r in range(2, len(mask))], dtype=bool)
        self._P = params
        self._planner = planner
        self._worker = planner_worker
        if planner is not None and self.serial_chains is not None:  # plan on the law's own capsules
            planner.use_compiled_geometry(self.serial_chains, self._mask)
        self._q0 = np.asarray(q0, dtype=float)
        self._ctx_plan = plant.CreateDefaultContext()  # scratch for the plan's end-effector positions
        P = params
        self._set_law(VP_APF_PLUS, VpApfPlusRecord(  # VP-APF's Eq 18–23 and Algorithm 1's parameters, then ours
            **self._record(params)._asdict(), posture_gain=P.posture_gain, track_error=P.track_error,
            path_acceleration=P.path_acceleration, critical_clearance=P.critical_clearance, limit_band=P.limit_band,
            limit_gain=P.limit_gain, circulation=P.circulation, dt=self._dt, goal_posture=float(P.goal_posture),
            null_space=float(P.null_space), damper_rate=P.damper_rate,
            path_speed=P.path_speed),
            on_ee=self._on_ee, seed=seed)
        direct = self._direct_plan(self._q0, self._goals)
        self._plan_index = self.DeclareAbstractState(AbstractValue.Make(direct))  # the plan followed
        self._pending_index = self.DeclareAbstractState(AbstractValue.Make(direct))  # the one being made
        self._taken_at, self._arrival_at = self._memory.start + TAKEN, self._memory.start + ARRIVAL  # in x
        self.DeclareInitializationUnrestrictedUpdateEvent(self._initialize)
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_sec=SUPERVISE_PERIOD, offset_sec=SUPERVISE_PERIOD,
                                                    update=self._supervise)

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
        # segment are beyond the influence distance (the planner's distance at each waypoint).
        clearance = None
        if len(W) > 1 and self._planner is not None:
            clearance = np.array([self._planner.distance(q) for q in W])
            far = clearance > self._d + self._p1
            v_ee = np.where(far[:-1] & far[1:], P.path_speed_far, P.path_speed)
        else:
            v_ee = P.path_speed
        T = np.maximum(np.maximum(dq / P.path_joint_speed, dx / v_ee), 1e-6)
        V = corner_speeds(W, P.path_acceleration, self._dt)
        return Plan(W, E, T, V, np.asarray(targets, dtype=float), np.asarray(goals, dtype=float), yielding,
                    conflict, kind, clearance)

    def _plans(self) -> bool:
        """Whether this law makes plans at all (a planner, and a component that uses one)."""
        P = self._P
        return self._planner is not None and (P.goal_posture or P.plan or P.watchdog)

    def _waiting_plan(self, q, goals) -> Plan:
        """Before the first plan takes over: hold q (the end-effectors' target where they are, the
        posture pulled to q), VP-APF's repulsion in charge. Starting towards the goals would mean one
        velocity step now and a second when the plan takes over (bench, free tasks: 400× the chatter
        of a start along the plan)."""
        E = self._ee_positions(q)
        return Plan(np.array([q]), E[None], np.zeros(0), np.zeros(1), E, np.asarray(goals, dtype=float), -1, False,
                    "waiting")

    def _direct_plan(self, q, goals) -> Plan:
        """No posture, no path: the goals themselves (VP-APF's attraction)."""
        return Plan(np.array([q]), self._ee_positions(q)[None], np.zeros(0), np.zeros(1), np.asarray(goals, dtype=float),
                    np.asarray(goals, dtype=float), -1, False, "none")

    def _leader(self, q, goals) -> int:
        if self._P.leader != "auto":
            return 0 if self._P.leader == "left" else 1
        err = np.linalg.norm(self._ee_positions(q) - goals, axis=1)
        return int(err[1] < err[0])  # the arm nearer its goal leads (left on a tie)

    def make_plan(self, q, goals, attempt: int = 0, yield_leader: int | None = None) -> Plan:
        """The goal posture and the path from q to `goals` (deterministic in (seed, attempt)); with
        `yield_leader`, the yield that leader's goal asks for. What the law's events ask for (attempt 0:
        its initialization's), and what a `PlannerWorker` answers."""
        P, planner = self._P, self._planner
        goals = np.asarray(goals, dtype=float)
        if not self._plans():
            return self._direct_plan(q, goals)
        rng = np.random.default_rng((self._seed, attempt))
        q_goal, conflict, yielding = None, False, -1
        margins = (P.plan_margin, 0.5 * P.plan_margin)
        if yield_leader is None:
            proven = planner.goals_conflict(goals, self._d)
            if not proven:
                for margin in margins:
                    q_goal = planner.goal_configuration(q, goals, rng, seeds=3, margin=margin)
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
                    q_goal = planner.goal_configuration(q, goals, rng, leader=leader, seeds=4, margin=margin)
                    if q_goal is not None:
                        break
                if q_goal is None:
                    continue
                if first is None:
                    first = (q_goal, leader)
                if not P.plan:
                    break
                path = planner.path(q, q_goal, rng, margin=P.plan_margin)
                if path is not None:
                    return self._planned(path, q, q_goal, goals, 1 - leader, conflict)
            if first is None:
                return self._direct_plan(q, goals)
            q_goal, leader = first
            yielding = 1 - leader
        if q_goal is None:
            return self._direct_plan(q, goals)
        # A yield's path keeps plan_margin; the goal posture's keeps the margin it was found with.
        path = planner.path(q, q_goal, rng, margin=P.plan_margin if yielding >= 0 else margin) if P.plan else None
        return self._planned(path, q, q_goal, goals, yielding, conflict)

    @property
    def planner(self):
        """The `DualArmPlanner` this law plans with (None: none)."""
        return self._planner

    def _planned(self, path, q, q_goal, goals, yielding, conflict) -> Plan:
        targets = goals.copy()
        if yielding >= 0:
            targets[yielding] = self._ee_positions(q_goal)[yielding]
        if path is None:
            return self._timed(np.array([q_goal]), targets, goals, yielding, conflict, "posture")
        kind = "rrt" if len(path) > 3 else ("straight" if len(path) == 2 else "arm_by_arm")
        return self._timed(path, targets, goals, yielding, conflict, kind)

    def _initialize(self, context, state):
        mem = state.get_mutable_discrete_state(self._state_index).get_mutable_value()[self._memory]
        mem[:] = 0.0
        mem[YIELDING] = mem[YIELDED] = mem[REQUEST] = -1.0
        mem[ARRIVAL] = mem[WINDOW_E0] = mem[WINDOW_E0 + 1] = math.inf
        goals = self._goals_now(context)
        mem[GOALS:GOALS + 6] = goals.ravel()  # the goals' speed starts at zero
        q = self._state_port.Eval(context)[:self._nq]
        if self._P.plan_latency != "instant" and self._plans():
            state.get_mutable_abstract_state(self._plan_index).set_value(self._waiting_plan(q, goals))
        self._request(state, mem, q, goals, context.get_time(), attempt=0)

    def _request(self, state, mem, q, goals, t, attempt, yield_leader=None) -> None:
        """Make a plan from q to `goals` and hand it over `plan_latency` later: at once (`instant`),
        or as the pending plan that takes over at ARRIVAL (`_step_inputs`, `_supervise`); with a
        worker, ask it (`_collect` takes its answer)."""
        P = self._P
        if self._worker is not None and self._plans():
            mem[REQUEST] = self._worker.submit(q, goals, attempt, yield_leader)
            mem[ASKED_AT] = t
            return
        t0 = time.perf_counter()
        plan = self.make_plan(q, goals, attempt=attempt, yield_leader=yield_leader)
        wall = time.perf_counter() - t0
        self._charge(mem, wall)
        if P.plan_latency == "instant" or not self._plans():  # nothing planned: nothing to wait for
            state.get_mutable_abstract_state(self._plan_index).set_value(plan)
            self._take_over(mem, plan, t, q)
            return
        latency = P.plan_budget_s if P.plan_latency == "budget" else self._dt * math.ceil(wall / self._dt)
        state.get_mutable_abstract_state(self._pending_index).set_value(plan)
        mem[ARRIVAL] = t + latency

    def _charge(self, mem, wall: float) -> None:
        """A plan's wall time [s] in the run's totals."""
        mem[PLANNING_TIME] += wall
        mem[WORST_PLAN] = max(mem[WORST_PLAN], wall)
        mem[OVER_BUDGET] += wall > self._P.plan_budget_s

    def _collect(self, state, mem, t: float) -> None:
        """The worker's answer to the request waited for, if it has come: the pending plan, taking over
        at t, or at the budget's end where that is later (`budget`)."""
        answer = self._worker.answer(int(mem[REQUEST]))
        if answer is None:
            return
        plan, wall = answer
        self._charge(mem, wall)
        state.get_mutable_abstract_state(self._pending_index).set_value(plan)
        mem[REQUEST] = -1.0
        mem[ARRIVAL] = max(t, mem[ASKED_AT] + self._P.plan_budget_s) if self._P.plan_latency == "budget" else t

    def close_worker(self) -> None:
        """End the planner worker's process, if any (`Simulation.close`)."""
        if self._worker is not None:
            self._worker.close()

    @staticmethod
    def _take_over(mem, plan: Plan, t: float, q) -> None:
        """The law's memory as `plan` starts at time t with the arms at q: its progress from the
        waypoint nearest q (the arms moved while it was made), the watch, the watchdog's window (its
        goal distances taken at the next supervisory tick) and the yield."""
        mem[S] = float(np.argmin(np.abs(plan.W - q).max(axis=1)))
        mem[OFF_PLAN] = 0.0
        mem[ARRIVAL] = mem[WINDOW_E0] = mem[WINDOW_E0 + 1] = math.inf
        mem[YIELDING] = plan.yielding
        if plan.yielding >= 0:
            mem[YIELDED] = plan.yielding
            mem[YIELD_T0] = t

    def _arrived(self, mem, t: float) -> bool:
        return t >= mem[ARRIVAL] - 1e-6 * self._dt

    @staticmethod
    def reference_posture(plan: Plan, s: float) -> np.ndarray:
        """The plan's reference posture at progress s (as the update's `path_reference`)."""
        K = len(plan.W)
        if s >= K - 1:
            return plan.W[-1]
        i = int(s)
        return plan.W[i] + (s - i) * (plan.W[i + 1] - plan.W[i])

    def made_progress(self, plan: Plan, mem, en) -> bool:
        """Whether the window that began at WINDOW_T0 made progress: the reference moved by
        watchdog_speed × watchdog_time (largest joint), or an arm away from its target (on
        conflicting goals: the leader; en its goal distances now) came watchdog_progress nearer it,
        or half its distance (an arm converging on its goal)."""
        P = self._P
        moved = np.abs(self.reference_posture(plan, mem[S]) - self.reference_posture(plan, mem[WINDOW_S0])).max()
        if moved >= P.watchdog_speed * P.watchdog_time:
            return True
        e0 = mem[WINDOW_E0:WINDOW_E0 + 2]
        return any(e0[k] - en[k] >= min(P.watchdog_progress, 0.5 * e0[k]) for k in self._away(plan, en))

    def _away(self, plan: Plan, en) -> list:
        """The arms the watchdog waits for: away from their targets (a yield's follower on conflicting
        goals stops where d allows, and is not waited for)."""
        return [k for k in (0, 1) if en[k] >= self._tol and not (plan.conflict and plan.yielding == k)]

    def _watchdog(self, plan: Plan, mem, en, t: float) -> bool:
        """Whether the watchdog fires at this supervisory tick (it fires at the end of a window
        without progress, `made_progress`); a window begins at each tick where none is open, where no
        arm is waited for, and where one ends."""
        if mem[WINDOW_E0] < math.inf and self._away(plan, en) and t - mem[WINDOW_T0] < self._P.watchdog_time - 1e-9:
            return False  # the window is open
        fired = mem[WINDOW_E0] < math.inf and bool(self._away(plan, en)) and not self.made_progress(plan, mem, en)
        mem[WINDOW_T0], mem[WINDOW_S0] = t, mem[S]
        mem[WINDOW_E0:WINDOW_E0 + 2] = en
        return fired

    def plan_broken(self, plan: Plan, mem, q) -> str | None:
        """Why the plan no longer holds (None: it does): `off_plan`, the measured posture has been
        track_error or more from the reference for off_plan_time; `blocked`, the plan's next
        WATCH_AHEAD waypoints, moved by the arms' present deviation from the reference (the other
        arm's actual motion against this one's next segment), come closer than d where the plan
        itself kept d."""
        if mem[OFF_PLAN] >= self._P.off_plan_time - 1e-9:
            return "off_plan"
        K, s = len(plan.W), mem[S]
        if K < 2 or s >= K - 1:
            return None
        ahead = slice(int(s) + 1, int(s) + 1 + WATCH_AHEAD)
        deviation = q - self.reference_posture(plan, s)
        moved = min(self._planner.distance(w + deviation) for w in plan.W[ahead])
        return "blocked" if moved < self._d <= plan.clearance[ahead].min() else None

    def _supervise(self, context, state):
        """10 Hz: install a plan that took over since the last tick (or takes over now); with no plan
        pending, ask for one when a goal moved farther than replan_distance from the plan's goal,
        when the watchdog fired, when the watch finds the plan broken, or when a yield is over."""
        P = self._P
        mem = state.get_mutable_discrete_state(self._state_index).get_mutable_value()[self._memory]
        t = context.get_time()
        if mem[REQUEST] >= 0.0:
            self._collect(state, mem, t)
        pending = state.get_abstract_state(self._pending_index).get_value()
        if mem[TAKEN] > 0.0 or self._arrived(mem, t):
            if mem[TAKEN] == 0.0:
                self._take_over(mem, pending, t, self._state_port.Eval(context)[:self._nq])
            mem[TAKEN] = 0.0
            state.get_mutable_abstract_state(self._plan_index).set_value(pending)
            plan = pending
        else:
            plan = context.get_abstract_state(self._plan_index).get_value()
        if mem[ARRIVAL] < math.inf or mem[REQUEST] >= 0.0:
            return  # a plan is being made
        goals = self._goals_now(context)
        q = self._state_port.Eval(context)[:self._nq]
        x = state.get_discrete_state().get_vector(self._state_index).get_value()
        telemetry = x[self._parts["telemetry"]]
        en = telemetry[TEL_GOAL_ERROR:TEL_GOAL_ERROR + 2]  # the last update's goal distances
        new, leader = None, None
        if np.abs(goals - plan.goals).max() > P.replan_distance:
            new = "goals"
        elif P.watchdog and self._watchdog(plan, mem, en, t):
            new = "deadlock"
            if plan.yielding < 0 and not plan.conflict and mem[CLOSE] > 0.0:
                leader = self._leader(q, goals)  # arms stuck in front of each other: one yields
        elif P.watch and self._plans() and (broken := self.plan_broken(plan, mem, q)) is not None:
            new = broken
            mem[WATCH_REPLANS + WATCH_REASONS.index(broken)] += 1.0
            if plan.yielding >= 0 and not plan.conflict:
                leader = 1 - plan.yielding  # the yield goes on, from where the arms are
        elif plan.yielding >= 0 and not plan.conflict:
            lead = 1 - plan.yielding
            at_goal = np.linalg.norm(self._ee_positions(q)[lead] - goals[lead]) < self._tol
            if at_goal or t - mem[YIELD_T0] >= P.yield_time:
                new = "resume"
        if new is None:
            return
        mem[REPLANS] += 1.0
        self._request(state, mem, q, goals, t, attempt=int(mem[REPLANS]), yield_leader=leader)

    # -- the update (ApfLawBase's) ------------------------------------------------------------------
    def _step_inputs(self, context, x) -> tuple:
        """The law's inputs after the estimated state: the table of the plan it follows
        (`Plan.table`) and the goals. A pending plan whose arrival has come takes over here, in the
        update's next state x (the next supervisory event installs it as the plan)."""
        taken, arrival = self._taken_at, self._arrival_at
        followed = self._plan_index
        if x[taken] > 0.0:
            followed = self._pending_index
        elif x[arrival] < math.inf and self._arrived(x[self._memory], context.get_time()):
            self._take_over(x[self._memory], context.get_abstract_state(self._pending_index).get_value(),
                            context.get_time(), self._state_port.Eval(context)[:self._nq])
            x[taken] = 1.0
            followed = self._pending_index
        return (context.get_abstract_state(followed).get_value().table,
                self._goals if self._goal_port is None else self._goal_port.Eval(context).reshape(2, 3))

    def _followed(self, context, taken: bool) -> Plan:
        return context.get_abstract_state(self._pending_index if taken else self._plan_index).get_value()

    def _initial_inputs(self) -> tuple:
        return (self._direct_plan(self._q0, self._goals).table, self._goals)

    def plan(self, context) -> Plan:
        """The plan the law follows in its own `context`."""
        mem = context.get_discrete_state(self._state_index).get_value()[self._memory]
        return self._followed(context, mem[TAKEN] > 0.0)

    def summary(self, root_context) -> dict:
        """What the run's JSON reports of this law: the arm that yielded (or None), the replans (and
        those the watch asked for, by reason), the kind of the last plan, the plans' wall time (s) and
        whether a worker process made them."""
        ctx = self.GetMyContextFromRoot(root_context)
        mem = ctx.get_discrete_state(self._state_index).get_value()[self._memory]
        yielded = int(mem[YIELDED])
        return {"yielded": None if yielded < 0 else self._arms[yielded].name, "replans": int(mem[REPLANS]),
                "plan": self.plan(ctx).kind, "planning_time_s": round(float(mem[PLANNING_TIME]), 4),
                "plan_latency": self._P.plan_latency, "planner_worker": self._worker is not None,
                "plans_over_budget": int(mem[OVER_BUDGET]),
                "watch_replans": {why: int(mem[WATCH_REPLANS + i]) for i, why in enumerate(WATCH_REASONS)},
                "longest_plan_s": round(float(mem[WORST_PLAN]), 4)}
