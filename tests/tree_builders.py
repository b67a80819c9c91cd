"""Small trees built from polylines, shared by the tree tests."""

from __future__ import annotations

import numpy as np

from synva_lite.trees.extraction.build import circle_ring, tree_from_graph


def tube_tree(polylines, radius=1.0):
    """A tree of circular tubes; every polyline starts at the shared first node. ``radius`` is one
    number, or one per polyline (the shared node takes the first polyline's)."""
    radii = np.broadcast_to(np.asarray(radius, float), (len(polylines),))
    first = np.asarray(polylines[0], float)
    pos, edges, tan, rad = [first[0]], [], [first[1] - first[0]], [radii[0]]  # the shared ring square to the first
    for pl, r in zip(polylines, radii):
        prev = 0
        for q in np.asarray(pl, float)[1:]:
            pos.append(q)
            tan.append(q - pos[prev])
            rad.append(r)
            edges.append((prev, len(pos) - 1))
            prev = len(pos) - 1
    rings = [circle_ring(p, d, r, 16) for p, d, r in zip(pos, tan, rad)]
    return tree_from_graph(np.array(pos), edges, rings)


def line(a, b, step=0.5):
    """Points from ``a`` to ``b`` at most ``step`` apart."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    k = max(int(np.ceil(np.linalg.norm(b - a) / step)), 1)
    return a + np.linspace(0, 1, k + 1)[:, None] * (b - a)
