"""Thirteen geometry features per vessel tree, the vectors MMD, COV and 1-NNA compare.

A *node chain* is a maximal run of edges between two event nodes of the tree (the root,
two-child nodes, leaves); a *branch* is an edge of the graph reduced to ends and junctions.

=====  ======================  ==============================================================
 #     name                    definition
=====  ======================  ==============================================================
 0     total_length            sum of edge lengths
 1     mean_branch_length      total length / number of branches between ends and junctions
 2     radius_mean             mean node radius (ring mean radius)
 3     radius_std              standard deviation of the node radii
 4     radius_max              largest node radius
 5     radius_min              smallest node radius
 6     bifurcation_angle       mean angle (degrees) between the two daughter directions at bifurcations
 7     murray_deviation        mean ``|r_p^3 - r_1^3 - r_2^3| / r_p^3`` at bifurcations (0: Murray's law)
 8     tapering                mean over node chains of ``(r_start - r_end) / (r_start * length)``
 9     symmetry                mean ``min(r_1, r_2) / max(r_1, r_2)`` of the daughters at bifurcations
 10    span                    bounding-box diagonal of the node positions
 11    compactness             span / total length
 12    tortuosity              mean node-chain arc length over chord length
=====  ======================  ==============================================================

A *bifurcation* is a junction of the centerline graph: a node (with its zero-length copies from
binarisation) where three or more branches meet. The root, at the midpoint of the longest path,
usually just continues one vessel in both directions and is then no bifurcation. Directions and
radii are taken one node into each branch; the widest is the parent ``p``, the next two the
daughters ``1, 2``, whatever the tree's direction. Trees without
bifurcations get angle 0, Murray deviation 0 and symmetry 1.
"""

from __future__ import annotations

import numpy as np

from .rings import N_FREE, plane_frame
from .tree import VesselTree

FEATURE_NAMES = ("total_length", "mean_branch_length", "radius_mean", "radius_std", "radius_max", "radius_min",
                 "bifurcation_angle", "murray_deviation", "tapering", "symmetry", "span", "compactness",
                 "tortuosity")


def _branches(tree: VesselTree) -> list[list[int]]:
    """Node chains from an event node to the next event node (inclusive)."""
    k = tree.child_count
    kids = [[] for _ in range(len(tree))]
    for i in range(1, len(tree)):
        kids[tree.parent[i]].append(i)
    out = []
    for s in [0] + [int(i) for i in np.flatnonzero(k == 2) if i != 0]:
        for c in kids[s]:
            chain = [s, c]
            while k[chain[-1]] == 1:
                chain.append(kids[chain[-1]][0])
            out.append(chain)
    return out


def tree_features(tree: VesselTree) -> np.ndarray:
    """The 13 features of the module table.

    Parameters
    ----------
    tree : VesselTree

    Returns
    -------
    (13,) float
    """
    p = tree.position
    r = tree.radii
    e = tree.edges
    total = float(np.linalg.norm(p[e[:, 1]] - p[e[:, 0]], axis=1).sum()) if len(e) else 0.0
    branches = _branches(tree)
    angles, murray, sym = [], [], []
    junctions = tree.junctions()
    for junction, nbrs in junctions:
        # orientation-free: of the branches meeting here the widest is the parent vessel, the next
        # two the daughters (the tree's root, at the longest path's midpoint, need not sit upstream)
        order = sorted(nbrs, key=lambda j: (-r[j], j))
        rp, (c1, c2) = r[order[0]], order[1:3]
        d1, d2 = p[c1] - p[junction], p[c2] - p[junction]
        cosang = d1 @ d2 / max(np.linalg.norm(d1) * np.linalg.norm(d2), 1e-12)
        angles.append(np.degrees(np.arccos(np.clip(cosang, -1, 1))))
        murray.append(abs(rp ** 3 - r[c1] ** 3 - r[c2] ** 3) / max(rp ** 3, 1e-12))
        sym.append(min(r[c1], r[c2]) / max(r[c1], r[c2], 1e-12))
    taper, tort = [], []
    for ch in branches:
        q = p[ch]
        arc = float(np.linalg.norm(np.diff(q, axis=0), axis=1).sum())
        chord = float(np.linalg.norm(q[-1] - q[0]))
        if arc > 0:
            taper.append((r[ch[0]] - r[ch[-1]]) / max(r[ch[0]] * arc, 1e-12))
            tort.append(arc / max(chord, 1e-12))
    n_leaves = int((tree.child_count == 0).sum()) + int(tree.child_count[0] == 1)  # a single-child root is an end
    n_branches = max(n_leaves + len(junctions) - 1, 1)  # edges of the graph reduced to ends and junctions
    span = float(np.linalg.norm(p.max(axis=0) - p.min(axis=0)))
    return np.array([
        total, total / n_branches, r.mean(), r.std(), r.max(), r.min(),
        np.mean(angles) if angles else 0.0, np.mean(murray) if murray else 0.0, np.mean(taper) if taper else 0.0,
        np.mean(sym) if sym else 1.0, span, span / total if total > 0 else 0.0, np.mean(tort) if tort else 1.0,
    ], dtype=float)


