"""Planes of point sets and flat caps over boundary loops.

:func:`plane_fit` is the one least-squares plane fit of the library (ostium rings, openings,
cross-sections): the SVD of the centred points. It is hand-written rather than
``trimesh.points.plane_fit``, which takes the SVD of the 3 x 3 scatter matrix: that squares the
condition number and changes the normal's last bits, and the normal feeds discrete decisions
downstream (``tests/test_planes.py`` checks the two agree on well-conditioned rings).
:func:`plane_basis` completes a normal to a frame; :func:`cap_loop` closes a loop (for closing a
vessel's openings before tetrahedralisation).
"""

from __future__ import annotations

import numpy as np


def plane_fit(points):
    """Least-squares plane of a point set: its centroid and principal axes.

    Parameters
    ----------
    points : (k, 3) float
        At least three points, not all on a line.

    Returns
    -------
    centroid : (3,) float
    axes : (3, 3) float
        Rows: the two in-plane axes (largest spread first), then the unit normal (sign arbitrary:
        the caller orients it).
    """
    p = np.asarray(points, float)
    c = p.mean(axis=0)
    _, _, vt = np.linalg.svd(p - c, full_matrices=False)
    return c, vt


def plane_basis(n):
    """Two unit vectors spanning the plane orthogonal to the unit vector ``n``.

    Parameters
    ----------
    n : (3,) float

    Returns
    -------
    e1, e2 : (3,) float
    """
    a = np.array([1.0, 0, 0]) if abs(n[0]) < 0.9 else np.array([0, 1.0, 0])
    e1 = np.cross(n, a)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(n, e1)


def cap_loop(points, loop, center, normal):
    """A flat cap over a loop: ``(new_points, faces)`` with new ids from ``len(points)``.

    Delaunay triangulation of the loop (projected onto its plane) and lattice points inside it;
    falls back to a fan around the centre when the loop is not convex enough for that.

    Parameters
    ----------
    points : (n, 3) float
    loop : (k,) int
    center, normal : (3,) float

    Returns
    -------
    new_points : (j, 3) float
        Numbered from ``len(points)``.
    faces : (f, 3) int
    """
    from scipy.spatial import Delaunay

    e1, e2 = plane_basis(normal)
    p = points[loop] - center
    uv = np.column_stack([p @ e1, p @ e2])
    k = len(loop)
    h = float(np.linalg.norm(np.diff(np.vstack([uv, uv[:1]]), axis=0), axis=1).mean())
    R = float(np.linalg.norm(uv, axis=1).max())
    gx = np.arange(-R, R + h, h)
    gy = np.arange(-R, R + h, h * np.sqrt(3) / 2)
    X, Y = np.meshgrid(gx, gy)
    X = X + (np.arange(len(gy))[:, None] % 2) * h / 2
    grid = np.column_stack([X.ravel(), Y.ravel()])
    from matplotlib.path import Path as MPath

    poly = MPath(uv)
    inside = poly.contains_points(grid)
    # keep lattice points at least 0.6 h from the boundary
    seg_a, seg_b = uv, np.roll(uv, -1, axis=0)
    g = grid[inside]
    if len(g):
        ab = seg_b - seg_a
        t = np.clip(((g[:, None] - seg_a[None]) * ab[None]).sum(-1) / (ab * ab).sum(-1)[None], 0, 1)
        d = np.linalg.norm(g[:, None] - (seg_a[None] + t[..., None] * ab[None]), axis=-1).min(1)
        g = g[d > 0.6 * h]
    allp = np.vstack([uv, g])
    ok = False
    if len(g):
        tri = Delaunay(allp).simplices
        cent = allp[tri].mean(axis=1)
        tri = tri[poly.contains_points(cent)]
        edges = np.sort(np.column_stack([np.arange(k), np.roll(np.arange(k), -1)]), axis=1)
        te = np.sort(np.vstack([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), axis=1)
        te_set = {tuple(e) for e in te}
        ok = all(tuple(e) in te_set for e in edges) and len(np.unique(tri)) == len(allp)
    base = len(points)
    if ok:
        ids = np.concatenate([np.asarray(loop), base + np.arange(len(g))])
        new3 = center + g[:, :1] * e1 + g[:, 1:] * e2
        return new3, ids[tri]
    nxt = np.roll(np.arange(k), -1)
    faces = np.column_stack([np.asarray(loop), np.asarray(loop)[nxt], np.full(k, base)])
    return center[None].copy(), faces


def rotation_to_z(n) -> np.ndarray:
    """The rotation taking unit vector ``n`` to +z (Rodrigues).

    Parameters
    ----------
    n : (3,) float

    Returns
    -------
    (3, 3) float
    """
    n = np.asarray(n, float) / np.linalg.norm(n)
    z = np.array([0.0, 0.0, 1.0])
    v = np.cross(n, z)
    c = float(n @ z)
    if np.linalg.norm(v) < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1 + c)


__all__ = ["cap_loop", "plane_basis", "plane_fit", "rotation_to_z"]
