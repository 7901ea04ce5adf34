"""What both potential-field laws share: ports, state, the per-step geometry, limits and telemetry.

`ApfLawBase` is a LeafSystem with
  inputs:  `estimated_state` (the plant's [q; v]), `query_object` (SceneGraph), `goals` (optional, 6:
           left then right end-effector goal in the world frame; the scenario's goals when unconnected);
  outputs: `desired_state` (the PIDs' [q; v], in the plant's order), `telemetry` (see TELEMETRY);
and computes everything in one periodic discrete update (never in an output callback: STYLE.md).

Per step it does, for both arms at once: one SceneGraph signed-distance query with `max_distance =
d + p1` (only left-vs-right pairs survive the station's filters), one kinematics update of a scratch
plant context made once here, two end-effector Jacobians and, while a pair is inside the influence
distance, one Jacobian at each arm's closest point. Subclasses give the law: `_arm_velocity`.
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
    """

    def __init__(self, plant, arms, goals, safety_distance, influence_distance, control_period,
                 goal_tolerance, q0, scene_graph_inspector=None):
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
        self._zero3 = np.zeros(3)
        self._q_lower = np.full(self._nq, -np.inf)
        self._q_upper = np.full(self._nq, np.inf)
        self._v_limit = np.full(self._nv, np.inf)
        for a in self._arms:
            self._q_lower[a.q_indices], self._q_upper[a.q_indices] = a.q_lower, a.q_upper
            self._v_limit[a.v_indices] = a.v_limit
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

    def closest_pair(self, query):
        """The pair of least signed distance within d + p1, or None: (distance, per-arm witnesses).

        Returns (distance, [(frame, p_BC, p_WC, n_W) for left, right]) where n_W is the unit direction
        that increases the distance when that arm's witness moves along it.
        """
        pairs = query.ComputeSignedDistancePairwiseClosestPoints(self._d + self._p1)
        if not pairs:
            return None
        best = min(pairs, key=_distance)
        if self._geometry is None:
            self._geometry = self._build_geometry_map(query.inspector())
        arm_a, frame_a, X_BGa = self._geometry[best.id_A]
        arm_b, frame_b, X_BGb = self._geometry[best.id_B]
        p_BCa = X_BGa.multiply(best.p_ACa)
        p_BCb = X_BGb.multiply(best.p_BCb)
        n = np.asarray(best.nhat_BA_W)
        p_WCa = query.GetPoseInWorld(best.id_A).multiply(best.p_ACa)
        p_WCb = query.GetPoseInWorld(best.id_B).multiply(best.p_BCb)
        if not np.all(np.isfinite(n)):
            # Touching shapes give a NaN normal: fall back to the line between the geometries' origins.
            n = query.GetPoseInWorld(best.id_A).translation() - query.GetPoseInWorld(best.id_B).translation()
            nn = np.linalg.norm(n)
            n = n / nn if nn > 1e-12 else np.array([0.0, 0.0, 1.0])
        witness = [None, None]
        witness[arm_a] = (frame_a, p_BCa, p_WCa, n)
        witness[arm_b] = (frame_b, p_BCb, p_WCb, -n)
        return best.distance, witness

    # -- the update -------------------------------------------------------------------------------
    def _update(self, context, discrete_state):
        t0 = time.perf_counter()
        x = self._state_port.Eval(context)
        query = self._query_port.Eval(context)
        goals = self._goal_port.Eval(context).reshape(2, 3) if self._goal_port.HasValue(context) else self._goals
        q = x[:self._nq]
        plant, ctx = self._plant, self._ctx
        plant.SetPositions(ctx, q)
        found = self.closest_pair(query)
        distance = found[0] if found else np.inf
        rho = distance - self._d
        tel = self._telemetry
        tel[:] = 0.0
        tel[0], tel[1] = distance, rho
        qdot = np.zeros(self._nv)
        for k, arm in enumerate(self._arms):
            p_E = arm.ee_frame.CalcPoseInWorld(ctx).translation()
            e = goals[k] - p_E
            J_E = plant.CalcJacobianTranslationalVelocity(
                ctx, JacobianWrtVariable.kV, arm.ee_frame, self._zero3, self._world, self._world)[:, arm.v_indices]
            rep = None
            if found is not None and rho <= self._p1:
                frame, p_BC, p_WC, n = found[1][k]
                J_m = plant.CalcJacobianTranslationalVelocity(
                    ctx, JacobianWrtVariable.kV, frame, p_BC, self._world, self._world)[:, arm.v_indices]
                rep = (J_m, n)
                tel[2 + 3 * k:5 + 3 * k] = p_WC
            qd, v_att, v_rep, mode = self._arm_velocity(k, e, J_E, rho, rep)
            qdot[arm.v_indices] = qd
            tel[8 + 3 * k:11 + 3 * k] = v_att
            tel[14 + 3 * k:17 + 3 * k] = v_rep
            tel[20 + k] = mode
            tel[22 + k] = np.linalg.norm(e)
        # Joint velocity limits (direction kept), then position limits.
        scale = np.max(np.abs(qdot) / self._v_limit)
        if scale > 1.0:
            qdot /= scale
        desired = discrete_state.get_mutable_vector(self._desired_index).get_mutable_value()
        q_des = desired[:self._nq]
        q_new = np.clip(q_des + qdot * self._dt, self._q_lower, self._q_upper)
        desired[self._nq:] = (q_new - q_des) / self._dt
        desired[:self._nq] = q_new
        discrete_state.get_mutable_vector(self._telemetry_index).SetFromVector(tel)
        self.step_times_us.append((time.perf_counter() - t0) * 1e6)

    def _arm_velocity(self, k, e, J_E, rho, rep):
        """Joint velocity of arm k. Args: goal error e = p_goal − p_E, J_E (3×6), clearance ρ and
        rep = (J_m, n) at the arm's closest point (None outside the influence distance).
        Returns (q̇ (6), v_att (3), v_rep (3), mode)."""
        raise NotImplementedError


def _distance(pair) -> float:
    return pair.distance