def ring_alignment(tree: VesselTree) -> np.ndarray:
    """How squarely each ring sits on the centerline: ``|cos|`` of the angle between the ring's plane
    normal and the edge into its node (1: the ring is perpendicular to the vessel, as a cross-section
    is; a randomly oriented ring gives 0.5 on average). Not one of the 13 features: they are all read
    off positions and radii, so they do not see a ring that lies tilted in the vessel.

    Parameters
    ----------
    tree : VesselTree

    Returns
    -------
    (m,) float
        One value per non-root node with an edge of non-zero length (zero-length edges from
        binarisation have no direction).
    """
    out = []
    for i in range(1, len(tree)):
        d = tree.position[i] - tree.position[tree.parent[i]]
        n = np.linalg.norm(d)
        if n > 1e-9:
            out.append(abs(float(plane_frame(tree.control[i][:N_FREE])[3] @ d)) / n)
    return np.asarray(out, dtype=float)


def segment_pair_distance(a0, a1, b0, b1, *, params: bool = False):
    """Shortest distances between segments ``a0[k] a1[k]`` and ``b0[k] b1[k]`` (row by row).

    The closed form of Ericson, *Real-Time Collision Detection*, section 5.1.9 (closest points of two
    segments, with the degenerate point-segment cases), vectorised: a library call per pair (for
    example a collision library) would cost a Python round trip for each of the up to 10^5 pairs of
    a tree. Tested against dense sampling of both segments.

    Parameters
    ----------
    a0, a1, b0, b1 : (k, 3) float
    params : bool
        Also return the closest points' parameters ``s`` on ``a`` and ``t`` on ``b`` (in [0, 1]).

    Returns
    -------
    (k,) float, or ((k,) float, (k,) float, (k,) float) with ``params``
    """
    a0, a1, b0, b1 = (np.asarray(x, float) for x in (a0, a1, b0, b1))
    d1, d2, r = a1 - a0, b1 - b0, a0 - b0
    a = np.einsum("ij,ij->i", d1, d1)
    e = np.einsum("ij,ij->i", d2, d2)
    f = np.einsum("ij,ij->i", d2, r)
    c = np.einsum("ij,ij->i", d1, r)
    b = np.einsum("ij,ij->i", d1, d2)
    tiny = 1e-300
    denom = a * e - b * b
    # s on the first segment: from the infinite lines when they are not parallel, else 0
    s = np.where(denom > 1e-12 * np.maximum(a * e, tiny), (b * f - c * e) / np.maximum(denom, tiny), 0.0)
    s = np.where(a > tiny, np.clip(s, 0.0, 1.0), 0.0)
    t = np.where(e > tiny, (b * s + f) / np.maximum(e, tiny), 0.0)
    # t outside [0, 1]: clamp it and recompute s for the clamped t
    lo, hi = t < 0.0, t > 1.0
    t = np.clip(t, 0.0, 1.0)
    # a point for a second segment (t = 0) is the same case as t clamped below
    lo |= e <= tiny
    s = np.where(lo & (a > tiny), np.clip(-c / np.maximum(a, tiny), 0.0, 1.0), s)
    s = np.where(hi & (a > tiny), np.clip((b - c) / np.maximum(a, tiny), 0.0, 1.0), s)
    diff = (a0 + s[:, None] * d1) - (b0 + t[:, None] * d2)
    dist = np.sqrt(np.einsum("ij,ij->i", diff, diff))
    return (dist, s, t) if params else dist


