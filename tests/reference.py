"""Plain NumPy references the compiled kernels are tested against (never used by the project)."""

import numpy as np


def damped_pinv_apply(J: np.ndarray, v: np.ndarray, damping: float) -> np.ndarray:
    """J⁺ v with the damped least-squares inverse J⁺ = Jᵀ (J Jᵀ + λ² I)⁻¹ (λ = 0: NumPy's pinv).
    J may be (3, n) with v (3,), or a stack (M, 3, n) with v (M, 3)."""
    if J.ndim == 2:
        return damped_pinv_apply(J[None], v[None], damping)[0]
    if damping == 0.0:
        return np.einsum("mij,mj->mi", np.linalg.pinv(J, rcond=1e-9), v)
    Jt = J.transpose(0, 2, 1)
    A = J @ Jt
    A += (damping * damping) * np.eye(J.shape[1])
    return (Jt @ np.linalg.solve(A, v[:, :, None]))[:, :, 0]
