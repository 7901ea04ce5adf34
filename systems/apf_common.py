"""What both potential-field laws share: ports, state, the per-step geometry, limits and telemetry.

`ApfLawBase` is a LeafSystem with
  inputs:  `estimated_state` (the plant's [q; v]), `query_object` (SceneGraph), `goals` (optional, 6:
           left then right end-effector goal in the world frame; the scenario's goals when unconnected);
  outputs: `desired_state` (the PIDs' [q; v], in the plant's order), `telemetry` (see TELEMETRY);
and computes everything in one periodic discrete update (never in an output callback: STYLE.md).

The per-step path is kept short:
  - one SceneGraph signed-distance query with `max_distance = d + p1`: the station's filters leave only
    left-vs-right pairs, and the distance bound only those that repel;
  - one kinematics update of a scratch plant context made once here;
  - per arm, one end-effector pose and Jacobian;
  - per body that holds witness points, one translational Jacobian call for all of them, the points
    taken in the body frame from the geometry-to-body poses mapped once (no world poses, no name
    lookups);
  - one batched mapping of every attraction and repulsion speed to joint speeds (Eq 21–22 at once).
Subclasses give the law: `_attraction_speed`, `_repulsion_speeds`, `_map`, `_finish`.
"""

from __future__ import annotations

import math
import time

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import QueryObject
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import BasicVector, LeafSystem

from systems.capsule_distance import segment_distance

# Telemetry layout (one row of the logged `telemetry` port).
TELEMETRY = (["distance", "clearance"]
             + [f"p_{s}_m_{c}" for s in ("left", "right") for c in "xyz"]
             + [f"v_att_{s}_{c}" for s in ("left", "right") for c in "xyz"]
             + [f"v_rep_{s}_{c}" for s in ("left", "right") for c in "xyz"]
             + ["mode_left", "mode_right", "goal_error_left", "goal_error_right", "num_pairs"])
MODE_FREE, MODE_REPULSING, MODE_DISTURBED, MODE_REACHED = 0.0, 1.0, 2.0, 3.0
_KV = JacobianWrtVariable.kV


def damped_pinv_apply(J: np.ndarray, v: np.ndarray, damping: float) -> np.ndarray:
    """J⁺ v with the damped least-squares inverse J⁺ = Jᵀ (J Jᵀ + λ² I)⁻¹ (finite at singular poses).

    J may be one (3, n) Jacobian with v (3,), or a stack (M, 3, n) with v (M, 3): the result is then
    the (M, n) rows J_i⁺ v_i. Each 3×3 system is solved in closed form (adjugate over determinant;
    J Jᵀ + λ² I is symmetric positive definite with det ≥ λ⁶) on Python floats: for the few rows of
    one step that is 3× cheaper than numpy.linalg.solve's per-call overhead (measured)."""
    if J.ndim == 2:
        return damped_pinv_apply(J[None], v[None], damping)[0]
    l2 = damping * damping
    y = []
    for ((a, b, c), (_, d, e), (_, _, f)), (v0, v1, v2) in zip((J @ J.transpose(0, 2, 1)).tolist(), v.tolist()):
        a += l2
        d += l2
        f += l2
        c00, c01, c02 = d * f - e * e, c * e - b * f, b * e - c * d
        c11, c12, c22 = a * f - c * c, b * c - a * e, a * d - b * b
        det = a * c00 + b * c01 + c * c02
        y.append(((c00 * v0 + c01 * v1 + c02 * v2) / det, (c01 * v0 + c11 * v1 + c12 * v2) / det,
                  (c02 * v0 + c12 * v1 + c22 * v2) / det))
    return np.einsum("mij,mi->mj", J, np.array(y))


def _columns(indices: np.ndarray):
    """A slice (a view, no copy) when the indices are contiguous, else the index array."""
    if np.array_equal(indices, np.arange(indices[0], indices[0] + len(indices))):
        return slice(int(indices[0]), int(indices[0]) + len(indices))
    return indices


