"""Cross-sections of a vessel surface by planes orthogonal to its centerline (the rings of the
spline tree, paper "Data Pre-processing": cut, keep the component closest to the centerline point,
order in the plane's own basis, remove radial outliers). The contour is ordered along its own
segments (:func:`walk_loop`), oriented and started by angle in the plane's basis: sorting the
points by angle alone scrambles a contour that is not star-shaped about its centroid, as the cuts
next to a bifurcation are.
"""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from ...geometry.caps import plane_basis


def plane_basis_along(t, reference=(0.0, 0.0, 1.0)):
    """``(e1, e2)`` spanning the plane orthogonal to the unit vector ``t``; ``e1`` is the projection
    of ``reference`` (+z; a fixed axis when ``t`` is along it), so neighbouring cuts and rings share
    their start direction.

    Parameters
    ----------
    t : (3,) float
    reference : (3,) float

    Returns
    -------
    e1, e2 : (3,) float
    """
    t = np.asarray(t, float)
    ref = np.asarray(reference, float)
    e1 = ref - (ref @ t) * t
    if np.linalg.norm(e1) < 1e-6:
        return plane_basis(t)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(t, e1)


class FaceIndex:
    """Faces near a point: a KD-tree of face centroids, searched with the largest face's
    circumradius added, so long thin triangles (a CAD cylinder's) are found too.

    Parameters
    ----------
    mesh : trimesh.Trimesh
    """

    def __init__(self, mesh: trimesh.Trimesh):
        from scipy.spatial import cKDTree

        tri = np.asarray(mesh.vertices)[np.asarray(mesh.faces)]
        self.centroids = tri.mean(axis=1)
        self.extent = np.linalg.norm(tri - self.centroids[:, None], axis=2).max(axis=1)
        self.reach = float(self.extent.max()) if len(tri) else 0.0
        self.tree = cKDTree(self.centroids)

    def faces_near(self, point, radius: float) -> np.ndarray:
        """Indices (sorted) of the faces that may come within ``radius`` of ``point``.

        Parameters
        ----------
        point : (3,) float
        radius : float

        Returns
        -------
        (k,) int64
        """
        idx = np.asarray(self.tree.query_ball_point(point, radius + self.reach), dtype=np.int64)
        d = np.linalg.norm(self.centroids[idx] - point, axis=1)
        return np.sort(idx[d <= radius + self.extent[idx]])


def cross_section(mesh, kd, center, tangent, r_guess, params):
    """The contour of the plane cut through ``center`` orthogonal to ``tangent``, or None.

    Parameters
    ----------
    mesh : trimesh.Trimesh
    kd : FaceIndex
        Of ``mesh`` (only faces within ``3 r_guess`` of ``center`` are cut).
    center, tangent : (3,) float
    r_guess : float
        The local radius.
    params : ExtractParams
        ``outlier_mad``, ``outlier_floor`` and ``ring_points``. The scaled MAD is at least
        ``outlier_floor`` times the median radius, so that a smooth, slightly oval contour keeps all
        its points: with the MAD alone, a clean cut of P1 seed 13's parent (radii 1.47 to 1.58 about
        its centre) lost a quarter of its loop, which the resampling bridged by a chord 0.47 inside
        the wall.

    Returns
    -------
    (ring_points, 3) float or None
        The component closest to ``center``, ordered by angle, radial outliers removed, resampled
        at equal arc length.
    """
    idx = kd.faces_near(center, 3.0 * r_guess)
    if len(idx) < 3:
        return None
    sub = trimesh.Trimesh(mesh.vertices, mesh.faces[idx], process=False)
    seg = trimesh.intersections.mesh_plane(sub, tangent, center)
    if len(seg) < 3:
        return None
    # connected components of the segments (shared end points)
    ends = seg.reshape(-1, 3)
    key = np.round(ends / (1e-7 * r_guess)).astype(np.int64)
    _, inv = np.unique(key, axis=0, return_inverse=True)
    inv = inv.reshape(-1, 2)
    m = int(inv.max()) + 1
    k, lab = connected_components(coo_matrix((np.ones(len(inv)), (inv[:, 0], inv[:, 1])), shape=(m, m)),
                                  directed=False)
    pts_of = [ends.reshape(-1, 2, 3)[lab[inv[:, 0]] == c].reshape(-1, 3) for c in range(k)]
    dist = [np.linalg.norm(p.mean(axis=0) - center) for p in pts_of]
    best = int(np.argmin(dist))
    xyz = np.zeros((m, 3))
    xyz[inv.reshape(-1)] = ends
    loop = walk_loop(inv[lab[inv[:, 0]] == best])
    e1, e2 = plane_basis_along(tangent)
    if loop is not None:  # the contour in its own order, counter-clockwise in (e1, e2)
        p = xyz[loop]
        rel = p - p.mean(axis=0)
        x, y = rel @ e1, rel @ e2
        if (x * np.roll(y, -1) - np.roll(x, -1) * y).sum() < 0:
            p = p[::-1]
            rel = rel[::-1]
        p = np.roll(p, -int(np.argmin(np.arctan2(rel @ e2, rel @ e1))), axis=0)
    else:  # not one simple loop (a cut through a vertex, an open piece): order by angle
        p = pts_of[best]
        p = p[np.unique(np.round(p / (1e-7 * r_guess)).astype(np.int64), axis=0, return_index=True)[1]]
        rel = p - p.mean(axis=0)
        p = p[np.argsort(np.arctan2(rel @ e2, rel @ e1), kind="stable")]
    if len(p) < 6:
        return None
    c = p.mean(axis=0)
    rad = np.linalg.norm(p - c, axis=1)
    med = np.median(rad)
    mad = max(1.4826 * np.median(np.abs(rad - med)), params.outlier_floor * med) + 1e-3 * med
    p = p[np.abs(rad - med) <= params.outlier_mad * mad]
    if len(p) < 6:
        return None
    return resample_closed(p, params.ring_points)


