"""Cutting a triangle mesh along the zero level of a per-vertex function."""

from __future__ import annotations

import numpy as np

from .topology import extract_submesh, region_components, vertex_adjacency


def cut_levelset(vertices, faces, labels, s, local=None, *, eps: float = 0.0):
    """Remove the part of the surface where ``s > 0``, splitting the triangles the zero level crosses.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    labels : (n,) array
        Carried along; a new vertex on a cut edge takes the label of the kept end.
    s : (n,) float
        The level-set function at the vertices (linear along edges); ``s > 0`` is removed.
    local : (m,) bool, optional
        Only these faces are cut or removed; the others are kept whole.
    eps : float
        ``|s| < eps`` counts as 0 (on the cut), which avoids slivers.

    Returns
    -------
    (vertices, faces, labels) of the kept part, unused vertices dropped (order kept).
    """
    v = np.asarray(vertices, float)
    f = np.asarray(faces, np.int64)
    lab = np.asarray(labels)
    s = np.array(s, dtype=float)
    s[np.abs(s) < eps] = 0.0
    local = np.ones(len(f), bool) if local is None else np.asarray(local, bool)
    beyond = s[f] > 0
    keep_whole = ~local | ~beyond.any(axis=1)
    new_faces = [f[keep_whole]]
    mixed = np.flatnonzero(local & beyond.any(axis=1) & ~beyond.all(axis=1))
    new_v, new_l = [], []
    edge_ids: dict = {}

    def cut(a, b):  # a kept (s <= 0), b removed (s > 0)
        if s[a] == 0.0:
            return a
        key = (a, b)
        if key not in edge_ids:
            t = s[a] / (s[a] - s[b])
            new_v.append(v[a] + t * (v[b] - v[a]))
            new_l.append(lab[a])
            edge_ids[key] = len(v) + len(new_v) - 1
        return edge_ids[key]

    extra = []
    for fi in mixed:
        tri = [int(x) for x in f[fi]]
        out = [s[x] > 0 for x in tri]
        if sum(out) == 2:
            k = out.index(False)
            a, b, c = tri[k], tri[(k + 1) % 3], tri[(k + 2) % 3]
            extra.append([a, cut(a, b), cut(a, c)])
        else:
            k = out.index(True)
            c, a, b = tri[k], tri[(k + 1) % 3], tri[(k + 2) % 3]
            ebc, eac = cut(b, c), cut(a, c)
            extra.append([a, b, ebc])
            extra.append([a, ebc, eac])
    if extra:
        new_faces.append(np.asarray(extra, np.int64))
    f2 = np.concatenate(new_faces)
    f2 = f2[(f2[:, 0] != f2[:, 1]) & (f2[:, 1] != f2[:, 2]) & (f2[:, 0] != f2[:, 2])]
    v2 = np.concatenate([v, np.asarray(new_v).reshape(-1, 3)])
    l2 = np.concatenate([lab, np.asarray(new_l, dtype=lab.dtype)])
    v3, f3, ids = extract_submesh(v2, f2)
    return v3, f3, l2[ids]


def cut_plane(vertices, faces, labels, *, origin, normal, local_center, local_radius, connected: bool = False):
    """Remove the part of the surface beyond a plane, only among faces near ``local_center``.

    Faces with a vertex within ``local_radius`` of ``local_center`` are clipped against the plane
    (``(x - origin) . normal > 0`` is removed); other faces are left untouched. New vertices on
    cut edges take the label of the kept end.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    labels : (n,) int
    origin, normal : (3,) float
        The plane; the side ``normal`` points to is removed.
    local_center : (3,) float
    local_radius : float
        Only faces with a vertex within this distance of ``local_center`` are cut.
    connected : bool
        Cut only the piece beyond the plane that holds the vertex nearest ``local_center`` (the
        vertices beyond the plane and within ``local_radius`` that are joined to it by edges), so
        that another branch which crosses the plane near the end keeps its wall. For a vessel end
        whose cap is the only surface beyond the plane nearby the cut is the same.

    Returns
    -------
    vertices, faces, labels
        The cut surface.
    """
    v = np.asarray(vertices, float)
    f = np.asarray(faces, np.int64)
    n = np.asarray(normal, float)
    n = n / np.linalg.norm(n)
    eps = 1e-9 * max(local_radius, 1e-12)
    s = (v - origin) @ n
    near = np.linalg.norm(v - local_center, axis=1) < local_radius
    # "beyond" as cut_levelset counts it
    local = _beyond_piece(v, f, s >= eps, near, local_center) if connected else near[f].any(axis=1)
    return cut_levelset(v, f, labels, s, local, eps=eps)


def _beyond_piece(v, f, beyond, near, center):
    """Faces that touch the edge-connected piece of ``beyond & near`` vertices holding the one nearest
    ``center`` (none when no vertex is beyond)."""
    cand = beyond & near
    if not cand.any():
        return np.zeros(len(f), bool)
    _, comp = region_components(vertex_adjacency(f, len(v)), cand)
    idx = np.flatnonzero(cand)
    seed = idx[np.argmin(np.linalg.norm(v[idx] - center, axis=1))]
    return (comp == comp[seed])[f].any(axis=1)


__all__ = ["cut_levelset", "cut_plane"]
