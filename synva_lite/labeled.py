"""Operations on a labeled mesh (per-vertex labels 0 vessel, 1 aneurysm, 2 ostium).

The pieces every sample writer and reader shares: the vessel and aneurysm sub-meshes (which share
the ostium vertices), the ordered ostium ring, the split of a mesh at its ostium, the
normalisation into [-1, 1] and the ostium frame (centroid and normal).
:class:`synva_lite.sample.SynVASample` is built from them.
"""

from __future__ import annotations

import numpy as np

from .errors import SynVAInputError
from .geometry.caps import plane_fit
from .geometry.topology import boundary_edges, boundary_loops, extract_submesh


def submeshes(faces, labels):
    """Split into the vessel part (faces with a 0 vertex) and the aneurysm part (the rest).

    A face never holds both 0 and 1 in a consistent labeling, so the two parts meet exactly at
    ostium (2) vertices.

    Parameters
    ----------
    faces : (m, 3) int
    labels : (n,) int
        Per-vertex labels 0 vessel / 1 aneurysm / 2 ostium.

    Returns
    -------
    vessel_faces_mask, aneurysm_faces_mask : (m,) bool
    """
    lab = np.asarray(labels)[np.asarray(faces)]
    vessel = (lab == 0).any(axis=1)
    return vessel, ~vessel


#: holes of the surface inside the aneurysm part up to this many edges are holes, not ostium rings
MAX_HOLE = 8


def ostium_ring(faces, labels, *, min_vertices: int = 3):
    """The ordered ostium ring: the single boundary loop of the aneurysm part, all labeled 2.

    Parameters
    ----------
    faces : (m, 3) int
    labels : (n,) int
    min_vertices : int
        Fewer ring vertices than this is a problem.

    Returns
    -------
    ring : (k,) int or None
        Ordered vertex ids of the loop; None when there are problems (no aneurysm vertex, several
        or open loops, a loop with non-ostium vertices, fewer than ``min_vertices``).
    problems : list of str

    A small hole of the surface inside the aneurysm part (up to ``MAX_HOLE`` edges, every edge on
    one face only: a missing triangle in a scanned dome) is not a ring; see :func:`aneurysm_holes`.
    A larger loop of open edges counts as a ring (a vessel opening inside the aneurysm part).

    The ring holds exactly the ostium vertices that have a vessel neighbour on an aneurysm face.
    Other ostium vertices can exist: a human annotation may mark a few one step inside the
    aneurysm (IntrA AN157, AN185, AN19 and AN55 each have one), and some P1 samples (10 of the 50 of
    ``generate(root, 50, seed=0, healthy_fraction=0.1)``) have label-2 vertices off the boundary loop.
    They keep label 2 and are not on the ring, so ``len(ring)`` can be smaller than the number of
    label-2 vertices (P1's ostium frame uses every label-2 vertex, ``frame="labels"``).
    """
    labels = np.asarray(labels)
    if not (labels == 1).any():
        return None, ["no aneurysm vertex"]
    try:
        loops, _ = _aneurysm_loops(faces, labels)
    except SynVAInputError as exc:
        return None, [f"aneurysm boundary: {exc}"]
    if len(loops) != 1:
        return None, [f"{len(loops)} ostium rings (expected 1)"]
    if not np.all(labels[loops[0]] == 2):
        return None, ["the ostium ring holds vertices not labeled ostium"]
    if len(loops[0]) < min_vertices:
        return None, [f"only {len(loops[0])} ostium vertices (< {min_vertices})"]
    return loops[0], []


def _aneurysm_loops(faces, labels, max_hole: int = MAX_HOLE):
    """The aneurysm part's boundary loops, split into rings and holes: a hole is a loop of at most
    ``max_hole`` edges that the surface itself leaves open (every edge on one face only)."""
    f = np.asarray(faces)
    _, amask = submeshes(f, labels)
    loops = boundary_loops(f[amask])
    short = [len(lp) <= max_hole for lp in loops]
    # the surface's own open edges, only when a loop is short enough to be a hole (rings rarely are:
    # ostium_ring runs on every P1 attempt)
    open_edges = {frozenset(map(int, e)) for e in boundary_edges(f)} if any(short) else set()
    rings, holes = [], []
    for loop, maybe in zip(loops, short):
        hole = maybe and all(frozenset((int(a), int(b))) in open_edges for a, b in zip(loop, np.roll(loop, -1)))
        (holes if hole else rings).append(loop)
    return rings, holes


