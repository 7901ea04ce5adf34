"""The layouts that cross between Python and compiled code, each written once: the laws' discrete
state and its telemetry columns, the named parameter records, and the constant tables packed into
two flat buffers.

Why buffers: numba unboxes every argument of a call from Python, and in the closed loop (cold caches
after the plant's step) that costs about a microsecond per array and about 0.15 µs per field of a
tuple. So one update passes five arrays: the estimated state, its input (goals or plan), the law's
state (written in place) and its constant tables (`pack_law_tables`, made once when the law is
built). The parameters travel in those tables as the values of a NamedTuple (`VpApfRecord` …) and
are read back into the same NamedTuple inside compiled code (`read_*`), so the laws name them.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from systems.kernels import jit

# -- the laws' state: [desired_state (2 nq) | telemetry | the law's memory] -------------------------------
TELEMETRY = (["distance", "clearance"]
             + [f"p_{s}_m_{c}" for s in ("left", "right") for c in "xyz"]
             + [f"v_att_{s}_{c}" for s in ("left", "right") for c in "xyz"]
             + [f"v_rep_{s}_{c}" for s in ("left", "right") for c in "xyz"]
             + ["mode_left", "mode_right", "goal_error_left", "goal_error_right", "num_pairs",
                "distance_fallback", "update_time_us", "update_cpu_us"])
TELEMETRY_SIZE = len(TELEMETRY)
TEL_DISTANCE = TELEMETRY.index("distance")
TEL_P_LEFT, TEL_P_RIGHT = TELEMETRY.index("p_left_m_x"), TELEMETRY.index("p_right_m_x")
TEL_V_ATT = TELEMETRY.index("v_att_left_x")        # then v_att_right
TEL_V_REP = TELEMETRY.index("v_rep_left_x")        # then v_rep_right
TEL_MODE = TELEMETRY.index("mode_left")            # then mode_right
TEL_GOAL_ERROR = TELEMETRY.index("goal_error_left")
TEL_NUM_PAIRS = TELEMETRY.index("num_pairs")
TEL_FALLBACK = TELEMETRY.index("distance_fallback")  # written by ApfLawBase's SceneGraph path
# Written by the LeafSystem (`systems.update_clock`): the update's wall time, then its CPU time.
TEL_UPDATE_TIME = TELEMETRY.index("update_time_us")
assert TELEMETRY[TEL_UPDATE_TIME + 1] == "update_cpu_us"
MODE_FREE, MODE_REPULSING, MODE_DISTURBED, MODE_REACHED = 0.0, 1.0, 2.0, 3.0


@jit
def state_parts(x, nq):
    """The law's discrete state's parts (views): desired state [q; v], telemetry, memory."""
    return x[:2 * nq], x[2 * nq:2 * nq + TELEMETRY_SIZE], x[2 * nq + TELEMETRY_SIZE:]


@jit
def write_telemetry(tel, d_min, d, i, p_l, p_r, v_att, v_rep_l, v_rep_r, modes, en, m):
    """One row of the `telemetry` output (TELEMETRY), i the closest pair (−1: none)."""
    tel[TEL_DISTANCE], tel[TEL_DISTANCE + 1] = d_min, d_min - d
    tel[TEL_P_LEFT:TEL_MODE] = 0.0
    if i >= 0:
        tel[TEL_P_LEFT:TEL_P_LEFT + 3], tel[TEL_P_RIGHT:TEL_P_RIGHT + 3] = p_l[i], p_r[i]
        tel[TEL_V_REP:TEL_V_REP + 3], tel[TEL_V_REP + 3:TEL_V_REP + 6] = v_rep_l, v_rep_r
    tel[TEL_V_ATT:TEL_V_ATT + 3], tel[TEL_V_ATT + 3:TEL_V_ATT + 6] = v_att[0], v_att[1]
    tel[TEL_MODE], tel[TEL_MODE + 1] = modes[0], modes[1]
    tel[TEL_GOAL_ERROR], tel[TEL_GOAL_ERROR + 1] = en[0], en[1]
    tel[TEL_NUM_PAIRS] = m


# -- the parameter records (fields in the order they are packed) -----------------------------------------
class TApfRecord(NamedTuple):
    """T-APF's parameters (Eq 9–14; `TApfParams`), with the scenario's d and goal tolerance."""
    zeta: float
    eta: float
    p1: float
    gain: float
    floor: float
    band: float
    d: float
    tol: float


class VpApfRecord(NamedTuple):
    """VP-APF's parameters (Eq 15–23, Algorithm 1; `VpApfParams`), with d and the goal tolerance."""
    zeta: float
    p0: float
    eta: float
    n: float
    p1: float
    cap: float
    damping: float
    floor: float
    band: float
    d: float
    tol: float
    stall_speed: float
    disturbance_speed: float


# vp_apf_plus's parameters: VP-APF's (`VpApfRecord`'s fields first, by construction), then ours
# (`VpApfPlusParams`; the switches as 0/1).
VpApfPlusRecord = NamedTuple("VpApfPlusRecord", [*VpApfRecord.__annotations__.items()] + [
    (name, float) for name in ("posture_gain", "track_error", "path_acceleration", "critical_clearance", "limit_band",
                               "limit_gain", "circulation", "dt", "goal_posture", "null_space", "damper_rate",
                               "path_speed")])


