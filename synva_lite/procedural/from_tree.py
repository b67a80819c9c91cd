"""A vessel tree (SynVA-V1's draws, real vessels' extracted trees) as P1's healthy vessel, so that
P1's ostium strategies and sac stages work on it."""

from __future__ import annotations

import numpy as np

from .._rng import as_generator
from .tree import TreeCenterlines
from .vessel import HealthyVessel


def tree_vessel(tree, mesh, seed: int, *, draws: dict | None = None, openings=None) -> HealthyVessel:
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
    openings : AssembleParams, optional
        For a closed surface whose ends will be cut open (:func:`~synva_lite.procedural.assemble.cut_openings`):
        fit each end's cut on the healthy surface first (:func:`fit_openings`), so that a vessel whose
        ends cannot be opened is refused before any sac work.

    Returns
    -------
    HealthyVessel

    Raises
    ------
    SynVAGenerationError
        With ``openings``, when an end cannot be opened by a plane.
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
    ends, end_paths = [], []
    for i in range(len(tree)):
        if deg[i] == 1:
            path = walk(i, kids[i][0] if kids[i] else tree.parent[i])
            t = pos[i] - pos[path[1]]
            ends.append((pos[i], t / np.linalg.norm(t), float(radii[i])))
            end_paths.append(pos[path])
    pts = [pos[p] for p in branches]
    br = np.array([radii[p].mean() for p in branches])
    r_ref = float(max(radii.min(), 0.5 * np.median(radii)))
    if openings is not None:
        ends = fit_openings(mesh, ends, end_paths, openings)
    cl = TreeCenterlines(points=tuple(pts), radii=br, draws={}, ends=tuple(ends), meshing_radius=r_ref,
                         bifurcation=0)
    return HealthyVessel(mesh=mesh, centerlines=cl, seed=seed, draws=dict(draws or {}))


#: The cuts :func:`fit_openings` tries at an end, in order: the tangent (the last segment, or the
#: chord over this many end radii of the branch) and how far the end is moved back (end radii).
OPENING_TRIES = tuple((chord, back) for back in (0.0, 0.5, 1.0) for chord in (0.0, 1.5, 3.0))


def fit_openings(mesh, ends, end_paths, params) -> list:
    """The ends of a closed tree surface, each moved so that P1's opening cut there leaves one loop.

    A learned or extracted tree can end in a kink (a last segment at a large angle to the branch) or
    near another branch, where the plane along the last segment cuts the wall twice. Each end tries
    the cuts of :data:`OPENING_TRIES` on the healthy surface alone
    (:func:`~synva_lite.geometry.cut.cut_plane` with ``connected=True``, as
    :func:`~synva_lite.procedural.assemble.cut_openings` cuts): the first that opens one boundary loop
    is kept. All the kept cuts together must then leave one loop per end.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        The closed surface.
    ends : list of (point (3,), unit tangent (3,), radius)
    end_paths : list of (k, 3) float
        Each end's branch, from the end inward.
    params : AssembleParams
        ``cut_offset`` and ``local_cut_radius``.

    Returns
    -------
    list of (point, unit tangent, radius)

    Raises
    ------
    SynVAGenerationError
        When no tried cut opens an end with one loop, or the cuts together do not.
    """
    from ..errors import SynVAGenerationError, SynVAInputError
    from ..geometry.topology import boundary_loops
    from .assemble import cut_ends

    v, f = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    lab = np.zeros(len(v), np.int8)

    def loops(ff):
        try:
            return len(boundary_loops(ff))
        except SynVAInputError:  # a non-manifold boundary
            return -1

    out = []
    for k, ((end, t, r), path) in enumerate(zip(ends, end_paths)):
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])

        def at(x):  # the point at arc length x from the end
            return np.array([np.interp(x, arc, path[:, c]) for c in range(3)])

        for chord, back in OPENING_TRIES:
            tt = t if chord == 0 else (path[0] - at(chord * r))
            if np.linalg.norm(tt) < 1e-12 or back * r >= arc[-1]:
                continue
            cut = (at(back * r), tt / np.linalg.norm(tt), r)
            _, ff, _ = cut_ends(v, f, lab, [cut], params)
            if len(ff) < len(f) and loops(ff) == 1:
                out.append(cut)
                break
        else:
            raise SynVAGenerationError(f"opening {k}: no plane cut of the end leaves one boundary loop "
                                       f"({len(OPENING_TRIES)} tried)")
    n = loops(cut_ends(v, f, lab, out, params)[1])
    if n != len(out):
        raise SynVAGenerationError(f"the {len(out)} openings together leave {n} boundary loops")
    return out


__all__ = ["tree_vessel", "fit_openings", "OPENING_TRIES"]
