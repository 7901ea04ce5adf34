"""Section 3.1: the distance between two links modelled as capsules, by the closest points of their
axis segments (Eq 3–8), and every left-right capsule pair within a distance."""

from __future__ import annotations

import math

import numpy as np

from systems.kernels import jit
from systems.kernels.linalg import dot, sub


@jit
def _gap(w, u, v, k1, k2):
    """‖MN‖ = ‖w + k1 u − k2 v‖ (Eq 5), w = A − C."""
    x, y, z = w[0] + k1 * u[0] - k2 * v[0], w[1] + k1 * u[1] - k2 * v[1], w[2] + k1 * u[2] - k2 * v[2]
    return math.sqrt(x * x + y * y + z * z)


@jit
def segment_closest(A, B, C, D):
    """Section 3.1: the closest points M = A + k1 (B − A), N = C + k2 (D − C) of segments AB, CD
    (Eq 3–4), minimising f = ‖MN‖² (Eq 5–7). Returns (‖MN‖, k1, k2).

    Case 1: the stationary point of Eq 8 when it lies inside both segments; otherwise the minimum
    lies on the border: cases 2–3, each end point against the other segment (its foot, clamped to
    the nearer end point). Parallel segments (Eq 8 singular) and points go straight to cases 2–3."""
    u, v, w = sub(B, A), sub(D, C), sub(A, C)
    a, b, c, d, e = dot(u, u), dot(u, v), dot(v, v), dot(u, w), dot(v, w)
    det = a * c - b * b                                                  # Eq 8's determinant
    if det > 1e-12 * max(a * c, 1e-300):
        k1, k2 = (b * e - c * d) / det, (a * e - b * d) / det            # case 1
        if 0.0 <= k1 <= 1.0 and 0.0 <= k2 <= 1.0:
            return _gap(w, u, v, k1, k2), k1, k2
    best, k1_best, k2_best = math.inf, 0.0, 0.0
    for k1 in (0.0, 1.0):                                                # A, B against CD
        k2 = min(max((e + k1 * b) / c, 0.0), 1.0) if c > 0.0 else 0.0
        dist = _gap(w, u, v, k1, k2)
        if dist < best:
            best, k1_best, k2_best = dist, k1, k2
    for k2 in (0.0, 1.0):                                                # C, D against AB
        k1 = min(max((k2 * b - d) / a, 0.0), 1.0) if a > 0.0 else 0.0
        dist = _gap(w, u, v, k1, k2)
        if dist < best:
            best, k1_best, k2_best = dist, k1, k2
    return best, k1_best, k2_best


@jit
def capsule_pairs(ends, radius, half_length, n_left, max_distance):
    """Every (left capsule, right capsule) pair within max_distance, capsules 0..n_left−1 the left
    arm's, given by their axes' end points `ends` (nc, 2, 3), radii and half lengths: (distance, n̂ from right to
    left, p_left, p_right, left capsule, right capsule), the witnesses on the surfaces along MN."""
    nc = len(radius)
    m_max = n_left * (nc - n_left)
    dist, n_l = np.zeros(m_max), np.zeros((m_max, 3))
    p_l, p_r = np.zeros((m_max, 3)), np.zeros((m_max, 3))
    left, right = np.zeros(m_max, np.int64), np.zeros(m_max, np.int64)
    m = 0
    for i in range(n_left):
        for j in range(n_left, nc):
            # Broad phase: the segments are at least ‖c_i − c_j‖ − h_i − h_j apart (c the midpoints).
            gap = 0.0
            for c in range(3):
                x = 0.5 * (ends[i, 0, c] + ends[i, 1, c] - ends[j, 0, c] - ends[j, 1, c])
                gap += x * x
            if math.sqrt(gap) - half_length[i] - half_length[j] - radius[i] - radius[j] > max_distance:
                continue
            axis_distance, k1, k2 = segment_closest(ends[i, 0], ends[i, 1], ends[j, 0], ends[j, 1])
            signed = axis_distance - radius[i] - radius[j]
            if signed > max_distance:
                continue
            for c in range(3):  # M = A + k1 (B − A), N = C + k2 (D − C); n̂ = MN / ‖MN‖ (right to left)
                M = ends[i, 0, c] + k1 * (ends[i, 1, c] - ends[i, 0, c])
                N = ends[j, 0, c] + k2 * (ends[j, 1, c] - ends[j, 0, c])
                n_l[m, c] = (M - N) / axis_distance if axis_distance > 1e-12 else (1.0 if c == 2 else 0.0)
                p_l[m, c] = M - radius[i] * n_l[m, c]
                p_r[m, c] = N + radius[j] * n_l[m, c]
            dist[m], left[m], right[m] = signed, i, j
            m += 1
    return dist[:m], n_l[:m], p_l[:m], p_r[:m], left[:m], right[:m]
