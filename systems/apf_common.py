"""What the potential-field laws share: ports, state, the per-step geometry, limits and telemetry.

`ApfLawBase` is a LeafSystem with
  inputs:  `estimated_state` (the plant's [q; v]), `query_object` (SceneGraph), and `goals` (6: left
           then right end-effector goal in the world frame) only for a law built with
           `goals_input=True` (then required; otherwise the goals are the constructor's, fixed, and
           no port is read for them: as Drake's InverseDynamicsController declares its reference
           acceleration input only when asked to);
  output:  `state`, the law's one discrete state [desired_state | telemetry (| plan_status)]:
           `desired_state` the PIDs' [q; v] in the plant's order, `telemetry` (see TELEMETRY), and
           vp_apf_plus's `plan_status`; `add_law_outputs` splits it into those three named ports with
           Drake's (C++) Demultiplexer;
and computes everything in one periodic discrete update (never in an output callback: STYLE.md).
One state vector, not one per output: from Python every state access is a binding call, and in the
closed loop (cold caches after the plant's step) each costs a few microseconds of the update.

Per update, Python reads the estimated state and the law's inputs (the goals; vp_apf_plus's plan)
and makes one compiled call with them, the law's discrete state (written in place) and its
constant tables (packed once: `kernels.layout.pack_law_tables`); Algorithm 1's disturbance is
drawn inside that call. The geometry (end-effector positions and Jacobians,
every left-right pair within d + p1 with its witnesses and normal) comes from one of two backends:
  compiled     each arm's serial chain and capsules, read from the MultibodyPlant and SceneGraph once
               (`systems.serial_chain`, checked against both when the law is built) and evaluated in
               compiled code: Section 3.1's segment distance over every capsule pair;
  scene_graph  SceneGraph's signed-distance query and the plant's Jacobians, for any robot (the
               witnesses' Jacobians by the rigid-body shift of the end-effector's, checked against
               Drake's own when the law is built).
`backend: auto` (the default) takes the compiled one where the robot allows it; `backend` says which
ran. Either way the run's reported distances are SceneGraph's (the station's clearance monitor).
Subclasses give the law (`_set_law`: its compiled entries, `kernels.layout.LawKernels`, and its
parameter record) and its inputs (`_inputs`).

The update's own wall time (from reading the ports to the command, µs) and, for a long one, its CPU
time are the telemetry's last two columns, `update_time_us` and `update_cpu_us`
(`systems.update_clock`): the run's per-step cost lives in the Context like everything else the law
writes (nothing is kept on the system during a run). They are the two columns that differ between
two runs of the same seed.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import QueryObject, Role
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import BasicVector, LeafSystem
from pydrake.systems.primitives import Demultiplexer

from systems import kernels
from systems.kernels import layout
from systems.kernels.layout import (MODE_DISTURBED, MODE_FREE, MODE_REACHED, MODE_REPULSING,  # noqa: F401
                                    TELEMETRY, Geometry, LawKernels, pack_law_tables)
from systems.serial_chain import NotRepresentable, check_against_scene_graph, read_serial_chains
from systems.update_clock import update_started, write_update_time

# The telemetry's columns and the modes: the layout the kernels write (`kernels.layout`).
MODE_COLUMNS = (TELEMETRY.index("mode_left"), TELEMETRY.index("mode_right"))
GOAL_ERROR_COLUMNS = (TELEMETRY.index("goal_error_left"), TELEMETRY.index("goal_error_right"))
_KV = JacobianWrtVariable.kV
BACKENDS = ("auto", "compiled", "scene_graph")


def _cross_matrix(r):
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


class ApfLawBase(LeafSystem):
    """Base of the T-APF, VP-APF and vp_apf_plus laws (see module docstring).

    Args:
        plant: the station's finalized MultibodyPlant (only its kinematics are used, on a private context).
        arms: (left, right) `ArmHandles`: model instance, end-effector frame, q/v indices and limits.
        goals: (2, 3) default end-effector goals [m] in the world frame.
        safety_distance: d [m]; the clearance is ρ = signed distance − d (Algorithm 2).
        influence_distance: p1 [m]; the repulsion acts while ρ ≤ p1.
        control_period: [s] of the discrete update.
        goal_tolerance: [m].
        q0: the plant's initial positions (the initial desired state).
        backend: auto, compiled or scene_graph (module docstring).
        inspector: the SceneGraph's model inspector (`scene_graph.model_inspector()`), from which the
            geometry tables and the backend are built here, once (`_bind_geometry`).
        goals_input: declare the `goals` input port (moving goals); without it the goals are `goals`.
        memory: a subclass's own discrete entries after the telemetry, their initial values
            (vp_apf_plus's plan_status).
        diagram, scene_graph: a built Diagram holding `plant` and its SceneGraph (the station's), on
            which the compiled path's capsule distances are checked against SceneGraph's when the law
            is built; without them only the chains' kinematics are checked against the plant.
    """

    def __init__(self, *, plant, arms, goals, safety_distance, influence_distance, control_period,
                 goal_tolerance, q0, backend: str = "auto", inspector, goals_input: bool = False, memory=None,
                 diagram=None, scene_graph=None):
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
        self._dt = float(control_period)
        self._tol = float(goal_tolerance)
        self._zero3 = np.zeros(3)
        self._ee = [a.ee_frame for a in self._arms]
        # The desired state integrates q̇ = v: every joint of the plant must be revolute or prismatic.
        if not (self._nq == self._nv and all(np.array_equal(a.q_indices, a.v_indices) for a in self._arms)):
            raise ValueError("the potential-field laws need a plant whose q̇ is v (revolute and prismatic joints only)")
        self._arm_of_v = np.full(self._nv, -1, dtype=np.int64)  # which arm each v entry drives
        self._v_limit = np.full(self._nv, np.inf)
        self._q_lower = np.full(self._nq, -np.inf)
        self._q_upper = np.full(self._nq, np.inf)
        for k, a in enumerate(self._arms):
            self._arm_of_v[a.v_indices] = k
            self._v_limit[a.v_indices] = a.v_limit
            self._q_lower[a.q_indices], self._q_upper[a.q_indices] = a.q_lower, a.q_upper
        self._body_to_arm = {b: k for k, a in enumerate(self._arms) for b in a.body_indices}
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
        self._backend_wanted = backend
        # Geometry tables (built once, below): geometry id -> row, per row the joints that move its
        # body; rows 0 and 1 are the two end-effectors. `backend` is the path the binding chose.
        self._chains = None
        self._fallback_chains = None  # the SceneGraph path's stand-in where SceneGraph's query throws
        kernels.start_background_compile()  # where the kernels run as Python only until they are compiled
        self._bind_geometry(inspector)
        if diagram is not None:
            self._check_against_scene_graph(diagram, scene_graph)

        self._state_port = self.DeclareVectorInputPort("estimated_state", self._nq + self._nv)
        self._query_port = self.DeclareAbstractInputPort("query_object", AbstractValue.Make(QueryObject()))
        self._goal_port = self.DeclareVectorInputPort("goals", 6) if goals_input else None
        # The one discrete state: [desired_state | telemetry | memory] (module docstring).
        memory = np.zeros(0) if memory is None else np.asarray(memory, dtype=float)
        self.output_sizes = {"desired_state": self._nq + self._nv, "telemetry": len(TELEMETRY)}
        if len(memory):
            self.output_sizes["plan_status"] = len(memory)
        ends = np.cumsum(list(self.output_sizes.values()))
        self._parts = {name: slice(int(end) - size, int(end))  # each output's part of the state
                       for (name, size), end in zip(self.output_sizes.items(), ends)}
        self._memory = self._parts.get("plan_status", slice(0, 0))
        # The telemetry's two columns written here, not by the kernels (`layout.state_parts`).
        self._update_time = self._parts["telemetry"].start + layout.TEL_UPDATE_TIME
        self._fallback = self._parts["telemetry"].start + layout.TEL_FALLBACK
        self._x0 = np.r_[np.asarray(q0, dtype=float), np.zeros(self._nv), np.zeros(len(TELEMETRY)), memory]
        self._state_index = self.DeclareDiscreteState(BasicVector(self._x0))
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=self._dt, offset_sec=0.0, update=self._update)
        self.DeclareStateOutputPort("state", self._state_index)

    # -- read-only views (tests, tools): what the law was built with --------------------------------
    @property
    def geometry_rows(self) -> dict:
        """{proximity geometry id of an arm: its row in the law's tables} (rows 0 and 1 are the two
        end-effectors)."""
        return dict(self._row)

    @property
    def joint_masks(self) -> np.ndarray:
        """(rows, nv): which joints move each row's geometry (Drake's Jacobians, when built)."""
        return self._mask.copy()

    @property
    def row_is_left(self) -> list:
        """For each row, whether its geometry is on the left arm."""
        return list(self._is_left)

    @property
    def arm_of_v(self) -> np.ndarray:
        """For each entry of v, the arm that it drives (0 left, 1 right, −1 neither)."""
        return self._arm_of_v.copy()

    @property
    def has_foreign_geometry(self) -> bool:
        """Whether the robot has proximity geometry on neither arm (a torso, a table): no obstacle to
        the law."""
        return self._foreign

    @property
    def serial_chains(self):
        """The compiled path's `SerialChains` (None where the law runs on the SceneGraph path)."""
        return self._chains

    def split_state(self, x) -> dict:
        """{output name: its part (a view) of a vector laid out as the law's state}."""
        return {name: x[part] for name, part in self._parts.items()}

    def state_parts(self, context) -> dict:
        """{output name: a copy of its part of the law's state} in the law's own `context`."""
        x = context.get_discrete_state(self._state_index).get_value()
        return {name: part.copy() for name, part in self.split_state(x).items()}

    def mutable_state_part(self, context, name: str) -> np.ndarray:
        """A writable view of one part of the law's state in `context` (to pose a test's situation)."""
        return self.split_state(context.get_mutable_discrete_state(self._state_index).get_mutable_value())[name]

    # -- geometry tables and backend, built once ---------------------------------------------------
    def _bind_geometry(self, inspector) -> None:
        """Map every proximity geometry of the arms to its arm and joint mask, and choose the backend.

        Raises ValueError if a collision body is not on its arm's chain to the end-effector (the
        shifted end-effector Jacobian would not be that body's Jacobian), or if `backend: compiled`
        was asked of a robot the compiled path cannot represent."""
        plant, ctx, W = self._plant, self._ctx, self._world
        rng = np.random.default_rng(0)
        q = np.zeros(self._nq)
        for a in self._arms:
            lo, hi = np.maximum(a.q_lower, -math.pi), np.minimum(a.q_upper, math.pi)
            q[a.q_indices] = rng.uniform(lo, hi)
        plant.SetPositions(ctx, q)
        J_E = [plant.CalcJacobianSpatialVelocity(ctx, _KV, f, self._zero3, W, W) for f in self._ee]
        p_E = [plant.CalcPointsPositions(ctx, f, self._zero3, W)[:, 0] for f in self._ee]
        row, masks, per_body, arm_of_row = {}, [np.ones(self._nv), np.ones(self._nv)], {}, [0, 1]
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
                shifted = (J_E[k][3:] - _cross_matrix(r) @ J_E[k][:3]) * mask
                if np.abs(shifted - J_p).max() > 1e-9 * (1.0 + np.abs(J_p).max()):
                    raise ValueError(f"collision body {body.name()!r} of the {self._arms[k].name} arm is not on "
                                     "the kinematic chain to the end-effector")
                per_body[body.index()] = mask
            row[gid] = len(masks)
            masks.append(per_body[body.index()])
            arm_of_row.append(k)
        self._row = row
        self._mask = np.array(masks)  # (rows, nv)
        self._is_left = [k == 0 for k in arm_of_row]
        self.backend, self.backend_reason = "scene_graph", None
        try:
            with kernels.compiling("serial-chain"):
                chains = read_serial_chains(plant, self._arms, inspector, row, self._mask)
        except NotRepresentable as e:
            if self._backend_wanted == "compiled":
                raise ValueError(f"backend compiled cannot drive this robot: {e}") from None
            self.backend_reason, chains = str(e), None
        self._fallback_chains = chains
        if chains is not None and self._backend_wanted != "scene_graph":
            self._chains, self._chain_arrays, self.backend = chains, chains.arrays, "compiled"
            self.backend_reason = chains.approximation or None

    def _check_against_scene_graph(self, diagram, scene_graph) -> None:
        """When the law is built, on `diagram` (built, holding the plant and `scene_graph`): the compiled
        chains' capsule distances against SceneGraph's (1e-3 m), whether they drive the law or only
        stand in for a failed SceneGraph query; `auto` takes the SceneGraph path (and says why) where
        they disagree, and the stand-in is dropped."""
        if self._fallback_chains is None:
            return
        try:
            with kernels.compiling("capsule-distance"):
                check_against_scene_graph(self._fallback_chains, self._plant, scene_graph, diagram, self._arms,
                                          self._row)
        except NotRepresentable as e:
            if self._backend_wanted == "compiled":
                raise ValueError(f"backend compiled cannot drive this robot: {e}") from None
            self.backend, self.backend_reason, self._chains = "scene_graph", str(e), None
            self._fallback_chains = None

    # -- the update -------------------------------------------------------------------------------
    def _set_law(self, law: LawKernels, params: tuple, *, on_ee=None, seed: int = 0) -> None:
        """The subclass's law (its compiled entries, `layout.LawKernels`) and parameters (its
        `layout` record), packed with the rest of what the update reads into the law's constant
        tables, once; `seed` and each arm's joints 1–3 for Algorithm 1's draw."""
        self._kernels = law
        first_three = np.array([a.v_indices[:3] for a in self._arms], dtype=np.int64)
        self._tables = pack_law_tables(
            chain=self._chain_arrays if self._chains is not None else None, mask=self._mask, prm=params,
            arm_of_v=self._arm_of_v, v_limit=self._v_limit, q_lower=self._q_lower, q_upper=self._q_upper,
            dt=self._dt, max_distance=self._bound, on_ee=on_ee, seed=seed, first_three=first_three)

    def compile_kernels(self) -> None:
        """Compile (or load from numba's cache) the law's update before a run, so that no reported
        wall time holds the compile: one update on copies of the initial state, through the backend
        the law runs on; nothing of the law changes."""
        x = self._x0.copy()
        state = np.r_[x[:self._nq], np.zeros(self._nv)]
        inputs = self._initial_inputs()
        floats, ints = self._tables
        with kernels.compiling(self.get_name() or "law"):
            if self._chains is not None:
                self._kernels.update(state, *inputs, x, floats, ints, 0)
            else:
                m, nv = 0, self._nv
                geometry = Geometry(np.zeros((2, 3)), np.zeros((2, 6, nv)), np.zeros(m), np.zeros((m, 3)),
                                    np.zeros((m, 3)), np.zeros((m, 3)), np.zeros(m, np.int64), np.zeros(m, np.int64))
                self._kernels.step(state, *inputs, geometry, x, floats, ints, 0)

    def _initial_inputs(self) -> tuple:
        """`_inputs` without a context: the law's inputs at its construction."""
        return (self._goals,)

    def _goals_now(self, context) -> np.ndarray:
        return self._goals if self._goal_port is None else self._goal_port.Eval(context).reshape(2, 3)

    def _inputs(self, context) -> tuple:
        """The law's inputs of this step after the estimated state: the goals (2, 3)."""
        return (self._goals_now(context),)

    def _step_inputs(self, context, x) -> tuple:
        """`_inputs`, inside the update, where x is the law's next state (a subclass may start the
        step's bookkeeping in it first)."""
        return self._inputs(context)

    def _update(self, context, discrete_state):
        started = update_started()
        state = self._state_port.Eval(context)
        x = discrete_state.get_mutable_value(self._state_index)
        inputs = self._step_inputs(context, x)
        floats, ints = self._tables
        step = round(context.get_time() / self._dt)  # the control step (Algorithm 1's draw)
        if self._chains is not None:  # one compiled call: the chains' geometry, the law, the command
            self._kernels.update(state, *inputs, x, floats, ints, step)
        else:
            geometry = self.step_geometry(context, state[:self._nq], x)
            self._kernels.step(state, *inputs, geometry, x, floats, ints, step)
        write_update_time(x, self._update_time, started)

    def step_geometry(self, context, q, x):
        """This step's `Geometry` (p_E, J_E, distances, n̂, p_l, p_r, row_l, row_r), on the
        SceneGraph path. Where SceneGraph's query throws (touching capsules in one plane, Drake issue
        18704), the step's geometry is Section 3.1's (the compiled chains) and `distance_fallback`
        (in the law's state x) is 1."""
        try:
            geometry = self._geometry_scene_graph(self._query_port.Eval(context), q)
            x[self._fallback] = 0.0
        except RuntimeError as e:
            if self._fallback_chains is None:
                raise RuntimeError(f"SceneGraph's signed distance failed in the {self.get_name()} law at "
                                   f"t = {context.get_time():.4f} s and this robot has no Section 3.1 stand-in "
                                   f"({self.backend_reason}): {str(e).strip().splitlines()[-1]}") from None
            geometry = self._fallback_chains.geometry(q, self._bound)
            x[self._fallback] = 1.0
        return geometry

    # -- the SceneGraph path -------------------------------------------------------------------------
    def _geometry_scene_graph(self, query, q):
        """The plant's end-effector Jacobians and SceneGraph's pairs within d + p1, as arrays."""
        plant, ctx, W, z3 = self._plant, self._ctx, self._world, self._zero3
        plant.SetPositions(ctx, q)
        J_E = np.array([plant.CalcJacobianSpatialVelocity(ctx, _KV, f, z3, W, W) for f in self._ee])
        p_E = np.array([plant.CalcPointsPositions(ctx, f, z3, W)[:, 0] for f in self._ee])
        pairs = query.ComputeSignedDistancePairwiseClosestPoints(self._bound)
        row, is_left = self._row, self._is_left
        dist, n_l, p_l, row_l, row_r = [], [], [], [], []
        pose_of = {}  # geometry id -> its world pose: pairs often share a link
        for pair in pairs:
            ra, rb = row.get(pair.id_A), row.get(pair.id_B)
            if ra is None or rb is None:
                continue  # geometry on neither arm (a torso, a table): each arm is the other's obstacle
            n = pair.nhat_BA_W
            if math.isnan(n.sum()):  # touching shapes: SceneGraph's normal is NaN
                n = self.touching_normal(query, pair)
            if is_left[ra]:  # A on the left arm: n̂ (from B to A) already points to the left
                gid, p, r_l, r_r = pair.id_A, pair.p_ACa, ra, rb
            else:
                gid, p, r_l, r_r, n = pair.id_B, pair.p_BCb, rb, ra, -n
            X = pose_of.get(gid)
            if X is None:
                X = pose_of[gid] = query.GetPoseInWorld(gid)
            dist.append(pair.distance)
            n_l.append(n)
            p_l.append(X.multiply(p))
            row_l.append(r_l)
            row_r.append(r_r)
        m = len(dist)
        dist, n_l, p_l = np.array(dist, dtype=float), np.array(n_l, dtype=float).reshape(m, 3), np.array(p_l).reshape(m, 3)
        p_r = p_l - dist[:, None] * n_l  # p_left = p_right + distance · n̂
        return Geometry(p_E, J_E, dist, n_l, p_l, p_r, np.array(row_l, dtype=np.int64), np.array(row_r, dtype=np.int64))

    def touching_normal(self, query, pair) -> np.ndarray:
        """Touching shapes give a NaN normal: use the line between the geometries' origins (B to A)."""
        n = query.GetPoseInWorld(pair.id_A).translation() - query.GetPoseInWorld(pair.id_B).translation()
        nn = np.linalg.norm(n)
        return n / nn if nn > 1e-12 else np.array([0.0, 0.0, 1.0])

def add_law_outputs(builder, law) -> dict:
    """Add a Demultiplexer that splits `law`'s `state` into its named outputs (`desired_state`,
    `telemetry`, and `plan_status` where the law has one); returns {name: OutputPort}. Drake's
    Demultiplexer is C++: its outputs cost no Python call."""
    split = builder.AddNamedSystem(f"{law.get_name()}_outputs", Demultiplexer(list(law.output_sizes.values())))
    builder.Connect(law.GetOutputPort("state"), split.get_input_port())
    return {name: split.get_output_port(i) for i, name in enumerate(law.output_sizes)}


def law_state(law, context) -> dict:
    """{output name: a copy of its part of `law`'s state} in the law's own `context`."""
    return law.state_parts(context)
