"""The centerline network of a voxel skeleton: openings, the voxel pitch, the paper's pruning
(see :mod:`synva_lite.trees.extraction.extract` for the rules)."""

from __future__ import annotations

import numpy as np
import trimesh

from ...errors import TreeExtractionError
from ...geometry.caps import plane_fit
from ...geometry.skeleton import trace_branches
from ...geometry.topology import boundary_loops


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


def voxel_pitch(closed: trimesh.Trimesh, openings, params, name: str = "mesh") -> tuple[float, float]:
    """``(pitch, r_min)``: the smallest radius estimated from the openings and ``2 V / A``, divided by
    ``params.voxels_per_radius``; coarser when the bounding box would exceed ``params.max_voxels``.

    Parameters
    ----------
    closed : trimesh.Trimesh
    openings : list
        From :func:`openings_of`.
    params : ExtractParams
    name : str
        Used in the error message.

    Returns
    -------
    pitch, r_min : float

    Raises
    ------
    TreeExtractionError
        When the capped surface encloses no volume.
    """
    r_tube = 2.0 * abs(closed.volume) / closed.area
    if not r_tube > 0:  # a flat or degenerate surface: no grid can hold it
        raise TreeExtractionError(f"{name}: the capped surface encloses no volume (flat or degenerate)")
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


def reattach_pieces(skel, comp, big, params, report: dict, surface=None):
    """The skeleton voxels to keep, with the pieces of vessel that the largest piece does not reach
    joined to it.

    Where two vessels touch in the scan the surface is one piece, but the inside voxels part at the
    contact (two walls, or overlapping tubes that the parity test counts as outside), and the
    skeleton falls into pieces: on the shared IntrA segments, up to a whole crossing vessel
    (AN157-7: 216 skeleton voxels, 39 % of the surface). A piece that extends at least
    ``params.reattach_length`` times its median radius is joined by one skeleton edge from its voxel
    nearest to the kept skeleton to that voxel, when the straight bridge between them stays inside
    the surface but for a stretch that never leaves the wall by more than ``params.reattach_wall``
    times the thinner of the two tubes' radii (a wall between touching vessels: on those segments
    0.09-0.66 of that radius; across open space to a separate vessel: 1.6). Pieces are joined nearest
    first, so a chain of pieces joins too; shorter pieces (specks in a wall bump) and those across
    open space stay dropped.

    Parameters
    ----------
    skel : Skeleton
    comp : (n,) int
        Connected-component label of each skeleton voxel.
    big : int
        The largest component's label.
    params : ExtractParams
    report : dict
        Receives ``skeleton_pieces_reattached``.
    surface : (vertices, faces), optional
        The closed (capped) surface the skeleton came from; without it no piece is joined.

    Returns
    -------
    skel : Skeleton
        With the joining edges added to its adjacency (a new object; the input is not changed).
    alive : (n,) bool
        The voxels of the largest piece and of the joined ones.
    """
    from dataclasses import replace

    from scipy.sparse import coo_matrix
    from scipy.spatial import cKDTree

    from ...geometry.skeleton import points_inside

    alive = comp == big
    report["skeleton_pieces_reattached"] = 0
    if surface is None or params.reattach_length <= 0 or alive.all():
        return skel, alive
    from ...geometry.proximity import closest_faces

    sv, sf = (np.asarray(x) for x in surface)
    pts, rad = skel.points, skel.radius
    pending = {}
    for c in np.unique(comp[~alive]):
        idx = np.flatnonzero(comp == c)
        if np.ptp(pts[idx], axis=0).max() >= params.reattach_length * float(np.median(rad[idx])):
            pending[int(c)] = idx
    joins, refused = [], set()
    while len(refused) < len(pending):
        kept = np.flatnonzero(alive)
        kd = cKDTree(pts[kept])
        cands = []
        for c, idx in pending.items():
            if c not in refused:
                d, j = kd.query(pts[idx])
                i = int(np.argmin(d))
                cands.append((float(d[i]), c, int(idx[i]), int(kept[j[i]])))
        d, c, i, j = min(cands)
        r_piece = float(np.median(rad[pending[c]]))
        r_main = float(rad[kept[kd.query_ball_point(pts[j], r_piece + d)]].max())
        q = pts[i] + np.linspace(0.0, 1.0, 21)[:, None] * (pts[j] - pts[i])
        out = q[~points_inside(q, sv, sf)]
        # exact point-to-triangle distances, the same on every CPU
        wall = float(closest_faces(out, sv, sf)[1].max()) if len(out) else 0.0
        if wall > params.reattach_wall * min(r_piece, r_main):
            refused.add(c)  # across open space: try the next nearest
            continue
        joins.append((i, j, max(d, 1e-12)))
        alive[pending.pop(c)] = True
        refused.clear()  # a joined piece can bring the others within reach
        report["skeleton_pieces_reattached"] += 1
    if not joins:
        return skel, alive
    i, j, d = (np.array(x) for x in zip(*joins))
    extra = coo_matrix((np.r_[d, d], (np.r_[i, j], np.r_[j, i])), shape=skel.adjacency.shape)
    return replace(skel, adjacency=(skel.adjacency + extra).tocsr()), alive


