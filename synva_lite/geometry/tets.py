"""Tetrahedral mesh measures: signed volumes, quality (dihedral angles, radius ratio), boundary triangles."""

from __future__ import annotations

import numpy as np


def tet_volumes(points, tets):
    """Signed volumes of tetrahedra; positive for right-handed order.

    Parameters
    ----------
    points : (n, 3) float
    tets : (t, 4) int

    Returns
    -------
    (t,) float
    """
    p = points[tets]
    return np.einsum("ij,ij->i", p[:, 1] - p[:, 0], np.cross(p[:, 2] - p[:, 0], p[:, 3] - p[:, 0])) / 6.0


def tet_quality(points, tets) -> dict:
    """Dihedral angles (degrees) and the radius ratio 3 r_in / r_circ (1 for a regular tet).

    Parameters
    ----------
    points : (n, 3) float
    tets : (t, 4) int

    Returns
    -------
    dict
        ``min_dihedral_deg``, ``max_dihedral_deg``, ``radius_ratio`` quantiles and a 10-bin
        ``radius_ratio_histogram``.
    """
    p = points[tets].astype(float)
    vol = np.abs(tet_volumes(points, tets))
    faces = [(1, 2, 3), (0, 2, 3), (0, 1, 3), (0, 1, 2)]
    normals, areas = [], []
    for a, b, c in faces:
        nrm = np.cross(p[:, b] - p[:, a], p[:, c] - p[:, a])
        areas.append(0.5 * np.linalg.norm(nrm, axis=1))
        normals.append(nrm / np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-300))
    # orient face normals outward: away from the opposite vertex
    for i, (a, b, c) in enumerate(faces):
        s = np.sign(np.einsum("ij,ij->i", normals[i], p[:, i] - p[:, a]))
        normals[i] = normals[i] * -s[:, None]
    dih = []
    for i in range(4):
        for j in range(i + 1, 4):
            dih.append(180 - np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", normals[i], normals[j]), -1, 1))))
    dih = np.stack(dih, axis=1)
    r_in = 3 * vol / np.maximum(np.sum(areas, axis=0), 1e-300)
    # circumradius: solve |x - p0| = |x - pi|
    A = 2 * (p[:, 1:] - p[:, :1])
    b = (p[:, 1:] ** 2).sum(-1) - (p[:, :1] ** 2).sum(-1)
    x = np.linalg.solve(A, b[..., None])[..., 0]
    r_circ = np.linalg.norm(x - p[:, 0], axis=1)
    rr = 3 * r_in / np.maximum(r_circ, 1e-300)
    q = np.quantile(rr, [0.0, 0.01, 0.05, 0.5])
    return {"min_dihedral_deg": float(dih.min()), "max_dihedral_deg": float(dih.max()),
            "radius_ratio": {"min": float(q[0]), "q01": float(q[1]), "q05": float(q[2]), "median": float(q[3]),
                             "mean": float(rr.mean())},
            "radius_ratio_histogram": np.histogram(rr, bins=10, range=(0, 1))[0].tolist()}


def boundary_of_tets(tets):
    """Boundary triangles of a tet mesh, oriented outward for positively oriented tets.

    Parameters
    ----------
    tets : (t, 4) int

    Returns
    -------
    (b, 3) int
    """
    t = np.asarray(tets, np.int64)
    f = np.concatenate([t[:, [1, 2, 3]], t[:, [0, 3, 2]], t[:, [0, 1, 3]], t[:, [0, 2, 1]]])
    key = np.sort(f, axis=1)
    _, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    return f[cnt[inv.ravel()] == 1]


__all__ = ["tet_volumes", "tet_quality", "boundary_of_tets"]
