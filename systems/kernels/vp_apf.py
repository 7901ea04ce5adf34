"""VP-APF, the paper's law (Section 3.3: Eq 15–23, Algorithms 1–2)."""

from __future__ import annotations

import math

import numpy as np

from systems.kernels import jit
from systems.kernels.chain import chains_geometry
from systems.kernels.command import command
from systems.kernels.disturbance import disturb
from systems.kernels.field import (PINV, arm_modes, arm_speeds2, attraction_speed, goal_distance_coefficients,
                                   map_into, map_repulsions, pair_repulsions, select_pairs, stalled_arms)
from systems.kernels.layout import LawKernels, law_tables, read_vp_apf, state_parts, write_telemetry
from systems.kernels.linalg import norm


@jit
def vp_apf_law(goals, g, mask, P, tel):
    """VP-APF (Section 3.3), both arms:
         v_att = Eq 18 (saturated, Algorithm 2)
         v_rep = w (v_rep1 + v_rep2) n̂ at each repelling pair's left witness, −… at the right
                 (Eq 19–20, with Eq 15–17's goal distance of each arm)
         q̇ = Σ_arms J_E⁺ v_att + Σ_pairs J_m⁺ v_rep                Eq 21–23 (damped J⁺)
    Returns (q̇ (nv,), the goal distances (2,)) before Algorithm 1; g is the step's `Geometry`, P a
    `VpApfRecord`."""
    qd = np.zeros(g.J_E.shape[2])
    v_att, en = np.zeros((2, 3)), np.zeros(2)
    for k in range(2):
        v_att[k] = attraction_speed(goals[k] - g.p_E[k], P.zeta, P.p0)           # Eq 18
        en[k] = norm(goals[k] - g.p_E[k])
        map_into(qd, g.J_E[k, 3:], v_att[k], PINV, P.damping)                     # Eq 21
    d_min, keep, weights = math.inf, np.zeros(0, np.int64), np.zeros(0)
    c_left = c_right = (0.0, 0.0)
    if len(g.dist):
        c_left = goal_distance_coefficients(en[0], P.eta, P.n, P.cap)            # Eq 15–17, 20
        c_right = goal_distance_coefficients(en[1], P.eta, P.n, P.cap)
        d_min, keep, weights = select_pairs(g.dist, P.band)
    J_w, V_w, _, closest = pair_repulsions(g, mask, keep, weights, c_left, c_right, P.d, P.floor, P.p1)  # Eq 19–20
    map_repulsions(qd, J_w, V_w, PINV, P.damping)                                 # Eq 22
    m = len(keep)
    v_l, v_r = (V_w[closest], V_w[m + closest]) if closest >= 0 else (np.zeros(3), np.zeros(3))
    write_telemetry(tel, d_min, P.d, keep[closest] if closest >= 0 else -1, g.p_l, g.p_r, v_att, v_l, v_r,
                    arm_modes(en, P.tol, len(g.dist) > 0), en, m)
    return qd, en                                                                 # Eq 23: the sum


@jit
def vp_apf_step(state, goals, geometry, x, floats, ints, step):
    """VP-APF, Algorithm 1 (a stalled arm's random joint speeds, drawn for this control step) and
    the command, on a step's geometry. Returns the disturbed arms (bit k: arm k)."""
    tables = law_tables(floats, ints)
    P = read_vp_apf(tables.prm)
    desired, tel, _ = state_parts(x, tables.limits.nq)
    qd, en = vp_apf_law(goals, geometry, tables.mask, P, tel)
    stalled = stalled_arms(arm_speeds2(qd, tables.limits.arm_of_v), en, P.tol, P.stall_speed,
                           P.disturbance_speed)                                   # Algorithm 1
    if stalled:
        disturb(qd, tel, stalled, tables.seed, step, tables.first_three, P.disturbance_speed)
    command(desired, qd, tables.limits)
    return stalled


@jit
def vp_apf_update(state, goals, x, floats, ints, step):
    """The compiled path's VP-APF update: the serial chains' geometry, then `vp_apf_step`."""
    return vp_apf_step(state, goals, chains_geometry(state, floats, ints), x, floats, ints, step)


VP_APF = LawKernels(vp_apf_step, vp_apf_update)
