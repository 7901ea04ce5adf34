"""DualArmPlanner: the look-ahead of `vp_apf_plus` — a goal posture for both arms and a short
collision-free joint-space path to it, with Drake's own tools.

  * Goal posture (`goal_configuration`): Drake's `InverseKinematics` over both arms: each
    end-effector on its goal, the arms at least d + margin apart
    (`AddMinimumDistanceLowerBoundConstraint`, the same query as `diagrams.feasibility`), as near the
    start configuration as possible. On conflicting goals (no such posture exists) the leader's
    end-effector is held on its goal and the follower's is pulled as close to its own as the
    distance constraint allows (`AddPositionCost`): one arm reaches, the other yields.
  * Path (`path`): the straight joint-space segment, then the two arm-by-arm paths (left first,
    right first), then a bidirectional RRT (RRT-Connect, Kuffner & LaValle 2000) with shortcutting;
    every edge is checked by Drake's `SceneGraphCollisionChecker` with the robot–robot padding
    d + margin, so every configuration of the path keeps the arms that far apart (up to the
    checker's interpolation step). The RRT and its shortcutting (greedy, then random partial
    shortcuts) are the pieces written here: pydrake has no sampling planner, and OMPL's RRT-Connect
    (`perf --ompl`) is not seeded from Python (no run could be repeated).

Where the law runs on the compiled path (`use_compiled_geometry`: its serial chains and capsules), the
postures are solved by `systems.kernels.posture.goal_posture` (the same constraints, a prioritised
damped least-squares iteration in compiled code: about a millisecond where SNOPT with SceneGraph's
distance gradients took 5–70 ms) and the edges, distances and configurations are checked on those
capsules (`edge_clear`, `least_distance`), the chains having been checked against the plant and
SceneGraph when the law was built; every goal posture is still checked by the collision checker
before it is used. Elsewhere (a robot on the SceneGraph path) Drake's `InverseKinematics` and the
checker do all of it.

Everything is deterministic in the `rng` it is given. The planner works on the collision
checker's own plant (the one `diffik_qp` builds), made once; it never touches the simulated plant.
"""

from __future__ import annotations

import numpy as np
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.solvers import SnoptSolver, Solve

from systems.kernels import posture as posture_kernels

POSTURE_ITERATIONS = 200  # the compiled posture solve's iterations (each about 10–30 µs)
SHORTCUT_TRIES = 60  # random partial shortcuts of an RRT path