def walk_loop(segments) -> np.ndarray | None:
    """The vertex order of a closed polygon given as unordered segments, or None unless the
    segments form exactly one simple loop (every vertex on two segments).

    Hand-written rather than a graph library call: the walk is also the check that the cut is
    one simple loop, and it runs for every node of every tree.

    Parameters
    ----------
    segments : (k, 2) int
        Vertex ids of each segment (degenerate and repeated segments are ignored).

    Returns
    -------
    (m,) int or None
        The ids in loop order, starting at the smallest id.
    """
    s = np.asarray(segments, np.int64).reshape(-1, 2)
    s = s[s[:, 0] != s[:, 1]]
    if len(s) < 3:
        return None
    s = np.unique(np.sort(s, axis=1), axis=0)
    ids, deg = np.unique(s, return_counts=True)
    if np.any(deg != 2) or len(ids) != len(s):
        return None
    nbr: dict = {}
    for a, b in s.tolist():
        nbr.setdefault(a, []).append(b)
        nbr.setdefault(b, []).append(a)
    start = int(ids[0])
    order, prev, cur = [start], -1, start
    while True:
        a, b = nbr[cur]
        nxt = b if a == prev else a
        if nxt == start:
            break
        order.append(nxt)
        prev, cur = cur, nxt
        if len(order) > len(ids):
            return None
    return np.asarray(order) if len(order) == len(ids) else None


def resample_closed(p, n):
    """Points at equal arc length along a closed polygon.

    Parameters
    ----------
    p : (m, 3) float
    n : int

    Returns
    -------
    (n, 3) float
    """
    q = np.vstack([p, p[:1]])
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=1))]
    u = np.arange(n) / n * s[-1]
    return np.stack([np.interp(u, s, q[:, d]) for d in range(3)], axis=1)


def area_centroid(p, tangent):
    """Area centroid of a closed planar polygon and its area.

    Parameters
    ----------
    p : (m, 3) float
        The polygon.
    tangent : (3,) float
        Its plane's normal.

    Returns
    -------
    centroid : (3,) float
    area : float
    """
    e1, e2 = plane_basis_along(tangent)
    o = p.mean(axis=0)
    x, y = (p - o) @ e1, (p - o) @ e2
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    A = cross.sum() / 2.0
    if abs(A) < 1e-12:
        return o, 0.0
    cx = ((x + xn) * cross).sum() / (6 * A)
    cy = ((y + yn) * cross).sum() / (6 * A)
    return o + cx * e1 + cy * e2, abs(A)



