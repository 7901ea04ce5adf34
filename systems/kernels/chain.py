"""Forward kinematics and end-effector Jacobians of the arms' serial chains (the compiled path's half
of a step's geometry; the chains are read from the MultibodyPlant by `systems.serial_chain`, which
checks these functions against the plant when a law is built)."""

from __future__ import annotations

import math

import numpy as np

from typing import NamedTuple

from systems.kernels import jit
from systems.kernels.layout import Geometry, law_tables
from systems.kernels.segment import capsule_pairs


@jit
def compose_into(X_AC, X_AB, X_BC):
    """X_AC = X_AB X_BC for 4×4 poses, written into X_AC (plain loops: no temporaries)."""
    for i in range(3):
        for j in range(4):
            X_AC[i, j] = X_AB[i, 0] * X_BC[0, j] + X_AB[i, 1] * X_BC[1, j] + X_AB[i, 2] * X_BC[2, j]
        X_AC[i, 3] += X_AB[i, 3]
    X_AC[3, :3] = 0.0
    X_AC[3, 3] = 1.0


@jit
def axis_rotation_into(X, axis, theta):
    """X = the rotation by theta about the unit axis (Rodrigues), as a 4×4 pose."""
    x, y, z = axis[0], axis[1], axis[2]
    c, s = math.cos(theta), math.sin(theta)
    t = 1.0 - c
    X[0, 0], X[0, 1], X[0, 2] = t * x * x + c, t * x * y - s * z, t * x * z + s * y
    X[1, 0], X[1, 1], X[1, 2] = t * x * y + s * z, t * y * y + c, t * y * z - s * x
    X[2, 0], X[2, 1], X[2, 2] = t * x * z - s * y, t * y * z + s * x, t * z * z + c
    X[:3, 3] = 0.0
    X[3, :3] = 0.0
    X[3, 3] = 1.0


@jit
def chain_kinematics(q, parent, q_index, X_PF, X_MC, axis, X_WB, a_W, o_W):
    """Forward kinematics of the chains' elements (a joint and the body it carries), parents first:
    X_WB = X_WP X_PF R(axis, q) X_MC (a weld: no R), and each revolute joint's axis a_W and origin
    o_W in the world (for its Jacobian column a × (p − o))."""
    X_WF, X_WM, R = np.empty((4, 4)), np.empty((4, 4)), np.empty((4, 4))
    for e in range(len(parent)):
        if parent[e] < 0:
            X_WF[:] = X_PF[e]
        else:
            compose_into(X_WF, X_WB[parent[e]], X_PF[e])
        if q_index[e] >= 0:
            for i in range(3):
                a_W[e, i] = X_WF[i, 0] * axis[e, 0] + X_WF[i, 1] * axis[e, 1] + X_WF[i, 2] * axis[e, 2]
                o_W[e, i] = X_WF[i, 3]
            axis_rotation_into(R, axis[e], q[q_index[e]])
            compose_into(X_WM, X_WF, R)
            compose_into(X_WB[e], X_WM, X_MC[e])
        else:
            compose_into(X_WB[e], X_WF, X_MC[e])


@jit
def end_effector_jacobians(X_WB, a_W, o_W, v_index, ancestors, ee_element, p_BE, nv):
    """p_E (2, 3) and J_E (2, 6, nv) = [J_ω; J_v] of both end-effectors: column j of a revolute joint
    j that moves E is (a_j, a_j × (p_E − o_j))."""
    p_E = np.zeros((2, 3))
    J_E = np.zeros((2, 6, nv))
    for k in range(2):
        X = X_WB[ee_element[k]]
        for i in range(3):
            p_E[k, i] = X[i, 0] * p_BE[k, 0] + X[i, 1] * p_BE[k, 1] + X[i, 2] * p_BE[k, 2] + X[i, 3]
        for e in range(len(v_index)):
            if v_index[e] >= 0 and ancestors[ee_element[k], e]:
                a, j = a_W[e], v_index[e]
                r0, r1, r2 = p_E[k, 0] - o_W[e, 0], p_E[k, 1] - o_W[e, 1], p_E[k, 2] - o_W[e, 2]
                J_E[k, 0, j], J_E[k, 1, j], J_E[k, 2, j] = a[0], a[1], a[2]
                J_E[k, 3, j] = a[1] * r2 - a[2] * r1                           # a × (p_E − o)
                J_E[k, 4, j] = a[2] * r0 - a[0] * r2
                J_E[k, 5, j] = a[0] * r1 - a[1] * r0
    return p_E, J_E


