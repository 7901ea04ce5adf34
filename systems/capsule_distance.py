"""Shortest distance between two segments and between two capsules: Section 3.1, written by hand.

The paper models each link as "a line segment with radius" (Figure 2). For segments AB and CD with
points M = A + k1 (B − A) and N = C + k2 (D − C) (Eq 3–4), it minimises f(k1, k2) = ‖MN‖² (Eq 5–7)
by setting ∂f/∂k1 = ∂f/∂k2 = 0 (Eq 8), then distinguishes three cases:

1. the stationary point has 0 ≤ k1, k2 ≤ 1: M and N are the common perpendicular's feet;
2. otherwise, the feet of A and B on CD and of C and D on AB, where they fall inside the segments;
3. otherwise, the end points: the least of AC, AD, BC, BD.

Cases 2 and 3 together are "the closest point of each end point on the other segment", which is what
`_point_segment` computes (clamping a foot that falls outside to the nearer end point). Degenerate
inputs are handled: parallel segments (Eq 8 is singular, case 1 is skipped: the minimum is then
always reached at an end point, cases 2–3) and zero-length segments (a point).

All functions broadcast over leading axes, so one call measures every capsule pair of the two arms.
"""

from __future__ import annotations

import numpy as np

_EPS = 1e-12


def _point_segment(P, A, B):
    """Closest point to P on segment AB, its parameter k in [0, 1], and the squared distance."""
    AB = B - A
    den = np.einsum("...i,...i->...", AB, AB)
    num = np.einsum("...i,...i->...", P - A, AB)
    k = np.where(den > _EPS, np.clip(num / np.where(den > _EPS, den, 1.0), 0.0, 1.0), 0.0)
    Q = A + k[..., None] * AB
    d2 = np.einsum("...i,...i->...", P - Q, P - Q)
    return Q, k, d2


def segment_distance(A, B, C, D):
    """Shortest distance between segments AB and CD (Section 3.1, Eq 3–8, three cases).

    Args:
        A, B, C, D: arrays of shape (..., 3), the end points.
    Returns:
        (distance, M, N, k1, k2): distance (...,), closest points M on AB and N on CD (..., 3), and
        their parameters k1, k2 in [0, 1] (Eq 3–4).
    """
    A, B, C, D = (np.asarray(x, dtype=float) for x in (A, B, C, D))
    A, B, C, D = np.broadcast_arrays(A, B, C, D)
    u, v, w = B - A, D - C, A - C
    # Eq 8: ∂f/∂k1 = 2 u·(w + k1 u − k2 v) = 0, ∂f/∂k2 = −2 v·(w + k1 u − k2 v) = 0.
    a = np.einsum("...i,...i->...", u, u)
    b = np.einsum("...i,...i->...", u, v)
    c = np.einsum("...i,...i->...", v, v)
    d = np.einsum("...i,...i->...", u, w)
    e = np.einsum("...i,...i->...", v, w)
    det = a * c - b * b
    ok = det > 1e-12 * np.maximum(a * c, _EPS)  # not parallel, neither segment a point
    safe = np.where(ok, det, 1.0)
    k1 = (b * e - c * d) / safe
    k2 = (a * e - b * d) / safe
    inside = ok & (k1 >= 0.0) & (k1 <= 1.0) & (k2 >= 0.0) & (k2 <= 1.0)

    # Case 1: the feet of the common perpendicular.
    M1 = A + k1[..., None] * u
    N1 = C + k2[..., None] * v
    d2_1 = np.where(inside, np.einsum("...i,...i->...", M1 - N1, M1 - N1), np.inf)

    # Cases 2 and 3: each end point against the other segment (foot if inside, else nearer end).
    NA, kA, dA = _point_segment(A, C, D)
    NB, kB, dB = _point_segment(B, C, D)
    MC, kC, dC = _point_segment(C, A, B)
    MD, kD, dD = _point_segment(D, A, B)
    cand = np.stack([d2_1, dA, dB, dC, dD], axis=-1)
    best = np.argmin(cand, axis=-1)
    ones, zeros = np.ones_like(kA), np.zeros_like(kA)
    Ms = np.stack([M1, A, B, MC, MD], axis=-2)
    Ns = np.stack([N1, NA, NB, C, D], axis=-2)
    k1s = np.stack([np.where(inside, k1, 0.0), zeros, ones, kC, kD], axis=-1)
    k2s = np.stack([np.where(inside, k2, 0.0), kA, kB, zeros, ones], axis=-1)
    idx = best[..., None]
    M = np.take_along_axis(Ms, idx[..., None], axis=-2)[..., 0, :]
    N = np.take_along_axis(Ns, idx[..., None], axis=-2)[..., 0, :]
    dist = np.sqrt(np.take_along_axis(cand, idx, axis=-1)[..., 0])
    return (dist, M, N, np.take_along_axis(k1s, idx, axis=-1)[..., 0],
            np.take_along_axis(k2s, idx, axis=-1)[..., 0])