def cycle_cut(skel, bg, a, b, path, node_r, deg, params, alive):
    """The voxels to remove to break a cycle at the branch ``a``-``b`` that the maximum spanning tree
    left out.

    A branch that runs inside the other branches' tubes (every voxel's ball overlaps the nearest
    other skeleton voxel's: their distance is at most ``params.cycle_inside`` times the sum of the
    two distance-transform radii; the bridge where two vessels touch side by side, or a second
    medial path through one wide or flattened lumen) goes whole. One that
    leaves them is vessel, and is cut only where it meets one of its nodes: the voxels within that
    node's radius of it go, and the rest stays as a terminal branch (it used to go whole: on the
    shared IntrA segments a loop or a crossing vessel, up to 43 % of the surface, AN173-8). The cut
    is made at the node of higher degree (a crossing meets more branches than a bifurcation), then
    the thinner one; a closed loop (``a == b``) is cut at its start.

    Parameters
    ----------
    skel : Skeleton
    bg : BranchGraph
    a, b : int
        The branch's end nodes.
    path : array of int
        Its voxels, from ``a`` to ``b``.
    node_r : (k,) float
        Each node's radius.
    deg : (k,) int
        Each node's degree.
    params : ExtractParams
    alive : (n,) bool
        The skeleton voxels kept so far.

    Returns
    -------
    array of int
        Voxel indices.
    """
    from scipy.spatial import cKDTree

    path = np.asarray(path)
    inner = path[1:-1] if len(path) > 2 else path[-1:]
    rest = alive.copy()
    rest[inner] = False
    others = np.flatnonzero(rest)
    if not len(others):
        return inner
    d, j = cKDTree(skel.points[others]).query(skel.points[inner])
    if np.all(d <= params.cycle_inside * (skel.radius[others[j]] + skel.radius[inner])):
        return inner
    at_a = a == b or (deg[a], -node_r[a]) >= (deg[b], -node_r[b])
    j, seq = (a, path) if at_a else (b, path[::-1])
    near = np.linalg.norm(skel.points[seq][:, None] - skel.points[bg.node_voxels[j]][None], axis=2).min(axis=1)
    far = np.flatnonzero(near[1:-1] > node_r[j])  # the leading run inside the node's ball goes, no more
    if not len(far):
        return inner
    return seq[1:1 + max(int(far[0]), 1)]


