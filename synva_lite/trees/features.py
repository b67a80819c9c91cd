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


def _junctions(tree: VesselTree) -> list[tuple[int, list[int]]]:
    """Graph junctions: groups of nodes joined by zero-length edges (a binarised node and its copies)
    with three or more incident branches; returns ``(representative node, neighbour nodes)``."""
    n = len(tree)
    p = tree.position
    group = np.arange(n)
    for c in range(1, n):  # pre-order: a parent's group is settled before its children
        if np.linalg.norm(p[c] - p[tree.parent[c]]) <= 1e-12:
            group[c] = group[tree.parent[c]]
    nbrs: dict[int, list[int]] = {}
    for c in range(1, n):
        a, b = int(group[tree.parent[c]]), int(group[c])
        if a != b:
            nbrs.setdefault(a, []).append(c)
            nbrs.setdefault(b, []).append(int(tree.parent[c]))
    return [(g, sorted(set(v))) for g, v in sorted(nbrs.items()) if len(set(v)) >= 3]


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
    junctions = _junctions(tree)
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


__all__ = ["tree_features", "FEATURE_NAMES", "ring_alignment"]
