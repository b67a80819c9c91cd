"""Bifurcation points and the nodes next to them, from the branches' reliable nodes (a step of
:func:`synva_lite.trees.extract.from_mesh`)."""

from __future__ import annotations

import numpy as np


def _branch_fits(chains, deg2, n_fit: int):
    """Per junction, for each incident branch: its node ids from the junction outwards, their arc
    lengths from the junction, and the indices (into both) of its first reliable nodes (outside the
    junction zone)."""
    out = {}
    for a, b, ids, q, zone in chains:
        for end, seq, qs, zs in ((a, ids, q, zone), (b, ids[::-1], q[-1] - q[::-1], zone[::-1])):
            if deg2[end] < 3:
                continue
            rel = [k for k in range(1, len(seq) - 1) if not zs[k]][:n_fit]
            if not rel:
                continue
            out.setdefault(end, []).append((seq, qs, rel))
    return out


def fit_junctions(positions, chains, deg2, radius, n_fit: int, report: dict, *, refit_point: bool = True) -> None:
    """Bifurcation points and junction-zone nodes from each branch's reliable nodes.

    Near a junction the skeleton (the medial axis of the union of the branches) leaves the branches'
    centerlines, and the branches of P1 and of the procedural trees curve there. A quadratic in arc
    length (from the skeleton's junction node) is fitted to each incident branch's first
    ``n_fit`` reliable nodes (a line where those nodes span less than the distance to
    extrapolate); the bifurcation point is the mean of the curves' values at arc length 0, and each
    zone node lies on its branch's curve plus a shift that is the bifurcation point's offset at the
    junction, decays as ``(1 - u) ** 2`` and meets the first reliable node (``u`` the node's arc
    length over the first reliable node's). Measured on the 20 benchmark trees
    (``benchmarks/bench_trees.py``): straight lines through the first two reliable nodes and a
    quadratic Bezier for the zone nodes gave a round-trip Hausdorff distance of median 0.57 local
    radii (5 of 20 within 0.3); these curves give 0.31 (9 of 20). The bifurcation points themselves
    stay about 0.4 child radii from the true ones (median) either way.

    ``refit_point=False`` keeps the skeleton's junction node as the bifurcation point (the zone
    nodes still follow the curves, shifted to meet it). On the benchmark sets that gives the closer
    round trip: Hausdorff within 0.3 local radii in 48 of 50 P1 vessels (42 refitted) and 14 of 20
    trees (9; median 0.24 against 0.31), as the curves, extrapolated over up to two radii, can miss
    a wide trunk's junction by half a radius where the skeleton's node does not (tree seed 18: 0.17
    against 0.51), although the refitted points are nearer the true ones in the median (0.40 against
    0.47 thinnest radii). It loses where the branches are straight and the skeleton's node is pulled
    into the junction: at a T junction (bar radius 1.2) the apex radius that editing measures reads
    1.36 against 1.26, and 133 of the 151 IntrA segments re-mesh as one genus-0 surface against 136.

    Parameters
    ----------
    positions : (n, 3) float
        Node positions, changed in place (bifurcation points and junction-zone nodes).
    chains : list of (a, b, ids, q, zone)
        Per branch of :func:`synva_lite.trees.extract.from_mesh`: its end nodes, node ids, arc
        lengths and junction-zone mask.
    deg2 : (m,) int
        Degree of each event node (3 or more: a junction).
    radius : sequence of float
        Distance-transform radius per node (a refitted point may move at most 2 of them).
    n_fit : int
        Reliable nodes per branch to fit.
    report : dict
        Counts ``junctions_refitted``.
    refit_point : bool
        Move the bifurcation point to the mean of the curves (else keep the skeleton's node).
    """
    fits = _branch_fits(chains, deg2, n_fit)
    curves = {}  # per junction: (seq, qs, rel, coefficients or None) of each incident branch
    for j, items in fits.items():
        curves[j] = []
        for seq, qs, rel in items:
            s_rel = np.asarray([qs[k] for k in rel])
            # a quadratic only where the nodes span at least the distance it is extrapolated over
            deg = min(2 if s_rel[-1] - s_rel[0] >= s_rel[0] else 1, len(rel) - 1)
            c = np.polynomial.polynomial.polyfit(s_rel, positions[[seq[k] for k in rel]], deg) if deg else None
            curves[j].append((seq, qs, rel, c))
        ends_ = [c[0] for _, _, _, c in curves[j] if c is not None]
        if refit_point and len(ends_) >= 2:
            x = np.mean(ends_, axis=0)
            if np.linalg.norm(x - positions[j]) <= 2.0 * radius[j]:
                positions[j] = x
                report["junctions_refitted"] = report.get("junctions_refitted", 0) + 1
    polyval = np.polynomial.polynomial.polyval
    for j, items in curves.items():
        for seq, qs, rel, c in items:
            k1 = rel[0]
            s1 = qs[k1]
            if c is not None:  # the curve's offsets from the bifurcation point and the first reliable node
                a0 = positions[j] - polyval(0.0, c)
                a1 = positions[seq[k1]] - polyval(s1, c)
            for k in range(1, k1):
                u = qs[k] / s1
                if c is None:
                    positions[seq[k]] = (1 - u) * positions[j] + u * positions[seq[k1]]
                else:
                    positions[seq[k]] = polyval(qs[k], c) + (1 - u) ** 2 * a0 + u * a1


__all__ = ["fit_junctions"]
