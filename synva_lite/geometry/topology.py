"""Mesh topology helpers: boundary loops, label regions, vertex rings."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from ..errors import SynVAInputError


def boundary_edges(faces) -> np.ndarray:
    """Directed boundary edges: edges used by exactly one face, in face orientation.

    Parameters
    ----------
    faces : (m, 3) int

    Returns
    -------
    (k, 2) int64
    """
    f = np.asarray(faces, dtype=np.int64)
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    cnt = edge_use_counts(e)
    return e[cnt == 1]


def edge_use_counts(edges) -> np.ndarray:
    """For each (directed) edge, how many edges of the list join the same two vertices.

    Parameters
    ----------
    edges : (e, 2) int

    Returns
    -------
    (e,) int
    """
    e = np.asarray(edges, dtype=np.int64)
    if len(e) == 0:
        return np.zeros(0, np.int64)
    n = int(e.max()) + 1
    key = np.minimum(e[:, 0], e[:, 1]) * n + np.maximum(e[:, 0], e[:, 1])
    _, inv, cnt = np.unique(key, return_inverse=True, return_counts=True)
    return cnt[inv]


def _split_pinched_loops(be) -> list[np.ndarray]:
    """Closed loops from boundary edges, each edge used once (pinch vertices allowed).

    The directed edges are followed where they chain; where the faces' orientation is not
    consistent (a directed chain ends), the walk continues along any unused boundary edge."""
    out: dict = {}
    both: dict = {}
    for a, b in be:
        a, b = int(a), int(b)
        out.setdefault(a, []).append(b)
        both.setdefault(a, []).append(b)
        both.setdefault(b, []).append(a)
    used: set = set()

    def take(v):
        for w in out.get(v, []) + both[v]:
            key = (min(v, w), max(v, w))
            if key not in used:
                used.add(key)
                return w
        return None

    loops = []
    for start in sorted(both):
        while True:
            v = take(start)
            if v is None:
                break
            loop = [start]
            while v != start:
                loop.append(v)
                v = take(v)
                if v is None:
                    raise SynVAInputError("open boundary chain (boundary edges do not close into loops)")
            # a walk through a pinch vertex twice is split into simple loops there
            stack: list = []
            where: dict = {}
            for x in loop:
                if x in where:
                    k = where[x]
                    sub = stack[k:]
                    for y in sub[1:]:
                        del where[y]
                    del stack[k + 1:]
                    if len(sub) >= 3:
                        loops.append(np.array(sub, dtype=np.int64))
                else:
                    where[x] = len(stack)
                    stack.append(x)
            if len(stack) >= 3:
                loops.append(np.array(stack, dtype=np.int64))
    loops.sort(key=len, reverse=True)
    return loops


def boundary_loops(faces, *, pinched: bool = False) -> list[np.ndarray]:
    """Ordered boundary loops (list of vertex-id arrays), longest first.

    Parameters
    ----------
    faces : (m, 3) int
    pinched : bool
        Accept boundary vertices where loops touch (more than one outgoing boundary edge, as on
        raggedly cut real segments): the boundary is then split into closed loops by walking the
        directed boundary edges, each used once, and a pinch vertex appears in several loops.

    Raises
    ------
    SynVAInputError
        When a boundary vertex has more than one outgoing boundary edge and ``pinched`` is False,
        or when the boundary edges do not close into loops.

    Returns
    -------
    list of (k,) int64
    """
    be = boundary_edges(faces)
    if len(be) == 0:
        return []
    if pinched:
        return _split_pinched_loops(be)
    nxt = {}
    for a, b in be:
        if a in nxt:
            raise SynVAInputError(f"non-manifold boundary at vertex {int(a)}")
        nxt[int(a)] = int(b)
    loops, seen = [], set()
    for start in list(nxt):
        if start in seen:
            continue
        loop, v = [], start
        while v not in seen:
            seen.add(v)
            loop.append(v)
            v = nxt.get(v)
            if v is None:
                raise SynVAInputError("open boundary chain (boundary edges do not close into loops)")
        loops.append(np.array(loop, dtype=np.int64))
    loops.sort(key=len, reverse=True)
    return loops


def vertex_adjacency(faces, n_vertices: int) -> sp.csr_matrix:
    """Symmetric vertex adjacency matrix from triangle faces.

    Parameters
    ----------
    faces : (m, 3) int
    n_vertices : int

    Returns
    -------
    scipy.sparse.csr_matrix
        (n, n), ones where two vertices share an edge.
    """
    f = np.asarray(faces, dtype=np.int64)
    i = np.concatenate([f[:, 0], f[:, 1], f[:, 2], f[:, 1], f[:, 2], f[:, 0]])
    j = np.concatenate([f[:, 1], f[:, 2], f[:, 0], f[:, 0], f[:, 1], f[:, 2]])
    A = sp.coo_matrix((np.ones(len(i), dtype=np.int8), (i, j)), shape=(n_vertices, n_vertices)).tocsr()
    A.data[:] = 1
    return A


def region_components(adjacency: sp.csr_matrix, mask) -> tuple[int, np.ndarray]:
    """Connected components of the vertices in ``mask``.

    Parameters
    ----------
    adjacency : scipy.sparse.csr_matrix
    mask : (n,) bool

    Returns
    -------
    n_components : int
    labels : (n,) int
        Component of every vertex, -1 outside the mask.
    """
    mask = np.asarray(mask, bool)
    idx = np.flatnonzero(mask)
    sub = adjacency[idx][:, idx]
    n, lab = connected_components(sub, directed=False)
    out = np.full(len(mask), -1, dtype=np.int64)
    out[idx] = lab
    return n, out


def k_ring(adjacency: sp.csr_matrix, seeds, k: int) -> np.ndarray:
    """The vertices within ``k`` edges of ``seeds``.

    Parameters
    ----------
    adjacency : scipy.sparse.csr_matrix
    seeds : sequence of int
    k : int

    Returns
    -------
    (n,) bool
    """
    n = adjacency.shape[0]
    m = np.zeros(n, bool)
    m[np.asarray(seeds, dtype=np.int64)] = True
    for _ in range(int(k)):
        m = m | (adjacency @ m.astype(np.int8) > 0)
    return m


def extract_submesh(vertices, faces, face_mask=None):
    """Sub-mesh of the masked faces, without the vertices they do not use.

    The one unreferenced-vertex removal of the library; kept vertices stay in their order.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    face_mask : (m,) bool, optional
        Faces to keep (all by default: only the unreferenced vertices go).

    Returns
    -------
    vertices : (k, 3) float
        The vertices the kept faces use.
    faces : (j, 3) int
        The kept faces, re-indexed into ``vertices``.
    original_vertex_ids : (k,) int
        Each kept vertex's id in the input.
    """
    f = np.asarray(faces)
    if face_mask is not None:
        f = f[face_mask]
    ids = np.unique(f)
    remap = np.full(len(vertices), -1, np.int64)
    remap[ids] = np.arange(len(ids))
    return np.asarray(vertices)[ids], remap[f], ids


def check_labels(labels, n_vertices: int, *, name: str = "labels") -> np.ndarray:
    """Check per-vertex labels.

    Parameters
    ----------
    labels : array_like
    n_vertices : int
    name : str
        The argument name in the error message.

    Returns
    -------
    (n,) int8
        0, 1 or 2.

    Raises
    ------
    SynVAInputError
        For a wrong shape or a value outside 0/1/2.
    """
    lab = np.asarray(labels)
    if lab.shape != (n_vertices,):
        raise SynVAInputError(f"{name} must have one entry per vertex ({n_vertices}), got shape {lab.shape}")
    if lab.size and (not np.issubdtype(lab.dtype, np.integer) and not np.all(np.mod(lab, 1) == 0)):
        raise SynVAInputError(f"{name} must be integers in {{0, 1, 2}}")
    bad = ~np.isin(lab, (0, 1, 2))
    if bad.any():
        raise SynVAInputError(f"{name} must be in {{0, 1, 2}}, got values {sorted(set(lab[bad].tolist()))[:5]}")
    return lab.astype(np.int8)


__all__ = ["boundary_edges", "edge_use_counts", "boundary_loops", "vertex_adjacency", "region_components",
           "k_ring", "check_labels", "extract_submesh"]