def capsule_distance(A, B, ra, C, D, rc):
    """Signed distance between capsules (AB, ra) and (CD, rc): segment distance minus both radii.

    Returns (signed_distance, P_a, P_c): the witness points on each capsule's surface along MN (for
    coincident axes, MN has no direction and the witness points are M and N themselves).
    """
    dist, M, N, _, _ = segment_distance(A, B, C, D)
    ra, rc = np.asarray(ra, dtype=float), np.asarray(rc, dtype=float)
    n = N - M
    nn = np.linalg.norm(n, axis=-1, keepdims=True)
    nhat = np.where(nn > _EPS, n / np.where(nn > _EPS, nn, 1.0), 0.0)
    return dist - ra - rc, M + np.expand_dims(ra, -1) * nhat, N - np.expand_dims(rc, -1) * nhat


def all_pairs_closest(ends_a, ends_b):
    """Section 3.1 for every segment of one set against every segment of another, at once.

    The same minimum as `segment_distance`, reached without branches (the form of Ericson,
    Real-Time Collision Detection, 5.1.9), so that the whole grid of pairs costs about 25 array
    operations whatever its size:
      k1 = clamp(k1*)                  k1* the stationary point of Eq 8 (0 for parallel segments);
      k2 = clamp((b k1 + f) / e)       the best k2 for that k1 (case 1 if nothing clamps);
      k1 = clamp((b k2 − c) / a)       the best k1 for that k2: when k2 clamped, the foot of an end
                                       point of CD on AB (cases 2–3); otherwise k1 itself again.
    with u = B − A, v = D − C, w = A − C, a = u·u, b = u·v, c = u·w, e = v·v, f = v·w (Eq 5–8).

    Args:
        ends_a: (n, 2, 3) end points A, B of n segments; ends_b: (k, 2, 3) end points C, D.
    Returns:
        (distance (n, k), k1 (n, k), k2 (n, k), u (n, 3), v (k, 3)): the closest points are
        M = A + k1 u and N = C + k2 v (Eq 3–4).
    """
    A, C = ends_a[:, 0], ends_b[:, 0]
    u, v = ends_a[:, 1] - A, ends_b[:, 1] - C
    a = np.maximum((u * u).sum(1), _EPS)[:, None]  # zero-length segments: a point, k = 0
    e = np.maximum((v * v).sum(1), _EPS)[None, :]
    b = u @ v.T
    w = A[:, None] - C[None, :]
    c = (w * u[:, None]).sum(-1)
    f = (w * v[None, :]).sum(-1)
    den = a * e - b * b
    k1 = (b * f - c * e) / np.where(den > 1e-12 * a * e, den, np.inf)  # parallel: 0
    k1 = np.minimum(np.maximum(k1, 0.0), 1.0)
    k2 = np.minimum(np.maximum((b * k1 + f) / e, 0.0), 1.0)
    k1 = np.minimum(np.maximum((b * k2 - c) / a, 0.0), 1.0)
    MN = w + k1[..., None] * u[:, None] - k2[..., None] * v[None, :]
    return np.sqrt((MN * MN).sum(-1)), k1, k2, u, v
