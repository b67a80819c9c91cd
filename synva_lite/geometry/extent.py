"""Extents of a surface: the farthest pair of points, and the largest chord through an axis.

Both are exact and fast enough to run per sample: the farthest pair by a pruned pair search over
the convex-hull vertices; the chords by binning the faces on a (height, azimuth) grid around the
axis and testing each ray against its cell only (numba kernels, hand-written for speed; tested
against brute force in ``tests/test_extent.py``). :mod:`synva_lite.morphology` uses them for
``D_max``, ``N_max``, ``W_max`` and ``W_ortho``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .caps import plane_basis


@njit(cache=True)
def _max_pair_distance(p, r, order):
    """Exact diameter with pruning: |pi - pj| <= r_i + r_j (r: distance to the centroid)."""
    best = 0.0
    n = p.shape[0]
    for a in range(n):
        i = order[a]
        if r[i] + r[order[0]] <= best:
            break
        for b in range(a + 1, n):
            j = order[b]
            if r[i] + r[j] <= best:
                break
            dx, dy, dz = p[i, 0] - p[j, 0], p[i, 1] - p[j, 1], p[i, 2] - p[j, 2]
            d = np.sqrt(dx * dx + dy * dy + dz * dz)
            if d > best:
                best = d
    return best


def farthest_pair_distance(points, hull_vertices=None) -> float:
    """Largest distance between two points (exact; a pruned pair search, the farthest first).

    The farthest pair of a point set lies on its convex hull, so pass ``hull_vertices`` to search
    those only.

    Parameters
    ----------
    points : (n, 3) float
    hull_vertices : (h,) int, optional
        Indices of the convex-hull vertices of ``points``.

    Returns
    -------
    float
        0 for fewer than two points.
    """
    p = np.asarray(points, dtype=np.float64)
    if len(p) < 2:
        return 0.0
    if hull_vertices is not None:
        p = p[hull_vertices]
    p = np.ascontiguousarray(p)
    r = np.linalg.norm(p - p.mean(axis=0), axis=1)
    return float(_max_pair_distance(p, r, np.argsort(-r)))


@njit(cache=True)
def _bin_triangles(b0, b1, p0, pn, nphi, ncell):
    """CSR of triangle ids per (height bin, azimuth bin) cell; azimuth ranges wrap modulo nphi."""
    m = b0.shape[0]
    counts = np.zeros(ncell + 1, np.int64)
    for t in range(m):
        for hb in range(b0[t], b1[t] + 1):
            for k in range(pn[t]):
                counts[hb * nphi + (p0[t] + k) % nphi + 1] += 1
    for c in range(ncell):
        counts[c + 1] += counts[c]
    fill = counts[:-1].copy()
    idx = np.empty(counts[-1], np.int64)
    for t in range(m):
        for hb in range(b0[t], b1[t] + 1):
            for k in range(pn[t]):
                c = hb * nphi + (p0[t] + k) % nphi
                idx[fill[c]] = t
                fill[c] += 1
    return counts, idx


@njit(cache=True)
def _first_hits(tri, ptr, idx, cell, q, d, eps):
    """Distance along each ray (q, d) to its first hit among the triangles of its cell (inf if none).

    Moller-Trumbore intersection, hits at ``t > eps``.
    """
    n = q.shape[0]
    out = np.full(n, np.inf)
    for r in range(n):
        c = cell[r]
        ox, oy, oz = q[r, 0], q[r, 1], q[r, 2]
        dx, dy, dz = d[r, 0], d[r, 1], d[r, 2]
        best = np.inf
        for k in range(ptr[c], ptr[c + 1]):
            t = idx[k]
            ax, ay, az = tri[t, 0, 0], tri[t, 0, 1], tri[t, 0, 2]
            e1x, e1y, e1z = tri[t, 1, 0] - ax, tri[t, 1, 1] - ay, tri[t, 1, 2] - az
            e2x, e2y, e2z = tri[t, 2, 0] - ax, tri[t, 2, 1] - ay, tri[t, 2, 2] - az
            px, py, pz = dy * e2z - dz * e2y, dz * e2x - dx * e2z, dx * e2y - dy * e2x
            det = e1x * px + e1y * py + e1z * pz
            if abs(det) < 1e-300:
                continue
            inv = 1.0 / det
            sx, sy, sz = ox - ax, oy - ay, oz - az
            u = (sx * px + sy * py + sz * pz) * inv
            if u < -1e-12 or u > 1.0 + 1e-12:
                continue
            qx, qy, qz = sy * e1z - sz * e1y, sz * e1x - sx * e1z, sx * e1y - sy * e1x
            v = (dx * qx + dy * qy + dz * qz) * inv
            if v < -1e-12 or u + v > 1.0 + 1e-12:
                continue
            tt = (e2x * qx + e2y * qy + e2z * qz) * inv
            if eps < tt < best:
                best = tt
        out[r] = best
    return out


@njit(cache=True)
def _face_cells(x, y, h, faces, h0, dh, nh, nphi, tol):
    """Per face: first/last height bin, first azimuth bin and azimuth bin count (all if it surrounds the axis)."""
    m = faces.shape[0]
    b0 = np.empty(m, np.int64)
    b1 = np.empty(m, np.int64)
    p0 = np.empty(m, np.int64)
    pn = np.empty(m, np.int64)
    w = 2.0 * np.pi / nphi
    for t in range(m):
        i, j, k = faces[t, 0], faces[t, 1], faces[t, 2]
        lo = min(h[i], min(h[j], h[k]))
        hi = max(h[i], max(h[j], h[k]))
        b0[t] = min(max(int((lo - h0) / dh), 0), nh - 1)
        b1[t] = min(max(int((hi - h0) / dh), 0), nh - 1)
        s0 = x[i] * y[j] - x[j] * y[i]
        s1 = x[j] * y[k] - x[k] * y[j]
        s2 = x[k] * y[i] - x[i] * y[k]
        around = (s0 >= 0 and s1 >= 0 and s2 >= 0) or (s0 <= 0 and s1 <= 0 and s2 <= 0)
        r0 = np.hypot(x[i], y[i])
        r1 = np.hypot(x[j], y[j])
        r2 = np.hypot(x[k], y[k])
        if around or min(r0, min(r1, r2)) < tol:
            p0[t] = 0
            pn[t] = nphi
            continue
        a0 = np.arctan2(y[i], x[i])
        d1 = (np.arctan2(y[j], x[j]) - a0 + np.pi) % (2 * np.pi) - np.pi
        d2 = (np.arctan2(y[k], x[k]) - a0 + np.pi) % (2 * np.pi) - np.pi
        amin = a0 + min(0.0, min(d1, d2))
        amax = a0 + max(0.0, max(d1, d2))
        if amax - amin > np.pi:
            p0[t] = 0
            pn[t] = nphi
            continue
        f0 = int(np.floor((amin + np.pi) / w))
        f1 = int(np.floor((amax + np.pi) / w))
        p0[t] = f0 % nphi
        pn[t] = min(f1 - f0 + 1, nphi)
    return b0, b1, p0, pn


def max_chord_width(vertices, faces, points, origin, axis, *, nh: int = 48, nphi: int = 48) -> float:
    """Largest chord from a point through its closest axis point to the opposite surface.

    ``vertices``/``faces`` are the closed (ostium-capped) aneurysm. From each point a ray starts
    on the axis at the point's height and runs away from the point; its first hit is the opposite
    wall. Such a ray lies in the plane perpendicular to the axis at its height, at one azimuth; it
    can only meet faces whose height range contains that height and whose azimuth range (the
    angles their vertices span around the axis; all angles when a face surrounds the axis)
    contains that azimuth. Faces are binned on that (height, azimuth) grid and each ray is tested
    exactly (Moller-Trumbore) against its cell only: exact, and no ray-casting scene to build.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
        The closed surface.
    points : (k, 3) float
        Ray start points (the aneurysm vertices); points on the axis cast no ray.
    origin : (3,) float
    axis : (3,) float
        The axis line, ``axis`` of unit length.
    nh, nphi : int
        Height and azimuth bins of the face grid.

    Returns
    -------
    float
        The largest chord, 0 if no ray hits.
    """
    p = np.asarray(points, np.float64)
    hp = (p - origin) @ axis
    qpt = origin + np.outer(hp, axis)
    d = qpt - p
    dist = np.linalg.norm(d, axis=1)
    scale = float(np.ptp(p, axis=0).max()) if len(p) else 1.0
    ok = dist > 1e-9 * max(scale, 1e-12)
    if not ok.any():
        return 0.0
    qpt, d, dist, hp = qpt[ok], d[ok] / dist[ok, None], dist[ok], hp[ok]
    e1, e2 = plane_basis(axis)
    rel = vertices - origin
    h, x, y = rel @ axis, rel @ e1, rel @ e2
    h0 = float(min(h.min(), hp.min()))
    dh = max(float(max(h.max(), hp.max()) - h0) / nh, 1e-300) * (1 + 1e-9)
    b0, b1, p0, pn = _face_cells(x, y, h, faces, h0, dh, nh, nphi, 1e-9 * max(scale, 1e-12))
    ptr, idx = _bin_triangles(b0, b1, p0, pn, nphi, nh * nphi)
    # the ray's cell: its height, and the azimuth of its direction (away from the point)
    w = 2 * np.pi / nphi
    rh = np.clip(((hp - h0) / dh).astype(np.int64), 0, nh - 1)
    rphi = np.floor((np.arctan2(d @ e2, d @ e1) + np.pi) / w).astype(np.int64) % nphi
    t = _first_hits(vertices[faces], ptr, idx, rh * nphi + rphi, np.ascontiguousarray(qpt), np.ascontiguousarray(d),
                    1e-12 * max(scale, 1e-12))
    hit = np.isfinite(t)
    return float((dist[hit] + t[hit]).max()) if hit.any() else 0.0


__all__ = ["farthest_pair_distance", "max_chord_width"]
