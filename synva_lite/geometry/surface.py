"""Checking and repairing a user's surface before any work is done on it.

Every entry point that takes a surface from outside (editing, ``synva edit``, ``export-tet``,
the converters, morphology on raw arrays) goes through :func:`prepare_surface`, so bad input fails
the same way everywhere: with a :class:`~synva_lite.errors.SynVAInputError` that says what is
wrong and how to fix it, before any geometry is computed.

What it repairs without asking: exact duplicate vertices (an STL, or ``trimesh.load(...,
process=False)``, gives one copy of a vertex per triangle: a triangle soup) are merged, keeping
the first copy's position in the vertex order; faces that repeat a vertex, and repeated faces, are
dropped. What it refuses: non-finite coordinates, indices out of range, several disconnected
pieces, edges shared by more than two faces.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

import trimesh

from ..errors import SynVAInputError
from .proximity import closest_faces
from .topology import boundary_loops, edge_use_counts, extract_submesh, region_components, vertex_adjacency


@dataclass
class SurfaceReport:
    """What :func:`prepare_surface` changed.

    Attributes
    ----------
    merged_vertices : int
        Duplicate vertices merged into an earlier copy.
    dropped_faces : int
        Faces removed (a repeated corner, or a repeated face).
    vertex_map : (n_input,) int
        New index of every input vertex.
    """

    merged_vertices: int
    dropped_faces: int
    vertex_map: np.ndarray

    @property
    def changed(self) -> bool:
        return bool(self.merged_vertices or self.dropped_faces)


def check_arrays(vertices, faces, *, name: str = "mesh") -> tuple[np.ndarray, np.ndarray]:
    """Check triangle arrays.

    Parameters
    ----------
    vertices : array_like
    faces : array_like
    name : str
        The argument name in error messages.

    Returns
    -------
    vertices : (n, 3) float64
    faces : (m, 3) int64

    Raises
    ------
    SynVAInputError
        Naming ``name``, for wrong shapes, bad indices or non-finite coordinates.
    """
    try:
        v = np.asarray(vertices, dtype=np.float64)
        f = np.asarray(faces)
    except (TypeError, ValueError) as exc:
        raise SynVAInputError(f"{name}: vertices and faces must be numeric arrays ({exc})") from None
    if v.ndim != 2 or v.shape[1] != 3:
        raise SynVAInputError(f"{name}: vertices must have shape (n, 3), got {v.shape}")
    if f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
        raise SynVAInputError(f"{name}: faces must have shape (m > 0, 3) (triangles), got {f.shape}")
    if not np.issubdtype(f.dtype, np.integer):
        if not np.all(np.isfinite(f)) or not np.all(f == np.round(f)):
            raise SynVAInputError(f"{name}: faces must hold integer vertex indices")
    f = f.astype(np.int64)
    if f.min() < 0 or f.max() >= len(v):
        raise SynVAInputError(f"{name}: faces index vertices 0..{len(v) - 1}, got indices {f.min()}..{f.max()}")
    bad = ~np.all(np.isfinite(v), axis=1)
    if bad.any():
        raise SynVAInputError(f"{name}: {int(bad.sum())} vertices are not finite (NaN or inf), e.g. vertex "
                              f"{int(np.flatnonzero(bad)[0])}; remove them and the faces that use them")
    return v, f


def merge_duplicates(vertices, faces) -> tuple[np.ndarray, np.ndarray, SurfaceReport]:
    """Merge exactly coincident vertices (first copy kept, vertex order otherwise unchanged), drop faces
    that repeat a corner and repeated faces.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int

    Returns
    -------
    vertices, faces
    report : SurfaceReport
    """
    v = np.asarray(vertices, float)
    f = np.asarray(faces, np.int64)
    _, first, inv = np.unique(v, axis=0, return_index=True, return_inverse=True)
    inv = inv.reshape(-1)
    rep = first[inv]  # the first copy of each vertex
    keep = rep == np.arange(len(v))
    new = np.cumsum(keep) - 1
    vmap = new[rep]
    f2 = vmap[f]
    ok = (f2[:, 0] != f2[:, 1]) & (f2[:, 1] != f2[:, 2]) & (f2[:, 0] != f2[:, 2])
    f2 = f2[ok]
    _, uniq = np.unique(np.sort(f2, axis=1), axis=0, return_index=True)
    f2 = f2[np.sort(uniq)]
    report = SurfaceReport(merged_vertices=int((~keep).sum()), dropped_faces=int(len(f) - len(f2)), vertex_map=vmap)
    return v[keep], f2, report


def prepare_surface(vertices, faces, *, name: str = "mesh", merge: bool = True, single_piece: bool = True):
    """Check a surface and repair what can be repaired safely; see the module docstring.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    name : str
        The argument name used in error messages.
    merge : bool
        Merge duplicate vertices; with ``False`` a surface that has any is refused instead (for
        callers whose per-vertex data, such as labels, would no longer line up).
    single_piece : bool
        Refuse a surface in several disconnected pieces.

    Returns
    -------
    vertices : (n', 3) float
    faces : (m', 3) int
    report : SurfaceReport
    """
    v, f = check_arrays(vertices, faces, name=name)
    v2, f2, rep = merge_duplicates(v, f)
    if rep.changed and not merge:
        raise SynVAInputError(f"{name}: {rep.merged_vertices} duplicate vertices and {rep.dropped_faces} degenerate or "
                              "repeated faces; merge them first (synva_lite.geometry.surface.prepare_surface, or "
                              "trimesh's merge_vertices) and carry per-vertex data with report.vertex_map")
    if len(f2) == 0:
        raise SynVAInputError(f"{name}: no face is left after removing degenerate faces")
    cnt = edge_use_counts(np.concatenate([f2[:, [0, 1]], f2[:, [1, 2]], f2[:, [2, 0]]]))
    if cnt.max() > 2:
        raise SynVAInputError(f"{name}: {int((cnt > 2).sum())} edges are shared by more than two faces "
                              "(non-manifold); repair the surface (for example pymeshlab's "
                              "meshing_repair_non_manifold_edges) first")
    if single_piece:
        used = np.unique(f2)
        A = vertex_adjacency(f2, len(v2))[used][:, used]
        k, comp = connected_components(A, directed=False)
        if k > 1:
            sizes = np.sort(np.bincount(comp))[::-1]
            hint = (" (it looks like a triangle soup whose duplicate vertices are not exactly equal: merge "
                    "them with a tolerance, e.g. trimesh's merge_vertices)" if k > len(f2) // 4 else
                    "; keep the vessel piece (largest_piece) or join them in a mesh tool")
            raise SynVAInputError(f"{name}: the surface has {k} disconnected pieces (vertex counts "
                                  f"{', '.join(str(int(s)) for s in sizes[:3])}{', ...' if k > 3 else ''}){hint}")
    return v2, f2, rep


def repair_manifold(vertices, faces, *, passes: int = 3) -> tuple[np.ndarray, np.ndarray, int]:
    """Remove non-manifold edges and split non-manifold vertices (pymeshlab), repeated until
    :func:`prepare_surface` accepts the surface or ``passes`` are spent.

    Real segments cut out of whole models (IntrA's generated vessels) often have a few edges shared
    by three or four faces at their ragged cut ends; removing the fewest faces there (pymeshlab's
    ``meshing_repair_non_manifold_edges``) leaves small holes that capping closes.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    passes : int

    Returns
    -------
    vertices : (n', 3) float
    faces : (m', 3) int
    removed_faces : int
        How many faces the repair removed.
    """
    import pymeshlab

    v, f = check_arrays(vertices, faces)
    v, f, _ = merge_duplicates(v, f)
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(v, f.astype(np.int32)))
    for _ in range(passes):
        cnt = edge_use_counts(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]))
        if cnt.max() <= 2:
            break
        ms.meshing_repair_non_manifold_edges(method=0)
        ms.meshing_repair_non_manifold_vertices(vertdispratio=0)
        ms.meshing_remove_unreferenced_vertices()
        ms.meshing_re_orient_faces_coherently()
        m = ms.current_mesh()
        v, f = m.vertex_matrix().astype(float), m.face_matrix().astype(np.int64)
    return v, f, int(len(np.asarray(faces)) - len(f))


def unpinch(vertices, faces) -> tuple[np.ndarray, np.ndarray, int]:
    """Split the pinch vertices of a surface's boundary: one copy of the vertex per fan of faces.

    A raggedly cut real segment can have boundary vertices where two boundary loops touch (or one
    loop touches itself): such a vertex has several outgoing boundary edges, and the faces around it
    form several fans that meet only there. Each fan after the first (by face order) gets its own
    copy of the vertex, so that every boundary vertex lies on one loop. The copy moves a millionth of
    the way towards its fan's other vertices, so that a reader that merges exact duplicates
    (:func:`merge_duplicates`, as every entry point does) keeps it apart; the faces' order is
    unchanged.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
        Manifold edges (each edge in at most two faces).

    Returns
    -------
    vertices : (n + k, 3) float
        The input vertices, then the ``k`` copies.
    faces : (m, 3) int64
    k : int
        Copies added.
    """
    from .topology import boundary_edges

    v = np.asarray(vertices, float)
    f = np.array(faces, dtype=np.int64)
    be = boundary_edges(f)
    if len(be) == 0:
        return v, f, 0
    starts, counts = np.unique(be[:, 0], return_counts=True)
    copies = []
    shift = 1e-6  # of the fan's mean distance from p
    for p in starts[counts > 1]:
        around = np.nonzero((f == p).any(axis=1))[0]
        rows, cols = [], []
        first = {}
        for k, face in enumerate(f[around]):  # faces around p sharing an edge (p, q) are one fan
            for q in face[face != p]:
                if int(q) in first:
                    rows.append(first[int(q)])
                    cols.append(k)
                else:
                    first[int(q)] = k
        n_fans, fan = connected_components(coo_matrix((np.ones(len(rows)), (rows, cols)),
                                                      shape=(len(around), len(around))), directed=False)
        for j in range(1, n_fans):
            ids = around[fan == j]  # scipy numbers the fans by their first face: fan 0 keeps p
            others = np.unique(f[ids][f[ids] != p])
            c = np.concatenate([v, np.reshape(copies, (-1, 3))])[others].mean(axis=0)  # others may be copies
            f[ids] = np.where(f[ids] == p, len(v) + len(copies), f[ids])
            copies.append(v[p] + shift * (c - v[p]))
    if not copies:
        return v, f, 0
    return np.concatenate([v, np.asarray(copies)]), f, len(copies)


def piece_sizes(vertices, faces) -> np.ndarray:
    """Face counts of the connected pieces, largest first (the ranks :func:`largest_piece` takes).

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int

    Returns
    -------
    (k,) int
    """
    return _ranked_pieces(*check_arrays(vertices, faces))[2]


def _ranked_pieces(v, f):
    """Per face its piece label, the labels by decreasing face count (ties: the lower label, that is the
    piece whose first vertex comes first) and those counts."""
    k, comp = connected_components(vertex_adjacency(f, len(v)), directed=False)
    fc = comp[f[:, 0]]
    counts = np.bincount(fc, minlength=k)
    order = np.argsort(-counts, kind="stable")
    order = order[counts[order] > 0]  # isolated vertices are no piece
    return fc, order, counts[order]


def largest_piece(vertices, faces, rank: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The connected piece with the most faces, or the ``rank``-th largest (unused vertices dropped,
    order otherwise kept).

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    rank : int
        0 for the largest piece, 1 for the next (:func:`piece_sizes` gives their face counts).

    Returns
    -------
    vertices, faces
    """
    return ranked_piece(vertices, faces, rank)[:2]


def ranked_piece(vertices, faces, rank: int = 0, *, arg: str = "rank", name: str = "the surface"):
    """The ``rank``-th largest connected piece together with the face counts of all pieces (one
    connected-component pass for both).

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    rank : int
    arg, name : str
        The argument and the surface named in the error for a rank out of range.

    Returns
    -------
    vertices, faces, sizes
        ``sizes`` as :func:`piece_sizes`.
    """
    v, f = check_arrays(vertices, faces)
    fc, order, sizes = _ranked_pieces(v, f)
    if isinstance(rank, bool) or not isinstance(rank, (int, np.integer)) or not 0 <= rank < len(order):
        raise SynVAInputError(f"{arg} must be an integer from 0 to {len(order) - 1} ({name} has {len(order)} "
                              f"connected pieces), got {rank!r}")
    return (*extract_submesh(v, f[fc == order[rank]])[:2], sizes)


# ---- capping, inside tests, self-intersections ---------------------------------------------------

def _capped_as_given(vertices, faces) -> trimesh.Trimesh:
    """The surface with each boundary loop closed by a centroid fan, in the faces' own orientation."""
    v = np.asarray(vertices, float)
    f = np.asarray(faces, np.int64)
    vv, ff = [v], [f]
    n = len(v)
    try:
        loops = boundary_loops(f)
    except SynVAInputError:  # loops touching at a vertex (raggedly cut real segments)
        try:
            loops = boundary_loops(f, pinched=True)
        except SynVAInputError:
            loops = []
    for loop in loops:
        vv.append(v[loop].mean(axis=0)[None])
        ff.append(np.column_stack([np.roll(loop, -1), loop, np.full(len(loop), n)]))
        n += 1
    return trimesh.Trimesh(np.concatenate(vv), np.concatenate(ff), process=False)


def outward_sign(v, f) -> float:
    """+1 when the faces wind outward (positive signed volume, capping holes by their centroids).

    Parameters
    ----------
    v : (n, 3) float
    f : (m, 3) int

    Returns
    -------
    float
        +1 or -1.
    """
    return 1.0 if _capped_as_given(v, f).volume >= 0 else -1.0


def capped(vertices, faces) -> trimesh.Trimesh:
    """The surface with each boundary loop closed by a centroid fan, oriented outward (for inside tests).

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int

    Returns
    -------
    trimesh.Trimesh
    """
    m = _capped_as_given(vertices, faces)
    if m.volume < 0:
        m.invert()
    return m


def signed_distance(points, closed: trimesh.Trimesh) -> np.ndarray:
    """Distance to a closed surface, positive inside (exact, deterministic ray parity for the sign:
    :func:`synva_lite.geometry.skeleton.points_inside`, not embree's rays).

    Parameters
    ----------
    points : (k, 3) float
    closed : trimesh.Trimesh

    Returns
    -------
    (k,) float
    """
    from .skeleton import points_inside

    _, d = closest_faces(points, closed.vertices, closed.faces)
    return np.where(points_inside(points, closed.vertices, closed.faces), d, -d)


def keep_component(v, f, seed_vertex):
    """The connected piece that holds ``seed_vertex``.

    Parameters
    ----------
    v : (n, 3) float
    f : (m, 3) int
    seed_vertex : int

    Returns
    -------
    vertices, faces
    original_vertex_ids : (k,) int
        Each kept vertex's id in the input.
    """
    A = vertex_adjacency(f, len(v))
    _, comp = region_components(A, np.ones(len(v), bool))
    return extract_submesh(v, f, (comp == comp[seed_vertex])[f].all(axis=1))


def self_intersections(vertices, faces) -> int:
    """Number of faces that intersect another face (pymeshlab's self-intersection selection).

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int

    Returns
    -------
    int
    """
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(np.asarray(vertices, float), np.asarray(faces, np.int32)))
    ms.compute_selection_by_self_intersections_per_face()
    return int(ms.current_mesh().selected_face_number())



__all__ = ["prepare_surface", "repair_manifold", "check_arrays", "merge_duplicates", "largest_piece", "ranked_piece",
           "piece_sizes", "SurfaceReport", "capped", "outward_sign", "signed_distance", "keep_component",
           "self_intersections", "unpinch"]