@jit
def read_t_apf(p):
    """`TApfRecord` from its packed values."""
    return TApfRecord(p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7])


@jit
def read_vp_apf(p):
    """`VpApfRecord` from its packed values."""
    return VpApfRecord(p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8], p[9], p[10], p[11], p[12])


@jit
def read_vp_apf_plus(p):
    """`VpApfPlusRecord` from its packed values."""
    return VpApfPlusRecord(p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8], p[9], p[10], p[11], p[12], p[13],
                           p[14], p[15], p[16], p[17], p[18], p[19], p[20], p[21], p[22], p[23], p[24])


# -- the constant tables -------------------------------------------------------------------------------
class Limits(NamedTuple):
    """The joint limits the command respects (views of the law's tables)."""
    arm_of_v: np.ndarray   # which arm each v entry drives (−1: neither)
    v_limit: np.ndarray
    q_lower: np.ndarray
    q_upper: np.ndarray
    dt: float
    nq: int


class LawTables(NamedTuple):
    """Everything a law's update reads that is fixed when the law is built (views)."""
    chain: tuple           # `SerialChains.arrays` (empty on the SceneGraph path)
    mask: np.ndarray       # (rows, nv): the joints that move each geometry row
    prm: np.ndarray        # the law's parameter record's values
    limits: Limits
    max_distance: float    # d + p1: the pairs a step's geometry holds
    on_ee: np.ndarray      # vp_apf_plus: whether a row is on its end-effector's link
    seed: int              # Algorithm 1's seed
    first_three: np.ndarray  # (2, 3): each arm's joints 1–3 (Algorithm 1's disturbance)


def pack_law_tables(*, chain, mask, prm, arm_of_v, v_limit, q_lower, q_upper, dt, max_distance, on_ee=None,
                    seed=0, first_three=None) -> tuple:
    """A law's `LawTables` as two flat buffers (floats, integers), which `law_tables` unpacks inside
    compiled code."""
    nq = len(q_lower)
    chain_f, chain_i = chain if chain is not None else (np.zeros(0), np.zeros(0, np.int64))
    on_ee = np.zeros(len(mask), np.int64) if on_ee is None else np.asarray(on_ee, np.int64)
    first_three = np.zeros((2, 3), np.int64) if first_three is None else np.asarray(first_three, np.int64)
    float_parts = [chain_f, np.ravel(mask), np.asarray(prm, float), [dt], v_limit, q_lower, q_upper, [max_distance]]
    int_parts = [chain_i, [nq, len(arm_of_v)], arm_of_v, list(np.shape(mask)), on_ee, [seed], first_three.ravel()]
    head = 2 + len(float_parts) + 1 + len(int_parts) + 1  # counts, then both parts' offsets
    f_offsets = np.cumsum([0] + [len(a) for a in float_parts])
    i_offsets = head + np.cumsum([0] + [len(a) for a in int_parts])
    floats = np.concatenate([np.asarray(a, dtype=float) for a in float_parts])
    ints = np.concatenate([[len(float_parts), len(int_parts)], f_offsets, i_offsets]
                          + [np.asarray(a, dtype=np.int64) for a in int_parts]).astype(np.int64)
    return floats, ints


@jit
def law_tables(floats, ints):
    """`LawTables` from `pack_law_tables`' buffers (views)."""
    nf = ints[0]
    f, i = ints[2:3 + nf], ints[3 + nf:]  # the float parts' offsets, then the integer parts'
    rows, nv = ints[i[3]], ints[i[3] + 1]
    limits = Limits(ints[i[2]:i[3]], floats[f[4]:f[5]], floats[f[5]:f[6]], floats[f[6]:f[7]], floats[f[3]],
                    ints[i[1]])
    return LawTables((floats[f[0]:f[1]], ints[i[0]:i[1]]), floats[f[1]:f[2]].reshape((rows, nv)),
                     floats[f[2]:f[3]], limits, floats[f[7]], ints[i[4]:i[5]], ints[i[5]],
                     ints[i[6]:i[7]].reshape((2, 3)))


class Geometry(NamedTuple):
    """One step's geometry, what every law reads (the package docstring), from either backend."""
    p_E: np.ndarray    # (2, 3) both end-effector positions in the world
    J_E: np.ndarray    # (2, 6, nv) their spatial Jacobians [J_ω; J_v]
    dist: np.ndarray   # (m,) every left-right pair within d + p1: its signed distance,
    n_l: np.ndarray    # (m, 3) the unit normal from the right witness to the left one,
    p_l: np.ndarray    # (m, 3) the left witness,
    p_r: np.ndarray    # (m, 3) the right witness,
    row_l: np.ndarray  # (m,) the left geometry's row (which joints move it: the tables' mask),
    row_r: np.ndarray  # (m,) and the right one's


class LawKernels(NamedTuple):
    """A law's two compiled entries, both `(state, input, ..., x, floats, ints, step)` with x the
    law's whole discrete state (written in place), (floats, ints) its `pack_law_tables` and step the
    control step's index (Algorithm 1's draw); `input` is the goals (2, 3), or vp_apf_plus's plan:
      step(state, input, geometry, x, floats, ints, step)
          the law on a step's `Geometry`, either path's;
      update(state, input, x, floats, ints, step)
          the compiled path's one call per step: the serial chains' geometry, then `step`.
    Both return the arms that Algorithm 1 disturbed (bit k: arm k)."""
    step: object
    update: object
