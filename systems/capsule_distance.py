"""Shortest distance between two segments and between two capsules (Section 3.1), for any array shape.

The paper models each link as "a line segment with radius" (Figure 2). The arithmetic is written once,
in compiled code: `systems.kernels.segment.segment_closest` (Eq 3–8 and the paper's three cases: the common
perpendicular's feet when they fall inside both segments, otherwise each end point against the other
segment). This module applies it over broadcast arrays, for tests, plots and tools; the laws call
the kernel directly.
"""

from __future__ import annotations

import numpy as np

from systems.kernels.segment import segment_closest

_EPS = 1e-12


def segment_distance(A, B, C, D):
    """Shortest distance between segments AB and CD (Section 3.1, Eq 3–8, three cases).

    Args:
        A, B, C, D: arrays of shape (..., 3), the end points (broadcast together).
    Returns:
        (distance, M, N, k1, k2): distance (...,), closest points M on AB and N on CD (..., 3), and
        their parameters k1, k2 in [0, 1] (Eq 3–4).
    """
    A, B, C, D = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (A, B, C, D)))
    shape = A.shape[:-1]
    A, B, C, D = (np.ascontiguousarray(x.reshape(-1, 3)) for x in (A, B, C, D))
    out = np.array([segment_closest(a, b, c, d) for a, b, c, d in zip(A, B, C, D)]).reshape(-1, 3)
    dist, k1, k2 = out[:, 0], out[:, 1], out[:, 2]
    M = A + k1[:, None] * (B - A)
    N = C + k2[:, None] * (D - C)
    return (dist.reshape(shape), M.reshape(shape + (3,)), N.reshape(shape + (3,)), k1.reshape(shape),
            k2.reshape(shape))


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
