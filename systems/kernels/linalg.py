"""Small linear algebra for the per-step path: 3-vectors as tuples, J Jᵀ of a 3 × n Jacobian, the
(damped) least-squares inverse applied to a vector, the null-space projector of a position task."""

from __future__ import annotations

import math

import numpy as np

from systems.kernels import jit


@jit
def dot(x, y):
    return x[0] * y[0] + x[1] * y[1] + x[2] * y[2]


@jit
def sub(x, y):
    """x − y of two 3-vectors, as a tuple (no allocation)."""
    return (x[0] - y[0], x[1] - y[1], x[2] - y[2])


@jit
def norm(x):
    return math.sqrt(dot(x, x))


@jit
def dot_n(x, y):
    s = 0.0
    for i in range(len(x)):
        s += x[i] * y[i]
    return s


@jit
def mat_vec(A, x):
    out = np.zeros(A.shape[0])
    for i in range(A.shape[0]):
        for j in range(A.shape[1]):
            out[i] += A[i, j] * x[j]
    return out


@jit
def mat_mat_into(out, A, B):
    out[:] = 0.0
    for i in range(A.shape[0]):
        for k in range(A.shape[1]):
            if A[i, k] != 0.0:
                for j in range(B.shape[1]):
                    out[i, j] += A[i, k] * B[k, j]


@jit
def det3(A):
    return (A[0, 0] * (A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1]) - A[0, 1] * (A[1, 0] * A[2, 2] - A[1, 2] * A[2, 0])
            + A[0, 2] * (A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]))


@jit
def cholesky_solve3(a00, a10, a20, a11, a21, a22, b0, b1, b2):
    """x with A x = b for a symmetric positive definite 3×3 A (its lower triangle given), by its
    Cholesky factor A = L Lᵀ (forward then back substitution); scalars in, a tuple out."""
    l00 = math.sqrt(a00)
    l10 = a10 / l00
    l20 = a20 / l00
    l11 = math.sqrt(a11 - l10 * l10)
    l21 = (a21 - l20 * l10) / l11
    l22 = math.sqrt(a22 - l20 * l20 - l21 * l21)
    y0 = b0 / l00                                                # L y = b
    y1 = (b1 - l10 * y0) / l11
    y2 = (b2 - l20 * y0 - l21 * y1) / l22
    x2 = y2 / l22                                                # Lᵀ x = y
    x1 = (y1 - l21 * x2) / l11
    x0 = (y0 - l10 * x1 - l20 * x2) / l00
    return x0, x1, x2


@jit
def gram_lower(J):
    """The lower triangle (a00, a10, a20, a11, a21, a22) of J Jᵀ for a 3 × n matrix, as scalars."""
    a00 = a10 = a20 = a11 = a21 = a22 = 0.0
    for c in range(J.shape[1]):
        a00 += J[0, c] * J[0, c]
        a10 += J[0, c] * J[1, c]
        a20 += J[0, c] * J[2, c]
        a11 += J[1, c] * J[1, c]
        a21 += J[1, c] * J[2, c]
        a22 += J[2, c] * J[2, c]
    return a00, a10, a20, a11, a21, a22


@jit
def gram(J):
    """J Jᵀ of a 3 × n matrix."""
    a00, a10, a20, a11, a21, a22 = gram_lower(J)
    return np.array(((a00, a10, a20), (a10, a11, a21), (a20, a21, a22)))


@jit
def add_transpose(qd, J, F, gain):
    """q̇ += gain Jᵀ F (Khatib's mapping of a Cartesian force, Eq 14)."""
    for c in range(J.shape[1]):
        qd[c] += gain * (J[0, c] * F[0] + J[1, c] * F[1] + J[2, c] * F[2])