def branch_contacts(tree: VesselTree, *, reach: float = 2.0, depth: float = 0.9) -> np.ndarray:
    """Pairs of edges where the vessel meets itself: branches that cross, or a chain that loops back.

    Edge ``i`` runs from ``parent[i]`` to node ``i``; its tube has the larger radius of its two
    rings. Two edges *touch* when their tubes overlap: the centerline segments come closer than the
    sum of the radii, and, next to an open end, where the vessel is cut flat rather than rounded,
    the overlap lies on the vessel's side of the end plane. They are *near* when the path between
    them along the tree is shorter than ``reach`` times that sum (neighbouring edges and the
    daughters next to a junction always overlap).

    A touching pair that is not near closes a loop: the tree path between the two edges plus the
    contact. The loop is harmless when the contact can be slid back along the path to near edges
    through touching pairs only (two daughters that leave a junction at a narrow angle and stay
    fused for a while, a real vessel's common case); otherwise the union of the tubes has a handle
    (genus > 0), which :func:`synva_lite.trees.to_mesh` rejects. The slide is a connected-component
    search in the square of (edge, edge) positions along the path, 8-connected
    (:func:`scipy.ndimage.label`). A generator can redraw such a tree before the costly meshing.
    Not one of the 13 features, which cannot see it.

    Parameters
    ----------
    tree : VesselTree
    reach : float
        Tree-path length, in sums of radii, within which touching edges are neighbours.
    depth : float
        A contact counts when the segments come closer than ``depth`` times the sum of the radii
        (the slide may pass through any touching pair). Lighter touches went either way in the
        meshing: of 40 V1 draws and the 151 IntrA trees, 7 of the 10 trees whose contacts all lay
        between 0.9 and 1.0 meshed as genus 0, and 3 of the 21 with deeper ones.

    Returns
    -------
    (k, 2) int
        Node indices ``(i, j)``, ``i < j``, of the edges whose contact closes a handle.
    """
    from scipy import ndimage
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import shortest_path

    from ...errors import check_range

    check_range("reach", reach, 0.0)
    check_range("depth", depth, 0.0, 1.0, lo_open=True)
    n = len(tree)
    if n < 3:
        return np.zeros((0, 2), np.int64)
    p = tree.position
    r = tree.radii
    parent = np.asarray(tree.parent)
    child = np.arange(1, n)
    par = parent[1:]
    m = n - 1  # edge e joins par[e] and child[e] = e + 1
    length = np.linalg.norm(p[child] - p[par], axis=1)
    # tree-path lengths between nodes; zero-length edges (binarisation) get a tiny weight so that
    # the sparse graph keeps them
    geo = shortest_path(coo_matrix((np.maximum(length, 1e-12), (par, child)), shape=(n, n)),
                        method="D", directed=False)
    rad = np.maximum(r[child], r[par])
    i, j = np.triu_indices(m, k=1)
    gap = np.min([geo[x, y] for x in (par[i], child[i]) for y in (par[j], child[j])], axis=0)
    both = rad[i] + rad[j]
    d, si, tj = segment_pair_distance(p[par[i]], p[child[i]], p[par[j]], p[child[j]], params=True)
    hit = d < both
    # a vessel end is cut flat at its node, while the capsules of its last edges reach up to a
    # radius beyond it: for a hit next to an end, the two capsules must share a point on the inner
    # side of the end planes of both edges (a convex feasibility problem: cyclic projections)
    ends = [int(x) for x in np.flatnonzero(tree.child_count == 0)] + ([0] if tree.child_count[0] == 1 else [])
    own = np.full(m, -1)
    if ends:
        g_end = np.minimum(geo[np.ix_(par, ends)], geo[np.ix_(child, ends)])  # (m, ends)
        k = np.argmin(g_end, axis=1)
        close = g_end[np.arange(m), k] <= 2.0 * rad
        own[close] = np.asarray(ends)[k[close]]
    cut = np.flatnonzero(hit & ((own[i] >= 0) | (own[j] >= 0)))
    if len(cut):
        tau = np.zeros((n, 3))
        for e_ in set(own[own >= 0].tolist()):
            v = p[e_] - p[int(tree.parent[e_]) if e_ != 0 else 1]
            tau[e_] = v / max(float(np.linalg.norm(v)), 1e-300)
        hit[cut] = _capsules_meet_inside(
            [(p[par[x[cut]]], p[child[x[cut]]], rad[x[cut]]) for x in (i, j)],
            [(p[own[x[cut]]], tau[own[x[cut]]] * (own[x[cut]] >= 0)[:, None]) for x in (i, j)],
            si[cut], tj[cut])
    touch = np.eye(m, dtype=bool)
    near = np.eye(m, dtype=bool)
    touch[i, j] = touch[j, i] = hit
    deep = np.zeros((m, m), dtype=bool)
    deep[i, j] = hit & (d < depth * both)
    near[i, j] = near[j, i] = gap <= reach * both
    level = np.asarray(tree.depth)
    out = []
    eight = np.ones((3, 3), bool)
    for a, b in zip(*np.nonzero(deep & ~near)):
        path = _edge_path(int(a) + 1, int(b) + 1, parent, level) - 1
        ok = touch[np.ix_(path, path)] | near[np.ix_(path, path)]
        lab, _ = ndimage.label(ok, structure=eight)
        if not (near[np.ix_(path, path)] & (lab == lab[0, -1])).any():
            out.append((int(a) + 1, int(b) + 1))
    return np.asarray(out, dtype=np.int64).reshape(-1, 2)


