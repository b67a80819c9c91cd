"""The centerline network of a voxel skeleton: openings, the voxel pitch, the paper's pruning
(see :mod:`synva_lite.trees.extract` for the rules)."""

from __future__ import annotations

import numpy as np
import trimesh

from ..errors import TreeExtractionError
from ..geometry.caps import plane_fit
from ..geometry.skeleton import trace_branches
from ..geometry.topology import boundary_loops


# ---- openings and the voxel pitch ------------------------------------------------------------------

def openings_of(v, f, r_tube):
    """Centre, unit outward normal, radius and points of each boundary loop wider than
    ``0.3 r_tube`` (smaller ones are holes, capped but not vessel ends).

    Parameters
    ----------
    v : (n, 3) float
    f : (m, 3) int
    r_tube : float
        A rough vessel radius.

    Returns
    -------
    list of dict
        ``center``, ``normal``, ``radius``, ``points`` per opening.
    """
    out = []
    for loop in boundary_loops(f, pinched=True):
        if len(loop) < 6 or np.linalg.norm(v[loop] - v[loop].mean(axis=0), axis=1).mean() < 0.3 * r_tube:
            continue
        p = v[loop]
        c, vt = plane_fit(p)
        n = vt[2]
        near = v[np.linalg.norm(v - c, axis=1) < 3 * np.linalg.norm(p - c, axis=1).max()]
        if (c - near.mean(axis=0)) @ n < 0:
            n = -n
        out.append({"center": c, "normal": n, "radius": float(np.linalg.norm(p - c, axis=1).mean()), "points": p})
    return out


def voxel_pitch(closed: trimesh.Trimesh, openings, params) -> tuple[float, float]:
    """``(pitch, r_min)``: the smallest radius estimated from the openings and ``2 V / A``, divided by
    ``params.voxels_per_radius``; coarser when the bounding box would exceed ``params.max_voxels``.

    Parameters
    ----------
    closed : trimesh.Trimesh
    openings : list
        From :func:`openings_of`.
    params : ExtractParams

    Returns
    -------
    pitch, r_min : float
    """
    r_tube = 2.0 * abs(closed.volume) / closed.area
    cands = [0.6 * r_tube] + [o["radius"] for o in openings]
    r_min = max(min(cands), 0.25 * r_tube)
    pitch = r_min / params.voxels_per_radius
    box = float(np.prod(closed.extents))
    if box / pitch ** 3 > params.max_voxels:
        pitch = (box / params.max_voxels) ** (1 / 3)
    return pitch, r_min


# ---- pruning and the event graph -------------------------------------------------------------------

def path_length(points) -> float:
    """Length of a polyline.

    Parameters
    ----------
    points : (m, 3) float

    Returns
    -------
    float
    """
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum()) if len(points) > 1 else 0.0


def prune_skeleton(skel, params, report: dict):
    """Remove spurs and break cycles until the event graph is a tree.

    Parameters
    ----------
    skel : Skeleton
    params : ExtractParams
        The paper's length filter.
    report : dict
        Receives the pruning counts.

    Returns
    -------
    BranchGraph
    """
    import networkx as nx

    from scipy.sparse.csgraph import connected_components

    _, comp = connected_components(skel.adjacency, directed=False)
    big = np.argmax(np.bincount(comp))
    alive = comp == big
    report["skeleton_pieces_dropped"] = int(len(np.unique(comp)) - 1)
    report["spurs_pruned"] = 0
    report["cycles_broken"] = 0
    for _ in range(200):
        bg = trace_branches(skel, alive)
        deg = bg.degree()
        node_r = np.array([skel.radius[vox].max() for vox in bg.node_voxels])
        changed = False
        best = {}
        for a, b, path in bg.branches:
            if a == b:
                continue
            for tip, j in ((a, b), (b, a)):
                if deg[tip] == 1 and deg[j] >= 3:
                    reach = path_length(skel.points[path]) + skel.radius[bg.node_voxels[tip]].max() - node_r[j]
                    if reach < params.prune_terminal * node_r[j] and (j not in best or reach < best[j][0]):
                        best[j] = (reach, path, j)
        for reach, path, j in best.values():
            dead = np.setdiff1d(path, bg.node_voxels[j])
            alive[dead] = False
            changed = True
            report["spurs_pruned"] += 1
        if not changed:
            # cycles: keep the maximum spanning tree by mean branch radius
            G = nx.MultiGraph()
            G.add_nodes_from(range(len(bg.node_voxels)))
            for k, (a, b, path) in enumerate(bg.branches):
                G.add_edge(a, b, key=k, weight=float(skel.radius[path].mean()))
            if G.number_of_edges() > G.number_of_nodes() - 1:
                keep = {k for _, _, k in nx.maximum_spanning_tree(G, algorithm="kruskal").edges(keys=True)}
                for k, (a, b, path) in enumerate(bg.branches):
                    if k not in keep:
                        inner = path[1:-1] if len(path) > 2 else path[-1:]
                        alive[inner] = False
                        report["cycles_broken"] += 1
                        changed = True
                        break  # one at a time: the graph is re-traced after each cut
        if not changed:
            return bg
    raise TreeExtractionError("pruning did not converge in 200 passes")



__all__ = ["openings_of", "voxel_pitch", "prune_skeleton", "path_length"]