def chain_outliers(radius, ratio: float, k: int = 2):
    """Rings along one chain that disagree with their neighbours: a ring whose area-equivalent radius
    is more than ``ratio`` times above, or below, the medians of up to ``k`` rings on *both* sides
    (a spike; a step, where the vessel narrows, is off one side only), or a missing one (NaN). The
    neighbours are the nearest valid rings, missing ones skipped: two failed cuts in a row before an
    opening (the plane there crosses the opening's rim) still get a reference, where a window of
    ``k`` positions held one valid ring and left the node to the distance transform, which shrinks
    towards the opening (IntrA AN120-8: 0.63 between rings of 1.61 and an opening of 2.1).

    On the extracted IntrA segments 1.8 % of the chain rings are more than twice or less than half
    their neighbours' median (a cut that takes in a slit of a touching vessel, or a failed cut whose
    circle took a distance-transform radius from a skeleton voxel off the axis); on P1 vessels and
    procedural trees none is more than 1.19 times off.

    Parameters
    ----------
    radius : (m,) float
        Area-equivalent radius of each ring in chain order, NaN where the cut failed.
    ratio : float
        At least 1.
    k : int
        Neighbours on each side.

    Returns
    -------
    reference : (m,) float
        The median of the valid neighbours on both sides (NaN with fewer than two in the chain).
    outlier : (m,) bool
        Where a reference exists: missing, or a spike against both sides.
    """
    r = np.asarray(radius, float)
    m = len(r)
    ref = np.full(m, np.nan)
    off = np.zeros(m, bool)
    valid = np.flatnonzero(np.isfinite(r))
    for i in range(m):
        at = np.searchsorted(valid, i)  # the nearest valid rings on each side, missing ones skipped
        left, right = r[valid[max(at - k, 0):at]], r[valid[at + (at < len(valid) and valid[at] == i):][:k]]
        if len(left) + len(right) < 2:
            continue
        ref[i] = float(np.median(np.r_[left, right]))
        if not np.isfinite(r[i]):
            off[i] = True
        elif len(left) and len(right):
            lo, hi = sorted((float(np.median(left)), float(np.median(right))))
            off[i] = r[i] > ratio * hi or r[i] < lo / ratio
    return ref, off


def ring_agrees(ring, tangent, node, r_ref: float, ratio: float) -> bool:
    """Whether a cut ring fits a reference radius: its area-equivalent radius within ``ratio`` of
    ``r_ref``, its centroid within ``(ratio - 1) r_ref`` of the node and no point further than
    ``ratio ** 2 r_ref`` (a cut that takes in a neighbour's lumen is too large, off the node or
    elongated).

    Parameters
    ----------
    ring : (m, 3) float
    tangent : (3,) float
        The cut plane's normal.
    node : (3,) float
    r_ref, ratio : float

    Returns
    -------
    bool
    """
    ctr, area = area_centroid(ring, tangent)
    r_eq = np.sqrt(area / np.pi)
    return bool(1 / ratio <= r_eq / r_ref <= ratio and np.linalg.norm(ctr - node) <= (ratio - 1) * r_ref
                and np.linalg.norm(ring - node, axis=1).max() <= ratio ** 2 * r_ref)


def chain_consistency(chains, extensions, rings, kind, keep, ring_override, node_tangent, params, report, recut,
                       positions):
    """Step 5's check along the chains (outside junction zones, with the nodes an end was extended
    by, but not the new end itself): a ring missing or more than ``chain_ring_ratio`` off the median
    of its neighbours (:func:`synva_lite.trees.extraction.sections.chain_outliers`) is cut again with that
    median as the radius guess; the new cut is kept if it agrees with the median and lies on the
    node, else the ring is dropped. Returns ``{node: median}`` for the rings examined (the circle
    that replaces a dropped ring takes that radius)."""
    q = params.chain_ring_ratio
    if not q:
        return {}
    flagged = {}
    for a, b, ids, _, zone in chains:
        seq = [i for i, z in zip(ids[1:-1], zone[1:-1]) if not z]
        seq = extensions.get(a, [])[:0:-1][1:] + ([a] if a in extensions else []) + seq
        seq += ([b] if b in extensions else []) + extensions.get(b, [])[1:-1]
        inner = [i for i in seq if keep[i] and kind[i] == "chain" and i not in ring_override]
        r_eq = [np.sqrt(area_centroid(rings[i], node_tangent(i))[1] / np.pi) if rings[i] is not None else np.nan
                for i in inner]
        ref, off = chain_outliers(r_eq, q)
        flagged.update((i, float(r0)) for i, r0, bad in zip(inner, ref, off) if bad)
    for i, r0 in flagged.items():
        c = recut(i, r0)
        ok = c is not None and ring_agrees(c, node_tangent(i), positions[i], r0, q)
        rings[i] = c if ok else None
        key = "chain_rings_recut" if ok else "chain_rings_replaced"
        report[key] = report.get(key, 0) + 1
    return flagged


__all__ = ["FaceIndex", "cross_section", "area_centroid", "resample_closed", "plane_basis_along", "walk_loop",
           "chain_outliers", "ring_agrees"]
