"""What both potential-field laws share: ports, state, the per-step geometry, limits and telemetry.

`ApfLawBase` is a LeafSystem with
  inputs:  `estimated_state` (the plant's [q; v]), `query_object` (SceneGraph), `goals` (optional, 6:
           left then right end-effector goal in the world frame; the scenario's goals when unconnected);
  outputs: `desired_state` (the PIDs' [q; v], in the plant's order), `telemetry` (see TELEMETRY);
and computes everything in one periodic discrete update (never in an output callback: STYLE.md).

The per-step path is a fixed, short list of Drake calls and batched numpy operations:
  - one SceneGraph signed-distance query. The station's filters leave only left-vs-right pairs; the
    distance bound is d + p1, tightened to the previous closest distance + pair_band + 1 cm and
    re-queried at d + p1 whenever the tight answer cannot be shown complete (so the pairs are exactly
    those of the d + p1 query, only fewer are wrapped for Python);
  - per repelling pair five reads (the two geometry ids, the normal, one witness point, one
    geometry pose, shared by the pairs of one link) and the repulsion speed on Python floats;
  - one kinematics update of a scratch plant context made once here, and per arm one end-effector
    position and one spatial Jacobian J_E = [J_ω; J_v] (Drake);
  - every witness point's translational Jacobian from its arm's J_E by the rigid-body shift
        J_v(p) = (J_v(E) − [p − p_E]× J_ω) ⊙ mask_body,
    mask_body the joints that move the body (exact for a body on the chain to E; `bind_geometry`
    checks that against Drake's own Jacobian at the point and refuses other robots);
  - every attraction and repulsion speed mapped to joint speeds at once (Eq 21–22: VP-APF's 3×3
    damped solves in closed form on floats) and summed in one matrix product (Eq 23), the Jacobians
    keeping all nv columns so that the sum is the plant's v.
Subclasses give the law: `_attraction_gain`, `_repulsion_coefficients`, `_map`, `_finish`.
"""

from __future__ import annotations

import math
import time

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import QueryObject, Role
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import BasicVector, LeafSystem

from systems.capsule_distance import all_pairs_closest

# Telemetry layout (one row of the logged `telemetry` port).
TELEMETRY = (["distance", "clearance"]
             + [f"p_{s}_m_{c}" for s in ("left", "right") for c in "xyz"]
             + [f"v_att_{s}_{c}" for s in ("left", "right") for c in "xyz"]
             + [f"v_rep_{s}_{c}" for s in ("left", "right") for c in "xyz"]
             + ["mode_left", "mode_right", "goal_error_left", "goal_error_right", "num_pairs"])
MODE_FREE, MODE_REPULSING, MODE_DISTURBED, MODE_REACHED = 0.0, 1.0, 2.0, 3.0
_KV = JacobianWrtVariable.kV
# [r]× as a linear map of r: (r @ _SKEW).reshape(3, 3) is the cross-product matrix of r.
_SKEW = np.zeros((3, 9))
for (_i, _j), (_k, _s) in {(0, 1): (2, -1.0), (0, 2): (1, 1.0), (1, 0): (2, 1.0), (1, 2): (0, -1.0),
                           (2, 0): (1, -1.0), (2, 1): (0, 1.0)}.items():
    _SKEW[_k, 3 * _i + _j] = _s
# The tight distance bound's allowance for motion between two updates [m] (see module docstring).
HINT_MARGIN = 0.01