def _capsules_meet_inside(capsules, planes, s, t, *, iterations: int = 200) -> np.ndarray:
    """Whether two capsules share a point behind two planes, pair by pair.

    Cyclic projections onto the four convex sets (two capsules, two half-spaces ``(x - o) . n <= 0``;
    ``n = 0`` switches a plane off) converge to a common point when there is one (von Neumann /
    Bregman); started from the capsules' meeting point. Vectorised over pairs.

    Parameters
    ----------
    capsules : two tuples (a (k, 3), b (k, 3), radius (k,))
    planes : two tuples (origin (k, 3), normal (k, 3))
    s, t : (k,) float
        Closest-point parameters of the two segments (the start).

    Returns
    -------
    (k,) bool
    """
    (a0, a1, ra), (b0, b1, rb) = capsules
    qa = a0 + s[:, None] * (a1 - a0)
    qb = b0 + t[:, None] * (b1 - b0)
    x = qa + (qb - qa) * (ra / (ra + rb))[:, None]

    def onto_capsule(x, a, b, r):
        ab = b - a
        u = np.clip(np.einsum("ij,ij->i", x - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300), 0, 1)
        c = a + u[:, None] * ab
        d = np.linalg.norm(x - c, axis=1)
        return np.where((d > r)[:, None], c + (x - c) * (r / np.maximum(d, 1e-300))[:, None], x), d - r

    tol = 1e-6 * np.minimum(ra, rb)
    for _ in range(iterations):
        worst = np.zeros(len(x))
        for a, b, r in capsules:
            x, over = onto_capsule(x, a, b, r)
            worst = np.maximum(worst, over)
        for o, nrm in planes:
            h = np.einsum("ij,ij->i", x - o, nrm)
            x = x - np.maximum(h, 0.0)[:, None] * nrm
            worst = np.maximum(worst, h)
        if np.all(worst <= tol):
            break
    _, over_a = onto_capsule(x, a0, a1, ra)
    _, over_b = onto_capsule(x, b0, b1, rb)
    return (over_a <= 1e-3 * ra) & (over_b <= 1e-3 * rb)


def _edge_path(a: int, b: int, parent: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """The edges (by child node) met walking the tree from edge ``a`` to edge ``b``, both included."""
    up_a, up_b = [a], [b]
    while up_a[-1] != up_b[-1]:
        if depth[up_a[-1]] >= depth[up_b[-1]]:
            up_a.append(int(parent[up_a[-1]]))
        else:
            up_b.append(int(parent[up_b[-1]]))
    lca = up_a[-1]
    first = [a] if lca == a else []
    last = [b] if lca == b else []
    return np.asarray(first + up_a[:-1] + up_b[:-1][::-1] + last, dtype=np.int64)


__all__ = ["tree_features", "FEATURE_NAMES", "ring_alignment", "branch_contacts", "segment_pair_distance"]
