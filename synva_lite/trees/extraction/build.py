"""Spline trees from centerline graphs: resampling, the graph, the root, the pre-order (paper,
"Data Pre-processing": bifurcation points merged, nodes with more than two children binarised, the
root at the midpoint of the longest path, a pre-order traversal).

:func:`from_centerlines` builds the tree of a P1 vessel from its true centerlines and radii (the
ground truth the mesh-to-tree extraction is measured against); :func:`tree_from_graph` is the shared
step from any centerline graph with node positions and rings.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from ...errors import SynVAInputError
from ..representation.rings import fit_ring, plane_frame
from .sections import plane_basis_along
from ..representation.tree import VesselTree


def resample_polyline(points, spacing: float) -> np.ndarray:
    """Points at (about) equal arc-length ``spacing`` along a polyline, both ends kept.

    Parameters
    ----------
    points : (k, 3) float
    spacing : float

    Returns
    -------
    (m, 3) float
    """
    p = np.asarray(points, float)
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    s = np.r_[0.0, np.cumsum(seg)]
    if s[-1] <= 0:
        raise SynVAInputError("a branch of zero length")
    n = max(1, int(round(s[-1] / spacing)))
    q = np.linspace(0.0, s[-1], n + 1)
    return np.stack([np.interp(q, s, p[:, k]) for k in range(3)], axis=1)


def circle_ring(center, tangent, radius: float, n: int = 32, *, reference=(0.0, 0.0, 1.0)):
    """``n`` points of a circle of ``radius`` around ``center`` orthogonal to ``tangent``, starting at the
    direction of ``reference`` projected into the ring plane (so neighbouring rings start alike).

    Parameters
    ----------
    center, tangent : (3,) float
    radius : float
    n : int
    reference : (3,) float

    Returns
    -------
    (n, 3) float
    """
    t = np.asarray(tangent, float)
    e1, e2 = plane_basis_along(t / np.linalg.norm(t), reference)
    a = 2 * np.pi * np.arange(n) / n
    return np.asarray(center, float) + radius * (np.outer(np.cos(a), e1) + np.outer(np.sin(a), e2))


def tree_from_graph(positions, edges, rings, *, meta=None) -> VesselTree:
    """A rooted binary pre-order tree from an undirected centerline graph.

    Parameters
    ----------
    positions : (n, 3) float
    edges : (e, 2) int
        Undirected; the graph must be a tree (connected, ``e = n - 1``).
    rings : sequence of (m_i, 3) float
        Each node's ordered cross-section contour (absolute coordinates), fitted here.
    meta : dict, optional
        Stored as the tree's ``meta``.

    Returns
    -------
    VesselTree

    The root is the node nearest the midpoint (by length) of the longest shortest path; nodes with
    more than two children are binarised by inserting zero-length copies; children are visited in
    the order of their subtree's length (longest first), so the traversal is deterministic.
    """
    pos = np.asarray(positions, float)
    e = np.asarray(edges, np.int64).reshape(-1, 2)
    n = len(pos)
    if len(rings) != n:
        raise SynVAInputError(f"rings: one contour per node ({n}), got {len(rings)}")
    if len(e) != n - 1:
        raise SynVAInputError(f"edges: a tree of {n} nodes has {n - 1} edges, got {len(e)}")
    w = np.linalg.norm(pos[e[:, 0]] - pos[e[:, 1]], axis=1) + 1e-12
    G = coo_matrix((np.r_[w, w], (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])), shape=(n, n)).tocsr()
    d0 = dijkstra(G, indices=0)
    if not np.all(np.isfinite(d0)):
        raise SynVAInputError("edges: the graph is not connected")
    a = int(np.argmax(d0))
    da, pred = dijkstra(G, indices=a, return_predecessors=True)
    b = int(np.argmax(da))
    path = [b]
    while path[-1] != a:
        path.append(int(pred[path[-1]]))
    half = da[b] / 2.0
    root = min(path, key=lambda i: (abs(da[i] - half), i))
    dr, predr = dijkstra(G, indices=root, return_predecessors=True)
    children = [[] for _ in range(n)]
    for i in range(n):
        if i != root:
            children[int(predr[i])].append(i)
    # subtree lengths, for a deterministic child order
    order = np.argsort(-dr, kind="stable")
    sub = np.zeros(n)
    for i in order:
        if i != root:
            p = int(predr[i])
            sub[p] = max(sub[p], sub[i] + (dr[i] - dr[p]))
    fitted = [fit_ring(r, center=pos[i]) for i, r in enumerate(rings)]
    # binarise: a node with children c0, c1, c2, ... keeps c0 and a zero-length copy of itself that
    # takes the rest (repeated until every node has at most two children)
    source = list(range(n))  # node id (real or copy) -> graph node
    kids = {i: sorted(children[i], key=lambda c: (-(sub[c] + dr[c] - dr[i]), c)) for i in range(n)}
    for i in range(n):
        node = i
        while len(kids[node]) > 2:
            copy = len(source)
            source.append(source[node])
            kids[copy] = kids[node][1:]
            kids[node] = [kids[node][0], copy]
            node = copy
    out_parent, out_src = [], []
    stack = [(root, -1)]
    while stack:  # pre-order: a node, then its first child's subtree, then its second's
        node, par = stack.pop()
        out_parent.append(par)
        out_src.append(source[node])
        me = len(out_parent) - 1
        for c in reversed(kids[node]):
            stack.append((c, me))
    src = np.asarray(out_src)
    return VesselTree(parent=np.array(out_parent), position=pos[src],
                      control=np.array([fitted[k][0] for k in src]), knots=np.array([fitted[k][1] for k in src]),
                      meta=dict(meta or {}))


def from_centerlines(centerlines, *, spacing: float | None = None, ring_points: int = 32) -> VesselTree:
    """The spline tree of a P1 bifurcation from its true centerlines and branch radii.

    Parameters
    ----------
    centerlines : synva_lite.procedural.centerlines.Centerlines
        Branches start at the junction (parent first).
    spacing : float, optional
        Node spacing along each branch; default one parent radius.
    ring_points : int
        Points of each circular cross-section before the spline fit.

    Returns
    -------
    VesselTree
    """
    pts = [np.asarray(p, float) for p in centerlines.points]
    radii = np.asarray(centerlines.radii, float)
    h = float(radii[0]) if spacing is None else float(spacing)
    positions, edges = [pts[0][0]], []
    tangents = [pts[0][1] - pts[0][0]]
    node_radius = [radii[0]]
    for p, r in zip(pts, radii):
        q = resample_polyline(p, h)
        prev = 0  # the junction node
        for j in range(1, len(q)):
            positions.append(q[j])
            tan = q[j] - q[j - 1]
            tangents.append(tan)
            node_radius.append(r)
            edges.append((prev, len(positions) - 1))
            prev = len(positions) - 1
    pos = np.asarray(positions)
    tangents[0] = pts[0][0] - pts[0][1]
    rings = [circle_ring(pos[i], tangents[i], node_radius[i], ring_points) for i in range(len(pos))]
    return tree_from_graph(pos, edges, rings, meta={"source": "P1 centerlines", "spacing": h})


__all__ = ["from_centerlines", "tree_from_graph", "resample_polyline", "circle_ring", "plane_frame"]