def damped_pinv_apply(J: np.ndarray, v: np.ndarray, damping: float) -> np.ndarray:
    """J⁺ v with the damped least-squares inverse J⁺ = Jᵀ (J Jᵀ + λ² I)⁻¹ (finite at singular poses).

    J may be one (3, n) Jacobian with v (3,), or a stack (M, 3, n) with v (M, 3): the result is then
    the (M, n) rows J_i⁺ v_i, from one batched solve (J Jᵀ + λ² I is symmetric positive definite)."""
    if J.ndim == 2:
        return damped_pinv_apply(J[None], v[None], damping)[0]
    Jt = J.transpose(0, 2, 1)
    A = J @ Jt
    A += (damping * damping) * np.eye(J.shape[1])
    return (Jt @ np.linalg.solve(A, v[:, :, None]))[:, :, 0]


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
        clearance_floor: [m], the smallest ρ used in the repulsion.
    """

    def __init__(self, plant, arms, goals, safety_distance, influence_distance, control_period,
                 goal_tolerance, q0, pair_band: float = 0.0, clearance_floor: float = 0.002):
        super().__init__()
        self._plant = plant
        self._arms = tuple(arms)
        self._ctx = plant.CreateDefaultContext()  # scratch, made once
        self._world = plant.world_frame()
        self._nq, self._nv = plant.num_positions(), plant.num_velocities()
        self._goals = np.asarray(goals, dtype=float).reshape(2, 3)
        self._d = float(safety_distance)
        self._p1 = float(influence_distance)
        self._bound = self._d + self._p1
        self._inv_p1 = 1.0 / self._p1
        self._dt = float(control_period)
        self._tol = float(goal_tolerance)
        self._band = float(pair_band)
        self._floor = float(clearance_floor)
        self._zero3 = np.zeros(3)
        self._cols = [_columns(a.v_indices) for a in self._arms]
        self._ee = [a.ee_frame for a in self._arms]
        self._inv_v_limit = np.zeros(self._nv)  # 1 / joint velocity limit, in v order (0: not an arm joint)
        for a in self._arms:
            self._inv_v_limit[a.v_indices] = 1.0 / a.v_limit
        # The desired state integrates q̇ = v: every joint of the plant must be revolute or prismatic.
        if not (self._nq == self._nv and all(np.array_equal(a.q_indices, a.v_indices) for a in self._arms)):
            raise ValueError("the potential-field laws need a plant whose q̇ is v (revolute and prismatic joints only)")
        self._inv_dt = 1.0 / self._dt
        self._q_lower = np.full(self._nq, -np.inf)
        self._q_upper = np.full(self._nq, np.inf)
        for a in self._arms:
            self._q_lower[a.q_indices], self._q_upper[a.q_indices] = a.q_lower, a.q_upper
        self._body_to_arm = {b: k for k, a in enumerate(self._arms) for b in a.body_indices}
        # Geometry tables (bind_geometry): geometry id -> row; per row the joint mask of its body.
        # Rows 0 and 1 are the two end-effectors.
        self._row = None
        self._mask = None
        self._foreign = False
        self._backend = "scene_graph"
        self._capsules = None
        self._arm_rows = {}  # m -> arm of each row
        # The previous update's closest distance: only a hint for the query's bound (any value gives
        # the same pairs, see _pairs_scene_graph), so it is not part of the system's state.
        self._hint = math.inf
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

    # -- geometry tables, built once ---------------------------------------------------------------
    def bind_geometry(self, inspector) -> None:
        """Map every proximity geometry of the arms to its arm and joint mask, once.

        Raises ValueError if a collision body is not on its arm's chain to the end-effector (the
        shifted end-effector Jacobian would not be that body's Jacobian)."""
        plant, ctx, W = self._plant, self._ctx, self._world
        rng = np.random.default_rng(0)
        q = np.zeros(self._nq)
        for a in self._arms:
            lo, hi = np.maximum(a.q_lower, -math.pi), np.minimum(a.q_upper, math.pi)
            q[a.q_indices] = rng.uniform(lo, hi)
        plant.SetPositions(ctx, q)
        J_E = [plant.CalcJacobianSpatialVelocity(ctx, _KV, f, self._zero3, W, W) for f in self._ee]
        p_E = [plant.CalcPointsPositions(ctx, f, self._zero3, W)[:, 0] for f in self._ee]
        row, masks, per_body = {}, [np.ones(self._nv), np.ones(self._nv)], {}
        self._foreign = False  # proximity geometry on neither arm (a torso, a table): pairs to drop
        for gid in inspector.GetAllGeometryIds(Role.kProximity):
            body = plant.GetBodyFromFrameId(inspector.GetFrameId(gid))
            if body is None or body.index() not in self._body_to_arm:
                self._foreign = True
                continue
            k = self._body_to_arm[body.index()]
            if body.index() not in per_body:
                frame = body.body_frame()
                J_B = plant.CalcJacobianSpatialVelocity(ctx, _KV, frame, self._zero3, W, W)
                mask = (np.abs(J_B).max(axis=0) > 0.0).astype(float)  # joints that move the body
                p_B = np.array([0.1, -0.2, 0.3])
                J_p = plant.CalcJacobianTranslationalVelocity(ctx, _KV, frame, p_B, W, W)
                r = plant.CalcPointsPositions(ctx, frame, p_B, W)[:, 0] - p_E[k]
                shifted = (J_E[k][3:] - (r @ _SKEW).reshape(3, 3) @ J_E[k][:3]) * mask
                if np.abs(shifted - J_p).max() > 1e-9 * (1.0 + np.abs(J_p).max()):
                    raise ValueError(f"collision body {body.name()!r} of the {self._arms[k].name} arm is not on "
                                     "the kinematic chain to the end-effector")
                per_body[body.index()] = mask
            row[gid] = len(masks)
            masks.append(per_body[body.index()])
        arm_of_row = [0, 1] + [self._body_to_arm[plant.GetBodyFromFrameId(inspector.GetFrameId(g)).index()]
                               for g in row]
        self._row = row
        self._mask = np.array(masks)[:, None, :]  # (rows, 1, nv): broadcasts over a Jacobian's 3 rows
        self._is_left = [k == 0 for k in arm_of_row]

    # -- the update -------------------------------------------------------------------------------
    def _update(self, context, discrete_state):
        t0 = time.perf_counter()
        if self._goals_connected is None:
            self._goals_connected = self._goal_port.HasValue(context)
        x = self._state_port.Eval(context)
        query = self._query_port.Eval(context)
        if self._row is None:
            self.bind_geometry(query.inspector())
        goals = self._goal_port.Eval(context).reshape(2, 3) if self._goals_connected else self._goals
        plant, ctx, W, z3 = self._plant, self._ctx, self._world, self._zero3
        ee_l, ee_r = self._ee
        plant.SetPositions(ctx, x[:self._nq])
        # Per arm: [J_ω; J_v] of the end-effector (6 × nv: the other arm's columns are zero) and its
        # position. Keeping all nv columns makes the sum over every row (Eq 23) the plant's v.
        J_E = np.array((plant.CalcJacobianSpatialVelocity(ctx, _KV, ee_l, z3, W, W),
                        plant.CalcJacobianSpatialVelocity(ctx, _KV, ee_r, z3, W, W)))
        p_E = np.concatenate((plant.CalcPointsPositions(ctx, ee_l, z3, W),
                              plant.CalcPointsPositions(ctx, ee_r, z3, W)), axis=1).T
        e = goals - p_E
        (a0, a1, a2), (b0, b1, b2) = e.tolist()
        en0, en1 = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2), math.sqrt(b0 * b0 + b1 * b1 + b2 * b2)
        V_att = e * [[self._attraction_gain(en0)], [self._attraction_gain(en1)]]

        # Repelling pairs: distances, band weights, the witness rows, n̂ pointing from the right
        # arm to the left one, and both witness points in the world frame.
        if self._backend == "numpy":
            d_min, dist, weights, rows, n_l, p_l, p_r = self._pairs_numpy()
        else:
            d_min, dist, weights, rows, n_l, p_l, p_r = self._pairs_scene_graph(query)
        m = len(dist)
        if m:
            # Rows: the two end-effectors, the m left witnesses, the m right witnesses.
            J = self._row_jacobians(J_E, p_E, rows, p_l, p_r)
            s_l, s_r = self._repulsion_speeds(dist, weights, en0, en1)
            V = np.concatenate((V_att, (np.array((s_l, s_r))[:, :, None] * n_l).reshape(-1, 3)))
        else:
            J, V = J_E[:, 3:], V_att

        # Eq 21–23 (Jᵀ for T-APF): every row mapped and summed at once, in the plant's v order.
        qd = self._map(J, V)
        c_l, c_r = self._cols
        q_l, mode_l = self._finish(0, qd[c_l], en0, m > 0, context)
        q_r, mode_r = self._finish(1, qd[c_r], en1, m > 0, context)
        if mode_l == MODE_DISTURBED:
            qd[c_l] = q_l
        if mode_r == MODE_DISTURBED:
            qd[c_r] = q_r
        self._command(discrete_state, qd)

        tel = [d_min, d_min - self._d]
        if m:
            i = dist.index(d_min)
            tel += (p_l[i].tolist() + p_r[i].tolist() + V_att.ravel().tolist() + V[2 + i].tolist()
                    + V[2 + m + i].tolist())
        else:
            tel += [0.0] * 6 + V_att.ravel().tolist() + [0.0] * 6
        tel += [mode_l, mode_r, en0, en1, m]
        discrete_state.get_mutable_value(self._telemetry_index)[:] = tel
        self.step_times_us.append((time.perf_counter() - t0) * 1e6)

    def _repulsion_speeds(self, dist, weights, en0, en1):
        """Per repelling pair, the signed repulsion speeds of its left and right witness along n̂.

        Eq 19–20 (Eq 12 for T-APF): speed = w a (c1/ρ² + c2 a), a = 1/ρ − 1/p1 (≥ 0), ρ ≥ floor,
        with each arm's (c1, c2); Python floats (a handful per step)."""
        (c1l, c2l), (c1r, c2r) = self._repulsion_coefficients(en0), self._repulsion_coefficients(en1)
        d, floor, inv_p1 = self._d, self._floor, self._inv_p1
        s_l, s_r = [], []
        for d_i, w in zip(dist, weights):
            rho = d_i - d
            if rho < floor:
                rho = floor
            a = 1.0 / rho - inv_p1
            if a < 0.0:
                a = 0.0
            b1, b2 = w * a / (rho * rho), w * a * a
            s_l.append(c1l * b1 + c2l * b2)
            s_r.append(-(c1r * b1 + c2r * b2))  # the right witness moves along −n̂
        return s_l, s_r

    def _command(self, discrete_state, qd) -> None:
        """Limit q̇ to the joint velocity limits (per arm, direction kept; rarely active) and integrate
        it into the desired state, within the position limits."""
        ratio = np.abs(qd) * self._inv_v_limit
        if ratio.max() > 1.0:
            for c in self._cols:
                s = ratio[c].max()
                if s > 1.0:
                    qd[c] /= s
        desired = discrete_state.get_mutable_value(self._desired_index)
        q_des = desired[:self._nq]
        q_new = np.minimum(np.maximum(q_des + qd * self._dt, self._q_lower), self._q_upper)
        desired[self._nq:] = (q_new - q_des) * self._inv_dt
        desired[:self._nq] = q_new

    def _row_jacobians(self, J_E, p_E, rows, p_l, p_r):
        """(2 + 2m, 3, nv) translational Jacobians of the rows [end-effectors, m left witnesses, m
        right witnesses], each its arm's end-effector spatial Jacobian shifted to the point (module
        docstring) and masked to the joints that move the point's body."""
        m = len(p_l)
        arm = self._arm_rows.get(m)
        if arm is None:
            arm = self._arm_rows[m] = np.repeat(np.array([0, 1, 0, 1], dtype=np.intp), [1, 1, m, m])
        J_arm = J_E[arm]
        r = np.concatenate((p_E, p_l, p_r)) - p_E[arm]
        J = J_arm[:, 3:] - (r @ _SKEW).reshape(-1, 3, 3) @ J_arm[:, :3]
        J *= self._mask[rows]
        return J

    # -- which pairs repel ------------------------------------------------------------------------
    def _select(self, dist: list):
        """(d_min, indices of the repelling pairs, their band weights) for distances `dist`."""
        d_min = min(dist)
        if self._band == 0.0:
            return d_min, [dist.index(d_min)], [1.0]
        if self._band == math.inf:
            return d_min, range(len(dist)), [1.0] * len(dist)
        edge, inv = d_min + self._band, 1.0 / self._band
        keep = [i for i, d_i in enumerate(dist) if d_i < edge]
        return d_min, keep, [1.0 - (dist[i] - d_min) * inv for i in keep]

    # -- distance backends: (d_min, distances, weights, rows [2, left witnesses, right witnesses]
    #    (an index array into the geometry tables), n̂ (m, 3) from the right witness to the left one,
    #    left witnesses (m, 3), right witnesses (m, 3)), in the world frame
    def _pairs_scene_graph(self, query):
        """SceneGraph's signed distances (the default).

        The bound: with h the previous closest distance, a query at B = h + margin + band (below
        d + p1) whose closest pair lies within h + margin has reported every pair within band of
        it (all of them lie below B), so it equals the d + p1 query's answer for this law; otherwise
        the d + p1 query is made."""
        pairs, dist = self._nearby_pairs(query)
        if not dist:
            self._hint = math.inf
            return math.inf, [], [], None, None, None, None
        d_min, keep, weights = self._select(dist)
        self._hint = d_min
        row, is_left = self._row, self._is_left
        rows_l, rows_r, normals, points, poses, kept = [0, 1], [], [], [], [], []
        pose_of = {}  # left geometry row -> its world pose (3 × 4): pairs often share a link
        for i in keep:
            pair = pairs[i]
            id_a, id_b = pair.id_A, pair.id_B
            ra, rb = row[id_a], row[id_b]
            kept.append(dist[i])
            if is_left[ra]:  # A on the left arm: n̂ (from B to A) already points to the left
                rows_l.append(ra)
                rows_r.append(rb)
                normals.append(pair.nhat_BA_W)
                points.append(pair.p_ACa)
                X = pose_of.get(ra)
                if X is None:
                    X = pose_of[ra] = query.GetPoseInWorld(id_a).GetAsMatrix34()
            else:
                rows_l.append(rb)
                rows_r.append(ra)
                normals.append(-pair.nhat_BA_W)
                points.append(pair.p_BCb)
                X = pose_of.get(rb)
                if X is None:
                    X = pose_of[rb] = query.GetPoseInWorld(id_b).GetAsMatrix34()
            poses.append(X)
        n_l = np.array(normals)
        if math.isnan(n_l.sum()):  # touching shapes: SceneGraph's normal is NaN
            for j, i in enumerate(keep):
                if math.isnan(n_l[j].sum()):
                    n_l[j] = (1.0 if is_left[row[pairs[i].id_A]] else -1.0) * self._touching_normal(query, pairs[i])
        X = np.array(poses)
        p_l = (X[:, :, :3] @ np.array(points)[:, :, None])[:, :, 0] + X[:, :, 3]
        p_r = p_l - np.array(kept)[:, None] * n_l  # p_left = p_right + distance · n̂
        return d_min, kept, weights, np.array(rows_l + rows_r), n_l, p_l, p_r

    def _nearby_pairs(self, query):
        """The left-vs-right pairs (and distances) this law needs: the d + p1 query's answer, asked
        at the tight bound first (see _pairs_scene_graph)."""
        hint = self._hint + HINT_MARGIN
        if hint + self._band < self._bound:
            pairs, dist = self._query(query, hint + self._band)
            if dist and min(dist) <= hint:
                return pairs, dist
        return self._query(query, self._bound)

    def _query(self, query, max_distance):
        """SceneGraph's pairs within max_distance and their distances, left-vs-right only."""
        pairs = query.ComputeSignedDistancePairwiseClosestPoints(max_distance)
        if self._foreign:  # geometry on neither arm (a torso, a table): each arm is the other's obstacle
            row = self._row
            pairs = [p for p in pairs if p.id_A in row and p.id_B in row]
        return pairs, [p.distance for p in pairs]

    def _pairs_numpy(self):
        """The paper's segment distance (Section 3.1) over every left-right capsule pair at once
        (`systems.capsule_distance.all_pairs_closest`, no Python per pair); the capsules (end points
        in their body frames, radii) are read from SceneGraph once. The witnesses are put on the
        capsules' surfaces, r along n̂ from the axes' closest points, as SceneGraph reports them."""
        caps = self._capsules
        plant, ctx, W = self._plant, self._ctx, self._world
        ends = np.array([plant.CalcPointsPositions(ctx, frame, P_B, W).T for frame, P_B in caps["ends"]])
        nl = caps["n_left"]
        axis, k1, k2, u, v = all_pairs_closest(ends[:nl], ends[nl:])
        signed = (axis - caps["r_pair"]).ravel().tolist()
        bound = self._bound
        inside = [i for i, d_i in enumerate(signed) if d_i <= bound]
        if not inside:
            return math.inf, [], [], None, None, None, None
        dist = [signed[i] for i in inside]
        d_min, keep, weights = self._select(dist)
        flat = [inside[i] for i in keep]
        nr = len(caps["ends"]) - nl
        i, j = np.divmod(np.array(flat), nr)
        M = ends[i, 0] + k1.ravel()[flat][:, None] * u[i]
        N = ends[nl + j, 0] + k2.ravel()[flat][:, None] * v[j]
        MN = M - N
        nn = axis.ravel()[flat]
        if nn.min() > 1e-12:
            n_l = MN / nn[:, None]
        else:  # coincident axes: any direction
            n_l = np.where((nn > 1e-12)[:, None], MN / np.maximum(nn, 1e-12)[:, None], [0.0, 0.0, 1.0])
        rows = caps["rows"]
        return (d_min, [dist[k] for k in keep], weights, np.concatenate(([0, 1], rows[i], rows[nl + j])),
                n_l, M - caps["r"][i][:, None] * n_l, N + caps["r"][nl + j][:, None] * n_l)

    def use_numpy_distance(self, inspector) -> None:
        """Switch to the numpy backend; every collision geometry of the arms must be a Capsule."""
        from pydrake.geometry import Capsule
        if self._row is None:
            self.bind_geometry(inspector)
        per_arm = ([], [])
        for gid, row in self._row.items():
            body = self._plant.GetBodyFromFrameId(inspector.GetFrameId(gid))
            shape = inspector.GetShape(gid)
            if not isinstance(shape, Capsule):
                raise ValueError(f"numpy distance backend needs capsules, {inspector.GetName(gid)} is not one")
            X_BG = inspector.GetPoseInFrame(gid)
            half = 0.5 * shape.length()
            P_B = np.column_stack([X_BG.multiply([0.0, 0.0, -half]), X_BG.multiply([0.0, 0.0, half])])
            per_arm[self._body_to_arm[body.index()]].append((body.body_frame(), P_B, shape.radius(), row))
        left, right = per_arm
        r_l = np.array([c[2] for c in left])
        r_r = np.array([c[2] for c in right])
        self._capsules = {"ends": [(f, P) for f, P, _, _ in left + right], "n_left": len(left),
                          "rows": np.array([c[3] for c in left + right], dtype=np.intp),
                          "r": np.r_[r_l, r_r], "r_pair": r_l[:, None] + r_r[None, :]}
        self._backend = "numpy"

    def _touching_normal(self, query, pair) -> np.ndarray:
        """Touching shapes give a NaN normal: use the line between the geometries' origins (B to A)."""
        n = query.GetPoseInWorld(pair.id_A).translation() - query.GetPoseInWorld(pair.id_B).translation()
        nn = np.linalg.norm(n)
        return n / nn if nn > 1e-12 else np.array([0.0, 0.0, 1.0])

    # -- the law (subclasses) ---------------------------------------------------------------------
    def _attraction_gain(self, en: float) -> float:
        """g with v_att = g·e for an end-effector ‖e‖ = en from its goal."""
        raise NotImplementedError

    def _repulsion_coefficients(self, en: float) -> tuple[float, float]:
        """(c1, c2) of the repulsion speed a (c1/ρ² + c2 a), a = 1/ρ − 1/p1, of an arm en from its goal."""
        raise NotImplementedError

    def _map(self, J, V) -> np.ndarray:
        """Σ over rows of the joint velocities of Cartesian speeds V (M, 3) at Jacobians J (M, 3, nv)."""
        raise NotImplementedError

    def _finish(self, k, qd, en, repulsing, context):
        """Final joint velocity of arm k and its telemetry mode."""
        if en < self._tol:
            return qd, MODE_REACHED
        return qd, MODE_REPULSING if repulsing else MODE_FREE
