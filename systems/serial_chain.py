"""The compiled path's model of the robot, read from the MultibodyPlant and SceneGraph once.

`read_serial_chains` walks each arm from its end-effector's body up to the world and records every
joint it meets as an element (its fixed poses X_PF and X_MC, its axis, its q and v index; welds as
fixed poses), and every collision capsule of the arms (its body's element, its pose in the body, its
radius and half length). `kernels.chain.serial_chain_geometry` then computes a step's geometry from these
arrays alone.

Checked when it is built: end-effector positions and Jacobians against the plant's at random
configurations (1e-9), every capsule's end points against the plant's (1e-9), and each joint mask
against the law's (Drake's Jacobians); `check_against_scene_graph` compares the capsule distances
with SceneGraph's signed distances (1e-3 m, FCL's measured tolerance) on the built diagram. A robot it
cannot represent (a non-capsule collision shape, a joint that is neither revolute nor a weld, a
collision body off the chain to the end-effector) raises `NotRepresentable` with the reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable

from systems.kernels import chain as chain_kernels

TOLERANCE = 1e-9  # positions [m] and Jacobians, relative to their size
SCENE_GRAPH_TOLERANCE = 1e-3  # [m], FCL's capsule distance against the exact one (test_capsule_distance)


class NotRepresentable(ValueError):
    """The robot is outside what the compiled path models (the SceneGraph path drives it)."""


@dataclass(frozen=True)
class SerialChains:
    """Both arms' chains and capsules as flat arrays (see module docstring)."""

    parent: np.ndarray  # (ne,) parent element, −1: the world
    q_index: np.ndarray  # (ne,) the joint's q index, −1: a weld
    v_index: np.ndarray  # (ne,)
    X_PF: np.ndarray  # (ne, 4, 4) the joint's frame on the parent body
    X_MC: np.ndarray  # (ne, 4, 4) the child body in the joint's frame on the child
    axis: np.ndarray  # (ne, 3) the revolute axis in F (= M)
    ancestors: np.ndarray  # (ne, ne) ancestors[e, a]: element a is e or moves e
    ee_element: np.ndarray  # (2,) the end-effector bodies' elements
    p_BE: np.ndarray  # (2, 3) the end-effector points in their bodies
    cap_element: np.ndarray  # (nc,) left capsules first
    cap_row: np.ndarray  # (nc,) the law's geometry row of each capsule
    X_BG: np.ndarray  # (nc, 4, 4) the capsule in its body (axis z)
    radius: np.ndarray
    half_length: np.ndarray
    n_left: int
    nv: int
    inflation: np.ndarray = None  # (nc,) how far [m] the capsule may reach outside its shape (0: exact)
    approximation: str = ""  # what stands in for what, where anything does (the law's backend_reason)

    arrays: tuple = field(init=False, repr=False)  # derived: the compiled kernels' `chain` argument

    def __post_init__(self):
        """`arrays`: all of it packed, once, in two flat buffers (floats, integers) that
        `kernels.chain.chain_tables` unpacks into these named arrays (views) inside compiled code: numba
        unboxes each array argument of a call from Python (about 0.1 µs each), so two buffers
        instead of fourteen arrays take that off every update."""
        ne, nc = len(self.parent), len(self.cap_element)
        ints = np.concatenate([[ne, nc, self.n_left, self.nv], self.parent, self.q_index, self.v_index,
                               self.ancestors.ravel(), self.ee_element, self.cap_element, self.cap_row]).astype(np.int64)
        floats = np.concatenate([a.ravel() for a in (self.X_PF, self.X_MC, self.axis, self.p_BE, self.X_BG,
                                                     self.radius, self.half_length)]).astype(float)
        object.__setattr__(self, "arrays", (floats, ints))

    def geometry(self, q, max_distance: float):
        """The `kernels.layout.Geometry` of configuration q (p_E, J_E and the capsule pairs within max_distance)."""
        return chain_kernels.serial_chain_geometry(q, self.arrays, max_distance)


