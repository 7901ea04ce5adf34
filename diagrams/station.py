"""The dual-arm station: MultibodyPlant + SceneGraph, collision filters, PID joint control, gravity
feed-forward and logging. Nothing else in the project knows how the plant is built.

A controller plugs in by reading `station.state_output` (the plant's full state [q; v], 24) and
`station.query_output` (SceneGraph's query object) and driving `station.desired_state_input`
(the desired [q; v] of all 12 joints, in the plant's own order).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.geometry import CollisionFilterDeclaration, SceneGraph
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.systems.controllers import InverseDynamics, PidController
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Adder, LogVectorOutput, MatrixGain, PassThrough

from diagrams.scenario import Scenario, ScenarioError
from systems.clearance_monitor import ArmClearanceMonitor

PACKAGE_XML = Path(__file__).resolve().parent.parent / "models" / "vp_apf_dual_arm" / "package.xml"
REMOTE_PACKAGE = "drake_models"  # in pydrake's default package map, fetched from the network
SIDES = ("left", "right")


@dataclass
class ArmHandles:
    """What a controller needs to know of one arm; built once, used on every step."""

    name: str
    instance: object  # ModelInstanceIndex
    ee_frame: object  # Frame of the end-effector point E
    q_indices: np.ndarray  # this arm's entries in the plant's q
    v_indices: np.ndarray  # ... and in v
    q_lower: np.ndarray
    q_upper: np.ndarray
    v_limit: np.ndarray
    body_indices: tuple  # BodyIndex of every body of the arm


def add_robot(plant, scenario: Scenario) -> list:
    """Parse the scenario's robot into `plant` (not yet finalized); returns the model instances.

    `scenario.robot` is a URL (package://vp_apf_dual_arm/... is ours) or a file path; a package.xml
    beside the file (as `models.generate --out DIR` writes) is registered too."""
    parser = Parser(plant)
    packages = parser.package_map()
    if packages.Contains(REMOTE_PACKAGE):  # Drake downloads it on first use: never at run time here
        packages.Remove(REMOTE_PACKAGE)
    packages.AddPackageXml(str(PACKAGE_XML))
    try:
        if "://" in scenario.robot:
            return parser.AddModelsFromUrl(scenario.robot)
        path = Path(scenario.robot).expanduser()
        own = path.parent / "package.xml"  # a generated package of the user's own robot
        if own.is_file() and own.resolve() != PACKAGE_XML.resolve():
            parser.package_map().AddPackageXml(str(own))
        return parser.AddModels(str(path))
    except Exception as e:
        why = str(e).splitlines()[0]
        if REMOTE_PACKAGE in why:
            why = (f"package://{REMOTE_PACKAGE} is downloaded by Drake on first use, which this project never does "
                   "at run time; give the robot's files as a local path")
        raise ScenarioError(f"cannot load robot {scenario.robot!r}: {why}") from None


def arm_handles(plant, scenario: Scenario) -> tuple[ArmHandles, ArmHandles]:
    """Handles of the left and right arm of a finalized plant."""
    arms = []
    for side, model in zip(SIDES, (scenario.left_model, scenario.right_model)):
        if not plant.HasModelInstanceNamed(model):
            raise ScenarioError(f"robot has no model instance {model!r} for the {side} arm")
        instance = plant.GetModelInstanceByName(model)
        if not plant.HasFrameNamed(scenario.ee_frame, instance):
            raise ScenarioError(f"{side} arm has no end-effector frame {scenario.ee_frame!r}")
        joints = [plant.get_joint(j) for j in plant.GetJointIndices(instance) if plant.get_joint(j).num_velocities() == 1]
        if len(joints) < 3:  # Algorithm 1 disturbs joints 1–3
            raise ScenarioError(f"{side} arm has {len(joints)} single-DOF joints; the laws need at least 3")
        arms.append(ArmHandles(
            name=side, instance=instance, ee_frame=plant.GetFrameByName(scenario.ee_frame, instance),
            q_indices=np.array([j.position_start() for j in joints]),
            v_indices=np.array([j.velocity_start() for j in joints]),
            q_lower=np.array([j.position_lower_limits()[0] for j in joints]),
            q_upper=np.array([j.position_upper_limits()[0] for j in joints]),
            v_limit=np.array([j.velocity_upper_limits()[0] for j in joints]),
            body_indices=tuple(plant.GetBodyIndices(instance))))
    return tuple(arms)


def filter_all_but_inter_arm_pairs(plant, scene_graph, arms) -> None:
    """Exclude every geometry pair inside one arm, so SceneGraph reports only left-vs-right pairs.

    Drake filters only parent–child pairs; with zero-length D-H links, links i and i+2 meet at one
    joint and would report a permanent contact. The paper treats each arm as the other's obstacle and
    nothing else, so every intra-arm pair is filtered here, once, in SceneGraph.
    """
    manager = scene_graph.collision_filter_manager()
    for arm in arms:
        bodies = [plant.get_body(b) for b in arm.body_indices]
        manager.Apply(CollisionFilterDeclaration().ExcludeWithin(plant.CollectRegisteredGeometries(bodies)))


def add_missing_actuators(plant, scenario: Scenario) -> None:
    """Give every single-DOF joint of the two arms that has no actuator one of its own (most URDFs
    have no `<transmission>`, and Drake adds actuators only for those), before the plant is
    finalized. Its effort limit is infinite: the URDF's `<limit effort>` reaches Drake through the
    transmission's actuator only."""
    import math

    from pydrake.multibody.tree import JointActuatorIndex
    # (GetJointActuatorIndices answers only once the plant is finalized: every actuator is read here.)
    actuated = {int(plant.get_joint_actuator(JointActuatorIndex(a)).joint().index()) for a in range(plant.num_actuators())}
    for model in (scenario.left_model, scenario.right_model):
        if not plant.HasModelInstanceNamed(model):
            continue  # arm_handles names the missing instance
        instance = plant.GetModelInstanceByName(model)
        for j in plant.GetJointIndices(instance):
            joint = plant.get_joint(j)
            if joint.num_velocities() == 1 and int(j) not in actuated:
                plant.AddJointActuator(f"{joint.name()}_actuator", joint, math.inf)


def load_dual_arm(plant, scene_graph, scenario: Scenario):
    """Parse the robot, add the arms' missing actuators, finalize the plant, apply the collision
    filters; returns the arm handles. Every plant of the project (station, stand-alone, the QP peer's
    collision checker) is made here."""
    add_robot(plant, scenario)
    add_missing_actuators(plant, scenario)
    plant.Finalize()
    arms = arm_handles(plant, scenario)
    filter_all_but_inter_arm_pairs(plant, scene_graph, arms)
    return arms


def arm_geometry_if_needed(plant, scene_graph, arms):
    """The arms' proximity geometry ids where the robot has collision geometry elsewhere too, else
    None (then SceneGraph, with the station's filters, reports left-vs-right pairs only)."""
    from pydrake.geometry import Role
    inspector = scene_graph.model_inspector()
    on_arms = set()
    for arm in arms:
        for b in arm.body_indices:
            on_arms.update(plant.GetCollisionGeometriesForBody(plant.get_body(b)))
    every = set(inspector.GetAllGeometryIds(Role.kProximity))
    return None if every <= on_arms else on_arms & every


def initial_positions(plant, arms, scenario: Scenario) -> np.ndarray:
    q0 = np.zeros(plant.num_positions())
    for arm, q in zip(arms, (scenario.q0_left, scenario.q0_right)):
        q = np.asarray(q, dtype=float)
        if len(q) != len(arm.q_indices):
            raise ScenarioError(f"q0_{arm.name} has {len(q)} angles, the {arm.name} arm has {len(arm.q_indices)} joints")
        outside = np.flatnonzero((q < arm.q_lower) | (q > arm.q_upper))
        if len(outside):
            j = int(outside[0])
            raise ScenarioError(f"q0_{arm.name} {q.tolist()} is outside the joint limits: joint {j + 1} at {q[j]:g} rad, "
                                f"limits [{arm.q_lower[j]:.4g}, {arm.q_upper[j]:.4g}] rad")
        q0[arm.q_indices] = q
    return q0


def joint_to_actuator(plant, v) -> np.ndarray:
    """(nu, len(v)): the matrix that puts a torque on each of the joints v (plant's velocity indices)
    onto that joint's actuator, in the plant's actuation order; ScenarioError for a joint without
    exactly one actuator of its own."""
    B = plant.MakeActuationMatrix()  # (nv, nu): joint torques = B u
    B = B.toarray() if hasattr(B, "toarray") else np.asarray(B)
    P_y = np.zeros((B.shape[1], len(v)))
    for j, i in enumerate(v):
        actuators = np.flatnonzero(B[i])
        if len(actuators) != 1 or B[i, actuators[0]] != 1.0 or np.count_nonzero(B[:, actuators[0]]) != 1:
            name = next(plant.get_joint(J).name() for J in plant.GetJointIndices()
                        if plant.get_joint(J).velocity_start() == i and plant.get_joint(J).num_velocities() == 1)
            raise ScenarioError(f"joint {name!r} needs exactly one actuator of its own (PID control)")
        P_y[actuators[0], j] = 1.0
    return P_y


def _connect_through(builder, source, sink, M: np.ndarray, name: str) -> None:
    """source → M → sink, with a MatrixGain named `name` unless M is the identity."""
    if M.shape[0] == M.shape[1] and np.array_equal(M, np.eye(M.shape[0])):
        builder.Connect(source, sink)
        return
    gain = builder.AddNamedSystem(name, MatrixGain(M))
    builder.Connect(source, gain.get_input_port())
    builder.Connect(gain.get_output_port(), sink)


def selection(rows, n: int) -> np.ndarray:
    S = np.zeros((len(rows), n))
    S[np.arange(len(rows)), rows] = 1.0
    return S


@dataclass
class DualArmStation:
    """The station: a Diagram (`diagram`, named `station`) of the plant, SceneGraph, the joint PIDs,
    gravity feed-forward and the clearance monitor, and what a controller needs to know of it.

    .. pydrake_system::

        name: station
        input_ports:
        - desired_state
        output_ports:
        - state
        - query_object
        - net_actuation
        - min_distance
        - desired_state

    `desired_state` in: the PIDs' [q; v] (the plant's order); out: the plant's state, SceneGraph's
    query object, the plant's net actuation, the arms' least signed distance (ArmClearanceMonitor:
    [distance, 1 where Section 3.1 stood in]) and the desired state as received. Nothing is logged
    inside it: `add_dual_arm_station` adds it to a builder with the loggers a run reads."""

    diagram: object
    plant: object
    scene_graph: SceneGraph
    arms: tuple
    q0: np.ndarray
    pid_inertia: np.ndarray  # (nv,) the inertias the PIDs' gains were made from (`pid_inertia_stable_everywhere`)
    pid_gain_scale: dict  # by arm name: the factor on the start pose's apparent inertias (≤ 1)
    loggers: dict = field(default_factory=dict)  # the caller's: name -> VectorLogSink

    @property
    def desired_state_input(self):
        return self.diagram.GetInputPort("desired_state")

    @property
    def state_output(self):
        return self.diagram.GetOutputPort("state")

    @property
    def query_output(self):
        return self.diagram.GetOutputPort("query_object")


def pid_time_step_bound(M, m, w: float, z: float) -> float:
    """The largest plant step at which the joint PIDs are stable (s), at the mass matrix M.

    The PIDs are k_p = m ω², k_d = 2 ζ ω m (m the apparent inertias), applied explicitly from the
    state at the start of each step of the discrete plant (v⁺ = v + h M⁻¹ τ, q⁺ = q + h v⁺). The
    closed loop M q̈ = −diag(m)(ω² q + 2ζω q̇) splits into modes of M⁻¹ diag(m)'s eigenvalues λ, each
    q̈ = −λ(ω² q + 2ζω q̇). One step of a mode has the characteristic polynomial
    z² − (2 − 2ζλωh − λω²h²) z + (1 − 2ζλωh); Jury's test gives stability iff
        ζλωh < 1   and   λω²h² + 4ζλωh < 4,
    i.e. h < min(1/(ζλω), 2(√(ζ²λ² + λ) − ζλ)/(λω)).
    The binding mode is the largest λ."""
    return float(_step_bound(_largest_mode(np.asarray(M)[None], m)[0], w, z))


def _largest_mode(M, m) -> np.ndarray:
    """The largest eigenvalue λ of M⁻¹ diag(m) for each mass matrix of the stack M (N, n, n)."""
    return np.linalg.eigvals(np.linalg.solve(M, np.broadcast_to(np.diag(m), M.shape))).real.max(axis=1)


def _step_bound(lam: np.ndarray, w: float, z: float) -> np.ndarray:
    """`pid_time_step_bound`'s h for modes λ (inf where ω or λ is not positive)."""
    lam = np.asarray(lam, dtype=float)
    out = np.full(lam.shape, math.inf)
    ok = (lam > 0) & (w > 0)
    lk = lam[ok]
    damping = 1.0 / (z * lk * w) if z > 0 else np.full(lk.shape, math.inf)
    out[ok] = np.minimum(damping, 2.0 * (np.sqrt(z * z * lk * lk + lk) - z * lk) / (lk * w))
    return out


def _mass_matrices(plant, q_samples: np.ndarray) -> np.ndarray:
    """The plant's mass matrix at every column of q_samples (nq × N): (N, nv, nv)."""
    ctx = plant.CreateDefaultContext()
    M = np.empty((q_samples.shape[1], plant.num_velocities(), plant.num_velocities()))
    for k in range(q_samples.shape[1]):
        plant.SetPositions(ctx, q_samples[:, k])
        M[k] = plant.CalcMassMatrix(ctx)
    return M


def _arm_modes(M, arms, inertia) -> dict:
    """`_largest_mode` of each arm's block of the stack M with the arm's inertias, by arm name."""
    return {arm.name: _largest_mode(M[:, arm.v_indices][:, :, arm.v_indices], inertia[arm.v_indices]) for arm in arms}


def pid_step_bounds(plant, arms, inertia, w: float, z: float, q_samples: np.ndarray) -> dict:
    """`pid_time_step_bound` of each arm's PIDs (apparent inertias `inertia`, (nv,)) at every column
    of q_samples (nq × N), by arm name: the PIDs' gains are fixed, the mass matrix is not, so a step
    that is stable at one pose can be unstable at another. (N,) seconds each."""
    return {name: _step_bound(lam, w, z) for name, lam in _arm_modes(_mass_matrices(plant, q_samples), arms, inertia).items()}


PID_STEP_MARGIN = 1.25  # the worst sampled pose's bound is at least this many plant steps
PID_POSE_SAMPLES = 400  # random poses per build (fixed seed), each arm's joints uniform within its limits ∩ [-π, π]


def pid_pose_samples(arms, q0) -> np.ndarray:
    """The poses `pid_inertia_stable_everywhere` checks (nq × (1 + PID_POSE_SAMPLES)): q0, then each
    arm's joints uniform within its limits ∩ [-π, π] (fixed seed: the same for every build)."""
    rng = np.random.default_rng(0)
    lo = np.maximum(np.concatenate([a.q_lower for a in arms]), -np.pi)
    hi = np.minimum(np.concatenate([a.q_upper for a in arms]), np.pi)
    idx = np.concatenate([a.q_indices for a in arms])
    Q = np.repeat(np.asarray(q0, dtype=float)[:, None], PID_POSE_SAMPLES + 1, axis=1)
    Q[idx, 1:] = rng.uniform(lo, hi, size=(PID_POSE_SAMPLES, len(idx))).T
    return Q


def pid_inertia_stable_everywhere(plant, arms, inertia, q0, w: float, z: float, h: float):
    """The inertias to make the PIDs' gains from, so that a plant step h is stable at every pose an arm
    can reach, not only at the start pose: each arm's start-pose apparent inertias `inertia` scaled by
    c ≤ 1, the largest with `pid_time_step_bound` ≥ PID_STEP_MARGIN · h at q0 and at PID_POSE_SAMPLES
    random poses. Returns (inertia (nv,), {arm name: c}).

    The scale is exact, not searched: M⁻¹ diag(c m) = c M⁻¹ diag(m), so every mode λ scales by c, and
    `pid_time_step_bound`'s two conditions at H = PID_STEP_MARGIN · h hold iff
        λ ≤ λ* = min(1/(ζωH), 4/(ωH (ωH + 4ζ))).
    With gains c·m, each arm's closed-loop bandwidth at its worst pose is √c · ω at most."""
    Q = pid_pose_samples(arms, q0)
    H = PID_STEP_MARGIN * h
    lam_star = 4.0 / (w * H * (w * H + 4.0 * z))
    if z > 0:
        lam_star = min(lam_star, 1.0 / (z * w * H))
    modes = _arm_modes(_mass_matrices(plant, Q), arms, np.asarray(inertia, dtype=float))
    scaled, scales = np.array(inertia, dtype=float), {}
    for arm in arms:
        scales[arm.name] = min(1.0, lam_star / float(modes[arm.name].max()))
        scaled[arm.v_indices] *= scales[arm.name]
    return scaled, scales


def check_pid_stability(M, M_diag, arms, scenario: Scenario) -> None:
    """Refuse a plant step at which the joint PIDs are unstable (`pid_time_step_bound`), at the start pose."""
    w, z = scenario.pid.bandwidth, scenario.pid.damping_ratio
    for arm in arms:
        i = arm.v_indices
        h_max = pid_time_step_bound(M[np.ix_(i, i)], M_diag[i], w, z)
        if scenario.plant_config.time_step >= h_max:
            raise ScenarioError(
                f"time_step {scenario.plant_config.time_step} s makes the {arm.name} arm's joint PIDs unstable "
                f"(pid.bandwidth {w} rad/s, pid.damping_ratio {z}): it must be below {h_max:.3g} s, "
                "or lower pid.bandwidth")


def add_dual_arm_station(builder: DiagramBuilder, scenario: Scenario) -> DualArmStation:
    """Add the station (`make_dual_arm_station`) to `builder`, with the loggers a run reads (its
    state, net actuation, clearance and desired state, every control period)."""
    station = make_dual_arm_station(scenario)
    builder.AddSystem(station.diagram)
    period, d = scenario.control_period, station.diagram
    station.loggers.update({
        "state": LogVectorOutput(d.GetOutputPort("state"), builder, period),
        "torque": LogVectorOutput(d.GetOutputPort("net_actuation"), builder, period),
        "min_distance": LogVectorOutput(d.GetOutputPort("min_distance"), builder, period),
        "desired": LogVectorOutput(d.GetOutputPort("desired_state"), builder, period),
    })
    return station


def make_dual_arm_station(scenario: Scenario) -> DualArmStation:
    """The station Diagram of `scenario` (see DualArmStation), not yet in any builder."""
    builder = DiagramBuilder()
    # Unsampled output ports: the plant's step is then a discrete update, as every other system's,
    # so a controller updating at the same instant reads the state of that instant (not the one the
    # plant's step at that instant makes), and the step computes no output nobody reads (reaction
    # forces, contact results) and copies no State: 1.5-1.9x faster (docs/drake_notes.md). Its force outputs
    # (the logged net actuation) are then computed from the state and inputs at the logging time.
    try:
        plant, scene_graph = AddMultibodyPlant(scenario.plant_config, builder)
    except (RuntimeError, ValueError) as e:  # a contact model or approximation Drake does not know
        raise ScenarioError(f"plant_config: {str(e).strip().splitlines()[0]}") from None
    arms = load_dual_arm(plant, scene_graph, scenario)
    q0 = initial_positions(plant, arms, scenario)
    nq, nv = plant.num_positions(), plant.num_velocities()

    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, q0)
    # Apparent inertia of each joint with the others free, 1/(M⁻¹)_ii: with M_ii instead, joints 1
    # and 3 (nearly parallel axes at the start pose) get gains whose sum drives their weakly inert
    # difference mode unstable at a 1 ms step (seen as ±effort-limit chatter).
    M = plant.CalcMassMatrix(ctx)
    M_diag = 1.0 / np.diag(np.linalg.inv(M))
    check_pid_stability(M, M_diag, arms, scenario)
    w, z, kir = scenario.pid.bandwidth, scenario.pid.damping_ratio, scenario.pid.ki_ratio
    # The start pose's inertias give gains that can need a step under 1 ms at poses a run reaches
    # later (0.66 ms at the worst pose found, where the loop diverged into effort-limit chatter).
    M_diag, gain_scale = pid_inertia_stable_everywhere(plant, arms, M_diag, q0, w, z, scenario.plant_config.time_step)

    desired = builder.AddNamedSystem("desired_state", PassThrough(nq + nv))
    gravity = builder.AddNamedSystem(
        "gravity_feedforward", InverseDynamics(plant, InverseDynamics.InverseDynamicsMode.kGravityCompensation))
    builder.Connect(plant.get_state_output_port(), gravity.get_input_port_estimated_state())
    # One PidController for both arms' joints (the gains are per joint: the same arithmetic as one
    # per arm, with fewer systems for the Simulator to evaluate at every plant step). P_x picks the
    # arms' [q; v] from the plant's state, P_y puts each joint's torque on its actuator.
    v = np.concatenate([arm.v_indices for arm in arms])
    x = np.concatenate([np.concatenate([arm.q_indices for arm in arms]), nq + v])
    P_x, P_y = selection(x, nq + nv), joint_to_actuator(plant, v)
    m = M_diag[v]
    kp = m * w * w
    pid = builder.AddNamedSystem("joint_pid", PidController(
        state_projection=P_x, output_projection=P_y, kp=kp, ki=kir * kp, kd=2 * z * w * m))
    torque = builder.AddNamedSystem("joint_torque", Adder(2, P_y.shape[0]))
    _connect_through(builder, desired.get_output_port(), pid.get_input_port_desired_state(), P_x, "desired_joint_state")
    builder.Connect(plant.get_state_output_port(), pid.get_input_port_estimated_state())
    builder.Connect(pid.get_output_port_control(), torque.get_input_port(0))
    _connect_through(builder, gravity.get_output_port_generalized_force(), torque.get_input_port(1),
                     P_y @ selection(v, nv), "joint_gravity")
    builder.Connect(torque.get_output_port(), plant.get_actuation_input_port())

    monitor = builder.AddNamedSystem("clearance_monitor", ArmClearanceMonitor(
        scene_graph.model_inspector(), arm_geometry=arm_geometry_if_needed(plant, scene_graph, arms)))
    builder.Connect(scene_graph.get_query_output_port(), monitor.get_input_port())
    builder.ExportInput(desired.get_input_port(), "desired_state")
    builder.ExportOutput(plant.get_state_output_port(), "state")
    builder.ExportOutput(scene_graph.get_query_output_port(), "query_object")
    builder.ExportOutput(plant.get_net_actuation_output_port(), "net_actuation")
    builder.ExportOutput(monitor.get_output_port(), "min_distance")
    builder.ExportOutput(desired.get_output_port(), "desired_state")
    diagram = builder.Build()
    diagram.set_name("station")
    return DualArmStation(diagram=diagram, plant=plant, scene_graph=scene_graph, arms=arms, q0=q0,
                          pid_inertia=M_diag, pid_gain_scale=gain_scale)


def make_plant(scenario: Scenario, time_step: float = 0.0):
    """A stand-alone (plant, scene_graph, diagram, arms) for kinematics, IK and tests."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(time_step=time_step), builder)
    arms = load_dual_arm(plant, scene_graph, scenario)
    return plant, scene_graph, builder.Build(), arms
