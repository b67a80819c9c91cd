"""How much of a surface a spline tree holds: the share of the surface's area within a few local radii
of the tree's tubes, so that a tree that lost a branch says so (a step of
:func:`synva_lite.trees.extraction.extract.from_mesh`, and the ``coverage`` column of
``synva trees extract``).

The tree's surface is taken as the union of the truncated cones along its edges (each node's ring
radius, linear in between). A surface point at distance ``d`` from the nearest axis of radius ``r``
lies ``d - r`` from that cone, so it is within ``within`` local radii of the tree's surface when
``d <= (1 + within) r`` (points inside a tube always are). The axes are sampled every quarter of the
thinner end's radius, so the distance to the nearest sample overstates ``d`` by at most an eighth of a
radius; the eight nearest samples are tried, so a thin branch next to a thick one does not hide the
thick one. Area weights (a third of each adjacent face) make the share independent of the meshing.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from ...errors import SynVAInputError

#: the distance from the tree's tubes, in local radii, within which a surface point counts as held
COVERAGE_WITHIN = 1.5


def axis_samples(tree, step: float = 0.25) -> tuple[np.ndarray, np.ndarray]:
    """Points along every edge of ``tree`` with the radius there.

    Parameters
    ----------
    tree : VesselTree
    step : float
        Spacing in units of the thinner end's radius.

    Returns
    -------
    points : (m, 3) float
    radii : (m,) float
    """
    p, r = np.asarray(tree.position, float), np.asarray(tree.radii, float)
    pts, rad = [p[:1]], [r[:1]]
    for a, b in tree.edges:
        length = float(np.linalg.norm(p[b] - p[a]))
        m = max(1, int(np.ceil(length / (step * max(min(r[a], r[b]), 1e-12)))))
        t = np.linspace(0.0, 1.0, m + 1)[1:]
        pts.append(p[a] + t[:, None] * (p[b] - p[a]))
        rad.append(r[a] + t * (r[b] - r[a]))
    return np.concatenate(pts), np.concatenate(rad)


def vertex_areas(vertices, faces) -> np.ndarray:
    """A third of the area of each face, given to each of its vertices.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int

    Returns
    -------
    (n,) float
    """
    v, f = np.asarray(vertices, float), np.asarray(faces, np.int64)
    a = 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
    return np.bincount(f.ravel(), weights=np.repeat(a / 3.0, 3), minlength=len(v))


def surface_coverage(tree, vertices, faces, *, within: float = 1.5) -> dict:
    """The share of the surface's area within ``within`` local radii of the tree's tubes.

    Parameters
    ----------
    tree : VesselTree
        In the surface's coordinates.
    vertices : (n, 3) float
    faces : (m, 3) int
    within : float
        Distance from the tubes' surface, in local radii.

    Returns
    -------
    dict
        ``share`` (0..1, area-weighted) and ``uncovered_area`` (in the surface's units squared).
    """
    if within < 0:
        raise SynVAInputError(f"within must be >= 0, got {within}")
    v = np.asarray(vertices, float)
    pts, rad = axis_samples(tree)
    k = min(8, len(pts))
    d, j = cKDTree(pts).query(v, k=k)
    if k == 1:
        d, j = d[:, None], j[:, None]
    covered = (d <= (1.0 + within) * rad[j]).any(axis=1)
    w = vertex_areas(v, faces)
    total = float(w.sum())
    return {"share": float(w[covered].sum() / total) if total > 0 else 1.0, "uncovered_area": float(w[~covered].sum())}


__all__ = ["COVERAGE_WITHIN", "surface_coverage", "axis_samples", "vertex_areas"]
