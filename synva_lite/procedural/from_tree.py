"""A vessel tree (SynVA-V1's draws, real vessels' extracted trees) as P1's healthy vessel, so that
P1's ostium strategies and sac stages work on it."""

from __future__ import annotations

import numpy as np

from .._rng import as_generator
from .tree import TreeCenterlines
from .vessel import HealthyVessel


def tree_vessel(tree, mesh, seed: int, *, draws: dict | None = None) -> HealthyVessel:
    """A vessel tree and its surface as a :class:`HealthyVessel` for P1's ostium and sac stages.

    The centerlines are seen from one of the tree's bifurcations (drawn with ``seed``): its widest
    branch is the parent, the others its children, then every other branch from its junction or
    end outward. A tree without a bifurcation is one branch from end to end, which
    :func:`~synva_lite.procedural.ostium.select_ostium` gives the curvature strategy. Used for
    SynVA-V1 draws and for real vessels (``dataset.generate(vessel="dir:...")``).

    Parameters
    ----------
    tree : VesselTree
    mesh : trimesh.Trimesh
        The tree's surface (closed, or open where the vessel is cut).
    seed : int
        Draws the bifurcation.
    draws : dict, optional
        Recorded as the vessel's draws.

    Returns
    -------
    HealthyVessel
    """

    pos = tree.position
    radii = tree.radii
    kids = [[] for _ in range(len(tree))]
    for i in range(1, len(tree)):
        kids[tree.parent[i]].append(i)
    deg = np.array([len(k) + (tree.parent[i] >= 0) for i, k in enumerate(kids)])
    junctions = [i for i in range(len(tree)) if deg[i] >= 3]

    def walk(a, b):  # from node a through b until an end or junction
        path = [a, b]
        while deg[path[-1]] == 2:
            nxt = [x for x in kids[path[-1]] + [tree.parent[path[-1]]] if x >= 0 and x != path[-2]]
            path.append(nxt[0])
        return path

    if junctions:
        j = junctions[int(as_generator(seed, name="seed").integers(len(junctions)))]
        nbs = kids[j] + ([tree.parent[j]] if tree.parent[j] >= 0 else [])
        branches = [walk(j, b) for b in nbs]
        branches.sort(key=lambda p: -radii[p[1]])  # the widest is the parent
    else:  # one unbranched vessel: a single branch from end to end (only the curvature strategy applies)
        a = next(i for i in range(len(tree)) if deg[i] == 1)
        branches = [walk(a, kids[a][0] if kids[a] else tree.parent[a])]
    seen = {(min(a, b), max(a, b)) for p in branches for a, b in zip(p[:-1], p[1:])}
    for i in range(1, len(tree)):  # the other branches, from every junction or end outward
        e = (min(i, tree.parent[i]), max(i, tree.parent[i]))
        if e not in seen:
            p = walk(tree.parent[i], i)
            seen |= {(min(a, b), max(a, b)) for a, b in zip(p[:-1], p[1:])}
            branches.append(p)
    ends = []
    for i in range(len(tree)):
        if deg[i] == 1:
            nb = kids[i][0] if kids[i] else tree.parent[i]
            t = pos[i] - pos[nb]
            ends.append((pos[i], t / np.linalg.norm(t), float(radii[i])))
    pts = [pos[p] for p in branches]
    br = np.array([radii[p].mean() for p in branches])
    r_ref = float(max(radii.min(), 0.5 * np.median(radii)))
    cl = TreeCenterlines(points=tuple(pts), radii=br, draws={}, ends=tuple(ends), meshing_radius=r_ref,
                         bifurcation=0)
    return HealthyVessel(mesh=mesh, centerlines=cl, seed=seed, draws=dict(draws or {}))


__all__ = ["tree_vessel"]