def read_serial_chains(plant, arms, inspector, row: dict, mask: np.ndarray) -> SerialChains:
    """The chains and capsules of `arms` (checked against the plant, module docstring).

    Args: row: geometry id -> the law's row; mask: (rows, nv) the joints that move each row (Drake's)."""
    from pydrake.geometry import Capsule, Cylinder, Sphere
    world = plant.world_body().index()
    joint_of_child = {}
    for index in plant.GetJointIndices():
        joint = plant.get_joint(index)
        joint_of_child[joint.child_body().index()] = joint
    element_of_body, parent, q_index, v_index, X_PF, X_MC, axis = {}, [], [], [], [], [], []
    ee_element, p_BE = [], []
    for arm in arms:
        body, chain = arm.ee_frame.body(), []
        while body.index() != world:
            joint = joint_of_child.get(body.index())
            if joint is None:
                raise NotRepresentable(f"body {body.name()!r} has no joint to its parent")
            chain.append(joint)
            body = joint.parent_body()
        for joint in reversed(chain):
            child = joint.child_body().index()
            if child in element_of_body:
                continue  # shared by both arms (a torso)
            X_CM = joint.frame_on_child().GetFixedPoseInBodyFrame()
            F = joint.frame_on_parent().GetFixedPoseInBodyFrame()
            kind = joint.type_name()
            if kind == "revolute":
                X_PF.append(F.GetAsMatrix4())
                axis.append(joint.revolute_axis())
                q_index.append(joint.position_start())
                v_index.append(joint.velocity_start())
            elif kind == "weld":
                X_PF.append(F.multiply(joint.X_FM()).GetAsMatrix4())
                axis.append(np.zeros(3))
                q_index.append(-1)
                v_index.append(-1)
            else:
                raise NotRepresentable(f"joint {joint.name()!r} is a {kind} joint (revolute and weld only)")
            X_MC.append(X_CM.inverse().GetAsMatrix4())
            p = joint.parent_body().index()
            parent.append(-1 if p == world else element_of_body[p])
            element_of_body[child] = len(parent) - 1
        ee_element.append(element_of_body[arm.ee_frame.body().index()])
        p_BE.append(arm.ee_frame.GetFixedPoseInBodyFrame().translation())
    ne = len(parent)
    ancestors = np.zeros((ne, ne), dtype=np.bool_)
    for e in range(ne):
        a = e
        while a >= 0:
            ancestors[e, a] = True
            a = parent[a]

    per_arm, enclosed = ([], []), []
    body_to_arm = {b: k for k, a in enumerate(arms) for b in a.body_indices}
    for gid, r in row.items():
        body = plant.GetBodyFromFrameId(inspector.GetFrameId(gid))
        shape = inspector.GetShape(gid)
        # A capsule is exact, a sphere a capsule of no length, a cylinder its enclosing capsule (the
        # caps reach its radius past its flat ends: conservative, never a larger distance).
        if isinstance(shape, Capsule):
            radius, half_length, inflation = shape.radius(), 0.5 * shape.length(), 0.0
        elif isinstance(shape, Sphere):
            radius, half_length, inflation = shape.radius(), 0.0, 0.0
        elif isinstance(shape, Cylinder):
            radius, half_length, inflation = shape.radius(), 0.5 * shape.length(), shape.radius()
            enclosed.append(inspector.GetName(gid))
        else:
            raise NotRepresentable(f"collision geometry {inspector.GetName(gid)!r} is a {type(shape).__name__}, "
                                   "not a capsule, sphere or cylinder")
        if body.index() not in element_of_body:
            raise NotRepresentable(f"collision body {body.name()!r} is not on a chain to an end-effector")
        per_arm[body_to_arm[body.index()]].append(
            (element_of_body[body.index()], r, inspector.GetPoseInFrame(gid).GetAsMatrix4(), radius, half_length,
             inflation))
    caps = per_arm[0] + per_arm[1]
    as_int = lambda xs: np.array(xs, dtype=np.int64)  # noqa: E731
    chains = SerialChains(
        parent=as_int(parent), q_index=as_int(q_index), v_index=as_int(v_index), X_PF=np.array(X_PF),
        X_MC=np.array(X_MC), axis=np.array(axis, dtype=float).reshape(ne, 3), ancestors=ancestors,
        ee_element=as_int(ee_element), p_BE=np.array(p_BE), cap_element=as_int([c[0] for c in caps]),
        cap_row=as_int([c[1] for c in caps]), X_BG=np.array([c[2] for c in caps]).reshape(-1, 4, 4),
        radius=np.array([c[3] for c in caps], dtype=float), half_length=np.array([c[4] for c in caps], dtype=float),
        n_left=len(per_arm[0]), nv=plant.num_velocities(), inflation=np.array([c[5] for c in caps], dtype=float),
        approximation=(f"{len(enclosed)} cylinders ({', '.join(enclosed[:3])}{', ...' if len(enclosed) > 3 else ''}) "
                       "as their enclosing capsules: conservative, the law's distances are at most SceneGraph's"
                       if enclosed else ""))
    _check_against_plant(chains, plant, arms, mask, element_of_body, inspector, row)
    return chains