class DualArmPlanner:
    """Goal postures and joint-space paths for the two arms of one robot (see module docstring).

    Args:
        checker: a SceneGraphCollisionChecker over both arms with the station's collision filters
            (`diagrams.diffik_qp.make_collision_checker`, the QP peer's); the planner sets its
            robot–robot padding and edge step, and solves its IK on the checker's own model.
        arms: the (left, right) `ArmHandles` of the checker's plant.
        safety_distance: d [m].
        margin: [m], the postures and paths keep the arms d + margin apart, unless a call names its
            own `margin`.
        edge_step: [rad], the collision checker's interpolation step along an edge.
        joint_margin: [rad], goal postures keep their joints this far inside the joint limits where
            they can (the law's joint-limit term pushes joints out of that band, and a posture inside
            it would be fought by it).
        ik_iterations: SNOPT's major iterations limit of each posture IK solve (0: SNOPT's default).
    """

    def __init__(self, *, checker, arms, safety_distance: float, margin: float, edge_step: float = 0.02,
                 joint_margin: float = 0.0, ik_iterations: int = 0):
        self.checker, self.arms = checker, tuple(arms)
        self._model = checker.model()
        self.plant = self._model.plant()
        self.safety_distance = float(safety_distance)
        checker.set_edge_step_size(edge_step)
        self.margin = float(margin)
        self.set_clearance(None)  # `free` and `edge_free` check at the padding of the last call that set one
        self._root = self._model.CreateDefaultContext()
        self._ctx = self.plant.GetMyMutableContextFromRoot(self._root)
        self._sg_ctx = self._model.scene_graph().GetMyContextFromRoot(self._root)
        nq = self.plant.num_positions()
        self.ee_depth = self._ee_depths(nq)
        self.q_lower, self.q_upper = np.full(nq, -np.inf), np.full(nq, np.inf)
        for a in self.arms:
            self.q_lower[a.q_indices], self.q_upper[a.q_indices] = a.q_lower, a.q_upper
        self.joint_margin = float(joint_margin)
        self.ik_iterations = int(ik_iterations)
        self.edge_step = float(edge_step)
        self._chain = self._mask = None

    def use_compiled_geometry(self, chains, mask) -> None:
        """Solve postures and check edges on a law's compiled geometry (module docstring): `chains`
        its `SerialChains` over the same positions as the checker's plant, `mask` (rows, nv) the joints
        that move each of its geometry rows. Bound once, when the law is built."""
        self._chain, self._mask = chains.arrays, np.ascontiguousarray(mask, dtype=float)
        # Load the machine code now (numba's cache, ~0.1 s once per process), not in the first plan.
        q = np.zeros(len(self.q_lower))
        posture_kernels.goal_posture(q, q, np.zeros((2, 3)), 0, 0.0, self.q_lower, self.q_upper, self._chain,
                                     self._mask, 1.0, 0)
        posture_kernels.edge_clear(q, q, self._chain, 0.0, 1.0)
        posture_kernels.least_distance(q, self._chain)

    def set_clearance(self, margin: float | None = None) -> float:
        """d + margin (the planner's own margin where None), set as the collision checker's robot–robot
        padding for the call that asks."""
        clearance = self.safety_distance + (self.margin if margin is None else float(margin))
        self.checker.SetPaddingAllRobotRobotPairs(clearance)
        self._padding = clearance
        return clearance

    def _ee_depths(self, nq) -> np.ndarray:
        """How deep each end-effector point lies inside its own arm's collision geometry [m] (0 if
        outside): two arms whose end-effectors are g apart are at most g − depth_L − depth_R apart."""
        self.plant.SetPositions(self._ctx, np.zeros(nq))
        query = self._model.scene_graph().get_query_output_port().Eval(self._sg_ctx)
        depths = []
        for arm in self.arms:
            own = set()
            for b in arm.body_indices:
                own.update(self.plant.GetCollisionGeometriesForBody(self.plant.get_body(b)))
            p = arm.ee_frame.CalcPoseInWorld(self._ctx).translation()
            d = [r.distance for r in query.ComputeSignedDistanceToPoint(p) if r.id_G in own]
            depths.append(max(0.0, -min(d, default=0.0)))
        return np.array(depths)

    def goals_conflict(self, goals, clearance: float) -> bool:
        """True when no configuration holding both goals can keep the arms `clearance` apart (proof)."""
        return float(np.linalg.norm(np.subtract(goals[0], goals[1]))) - self.ee_depth.sum() < clearance

    # -- queries ----------------------------------------------------------------------------------
    def distance(self, q) -> float:
        """Minimum signed distance between the arms at q (SceneGraph's left-vs-right pairs, or the
        compiled capsules')."""
        if self._chain is not None:
            return float(posture_kernels.least_distance(np.asarray(q, dtype=float), self._chain))
        self.plant.SetPositions(self._ctx, q)
        query = self._model.scene_graph().get_query_output_port().Eval(self._sg_ctx)
        return min((p.distance for p in query.ComputeSignedDistancePairwiseClosestPoints(np.inf)), default=np.inf)

    def ee_positions(self, q) -> np.ndarray:
        """(2, 3) end-effector positions at q."""
        self.plant.SetPositions(self._ctx, q)
        return np.array([a.ee_frame.CalcPoseInWorld(self._ctx).translation() for a in self.arms])

    def free(self, q) -> bool:
        """Whether the arms are at least the padding apart at q (the collision checker's answer)."""
        return bool(self.checker.CheckConfigCollisionFree(q))

    def free_on_capsules(self, q) -> bool:
        """`free` on the compiled capsules (`use_compiled_geometry`)."""
        return bool(posture_kernels.least_distance(np.asarray(q, dtype=float), self._chain) >= self._padding)

    def edge_free(self, q0, q1) -> bool:
        """Whether the straight edge q0 → q1 keeps the padding (sampled at the edge step)."""
        if self._chain is not None:
            return bool(posture_kernels.edge_clear(np.asarray(q0, dtype=float), np.asarray(q1, dtype=float),
                                                   self._chain, self._padding, self.edge_step))
        return bool(self.checker.CheckEdgeCollisionFree(q0, q1))

    def _bounds(self, inside: bool):
        """The joint bounds of a posture: the limits, `joint_margin` inside them where `inside` (and
        the limits leave room)."""
        if not inside:
            return self.q_lower, self.q_upper
        lo, hi = self.q_lower + self.joint_margin, self.q_upper - self.joint_margin
        ok = lo < hi
        return np.where(ok, lo, self.q_lower), np.where(ok, hi, self.q_upper)

    # -- goal posture -----------------------------------------------------------------------------
    def _ik(self, q_start, goals, guess, leader, clearance, tol, inside=False):
        """One IK solve; `clearance`: the arms' least distance [m], or None (the other arm ignored)."""
        if self._chain is not None:
            lo, hi = self._bounds(inside)
            q, feasible, _, _ = posture_kernels.goal_posture(
                np.asarray(q_start, dtype=float), np.asarray(guess, dtype=float), np.asarray(goals, dtype=float),
                -1 if leader is None else int(leader), -1.0 if clearance is None else float(clearance), lo, hi,
                self._chain, self._mask, float(tol), POSTURE_ITERATIONS)
            return q if feasible else None
        W = self.plant.world_frame()
        ik = InverseKinematics(self.plant, self._ctx)
        for i, (arm, goal) in enumerate(zip(self.arms, goals)):
            g = np.asarray(goal, dtype=float)
            if leader is None or i == leader:
                ik.AddPositionConstraint(arm.ee_frame, np.zeros(3), W, g - tol, g + tol)
            else:
                ik.AddPositionCost(W, g, arm.ee_frame, np.zeros(3), 100.0 * np.eye(3))
        if clearance is not None:
            ik.AddMinimumDistanceLowerBoundConstraint(clearance + 0.002, clearance + 0.05)
        prog = ik.prog()
        if inside:  # (where the band leaves no room, the joint limits IK already holds)
            prog.AddBoundingBoxConstraint(*self._bounds(True), ik.q())
        prog.AddQuadraticErrorCost(0.1 * np.eye(len(q_start)), q_start, ik.q())
        if self.ik_iterations:  # deterministic, unlike a time limit
            prog.SetSolverOption(SnoptSolver.id(), "Major iterations limit", self.ik_iterations)
        for nudge in (0.0, 0.02):  # a singular guess (arms stretched) can stall SNOPT: nudge it once
            prog.SetInitialGuess(ik.q(), guess + nudge * np.sin(np.arange(len(guess)) + 1.0))
            result = Solve(prog)
            if result.is_success():
                break
        else:
            return None
        return np.clip(result.GetSolution(ik.q()), self.q_lower, self.q_upper)

    def goal_configuration(self, q_start, goals, rng, leader: int | None = None, seeds: int = 6,
                           tol: float = 1e-4, margin: float | None = None):
        """A configuration near q_start with both end-effectors on `goals` and the arms d + margin
        apart; with `leader` (0 left, 1 right) only the leader's end-effector is constrained and
        the follower's is pulled towards its goal. The seeds: the nearest posture that ignores the
        other arm (for a yield, first with the follower where it is), the start, then random postures; of the postures found (the first two without a
        leader) the one with the least joint travel is kept (squared; for a yield the largest joint's,
        among those that bring the
        follower within 2 cm of the best one's goal distance). Each posture keeps `joint_margin`
        inside the joint limits where the solver finds one that does. None if none."""
        q_start = np.asarray(q_start, dtype=float)
        goals = np.asarray(goals, dtype=float)
        clearance = self.set_clearance(margin)
        free_ik = self._ik(q_start, goals, q_start, leader, clearance=None, tol=tol)
        guesses = ([free_ik] if free_ik is not None else []) + [q_start]
        if leader is not None and free_ik is not None:  # the leader at its goal, the follower where it is
            stay = q_start.copy()
            stay[self.arms[leader].q_indices] = free_ik[self.arms[leader].q_indices]
            guesses.insert(0, stay)
        found = []  # (the follower's distance to its goal (0 without a leader), joint travel, q)
        for k in range(seeds):
            guess = guesses[k] if k < len(guesses) else rng.uniform(np.maximum(self.q_lower, -np.pi),
                                                                   np.minimum(self.q_upper, np.pi))
            q = None
            for inside in ((True, False) if self.joint_margin > 0.0 else (False,)):
                q = self._ik(q_start, goals, guess, leader, clearance=clearance, tol=tol, inside=inside)
                if q is not None:
                    break
            if q is None or not self.free(q):
                continue
            miss = 0.0 if leader is None else float(np.linalg.norm(self.ee_positions(q)[1 - leader] - goals[1 - leader]))
            travel = float(np.sum((q - q_start) ** 2)) if leader is None else float(np.abs(q - q_start).max())
            found.append((miss, travel, q))
            if leader is None and len(found) == 2:
                break
        if not found:
            return None
        # The shortest move (squared joint travel; for a yield the largest joint travel) among those
        # within 2 cm of the follower's best.
        best_miss = min(f[0] for f in found)
        return min((f for f in found if f[0] <= best_miss + 0.02), key=lambda f: f[1])[2]

    # -- path -------------------------------------------------------------------------------------
    def path(self, q_start, q_goal, rng, max_iterations: int = 1500, step: float = 0.25, margin: float | None = None):
        """Waypoints (K, nq) from q_start to q_goal whose edges are all collision-free at d + margin,
        or None. q_start itself may be inside the padding (a start near d): its first edge is then
        accepted if it does not bring the arms closer."""
        q_start, q_goal = np.asarray(q_start, dtype=float), np.asarray(q_goal, dtype=float)
        self.set_clearance(margin)
        if not self.free(q_goal):
            return None
        start_ok = self.free(q_start)
        edge = self.edge_free if start_ok else self._edge_from_inside(q_start)
        # The trivial paths: straight, then one arm at a time.
        candidates = [[q_start, q_goal]]
        for first in self.arms:
            mid = q_start.copy()
            mid[first.q_indices] = q_goal[first.q_indices]
            candidates.append([q_start, mid, q_goal])
        for c in candidates:
            if all((edge if i == 0 else self.edge_free)(a, b) for i, (a, b) in enumerate(zip(c[:-1], c[1:]))):
                return np.array(c)
        path = self._rrt_connect(q_start, q_goal, rng, max_iterations, step, edge)
        if path is None:
            return None
        return self._shortcut(self._random_shortcuts(self._shortcut(path, edge), rng), edge)

    def _edge_from_inside(self, q_start):
        d0 = self.distance(q_start)

        def edge(a, b):
            if a is not q_start:
                return self.edge_free(a, b)
            # Leave the padded region without closing in: sample the edge until it is free again.
            n = max(2, int(np.ceil(np.abs(b - a).max() / 0.02)))
            for s in np.linspace(0.0, 1.0, n + 1)[1:]:
                q = a + s * (b - a)
                if self.free(q):
                    return self.edge_free(q, b)
                if self.distance(q) < d0 - 1e-4:
                    return False
            return False
        return edge

    def _rrt_connect(self, q_start, q_goal, rng, max_iterations, step, start_edge):
        lo, hi = np.maximum(self.q_lower, -np.pi), np.minimum(self.q_upper, np.pi)
        nq = len(q_start)
        trees = ([q_start], [q_goal])
        arrays = [np.empty((max_iterations * 4 + 2, nq)) for _ in range(2)]  # the nodes, for the nearest query
        arrays[0][0], arrays[1][0] = q_start, q_goal
        parents = ([-1], [-1])

        def extend(t, q_target, connect):
            nodes = trees[t]
            X = arrays[t][:len(nodes)]
            i = int(np.argmin(((X - q_target) ** 2).sum(axis=1)))
            while True:
                q_near = nodes[i]
                delta = q_target - q_near
                dist = np.linalg.norm(delta)
                q_new = q_target if dist <= step else q_near + step * delta / dist
                ok = start_edge(q_near, q_new) if (t == 0 and i == 0) else self.edge_free(q_near, q_new)
                if not ok:
                    return None, False
                if len(nodes) >= len(arrays[t]):
                    return None, False
                arrays[t][len(nodes)] = q_new
                nodes.append(q_new)
                parents[t].append(i)
                i = len(nodes) - 1
                if dist <= step:
                    return i, True
                if not connect:
                    return i, False

        def branch(t, i):
            out = []
            while i >= 0:
                out.append(trees[t][i])
                i = parents[t][i]
            return out

        a = 0
        for _ in range(max_iterations):
            q_rand = q_goal if rng.random() < 0.1 else rng.uniform(lo, hi)
            i_new, _ = extend(a, q_rand, connect=False)
            if i_new is not None:
                j, reached = extend(1 - a, trees[a][i_new], connect=True)
                if reached:
                    ia, ib = (i_new, j) if a == 0 else (j, i_new)
                    return np.array(branch(0, ia)[::-1] + branch(1, ib)[1:])
            a = 1 - a
        return None

    def _random_shortcuts(self, path, rng, tries: int = SHORTCUT_TRIES):
        """Random partial shortcuts (Geraerts & Overmars 2007): two points drawn along the path (by its
        joint-space length), the stretch between them replaced by the straight edge wherever that edge
        and the two part-edges to it keep the padding; the first edge (from a start that may be inside
        the padding) is kept."""
        path = [np.asarray(q, dtype=float) for q in path]
        for _ in range(tries):
            if len(path) < 3:
                break
            lengths = np.linalg.norm(np.diff(np.array(path), axis=0), axis=1)
            cum = np.r_[0.0, np.cumsum(lengths)]
            a, b = np.sort(rng.uniform(cum[1], cum[-1], size=2))  # beyond the first waypoint
            i, j = int(np.searchsorted(cum, a, side="right")) - 1, int(np.searchsorted(cum, b, side="right")) - 1
            j = min(j, len(path) - 2)
            if j <= i:
                continue
            qa = path[i] + (a - cum[i]) / max(lengths[i], 1e-12) * (path[i + 1] - path[i])
            qb = path[j] + (b - cum[j]) / max(lengths[j], 1e-12) * (path[j + 1] - path[j])
            # The two part-edges too: the checker samples them at other points than their whole edges.
            if self.edge_free(qa, qb) and self.edge_free(path[i], qa) and self.edge_free(qb, path[j + 1]):
                path = path[:i + 1] + [qa, qb] + path[j + 1:]
        return np.array(path)

    def _shortcut(self, path, start_edge):
        """Greedy shortcutting: from each kept waypoint, jump to the farthest one it sees directly."""
        path = list(path)
        out, i = [path[0]], 0
        while i < len(path) - 1:
            j = len(path) - 1
            while j > i + 1 and not (start_edge if i == 0 else self.edge_free)(path[i], path[j]):
                j -= 1
            out.append(path[j])
            i = j
        return np.array(out)
