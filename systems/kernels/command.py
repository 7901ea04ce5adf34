"""The last step of every law: the joint velocity q̇ kept within the joints' velocity limits and
integrated into the PIDs' desired state [q; v] within the position limits (the QP peer's
`DiffIkIntegrator` integrates its velocity the same way, `integrate_within_limits`)."""

from __future__ import annotations

from systems.kernels import jit


@jit
def scale_to_velocity_limits(qd, arm_of_v, v_limit):
    """Scale each arm's q̇ so that no joint exceeds its velocity limit (direction kept; rarely active)."""
    for k in range(2):
        s = 1.0
        for j in range(len(qd)):
            if arm_of_v[j] == k:
                s = max(s, abs(qd[j]) / v_limit[j])
        if s > 1.0:
            for j in range(len(qd)):
                if arm_of_v[j] == k:
                    qd[j] /= s


@jit
def integrate_within_limits(desired, qd, q_lower, q_upper, dt, nq):
    """desired = [q; v] ← [clip(q + q̇ dt); the velocity that step takes], in place."""
    for j in range(nq):
        q_new = min(max(desired[j] + qd[j] * dt, q_lower[j]), q_upper[j])
        desired[nq + j] = (q_new - desired[j]) / dt
        desired[j] = q_new


@jit
def command(desired, qd, limits):
    """The law's command from its q̇ and the joint limits (`layout.Limits`), in place."""
    scale_to_velocity_limits(qd, limits.arm_of_v, limits.v_limit)
    integrate_within_limits(desired, qd, limits.q_lower, limits.q_upper, limits.dt, limits.nq)