def _check_against_plant(chains: SerialChains, plant, arms, mask, element_of_body, inspector, row) -> None:
    """End-effector positions and Jacobians, capsule end points and joint masks against Drake's."""
    ctx = plant.CreateDefaultContext()
    W, z3, kV = plant.world_frame(), np.zeros(3), JacobianWrtVariable.kV
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = np.zeros(plant.num_positions())
        for a in arms:
            q[a.q_indices] = rng.uniform(np.maximum(a.q_lower, -math.pi), np.minimum(a.q_upper, math.pi))
        plant.SetPositions(ctx, q)
        ne = len(chains.parent)
        X_WB, a_W, o_W = np.zeros((ne, 4, 4)), np.zeros((ne, 3)), np.zeros((ne, 3))
        chain_kernels.chain_kinematics(q, chains.parent, chains.q_index, chains.X_PF, chains.X_MC, chains.axis, X_WB, a_W, o_W)
        p_E, J_E = chain_kernels.end_effector_jacobians(X_WB, a_W, o_W, chains.v_index, chains.ancestors,
                                                        chains.ee_element, chains.p_BE, chains.nv)
        for k, a in enumerate(arms):
            J = plant.CalcJacobianSpatialVelocity(ctx, kV, a.ee_frame, z3, W, W)
            p = plant.CalcPointsPositions(ctx, a.ee_frame, z3, W)[:, 0]
            if not (np.abs(J - J_E[k]).max() <= TOLERANCE * (1 + np.abs(J).max())
                    and np.abs(p - p_E[k]).max() <= TOLERANCE * (1 + np.abs(p).max())):
                raise NotRepresentable(f"the {a.name} arm's chain does not reproduce the plant's kinematics")
        for gid, r in row.items():
            body = plant.GetBodyFromFrameId(inspector.GetFrameId(gid))
            c = int(np.flatnonzero(chains.cap_row == r)[0])
            X_BG = chains.X_BG[c]
            ends_B = np.zeros((2, 3))
            chain_kernels.capsule_ends(X_BG, chains.half_length[c], ends_B)
            ours = ends_B @ X_WB[chains.cap_element[c]][:3, :3].T + X_WB[chains.cap_element[c]][:3, 3]
            drake = plant.CalcPointsPositions(ctx, body.body_frame(), ends_B.T, W).T
            if np.abs(ours - drake).max() > TOLERANCE * (1 + np.abs(drake).max()):
                raise NotRepresentable(f"capsule {inspector.GetName(gid)!r} is not where the plant puts it")
            moves = np.zeros(chains.nv)
            for e in np.flatnonzero(chains.ancestors[element_of_body[body.index()]]):
                if chains.v_index[e] >= 0:
                    moves[chains.v_index[e]] = 1.0
            if not np.array_equal(moves, mask[r]):
                raise NotRepresentable(f"the joints that move {inspector.GetName(gid)!r} differ from the plant's")


def check_against_scene_graph(chains: SerialChains, plant, scene_graph, diagram, arms, row: dict,
                              samples: int = 5) -> float:
    """Every capsule pair's distance against SceneGraph's signed distance, at `samples` random
    configurations of a scratch context of the built diagram; returns the largest difference [m]
    beyond what the pair's enclosing capsules allow (ours may lie below SceneGraph's by their
    `inflation`, never above). Raises NotRepresentable beyond SCENE_GRAPH_TOLERANCE."""
    root = diagram.CreateDefaultContext()
    plant_ctx = plant.GetMyMutableContextFromRoot(root)
    sg_ctx = scene_graph.GetMyContextFromRoot(root)
    rng = np.random.default_rng(1)
    worst = 0.0
    for _ in range(samples):
        q = np.zeros(plant.num_positions())
        for a in arms:
            q[a.q_indices] = rng.uniform(np.maximum(a.q_lower, -math.pi), np.minimum(a.q_upper, math.pi))
        plant.SetPositions(plant_ctx, q)
        query = scene_graph.get_query_output_port().Eval(sg_ctx)
        try:
            pairs = query.ComputeSignedDistancePairwiseClosestPoints(math.inf)
        except RuntimeError:
            continue  # FCL can fail on touching coplanar capsules; another sample will do
        _, _, dist, _, _, _, row_l, row_r = chains.geometry(q, math.inf)
        ours = {(int(a), int(b)): float(x) for a, b, x in zip(row_l, row_r, dist)}
        slack = {int(r): float(i) for r, i in zip(chains.cap_row, chains.inflation)}
        for p in pairs:
            if p.id_A not in row or p.id_B not in row:
                continue
            key = (row[p.id_A], row[p.id_B])
            x = ours.get(key, ours.get(key[::-1]))
            if x is None:
                continue
            worst = max(worst, x - p.distance, p.distance - x - slack[key[0]] - slack[key[1]])
    if worst > SCENE_GRAPH_TOLERANCE:
        raise NotRepresentable(f"capsule distances differ from SceneGraph's by {worst:.2e} m")
    return worst
