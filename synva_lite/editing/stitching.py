"""Joining an open aneurysm surface to an opened vessel along their boundary loops (:func:`stitch`);
see :mod:`synva_lite.editing`.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from ..errors import SynVAGenerationError, SynVAInputError, check_int
from ..geometry.loops import match_loops, resample_loop
from ..geometry.topology import boundary_loops, k_ring, vertex_adjacency
from .ostium import as_arrays


def stitch(vessel_vertices, vessel_faces, vessel_loop, an_vertices, an_faces, an_loop=None, *,
           smooth_hops: int | None = None, snap_hops: int | None = None):
    """Stitch an open aneurysm surface onto the opening ``vessel_loop`` of a vessel surface.

    Parameters
    ----------
    vessel_vertices, vessel_faces : arrays
        The opened vessel (kept; its vertices never move except in seam smoothing).
    vessel_loop : (k,) int
        Ordered vertex ids of the opening.
    an_vertices, an_faces : arrays
        The open aneurysm surface; its boundary loop is brought to ``k`` vertices, matched and
        snapped onto the opening.
    an_loop : (l,) int, optional
        The aneurysm's boundary loop; by default the boundary loop nearest the opening.
    smooth_hops, snap_hops : int, optional
        Rings around the seam averaged (default: about 0.15 contour radii in edges, at least 2), and
        rings of the aneurysm over which the snap displacement fades (default twice that).

    Returns
    -------
    dict with ``vertices``, ``faces``, ``labels`` (0 vessel, 1 aneurysm, 2 seam/ostium),
    ``ring`` (ordered ostium ids), ``match`` (see :func:`match_loops`), ``snap`` (max and mean
    snap distance).
    """
    vv = np.asarray(vessel_vertices, float)
    vf = np.asarray(vessel_faces, np.int64)
    vl = np.asarray(vessel_loop, np.int64)
    av, af = as_arrays((an_vertices, an_faces))
    if an_loop is None:
        loops = boundary_loops(af)
        if not loops:
            raise SynVAInputError("the aneurysm surface has no boundary (it must be open at the ostium)")
        c = vv[vl].mean(axis=0)
        an_loop = loops[int(np.argmin([np.linalg.norm(av[lp].mean(axis=0) - c) for lp in loops]))]
    av, af, al = resample_loop(av, af, an_loop, len(vl))
    m = match_loops(vv[vl], av[al])
    al = al[m["order"]]  # al[i] now corresponds to vl[i]
    # orientation: the shared edges must run opposite ways in the two parts
    def direction(faces, loop):
        e = {(int(x), int(y)) for x, y in np.vstack([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])}
        return 1 if (int(loop[0]), int(loop[1])) in e else -1
    if direction(vf, vl) == direction(af, al):
        af = af[:, ::-1]
    # soft snap: the boundary moves onto the vessel loop, the displacement fading inwards
    disp = vv[vl] - av[al]
    radius = float(np.linalg.norm(vv[vl] - vv[vl].mean(axis=0), axis=1).mean())
    h = float(np.linalg.norm(vv[vl] - np.roll(vv[vl], -1, axis=0), axis=1).mean())
    smooth_hops = max(2, int(round(0.15 * radius / h))) if smooth_hops is None else check_int("smooth_hops", smooth_hops, lo=0)
    snap_hops = 2 * smooth_hops if snap_hops is None else check_int("snap_hops", snap_hops, lo=0)
    A = vertex_adjacency(af, len(av))
    hop = np.full(len(av), np.iinfo(np.int64).max)
    hop[al] = 0
    frontier = np.zeros(len(av), bool)
    frontier[al] = True
    for k in range(1, snap_hops + 1):
        nxt = (A @ frontier.astype(np.int64)) > 0
        new = nxt & (hop == np.iinfo(np.int64).max)
        hop[new] = k
        frontier = new
    # each aneurysm vertex takes the displacement of its nearest boundary vertex, weighted by hop
    near_b = al[cKDTree(av[al]).query(av)[1]]
    lookup = np.zeros((len(av), 3))
    lookup[al] = disp
    w = np.where(hop <= snap_hops, 1.0 - hop / (snap_hops + 1.0), 0.0)
    av = av + w[:, None] * lookup[near_b]
    av[al] = vv[vl]
    # merge: aneurysm boundary vertices become the vessel loop vertices
    keep = np.ones(len(av), bool)
    keep[al] = False
    new_id = np.full(len(av), -1, np.int64)
    new_id[keep] = len(vv) + np.arange(int(keep.sum()))
    new_id[al] = vl
    V = np.vstack([vv, av[keep]])
    F = np.vstack([vf, new_id[af]])
    labels = np.zeros(len(V), np.int8)
    labels[len(vv):] = 1
    labels[vl] = 2
    # seam smoothing: N-hop neighbourhood averaging, never moving the other openings
    AV = vertex_adjacency(F, len(V))
    region = k_ring(AV, vl, smooth_hops)
    try:
        loops = boundary_loops(F)
    except SynVAInputError as exc:
        raise SynVAGenerationError(f"the stitched mesh has a non-manifold boundary: {exc}") from exc
    other = np.unique(np.concatenate(loops)) if loops else np.zeros(0, np.int64)  # none on a closed vessel
    region[other] = False
    deg = np.asarray(AV.sum(axis=1)).ravel()
    for _ in range(3):
        avg = (AV @ V) / np.maximum(deg, 1)[:, None]
        V[region] = 0.5 * V[region] + 0.5 * avg[region]
    return {"vertices": V, "faces": F, "labels": labels, "ring": vl.copy(), "match": m,
            "snap": {"max": float(np.linalg.norm(disp, axis=1).max()), "mean": float(np.linalg.norm(disp, axis=1).mean()),
                     "smooth_hops": smooth_hops, "snap_hops": snap_hops}}


__all__ = ["stitch"]
