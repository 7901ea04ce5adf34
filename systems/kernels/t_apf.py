"""T-APF, the traditional artificial potential field (Eq 9–14), through the Jacobian transpose."""

from __future__ import annotations

import math

import numpy as np

from systems.kernels import jit
from systems.kernels.chain import chains_geometry
from systems.kernels.command import command
from systems.kernels.field import TRANSPOSE, arm_modes, map_into, map_repulsions, pair_repulsions, select_pairs
from systems.kernels.layout import LawKernels, law_tables, read_t_apf, state_parts, write_telemetry
from systems.kernels.linalg import norm


@jit
def t_apf_law(goals, g, mask, P, tel):
    """The traditional APF (Eq 9–14) through the Jacobian transpose (Khatib):
         F_a = ζ (p_goal − p_E)                              Eq 10
         F_r = w η (1/ρ − 1/p1)/ρ² n̂,  ρ = d_i − d ≤ p1      Eq 12 (− n̂ at the right witness)
         q̇ = k (Σ_arms J_Eᵀ F_a + Σ_pairs J_mᵀ F_r)          Eq 14
    Returns q̇ (nv,); g is the step's `Geometry`, P a `TApfRecord`."""
    qd = np.zeros(g.J_E.shape[2])
    F_a, en = np.zeros((2, 3)), np.zeros(2)
    # Inside d (ρ < 0), where Eq 11–12 are undefined, the attraction waits: the repulsion alone moves
    # the arms apart first (docs/paper_to_code.md, how we read the paper).
    inside = len(g.dist) > 0 and g.dist.min() < P.d
    for k in range(2):
        F_a[k] = P.zeta * (goals[k] - g.p_E[k])                          # Eq 10
        en[k] = norm(goals[k] - g.p_E[k])
        if inside:
            F_a[k] = 0.0  # withheld (and reported so in the telemetry)
        map_into(qd, g.J_E[k, 3:], F_a[k], TRANSPOSE, P.gain)            # Eq 14's J_Eᵀ F_a
    d_min, keep, weights = select_pairs(g.dist, P.band) if len(g.dist) else (math.inf, np.zeros(0, np.int64),
                                                                             np.zeros(0))
    J_w, F_r, _, closest = pair_repulsions(g, mask, keep, weights, (P.eta, 0.0), (P.eta, 0.0), P.d, P.floor,
                                           P.p1)                                 # Eq 12
    map_repulsions(qd, J_w, F_r, TRANSPOSE, P.gain)                      # Eq 14's J_mᵀ F_r
    m = len(keep)
    F_l, F_rr = (F_r[closest], F_r[m + closest]) if closest >= 0 else (np.zeros(3), np.zeros(3))
    write_telemetry(tel, d_min, P.d, keep[closest] if closest >= 0 else -1, g.p_l, g.p_r, F_a, F_l, F_rr,
                    arm_modes(en, P.tol, len(g.dist) > 0), en, m)
    return qd


@jit
def t_apf_step(state, goals, geometry, x, floats, ints, step):
    """T-APF and the command on a step's geometry; T-APF has no disturbance (returns 0)."""
    tables = law_tables(floats, ints)
    desired, tel, _ = state_parts(x, tables.limits.nq)
    qd = t_apf_law(goals, geometry, tables.mask, read_t_apf(tables.prm), tel)
    command(desired, qd, tables.limits)
    return 0


@jit
def t_apf_update(state, goals, x, floats, ints, step):
    """The compiled path's T-APF update: the serial chains' geometry, then `t_apf_step`."""
    return t_apf_step(state, goals, chains_geometry(state, floats, ints), x, floats, ints, step)


T_APF = LawKernels(t_apf_step, t_apf_update)
