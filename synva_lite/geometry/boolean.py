"""Boolean union with per-triangle provenance through manifold3d.

Each input is wrapped with ``.as_original()``, so the output mesh reports, for every triangle, the
input it came from (``run_original_id``): exact labels at no cost.
"""

from __future__ import annotations

import manifold3d
import numpy as np
import trimesh

from ..errors import SynVAGenerationError
from .meshing import as_mesh


def _to_manifold(mesh: trimesh.Trimesh, name: str) -> manifold3d.Manifold:
    mg = manifold3d.Mesh(vert_properties=np.asarray(mesh.vertices, dtype=np.float32),
                         tri_verts=np.asarray(mesh.faces, dtype=np.uint32))
    m = manifold3d.Manifold(mg)
    if m.status() != manifold3d.Error.NoError or m.is_empty():
        raise SynVAGenerationError(f"{name} is not a closed manifold mesh ({m.status()})")
    return m


def hull_sweep(rings, *, fill_voids: bool = False) -> trimesh.Trimesh:
    """Union of the convex hulls of consecutive point sets: a swept solid through ``rings``.

    Parameters
    ----------
    rings : sequence of ((m, 3) float, (k, 3) float) pairs
        Each pair's convex hull is one piece (for a vessel: two consecutive cross-section rings).
    fill_voids : bool
        Fill the pockets the pieces enclose between them (drop the inward-facing shells, of negative
        volume, that bound them); otherwise they stay as inner shells.

    Returns
    -------
    trimesh.Trimesh
        The union (manifold3d), closed and outward-oriented, vertices in canonical order. Unlike a
        loft through the rings it cannot self-intersect, whatever the rings' tilt; a concave ring
        is filled to its hull over one step.
    """
    parts = [manifold3d.Manifold.hull_points(np.vstack([np.asarray(a, np.float32), np.asarray(b, np.float32)]))
             for a, b in rings]
    if not parts:
        raise SynVAGenerationError("hull_sweep: no ring pairs")
    out = manifold3d.Manifold.batch_boolean(parts, manifold3d.OpType.Add) if len(parts) > 1 else parts[0]
    if out.is_empty():
        raise SynVAGenerationError("hull_sweep: the union is empty")
    mg = out.to_mesh()
    verts = np.asarray(mg.vert_properties, dtype=np.float64)[:, :3]
    tri = np.asarray(mg.tri_verts, dtype=np.int64)
    verts, tri = _drop_shells(verts, tri, voids=fill_voids)
    verts, tri, _ = canonical_order(verts, tri, np.zeros(len(tri), np.int64))
    return as_mesh(verts, tri)


def _drop_shells(verts, tri, rel: float = 1e-9, voids: bool = False):
    """Without the closed shells that enclose no volume (``|V| <= rel * max |V|``), and with
    ``voids`` without those of negative volume too (the boundaries of enclosed pockets).

    Pieces that share a ring exactly (consecutive hulls of a sweep) touch along coplanar faces, and
    the union leaves a few flat shells of 4 to 24 faces there; they are no part of the solid, but
    they would count as extra components and holes in the Euler characteristic. Genuine inner
    voids (a pocket between pieces at a bifurcation) have volume and stay.
    """
    from .topology import extract_submesh, region_components, vertex_adjacency

    if len(tri) == 0:
        return verts, tri
    k, lab_v = region_components(vertex_adjacency(tri, len(verts)), np.ones(len(verts), bool))
    if k == 1:
        return verts, tri
    lab = lab_v[tri[:, 0]]
    a, b, c = verts[tri[:, 0]], verts[tri[:, 1]], verts[tri[:, 2]]
    vol = np.bincount(lab, weights=np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0, minlength=k)
    keep = (vol if voids else np.abs(vol)) > rel * np.abs(vol).max()
    return extract_submesh(verts, tri, keep[lab])[:2]


def union_with_provenance(meshes) -> tuple[trimesh.Trimesh, np.ndarray]:
    """Union of closed meshes; returns the mesh and, per face, the index of its source mesh.

    Parameters
    ----------
    meshes : sequence of trimesh.Trimesh
        Closed, consistently oriented meshes.

    Returns
    -------
    mesh : trimesh.Trimesh
    source : (m,) int
        ``source[f]`` is the index in ``meshes`` of the input that face ``f`` came from.
    """
    parts = [_to_manifold(m, f"meshes[{i}]").as_original() for i, m in enumerate(meshes)]
    ids = [p.original_id() for p in parts]
    out = parts[0]
    for p in parts[1:]:
        out = out + p
    if out.is_empty():
        raise SynVAGenerationError("boolean union produced an empty mesh")
    mg = out.to_mesh()
    tri = np.asarray(mg.tri_verts, dtype=np.int64)
    verts = np.asarray(mg.vert_properties, dtype=np.float64)[:, :3]
    run_index = np.asarray(mg.run_index, dtype=np.int64)
    run_id = np.asarray(mg.run_original_id, dtype=np.int64)
    per_run = np.repeat(run_id, np.diff(run_index) // 3)
    lookup = {int(oid): k for k, oid in enumerate(ids)}
    source = np.array([lookup[int(o)] for o in per_run], dtype=np.int64) if len(per_run) else np.zeros(0, int)
    if len(source) != len(tri):
        raise SynVAGenerationError("boolean union: provenance does not cover every triangle")
    verts, tri, source = canonical_order(verts, tri, source)
    return as_mesh(verts, tri), source


def canonical_order(vertices, faces, face_data=None):
    """Sort vertices lexicographically and faces by their (rotated) vertex ids.

    manifold3d runs in parallel, so the order of its output can change from run to run; a canonical
    order makes everything downstream (remeshing, labels, files) byte-identical for the same seed.
    Face orientation is kept (faces are only rotated).

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    face_data : (m, ...) array, optional
        Permuted with the faces.

    Returns
    -------
    vertices, faces[, face_data]
    """
    v = np.asarray(vertices)
    f = np.asarray(faces, np.int64)
    order = np.lexsort((v[:, 2], v[:, 1], v[:, 0]))
    inv = np.empty_like(order)
    inv[order] = np.arange(len(order))
    f = inv[f]
    r = np.argmin(f, axis=1)
    rows = np.arange(len(f))
    f = np.stack([f[rows, (r + k) % 3] for k in range(3)], axis=1)
    forder = np.lexsort((f[:, 2], f[:, 1], f[:, 0]))
    out = (v[order], f[forder])
    return out + ((np.asarray(face_data)[forder],) if face_data is not None else ())


__all__ = ["hull_sweep", "union_with_provenance", "canonical_order"]
