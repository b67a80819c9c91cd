"""Closest-face queries: exact point-triangle distances over candidates that provably hold the answer.

Two choices make the result the same on every CPU for the same input:

- arithmetic is elementwise only (no ``einsum``, no BLAS), so identical inputs give identical
  distances whatever SIMD kernels numpy picks;
- ties are broken by a rule, not by rounding: among the faces within a relative tolerance of the
  smallest distance (a point whose nearest surface point lies on an edge or vertex shared by
  several faces is at the same distance from all of them), the face whose supporting plane lies
  farthest from the point wins (the point is most "in front" of it), then the lowest face index.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from ..errors import SynVAInputError


def _dot(a, b):
    return a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1] + a[:, 2] * b[:, 2]


def _cross(a, b):
    return np.stack([a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1], a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                     a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]], axis=1)


def point_triangle_sqdist(p, a, b, c) -> np.ndarray:
    """Squared distance from points ``p`` to triangles ``(a, b, c)``, row by row (Ericson's regions).

    Parameters
    ----------
    p, a, b, c : (n, 3) float

    Returns
    -------
    (n,) float
    """
    ab, ac, ap = b - a, c - a, p - a
    d1 = _dot(ab, ap)
    d2 = _dot(ac, ap)
    bp = p - b
    d3 = _dot(ab, bp)
    d4 = _dot(ac, bp)
    cp = p - c
    d5 = _dot(ab, cp)
    d6 = _dot(ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    denom = va + vb + vc
    denom = np.where(np.abs(denom) < 1e-300, 1e-300, denom)
    v = vb / denom
    w = vc / denom
    q = a + ab * v[:, None] + ac * w[:, None]  # interior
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
    return _dot(diff, diff)


def closest_faces(points, vertices, faces, *, rtol: float = 1e-9) -> tuple[np.ndarray, np.ndarray]:
    """Index of the closest face and the distance, for each point (exact).

    Candidates: the distance ``d_v`` to the nearest referenced vertex bounds the answer from above,
    and a face ``f`` with centroid ``c_f`` and circumradius about it ``R_f`` is at least
    ``|p - c_f| - R_f`` away, so only faces with ``|p - c_f| <= d_v + R_f`` are measured. Exact for
    any triangle shapes (long slivers included).

    Parameters
    ----------
    points : (n, 3) float
    vertices : (v, 3) float
    faces : (m, 3) int
    rtol : float
        Faces within ``rtol`` (relative to the mesh's largest extent) of the smallest distance
        count as tied; see the module docstring for the rule that breaks the tie.

    Returns
    -------
    face : (n,) int
    distance : (n,) float
    """
    p = np.asarray(points, float).reshape(-1, 3)
    v = np.asarray(vertices, float)
    f = np.asarray(faces, np.int64)
    if len(f) == 0:
        raise SynVAInputError("faces: the mesh has no faces")
    if len(p) == 0:
        return np.zeros(0, np.int64), np.zeros(0)
    used = np.unique(f)
    dv, _ = cKDTree(v[used]).query(p)
    cent = (v[f[:, 0]] + v[f[:, 1]] + v[f[:, 2]]) / 3.0
    rad = np.sqrt(np.max(np.stack([_dot(v[f[:, k]] - cent, v[f[:, k]] - cent) for k in range(3)], axis=1), axis=1))
    extent = float(np.ptp(v[used], axis=0).max() or 1.0)
    slack = 1e-12 * extent
    lists = cKDTree(cent).query_ball_point(p, dv + rad.max() + slack)
    counts = np.fromiter((len(x) for x in lists), np.int64, len(p))
    cand = np.fromiter((i for x in lists for i in x), np.int64, int(counts.sum()))
    owner = np.repeat(np.arange(len(p)), counts)
    dc = np.sqrt(_dot(p[owner] - cent[cand], p[owner] - cent[cand]))
    keep = dc <= dv[owner] + rad[cand] + slack
    cand, owner = cand[keep], owner[keep]
    d2 = point_triangle_sqdist(p[owner], v[f[cand, 0]], v[f[cand, 1]], v[f[cand, 2]])
    best = np.full(len(p), np.inf)
    np.minimum.at(best, owner, d2)
    tol = rtol * extent
    tied = np.sqrt(d2) <= np.sqrt(best[owner]) + tol
    cand, owner, d2 = cand[tied], owner[tied], d2[tied]
    n = _cross(v[f[cand, 1]] - v[f[cand, 0]], v[f[cand, 2]] - v[f[cand, 0]])
    nn = np.sqrt(_dot(n, n))
    plane = np.abs(_dot(p[owner] - v[f[cand, 0]], n)) / np.where(nn > 0, nn, 1.0)
    order = np.lexsort((cand, -plane, owner))  # per point: farthest plane first, then lowest index
    first = np.ones(len(order), bool)
    first[1:] = owner[order][1:] != owner[order][:-1]
    pick = order[first]
    out_f = np.empty(len(p), np.int64)
    out_f[owner[pick]] = cand[pick]
    return out_f, np.sqrt(best)


__all__ = ["closest_faces", "point_triangle_sqdist"]