@jit
def capsule_ends(X_WG, half_length, ends):
    """The end points (2, 3) of a capsule's axis, its frame's z, from its world pose X_WG."""
    for c in range(3):
        ends[0, c] = X_WG[c, 3] - half_length * X_WG[c, 2]
        ends[1, c] = X_WG[c, 3] + half_length * X_WG[c, 2]


class ChainTables(NamedTuple):
    """`SerialChains`' arrays inside compiled code (views of its two packed buffers; the fields are
    documented there)."""
    parent: np.ndarray
    q_index: np.ndarray
    v_index: np.ndarray
    X_PF: np.ndarray
    X_MC: np.ndarray
    axis: np.ndarray
    ancestors: np.ndarray
    ee_element: np.ndarray
    p_BE: np.ndarray
    cap_element: np.ndarray
    cap_row: np.ndarray
    X_BG: np.ndarray
    radius: np.ndarray
    half_length: np.ndarray
    n_left: int
    nv: int


@jit
def chain_tables(floats, ints):
    """`ChainTables` from `SerialChains.arrays`' two packed buffers (views, in the order of its
    fields)."""
    ne, nc, n_left, nv = ints[0], ints[1], ints[2], ints[3]
    i = 4
    parent, q_index, v_index = ints[i:i + ne], ints[i + ne:i + 2 * ne], ints[i + 2 * ne:i + 3 * ne]
    i += 3 * ne
    ancestors = ints[i:i + ne * ne].reshape((ne, ne))
    i += ne * ne
    ee_element = ints[i:i + 2]
    cap_element, cap_row = ints[i + 2:i + 2 + nc], ints[i + 2 + nc:i + 2 + 2 * nc]
    j = 0
    X_PF = floats[j:j + 16 * ne].reshape((ne, 4, 4))
    X_MC = floats[j + 16 * ne:j + 32 * ne].reshape((ne, 4, 4))
    j += 32 * ne
    axis = floats[j:j + 3 * ne].reshape((ne, 3))
    p_BE = floats[j + 3 * ne:j + 3 * ne + 6].reshape((2, 3))
    j += 3 * ne + 6
    X_BG = floats[j:j + 16 * nc].reshape((nc, 4, 4))
    radius, half_length = floats[j + 16 * nc:j + 17 * nc], floats[j + 17 * nc:j + 18 * nc]
    return ChainTables(parent, q_index, v_index, X_PF, X_MC, axis, ancestors, ee_element, p_BE, cap_element, cap_row,
                       X_BG, radius, half_length, n_left, nv)


@jit
def serial_chain_geometry(q, chain, max_distance):
    """The compiled path's `Geometry` of one step: p_E, J_E and the capsule pairs within
    max_distance, with their geometry rows; `chain` is `SerialChains.arrays`."""
    c = chain_tables(chain[0], chain[1])
    ne, nc = len(c.parent), len(c.cap_element)
    X_WB, a_W, o_W = np.zeros((ne, 4, 4)), np.zeros((ne, 3)), np.zeros((ne, 3))
    chain_kinematics(q, c.parent, c.q_index, c.X_PF, c.X_MC, c.axis, X_WB, a_W, o_W)
    p_E, J_E = end_effector_jacobians(X_WB, a_W, o_W, c.v_index, c.ancestors, c.ee_element, c.p_BE, c.nv)
    ends, X = np.zeros((nc, 2, 3)), np.empty((4, 4))
    for i in range(nc):
        compose_into(X, X_WB[c.cap_element[i]], c.X_BG[i])
        capsule_ends(X, c.half_length[i], ends[i])
    dist, n_l, p_l, p_r, left, right = capsule_pairs(ends, c.radius, c.half_length, c.n_left, max_distance)
    return Geometry(p_E, J_E, dist, n_l, p_l, p_r, c.cap_row[left], c.cap_row[right])


@jit
def chains_geometry(state, floats, ints):
    """The compiled path's `Geometry` of this step, from a law's tables (`layout.pack_law_tables`):
    its serial chains at the estimated state's positions, the pairs within d + p1."""
    tables = law_tables(floats, ints)
    return serial_chain_geometry(state[:tables.limits.nq], tables.chain, tables.max_distance)
