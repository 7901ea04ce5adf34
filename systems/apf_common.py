"""What both potential-field laws share: ports, state, the per-step geometry, limits and telemetry.

`ApfLawBase` is a LeafSystem with
  inputs:  `estimated_state` (the plant's [q; v]), `query_object` (SceneGraph), `goals` (optional, 6:
           left then right end-effector goal in the world frame; the scenario's goals when unconnected);
  outputs: `desired_state` (the PIDs' [q; v], in the plant's order), `telemetry` (see TELEMETRY);
and computes everything in one periodic discrete update (never in an output callback: STYLE.md).

Per step it does, for both arms at once: one SceneGraph signed-distance query with `max_distance =
d + p1` (only left-vs-right pairs survive the station's filters), one kinematics update of a scratch
plant context made once here, two end-effector Jacobians and, while a pair is inside the influence
distance, one Jacobian per witness point of each pair inside it. Subclasses give the law:
`_attraction`, `_repulsion`, `_finish`.
"""

from __future__ import annotations

import time

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import QueryObject
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import BasicVector, LeafSystem

# Telemetry layout (one row of the logged `telemetry` port).
TELEMETRY = (["distance", "clearance"]
             + [f"p_{s}_m_{c}" for s in ("left", "right") for c in "xyz"]
             + [f"v_att_{s}_{c}" for s in ("left", "right") for c in "xyz"]
             + [f"v_rep_{s}_{c}" for s in ("left", "right") for c in "xyz"]
             + ["mode_left", "mode_right", "goal_error_left", "goal_error_right"])
MODE_FREE, MODE_REPULSING, MODE_DISTURBED, MODE_REACHED = 0.0, 1.0, 2.0, 3.0