@jit
def add_damped_pinv(qd, J, v, damping, scale=1.0):
    """q̇ += J⁺ (scale v) with the damped least-squares inverse J⁺ = Jᵀ (J Jᵀ + λ² I)⁻¹ (Eq 21–22;
    finite at singular poses). This runs at every repelling witness, so J Jᵀ and its solve stay in
    scalars: a heap array per call cost more than the arithmetic. With λ = 0 (the plain
    pseudo-inverse) at a rank-deficient J (a witness that only some joints move, a stretched arm)
    J Jᵀ is singular and the pseudo-inverse is taken by SVD (`add_pinv_svd`)."""
    a00, a10, a20, a11, a21, a22 = gram_lower(J)
    lam2 = damping * damping
    a00, a11, a22 = a00 + lam2, a11 + lam2, a22 + lam2
    trace = max(a00 + a11 + a22, 1e-300)
    if lam2 < 1e-9 * trace:  # (nearly) the plain pseudo-inverse: is J Jᵀ singular?
        det = a00 * (a11 * a22 - a21 * a21) - a10 * (a10 * a22 - a21 * a20) + a20 * (a10 * a21 - a11 * a20)
        if det <= 1e-12 * trace * trace * trace:
            add_pinv_svd(qd, J, v, scale)
            return
    x0, x1, x2 = cholesky_solve3(a00, a10, a20, a11, a21, a22, scale * v[0], scale * v[1], scale * v[2])
    for c in range(J.shape[1]):
        qd[c] += J[0, c] * x0 + J[1, c] * x1 + J[2, c] * x2


@jit
def add_pinv_svd(qd, J, v, scale):
    """q̇ += J⁺ (scale v) with the Moore–Penrose pseudo-inverse from J's SVD (singular values below
    1e-9 of the largest dropped): the λ = 0 case of `add_damped_pinv` at a singular J."""
    if not np.any(J):
        return
    U, sv, Vt = np.linalg.svd(np.ascontiguousarray(J), full_matrices=False)
    for r in range(len(sv)):
        if sv[r] > 1e-9 * sv[0]:
            c = (U[0, r] * v[0] + U[1, r] * v[1] + U[2, r] * v[2]) * scale / sv[r]
            for j in range(J.shape[1]):
                qd[j] += Vt[r, j] * c


@jit
def null_space_projector(J_E, arm_of_v):
    """(nv, nv) block-diagonal projector onto the null space of both end-effectors' position tasks:
    N_k = I − J_k⁺ J_k on arm k's joints, J_k⁺ = J_kᵀ (J_k J_kᵀ)⁻¹ (the exact pseudo-inverse); where
    J_k J_kᵀ is near singular (a stretched arm), from J_k's SVD instead."""
    nv = J_E.shape[2]
    N = np.eye(nv)
    for k in range(2):
        J = J_E[k, 3:]
        A = gram(J)
        if det3(A) > 1e-9 * (A[0, 0] + A[1, 1] + A[2, 2]) ** 3:
            A_inv = np.zeros((3, 3))
            for i in range(3):  # column i solves A x = e_i
                A_inv[0, i], A_inv[1, i], A_inv[2, i] = cholesky_solve3(
                    A[0, 0], A[1, 0], A[2, 0], A[1, 1], A[2, 1], A[2, 2], 1.0 if i == 0 else 0.0,
                    1.0 if i == 1 else 0.0, 1.0 if i == 2 else 0.0)
            for a in range(nv):
                if arm_of_v[a] != k:
                    continue
                for b in range(nv):
                    if arm_of_v[b] != k:
                        continue
                    s = 0.0
                    for i in range(3):
                        for j in range(3):
                            s += J[i, a] * A_inv[i, j] * J[j, b]
                    N[a, b] -= s                                  # N = I − Jᵀ (J Jᵀ)⁻¹ J
        else:
            cols = np.flatnonzero(arm_of_v == k)
            _, sv, Vt = np.linalg.svd(np.ascontiguousarray(J[:, cols]))
            rank = 0
            for x in sv:
                if x > 1e-9 * max(sv[0], 1e-300):
                    rank += 1
            for a in range(len(cols)):
                for b in range(len(cols)):
                    for r in range(rank):
                        N[cols[a], cols[b]] -= Vt[r, a] * Vt[r, b]      # N = I − V Vᵀ, V the row space
    return N