def prune_skeleton(skel, params, report: dict, surface=None):
    """Remove spurs and break cycles until the event graph is a tree.

    Parameters
    ----------
    skel : Skeleton
    params : ExtractParams
        The paper's length filter.
    report : dict
        Receives the pruning counts.
    surface : (vertices, faces), optional
        The closed surface, for :func:`reattach_pieces` (without it only the largest piece is kept).

    Returns
    -------
    BranchGraph
    """
    import networkx as nx

    from scipy.sparse.csgraph import connected_components

    _, comp = connected_components(skel.adjacency, directed=False)
    big = np.argmax(np.bincount(comp))
    skel, alive = reattach_pieces(skel, comp, big, params, report, surface)
    report["skeleton_pieces_dropped"] = int(len(np.unique(comp[~alive])))
    report["skeleton_voxels_dropped"] = int((~alive).sum())  # their size: skeleton voxels (x pitch: length)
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
                        alive[cycle_cut(skel, bg, a, b, path, node_r, deg, params, alive)] = False
                        report["cycles_broken"] += 1
                        changed = True
                        break  # one at a time: the graph is re-traced after each cut
        if not changed:
            return bg
    raise TreeExtractionError("pruning did not converge in 200 passes")



def resample_branch(points, radius, params, dense_a: bool, dense_b: bool):
    """Arc-length positions of the nodes along one branch (both ends included)."""
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))]
    L = s[-1]
    if L <= 0:
        return np.array([0.0])
    drds = np.abs(np.gradient(radius, s)) if len(s) > 2 else np.zeros(len(s))
    steps, pos = [], 0.0
    while pos < L:
        r = float(np.interp(pos, s, radius))
        near = (dense_a and pos < params.dense_zone * r) or (dense_b and L - pos < params.dense_zone * r)
        fast = float(np.interp(pos, s, drds)) > params.radius_change
        h = (params.dense_spacing if (near or fast) else params.spacing) * r
        steps.append(max(h, 1e-9))
        pos += steps[-1]
    cum = np.r_[0.0, np.cumsum(steps)]  # cum[-1] >= L
    if len(cum) > 2 and abs(L / cum[-2] - 1) < abs(L / cum[-1] - 1):
        cum = cum[:-1]  # stretching the last full step beats shrinking all of them
    q = cum * (L / cum[-1])
    return np.clip(q, 0.0, L)


def trim_open_ends(branches, node_pos, node_r, deg2, openings, skel, params, report):
    """Step 6's open ends, first half: the skeleton of a capped open end (cut obliquely, or wider
    than the vessel) can run on past the axis into a corner of the cap, a spur that moves away from
    the opening's centre (on IntrA, thin tips of one or two voxels whose joined end ring was up to
    16 times their radius). The branch of the end that the opening will be joined to (the nearest
    end within ``open_end_snap``, when the opening is that end's nearest too) is cut at its voxel
    closest to the opening's centre if no more than two opening radii of it go, and the end node
    moves there (``node_pos``, ``node_r`` updated)."""
    ends = {}
    for k, (a, b, _) in enumerate(branches):
        for e, side in ((b, -1), (a, 0)):
            if deg2[e] == 1:
                ends[e] = (k, side)
    if not ends or not openings:
        return branches
    e_ids = list(ends)
    D = np.linalg.norm(node_pos[e_ids][:, None] - np.array([o["center"] for o in openings])[None], axis=2)
    for m, o in enumerate(openings):
        e = e_ids[int(np.argmin(D[:, m]))]
        # only an end and an opening that are each other's nearest (a thin branch's tip can be nearer
        # to a wide vessel's opening than that vessel's own end), within the join's reach
        if (int(np.argmin(D[e_ids.index(e)])) != m
                or D[:, m].min() > params.open_end_snap * max(node_r[e], o["radius"])):
            continue
        k, side = ends[e]
        a, b, path = branches[k]
        path = np.asarray(path) if side == -1 else np.asarray(path)[::-1]  # from the other node to e
        j = max(int(np.argmin(np.linalg.norm(skel.points[path] - o["center"], axis=1))), 1)
        if j < len(path) - 1 and path_length(skel.points[path[j:]]) <= 2.0 * o["radius"]:
            path = path[:j + 1]
            node_pos[e], node_r[e] = skel.points[path[-1]], float(skel.radius[path[-1]])
            branches[k] = (a, b, path if side == -1 else path[::-1])
            report["open_end_spurs_cut"] = report.get("open_end_spurs_cut", 0) + 1
    return branches


__all__ = ["openings_of", "voxel_pitch", "prune_skeleton", "reattach_pieces", "cycle_cut", "path_length"]