def damped_pinv_apply(J: np.ndarray, v: np.ndarray, damping: float) -> np.ndarray:
    """J⁺ v with the damped least-squares inverse J⁺ = Jᵀ (J Jᵀ + λ² I)⁻¹ (finite at singular poses)."""
    A = J @ J.T
    A[np.diag_indices_from(A)] += damping * damping
    return J.T @ np.linalg.solve(A, v)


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
        all_pairs: repel at the witness points of every left-right pair inside the influence distance
            (each link's closest point, as Figure 4 draws repulsion at several joints); False uses only
            the single closest pair (Eq 19's p_j), whose switching between links makes the command jump.
    """

    def __init__(self, plant, arms, goals, safety_distance, influence_distance, control_period,
                 goal_tolerance, q0, all_pairs: bool = True):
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
        self._all_pairs = bool(all_pairs)
        self._zero3 = np.zeros(3)
        self._q_lower = np.full(self._nq, -np.inf)
        self._q_upper = np.full(self._nq, np.inf)
        for a in self._arms:
            self._q_lower[a.q_indices], self._q_upper[a.q_indices] = a.q_lower, a.q_upper
        # Geometry id -> (arm index, body frame, X_BG); filled lazily from the first query's inspector.
        self._geometry = None
        self._body_to_arm = {b: k for k, a in enumerate(self._arms) for b in a.body_indices}
        self._telemetry = np.zeros(len(TELEMETRY))
        self.step_times_us: list[float] = []

        self._state_port = self.DeclareVectorInputPort("estimated_state", self._nq + self._nv)
        self._query_port = self.DeclareAbstractInputPort("query_object", AbstractValue.Make(QueryObject()))
        self._goal_port = self.DeclareVectorInputPort("goals", 6)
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
            out[gid] = (self._body_to_arm[body.index()], body.body_frame(), inspector.GetPoseInFrame(gid))
        return out

    def _witnesses(self, query, pair):
        """Per-arm witness of one pair: [(arm, frame, p_BC, p_WC, n_W)] for A and B, n_W the unit
        direction along which that arm's witness moving increases the distance."""
        arm_a, frame_a, X_BGa = self._geometry[pair.id_A]
        arm_b, frame_b, X_BGb = self._geometry[pair.id_B]
        X_WGa, X_WGb = query.GetPoseInWorld(pair.id_A), query.GetPoseInWorld(pair.id_B)
        n = pair.nhat_BA_W
        if not (np.isfinite(n[0]) and np.isfinite(n[1]) and np.isfinite(n[2])):
            # Touching shapes give a NaN normal: use the line between the geometries' origins.
            n = X_WGa.translation() - X_WGb.translation()
            nn = np.linalg.norm(n)
            n = n / nn if nn > 1e-12 else np.array([0.0, 0.0, 1.0])
        return ((arm_a, frame_a, X_BGa.multiply(pair.p_ACa), X_WGa.multiply(pair.p_ACa), n),
                (arm_b, frame_b, X_BGb.multiply(pair.p_BCb), X_WGb.multiply(pair.p_BCb), -n))

    # -- the update -------------------------------------------------------------------------------
    def _update(self, context, discrete_state):
        t0 = time.perf_counter()
        x = self._state_port.Eval(context)
        query = self._query_port.Eval(context)
        goals = self._goal_port.Eval(context).reshape(2, 3) if self._goal_port.HasValue(context) else self._goals
        q = x[:self._nq]
        plant, ctx = self._plant, self._ctx
        plant.SetPositions(ctx, q)
        tel = self._telemetry
        tel[:] = 0.0
        # Only left-vs-right pairs within the influence distance come back (station filters + max_distance).
        pairs = query.ComputeSignedDistancePairwiseClosestPoints(self._d + self._p1)
        if pairs and self._geometry is None:
            self._geometry = self._build_geometry_map(query.inspector())
        closest = min(pairs, key=_distance) if pairs else None
        tel[0] = closest.distance if closest is not None else np.inf
        tel[1] = tel[0] - self._d
        qd, en, repulsing = [None, None], [0.0, 0.0], [False, False]
        for k, arm in enumerate(self._arms):
            e = goals[k] - arm.ee_frame.CalcPoseInWorld(ctx).translation()
            en[k] = float(np.linalg.norm(e))
            J_E = plant.CalcJacobianTranslationalVelocity(
                ctx, JacobianWrtVariable.kV, arm.ee_frame, self._zero3, self._world, self._world)[:, arm.v_indices]
            qd[k], v_att = self._attraction(k, e, en[k], J_E)
            tel[8 + 3 * k:11 + 3 * k] = v_att
            tel[22 + k] = en[k]
        for pair in (pairs if self._all_pairs else ([closest] if closest is not None else [])):
            rho = pair.distance - self._d
            if rho > self._p1:
                continue
            for k, frame, p_BC, p_WC, n in self._witnesses(query, pair):
                J_m = plant.CalcJacobianTranslationalVelocity(
                    ctx, JacobianWrtVariable.kV, frame, p_BC, self._world, self._world)[:, self._arms[k].v_indices]
                dq, v_rep = self._repulsion(k, en[k], rho, J_m, n)
                qd[k] = qd[k] + dq
                repulsing[k] = True
                if pair is closest:
                    tel[2 + 3 * k:5 + 3 * k] = p_WC
                    tel[14 + 3 * k:17 + 3 * k] = v_rep
        qdot = np.empty(self._nv)
        for k, arm in enumerate(self._arms):
            qk, tel[20 + k] = self._finish(k, qd[k], en[k], repulsing[k], context)
            # Joint velocity limits, per arm, direction kept.
            scale = np.max(np.abs(qk) / arm.v_limit)
            qdot[arm.v_indices] = qk / scale if scale > 1.0 else qk
        # Integrate into the desired state, within the position limits.
        desired = discrete_state.get_mutable_vector(self._desired_index).get_mutable_value()
        q_des = desired[:self._nq]
        q_new = np.clip(q_des + qdot * self._dt, self._q_lower, self._q_upper)
        desired[self._nq:] = (q_new - q_des) / self._dt
        desired[:self._nq] = q_new
        discrete_state.get_mutable_vector(self._telemetry_index).SetFromVector(tel)
        self.step_times_us.append((time.perf_counter() - t0) * 1e6)

    # -- the law (subclasses) ---------------------------------------------------------------------
    def _attraction(self, k, e, en, J_E):
        """Joint velocity (6) and Cartesian attraction (3) of arm k for goal error e (‖e‖ = en)."""
        raise NotImplementedError

    def _repulsion(self, k, en, rho, J_m, n):
        """Joint velocity (6) and Cartesian repulsion (3) of arm k from one pair of clearance rho,
        with J_m (3×6) at the arm's witness point and n the unit direction away from the other arm."""
        raise NotImplementedError

    def _finish(self, k, qd, en, repulsing, context):
        """Final joint velocity of arm k and its telemetry mode."""
        if en < self._tol:
            return qd, MODE_REACHED
        return qd, MODE_REPULSING if repulsing else MODE_FREE


def _distance(pair) -> float:
    return pair.distance
