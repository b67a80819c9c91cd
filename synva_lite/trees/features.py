"""Thirteen geometry features per vessel tree, the vectors MMD, COV and 1-NNA compare.

A *branch* is a maximal chain of edges between two event nodes (the root, bifurcations, leaves).

=====  ======================  ==============================================================
 #     name                    definition
=====  ======================  ==============================================================
 0     total_length            sum of edge lengths
 1     mean_branch_length      total length / number of branches
 2     radius_mean             mean node radius (ring mean radius)
 3     radius_std              standard deviation of the node radii
 4     radius_max              largest node radius
 5     radius_min              smallest node radius
 6     bifurcation_angle       mean angle (degrees) between the two child directions at bifurcations
 7     murray_deviation        mean ``|r_p^3 - r_1^3 - r_2^3| / r_p^3`` at bifurcations (0: Murray's law)
 8     tapering                mean over branches of ``(r_start - r_end) / (r_start * length)``
 9     symmetry                mean ``min(r_1, r_2) / max(r_1, r_2)`` of the children at bifurcations
 10    span                    bounding-box diagonal of the node positions
 11    compactness             span / total length
 12    tortuosity              mean branch arc length over chord length
=====  ======================  ==============================================================

Child directions and radii at a bifurcation are taken one node into each child branch. Trees
without bifurcations get angle 0, Murray deviation 0 and symmetry 1.
"""

from __future__ import annotations

import numpy as np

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
    """The 13 features of the module table, as a (13,) float array."""
    p = tree.position
    r = tree.radii
    k = tree.child_count
    e = tree.edges
    total = float(np.linalg.norm(p[e[:, 1]] - p[e[:, 0]], axis=1).sum()) if len(e) else 0.0
    branches = _branches(tree)
    kids = [[] for _ in range(len(tree))]
    for i in range(1, len(tree)):
        kids[tree.parent[i]].append(i)
    angles, murray, sym = [], [], []
    for b in np.flatnonzero(k == 2):
        c1, c2 = kids[b]
        d1, d2 = p[c1] - p[b], p[c2] - p[b]
        cosang = d1 @ d2 / max(np.linalg.norm(d1) * np.linalg.norm(d2), 1e-12)
        angles.append(np.degrees(np.arccos(np.clip(cosang, -1, 1))))
        murray.append(abs(r[b] ** 3 - r[c1] ** 3 - r[c2] ** 3) / max(r[b] ** 3, 1e-12))
        sym.append(min(r[c1], r[c2]) / max(r[c1], r[c2], 1e-12))
    taper, tort = [], []
    for ch in branches:
        q = p[ch]
        arc = float(np.linalg.norm(np.diff(q, axis=0), axis=1).sum())
        chord = float(np.linalg.norm(q[-1] - q[0]))
        if arc > 0:
            taper.append((r[ch[0]] - r[ch[-1]]) / max(r[ch[0]] * arc, 1e-12))
            tort.append(arc / max(chord, 1e-12))
    span = float(np.linalg.norm(p.max(axis=0) - p.min(axis=0)))
    return np.array([
        total, total / max(len(branches), 1), r.mean(), r.std(), r.max(), r.min(),
        np.mean(angles) if angles else 0.0, np.mean(murray) if murray else 0.0, np.mean(taper) if taper else 0.0,
        np.mean(sym) if sym else 1.0, span, span / total if total > 0 else 0.0, np.mean(tort) if tort else 1.0,
    ], dtype=float)


__all__ = ["tree_features", "FEATURE_NAMES"]
