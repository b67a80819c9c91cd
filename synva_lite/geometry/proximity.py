"""Closest-face queries: exact point-triangle distances over a few candidate faces from a KD-tree."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


def _point_triangle_sqdist(p, a, b, c):
    """Squared distance from points p (n, 3) to triangles (a, b, c) (n, 3) each (Ericson's method)."""
    ab, ac, ap = b - a, c - a, p - a
    d1 = np.einsum("ij,ij->i", ab, ap)
    d2 = np.einsum("ij,ij->i", ac, ap)
    bp = p - b
    d3 = np.einsum("ij,ij->i", ab, bp)
    d4 = np.einsum("ij,ij->i", ac, bp)
    cp = p - c
    d5 = np.einsum("ij,ij->i", ab, cp)
    d6 = np.einsum("ij,ij->i", ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    denom = va + vb + vc
    denom = np.where(np.abs(denom) < 1e-300, 1e-300, denom)
    v = vb / denom
    w = vc / denom
    q = a + ab * v[:, None] + ac * w[:, None]  # interior
    # regions
    m = (d1 <= 0) & (d2 <= 0)
    q[m] = a[m]
    m2 = (d3 >= 0) & (d4 <= d3)
    q[m2] = b[m2]
    m3 = (d6 >= 0) & (d5 <= d6)
    q[m3] = c[m3]
    m4 = (vc <= 0) & (d1 >= 0) & (d3 <= 0) & ~(m | m2 | m3)
    t = d1 / np.where(d1 - d3 == 0, 1e-300, d1 - d3)
    q[m4] = (a + ab * t[:, None])[m4]
    m5 = (vb <= 0) & (d2 >= 0) & (d6 <= 0) & ~(m | m2 | m3 | m4)
    t = d2 / np.where(d2 - d6 == 0, 1e-300, d2 - d6)
    q[m5] = (a + ac * t[:, None])[m5]
    m6 = (va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0) & ~(m | m2 | m3 | m4 | m5)
    t = (d4 - d3) / np.where((d4 - d3) + (d5 - d6) == 0, 1e-300, (d4 - d3) + (d5 - d6))
    q[m6] = (b + (c - b) * t[:, None])[m6]
    diff = p - q
    return np.einsum("ij,ij->i", diff, diff)


def closest_faces(points, vertices, faces, *, k: int = 12) -> tuple[np.ndarray, np.ndarray]:
    """Index of the closest face and the distance, for each point.

    Candidate faces are the ``k`` faces whose centroids are nearest; exact point-triangle distances
    decide among them (exact whenever the true closest face is among the candidates, which holds
    for points on or near a reasonably uniform surface).
    """
    p = np.asarray(points, float)
    v = np.asarray(vertices, float)
    f = np.asarray(faces, np.int64)
    k = min(k, len(f))
    cent = v[f].mean(axis=1)
    _, cand = cKDTree(cent).query(p, k=k)
    cand = cand.reshape(len(p), k)
    best_d = np.full(len(p), np.inf)
    best_f = np.zeros(len(p), np.int64)
    for j in range(k):
        fi = cand[:, j]
        d = _point_triangle_sqdist(p, v[f[fi, 0]], v[f[fi, 1]], v[f[fi, 2]])
        better = d < best_d
        best_d[better] = d[better]
        best_f[better] = fi[better]
    return best_f, np.sqrt(best_d)