class ApfLawBase(LeafSystem):
    """Base of the VP-APF and T-APF laws (see module docstring).

    Args:
        plant: the station's finalized MultibodyPlant (only its kinematics are used, on a private context).
        arms: (left, right) `ArmHandles`: model instance, end-effector frame, q/v indices and limits.
        goals: (2, 3) default end-effector goals [m] in the world frame.
        safety_distance: d [m]; the clearance is ρ = signed distance − d (Algorithm 2).
        influence_distance: p1 [m]; the repulsion acts while ρ ≤ p1.
        control_period: [s] of the discrete update.
        goal_tolerance: [m].
        q0: the plant's initial positions (the initial desired state).
        pair_band: [m], the pairs that repel are those within pair_band of the closest pair's
            distance, weighted w = 1 − (d_i − d_min)/pair_band (see VpApfParams.pair_band): 0 is the
            single closest pair of Eq 19, inf every pair inside the influence distance.
    """

    def __init__(self, plant, arms, goals, safety_distance, influence_distance, control_period,
                 goal_tolerance, q0, pair_band: float = 0.0):
        super().__init__()
        self._plant = plant
        self._arms = tuple(arms)
        self._ctx = plant.CreateDefaultContext()  # scratch, made once
        self._world = plant.world_frame()
        self._nq, self._nv = plant.num_positions(), plant.num_velocities()
        self._goals = np.asarray(goals, dtype=float).reshape(2, 3)
        self._d = float(safety_distance)
        self._p1 = float(influence_distance)
        self._dt = float(control_period)
        self._tol = float(goal_tolerance)
        self._band = float(pair_band)
        self._zero3 = np.zeros(3)
        self._cols = [_columns(a.v_indices) for a in self._arms]
        self._q_all = np.concatenate([a.q_indices for a in self._arms])  # Q.ravel() order, one q per v
        self._inv_v_limits = 1.0 / np.array([a.v_limit for a in self._arms])
        self._q_identity = bool(np.array_equal(self._q_all, np.arange(self._nq)) and self._nq == self._nv)
        self._inv_dt = 1.0 / self._dt
        self._q_lower = np.full(self._nq, -np.inf)
        self._q_upper = np.full(self._nq, np.inf)
        for a in self._arms:
            self._q_lower[a.q_indices], self._q_upper[a.q_indices] = a.q_lower, a.q_upper
        # Geometry id -> (arm index, body frame, R_BG, p_BG); built from the first query's inspector.
        self._geometry = None
        self._backend = "scene_graph"
        self._capsules = None
        self._body_to_arm = {b: k for k, a in enumerate(self._arms) for b in a.body_indices}
        self._telemetry = np.zeros(len(TELEMETRY))
        self.step_times_us: list[float] = []

        self._state_port = self.DeclareVectorInputPort("estimated_state", self._nq + self._nv)
        self._query_port = self.DeclareAbstractInputPort("query_object", AbstractValue.Make(QueryObject()))
        self._goal_port = self.DeclareVectorInputPort("goals", 6)
        self._goals_connected = None
        x0 = np.r_[np.asarray(q0, dtype=float), np.zeros(self._nv)]
        self._desired_index = self.DeclareDiscreteState(BasicVector(x0))
        self._telemetry_index = self.DeclareDiscreteState(len(TELEMETRY))
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=self._dt, offset_sec=0.0, update=self._update)
        self.DeclareStateOutputPort("desired_state", self._desired_index)
        self.DeclareStateOutputPort("telemetry", self._telemetry_index)

    # -- geometry maps, built once -------------------------------------------------------------
    def _build_geometry_map(self, inspector) -> dict:
        out = {}
        for gid in inspector.GetAllGeometryIds():
            body = self._plant.GetBodyFromFrameId(inspector.GetFrameId(gid))
            if body is None or body.index() not in self._body_to_arm:
                continue
            X_BG = inspector.GetPoseInFrame(gid)
            out[gid] = (self._body_to_arm[body.index()], body.body_frame(),
                        X_BG.rotation().matrix(), X_BG.translation())
        return out

    # -- the update -------------------------------------------------------------------------------
    def _update(self, context, discrete_state):
        t0 = time.perf_counter()
        if self._goals_connected is None:
            self._goals_connected = self._goal_port.HasValue(context)
        x = self._state_port.Eval(context)
        query = self._query_port.Eval(context)
        goals = self._goal_port.Eval(context).reshape(2, 3) if self._goals_connected else self._goals
        plant, ctx, W, KV, z3 = self._plant, self._ctx, self._world, _KV, self._zero3
        plant.SetPositions(ctx, x[:self._nq])
        tel = self._telemetry
        tel.fill(0.0)

        # Left-vs-right pairs within d + p1 (SceneGraph: station filters + max_distance); of those, the
        # ones within the band of the closest repel (weights: see pair_band).
        if self._backend == "numpy":
            dist, items, witness = self._pairs_numpy()
        else:
            dist, items, witness = self._pairs_scene_graph(query)
        weights = None
        if dist:
            d_min = min(dist)
            if self._band == 0.0:
                i = dist.index(d_min)
                items, dist = [items[i]], [d_min]
            elif self._band < np.inf:
                keep = [i for i, d_i in enumerate(dist) if d_i < d_min + self._band]
                items, dist = [items[i] for i in keep], [dist[i] for i in keep]
                weights = 1.0 - (np.array(dist) - d_min) / self._band
            i_min = dist.index(d_min)
        else:
            d_min, i_min = np.inf, -1
        m = len(items)
        tel[0], tel[1], tel[24] = d_min, d_min - self._d, m

        # One row per end-effector (attraction), then two per repelling pair (one per arm).
        M = 2 + 2 * m
        J = np.empty((M, 3, 6))
        V = np.empty((M, 3))
        arm_of = np.empty(M, dtype=np.intp)
        en = np.empty(2)
        for k, arm in enumerate(self._arms):
            e = goals[k] - plant.CalcPointsPositions(ctx, arm.ee_frame, z3, W)[:, 0]
            en[k] = math.sqrt(e @ e)
            J[k] = plant.CalcJacobianTranslationalVelocity(ctx, KV, arm.ee_frame, z3, W, W)[:, self._cols[k]]
            V[k] = self._attraction_speed(e, en[k])
        arm_of[0], arm_of[1] = 0, 1
        for i, item in enumerate(items):
            ka, frame_a, p_BCa, kb, frame_b, p_BCb, n = witness(item)
            ra, rb = 2 + 2 * i, 3 + 2 * i
            J[ra] = plant.CalcJacobianTranslationalVelocity(ctx, KV, frame_a, p_BCa, W, W)[:, self._cols[ka]]
            J[rb] = plant.CalcJacobianTranslationalVelocity(ctx, KV, frame_b, p_BCb, W, W)[:, self._cols[kb]]
            V[ra], V[rb] = n, -n
            arm_of[ra], arm_of[rb] = ka, kb
            if i == i_min:
                tel[2 + 3 * ka:5 + 3 * ka] = plant.CalcPointsPositions(ctx, frame_a, p_BCa, W)[:, 0]
                tel[2 + 3 * kb:5 + 3 * kb] = plant.CalcPointsPositions(ctx, frame_b, p_BCb, W)[:, 0]
        if m:
            rho = np.repeat(np.array(dist) - self._d, 2)
            speed = self._repulsion_speeds(en[arm_of[2:]], rho)
            if weights is not None:
                speed *= np.repeat(weights, 2)
            V[2:] *= speed[:, None]
            c = 2 + 2 * i_min
            for row in (c, c + 1):
                k = arm_of[row]
                tel[14 + 3 * k:17 + 3 * k] = V[row]
        tel[8:14] = V[:2].ravel()
        tel[22:24] = en

        # Eq 21–22 (Jᵀ for T-APF) for every row at once, then the sum of each arm's rows (Eq 23).
        R = self._map(J, V)
        if m:
            S = np.zeros((2, M))
            S[arm_of, np.arange(M)] = 1.0
            Q = S @ R
        else:
            Q = R
        for k in range(2):
            Q[k], tel[20 + k] = self._finish(k, Q[k], en[k], m > 0, context)
        # Joint velocity limits, per arm, direction kept.
        scale = (np.abs(Q) * self._inv_v_limits).max(axis=1)
        if scale[0] > 1.0 or scale[1] > 1.0:
            Q /= np.maximum(scale, 1.0)[:, None]

        # Integrate into the desired state, within the position limits.
        desired = discrete_state.get_mutable_vector(self._desired_index).get_mutable_value()
        q_des = desired[:self._nq]
        if self._q_identity:
            q_new = q_des + Q.ravel() * self._dt
        else:
            q_new = q_des.copy()
            q_new[self._q_all] += Q.ravel() * self._dt  # q̇ = v for the arms' revolute joints
        q_new = np.minimum(np.maximum(q_new, self._q_lower), self._q_upper)
        desired[self._nq:] = (q_new - q_des) * self._inv_dt
        desired[:self._nq] = q_new
        discrete_state.set_value(self._telemetry_index, tel)
        self.step_times_us.append((time.perf_counter() - t0) * 1e6)

    # -- distance backends: (distances, items, witness(item) -> (ka, frame_a, p_BCa, kb, frame_b, p_BCb, n))
    def _pairs_scene_graph(self, query):
        """SceneGraph's signed distances (the default)."""
        pairs = query.ComputeSignedDistancePairwiseClosestPoints(self._d + self._p1)
        if pairs and self._geometry is None:
            self._geometry = self._build_geometry_map(query.inspector())
        geometry = self._geometry

        def witness(pair):
            n = pair.nhat_BA_W
            if not (n[0] == n[0] and n[1] == n[1] and n[2] == n[2]):
                n = self._touching_normal(query, pair)
            ka, frame_a, R_a, p_a = geometry[pair.id_A]
            kb, frame_b, R_b, p_b = geometry[pair.id_B]
            return ka, frame_a, R_a @ pair.p_ACa + p_a, kb, frame_b, R_b @ pair.p_BCb + p_b, n
        return [p.distance for p in pairs], pairs, witness

    def _pairs_numpy(self):
        """The paper's segment distance (Section 3.1) over every left-right capsule pair in one
        vectorised call (`systems.capsule_distance`); the capsules are read from SceneGraph once."""
        caps = self._capsules
        plant, ctx, W = self._plant, self._ctx, self._world
        ends = [plant.CalcPointsPositions(ctx, frame, P_B, W) for frame, P_B in caps["ends"]]
        nl = caps["n_left"]
        A = np.array([e[:, 0] for e in ends[:nl]])[:, None]
        B = np.array([e[:, 1] for e in ends[:nl]])[:, None]
        C = np.array([e[:, 0] for e in ends[nl:]])[None]
        D = np.array([e[:, 1] for e in ends[nl:]])[None]
        seg, Mw, Nw, k1, k2 = segment_distance(A, B, C, D)
        signed = seg - caps["r_pair"]
        flat = np.flatnonzero(signed.ravel() <= self._d + self._p1)
        nr = signed.shape[1]

        def witness(idx):
            i, j = divmod(int(idx), nr)
            n = Mw[i, j] - Nw[i, j]
            nn = math.sqrt(n @ n)
            n = n / nn if nn > 1e-12 else np.array([0.0, 0.0, 1.0])  # coincident axes: any direction
            (fa, Pa), (fb, Pb) = caps["ends"][i], caps["ends"][nl + j]
            # Witnesses on the axes (M, N) in the body frames: along n their velocities equal the
            # surface points' ((ω × r n)·n = 0).
            pa = Pa[:, 0] + k1[i, j] * (Pa[:, 1] - Pa[:, 0])
            pb = Pb[:, 0] + k2[i, j] * (Pb[:, 1] - Pb[:, 0])
            return caps["arm"][i], fa, pa, caps["arm"][nl + j], fb, pb, n
        return signed.ravel()[flat].tolist(), flat, witness

    def use_numpy_distance(self, inspector) -> None:
        """Switch to the numpy backend; every collision geometry of the arms must be a Capsule."""
        from pydrake.geometry import Capsule, Role
        per_arm = ([], [])
        for gid in inspector.GetAllGeometryIds(Role.kProximity):
            body = self._plant.GetBodyFromFrameId(inspector.GetFrameId(gid))
            if body is None or body.index() not in self._body_to_arm:
                continue
            shape = inspector.GetShape(gid)
            if not isinstance(shape, Capsule):
                raise ValueError(f"numpy distance backend needs capsules, {inspector.GetName(gid)} is not one")
            X_BG = inspector.GetPoseInFrame(gid)
            half = 0.5 * shape.length()
            P_B = np.column_stack([X_BG.multiply([0.0, 0.0, -half]), X_BG.multiply([0.0, 0.0, half])])
            per_arm[self._body_to_arm[body.index()]].append((body.body_frame(), P_B, shape.radius()))
        left, right = per_arm
        r_l = np.array([c[2] for c in left])
        r_r = np.array([c[2] for c in right])
        self._capsules = {"ends": [(f, P) for f, P, _ in left + right], "n_left": len(left),
                          "arm": [0] * len(left) + [1] * len(right), "r_pair": r_l[:, None] + r_r[None, :]}
        self._backend = "numpy"

    def _touching_normal(self, query, pair) -> np.ndarray:
        """Touching shapes give a NaN normal: use the line between the geometries' origins."""
        n = query.GetPoseInWorld(pair.id_A).translation() - query.GetPoseInWorld(pair.id_B).translation()
        nn = np.linalg.norm(n)
        return n / nn if nn > 1e-12 else np.array([0.0, 0.0, 1.0])

    # -- the law (subclasses) ---------------------------------------------------------------------
    def _attraction_speed(self, e, en) -> np.ndarray:
        """Cartesian attraction (3) of an end-effector with goal error e (‖e‖ = en)."""
        raise NotImplementedError

    def _repulsion_speeds(self, en, rho) -> np.ndarray:
        """Repulsion magnitudes (m,) for rows whose arm is en (m,) from its goal, at clearances rho (m,)."""
        raise NotImplementedError

    def _map(self, J, V) -> np.ndarray:
        """Joint velocities (M, 6) of Cartesian speeds V (M, 3) at Jacobians J (M, 3, 6), row by row."""
        raise NotImplementedError

    def _finish(self, k, qd, en, repulsing, context):
        """Final joint velocity of arm k and its telemetry mode."""
        if en < self._tol:
            return qd, MODE_REACHED
        return qd, MODE_REPULSING if repulsing else MODE_FREE
