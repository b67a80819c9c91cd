"""The nodes next to bifurcation points, from the branches' reliable nodes (a step of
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


def fit_junctions(positions, chains, deg2, radius, n_fit: int, report: dict) -> None:
    """Junction-zone nodes from each branch's reliable nodes; the bifurcation point stays at the
    skeleton's junction node.

    Near a junction the skeleton (the medial axis of the union of the branches) leaves the branches'
    centerlines, and the branches of P1 and of the procedural trees curve there. A quadratic in arc
    length (from the skeleton's junction node) is fitted to each incident branch's first
    ``n_fit`` reliable nodes (a line where those nodes span less than the distance to
    extrapolate); each zone node lies on its branch's curve plus a shift that is the junction
    node's offset from the curve at arc length 0, decays as ``(1 - u) ** 2`` and meets the first
    reliable node (``u`` the node's arc length over the first reliable node's).

    The bifurcation point is not refitted. Moving it to the mean of the curves' values at arc
    length 0 (extrapolated over up to two radii from the reliable nodes, which curve) put it closer
    to the true point in the median (0.40 against 0.47 thinnest radii on the 20 benchmark trees) but
    left the zone nodes inconsistent with the surface: the round-trip Hausdorff distance
    (``benchmarks/bench_trees.py``) was median 0.31 local radii, 9 of 20 trees within 0.3, against
    0.24 and 14 of 20 with the skeleton's point (P1 vessels 17 and 19 of 20; all 50: 42 and 48).
    The price is on real data: 133 of the 151 IntrA segments re-mesh as one genus-0 surface, against
    136 with the refitted point (three more reconstructions with a handle next to a junction).

    Parameters
    ----------
    positions : (n, 3) float
        Node positions, changed in place (junction-zone nodes).
    chains : list of (a, b, ids, q, zone)
        Per branch of :func:`synva_lite.trees.extract.from_mesh`: its end nodes, node ids, arc
        lengths and junction-zone mask.
    deg2 : (m,) int
        Degree of each event node (3 or more: a junction).
    radius : sequence of float
        Distance-transform radius per node.
    n_fit : int
        Reliable nodes per branch to fit.
    report : dict
        Counts ``zone_nodes_refitted``.
    """
    polyval = np.polynomial.polynomial.polyval
    for j, items in _branch_fits(chains, deg2, n_fit).items():
        for seq, qs, rel in items:
            s_rel = np.asarray([qs[k] for k in rel])
            # a quadratic only where the nodes span at least the distance it is extrapolated over
            deg = min(2 if s_rel[-1] - s_rel[0] >= s_rel[0] else 1, len(rel) - 1)
            k1 = rel[0]
            s1 = qs[k1]
            if deg:  # the curve's offsets from the junction node and the first reliable node
                c = np.polynomial.polynomial.polyfit(s_rel, positions[[seq[k] for k in rel]], deg)
                a0 = positions[j] - polyval(0.0, c)
                a1 = positions[seq[k1]] - polyval(s1, c)
            for k in range(1, k1):
                u = qs[k] / s1
                if not deg:
                    positions[seq[k]] = (1 - u) * positions[j] + u * positions[seq[k1]]
                else:
                    positions[seq[k]] = polyval(qs[k], c) + (1 - u) ** 2 * a0 + u * a1
                report["zone_nodes_refitted"] = report.get("zone_nodes_refitted", 0) + 1


__all__ = ["fit_junctions"]