def aneurysm_holes(faces, labels, *, max_edges: int = MAX_HOLE) -> list[np.ndarray]:
    """Small holes of the surface inside the aneurysm part: boundary loops of the aneurysm faces, of at
    most ``max_edges`` edges, that the surface leaves open (a missing triangle in a scanned dome).

    :func:`ostium_ring` does not count them as ostium rings; a sample with one still fails
    ``validate()`` (an opening that no vessel end explains) until it is filled
    (:func:`fill_holes`).

    Parameters
    ----------
    faces : (m, 3) int
    labels : (n,) int
    max_edges : int
        Larger open loops are not holes (:func:`ostium_ring` counts them as rings).

    Returns
    -------
    list of (k,) int
        Ordered vertex ids of each hole.
    """
    return _aneurysm_loops(faces, labels, max_edges)[1]


def fill_holes(faces, loops) -> np.ndarray:
    """Close each loop with a fan of triangles from its first vertex, wound like the faces around it.

    Meant for small holes (a few edges), which are flat enough for a fan; a missing triangle comes
    back as that triangle.

    Parameters
    ----------
    faces : (m, 3) int
    loops : list of (k,) int
        Boundary loops of ``faces`` (e.g. :func:`aneurysm_holes`), ``k >= 3``.

    Returns
    -------
    (m + sum(k - 2), 3) int64
        ``faces`` followed by the new triangles.
    """
    f = np.asarray(faces, np.int64)
    be = {(int(a), int(b)) for a, b in boundary_edges(f)}
    new = []
    for loop in loops:
        lp = [int(i) for i in loop]
        if len(lp) < 3:
            raise SynVAInputError(f"loops: a hole needs at least 3 vertices, got {len(lp)}")
        if (lp[0], lp[1]) not in be:  # walk the loop along the faces' own direction
            lp = lp[::-1]
        # each new triangle runs along a boundary edge backwards, as a face across it would
        new += [(lp[0], lp[i + 1], lp[i]) for i in range(1, len(lp) - 1)]
    return np.vstack([f, np.asarray(new, np.int64).reshape(-1, 3)])


def split_at_ostium(vertices, faces, labels, ring):
    """The vessel part, the ring as ids into it, and the aneurysm part of a labeled mesh.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    labels : (n,) int
        0 vessel, 1 aneurysm, 2 ostium.
    ring : (k,) int
        The ordered ostium ring (:func:`ostium_ring`), ids into ``vertices``.

    Returns
    -------
    vessel_vertices : (nv, 3) float
    vessel_faces : (mv, 3) int
    ring_in_vessel : (k,) int
        The ring as ids into ``vessel_vertices``.
    sac_vertices : (na, 3) float
    sac_faces : (ma, 3) int
        The two sub-meshes share the ring vertices.
    """
    vmask, amask = submeshes(faces, labels)
    vv, vf, vids = extract_submesh(vertices, faces, vmask)
    sv, sf, _ = extract_submesh(vertices, faces, amask)
    where = np.full(len(vertices), -1, np.int64)
    where[vids] = np.arange(len(vids))
    r = where[np.asarray(ring, np.int64)]
    if (r < 0).any():
        raise SynVAInputError("ostium ring vertices are missing from the vessel part")
    return vv, vf, r, sv, sf


def normalize(vertices):
    """Centre the bounding box and scale its largest half-extent to 1.

    Parameters
    ----------
    vertices : (n, 3) float

    Returns
    -------
    vertices : (n, 3) float
        In [-1, 1].
    center : (3,) float
    scale : float
        ``x_physical = x * scale + center``.
    """
    v = np.asarray(vertices, float)
    lo, hi = v.min(axis=0), v.max(axis=0)
    center = (lo + hi) / 2.0
    scale = float((hi - lo).max() / 2.0)
    return (v - center) / scale, center, scale


def ostium_frame(vertices, labels, ring=None):
    """Ostium centroid and normal.

    The centroid is the centre of mass of the ring vertices (of every label-2 vertex without a
    ring); the normal is the least-squares plane normal, oriented towards the aneurysm.

    Parameters
    ----------
    vertices : (n, 3) float
    labels : (n,) int
    ring : (k,) int, optional

    Returns
    -------
    centroid : (3,) float
    normal : (3,) float
        Unit length.
    """
    v = np.asarray(vertices, float)
    lab = np.asarray(labels)
    idx = np.flatnonzero(lab == 2) if ring is None else np.asarray(ring, np.int64)
    p = v[idx]
    c, vt = plane_fit(p)
    nrm = vt[-1]
    an = v[lab == 1]
    ref = (an.mean(axis=0) if len(an) else v[lab == 2].mean(axis=0)) - c
    if nrm @ ref < 0:
        nrm = -nrm
    return c, nrm / np.linalg.norm(nrm)


__all__ = ["submeshes", "ostium_ring", "aneurysm_holes", "fill_holes", "extract_submesh", "split_at_ostium", "normalize", "ostium_frame"]
