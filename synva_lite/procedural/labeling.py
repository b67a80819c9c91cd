"""Vertex labels of a pathological vessel: provenance transfer, the paper's ray casting, consistency.

Labels: 0 vessel, 1 aneurysm, 2 ostium (aneurysm vertices adjacent to vessel vertices).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from ..geometry.proximity import closest_faces
from ..geometry.topology import region_components, vertex_adjacency


def transfer_face_labels(points, source_vertices, source_faces, face_labels) -> np.ndarray:
    """Label each point with the label of the closest face of the source mesh.

    Parameters
    ----------
    points : (n, 3) float
    source_vertices : (k, 3) float
    source_faces : (m, 3) int
    face_labels : (m,) int

    Returns
    -------
    (n,) int8
    """
    fi, _ = closest_faces(points, source_vertices, source_faces)
    return np.asarray(face_labels)[fi].astype(np.int8)


def raycast_labels(vertices, faces, sac_mesh, *, tolerance: float) -> np.ndarray:
    """The paper's labeling: a vertex is aneurysm (1) when the ray from the sac centroid towards it
    first meets the surface at the vertex's own distance (within ``tolerance``), i.e. when the
    vertex is visible from the centroid; where the ray meets nothing (it leaves through an
    opening), a k-d tree fallback marks vertices within ``tolerance`` of the sac.

    Kept for comparison (notebook 05): from inside the sac, the vessel wall across the neck is
    visible as well, so far more than the sac is marked.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
        The pathological surface being labeled.
    sac_mesh : trimesh.Trimesh
        The closed sac; its vertex centroid is the ray origin.
    tolerance : float
        Absolute distance tolerance.

    Returns
    -------
    (n,) int8
        1 aneurysm, 0 vessel.
    """
    import trimesh

    v = np.asarray(vertices, float)
    mesh = trimesh.Trimesh(v, np.asarray(faces), process=False)
    c = np.asarray(sac_mesh.vertices).mean(axis=0)
    d = v - c
    dist = np.linalg.norm(d, axis=1)
    dirs = d / np.maximum(dist, 1e-12)[:, None]
    locs, idx_ray, _ = mesh.ray.intersects_location(np.repeat(c[None], len(v), axis=0), dirs,
                                                    multiple_hits=False)
    hit = np.full(len(v), np.nan)
    hit[idx_ray] = np.linalg.norm(locs - c, axis=1)
    lab = np.zeros(len(v), np.int8)
    ok = np.isfinite(hit)
    lab[ok] = (np.abs(hit[ok] - dist[ok]) < tolerance).astype(np.int8)
    if (~ok).any():
        near, _ = cKDTree(np.asarray(sac_mesh.vertices)).query(v[~ok])
        lab[~ok] = (near < tolerance).astype(np.int8)
    return lab


def make_consistent(faces, labels01) -> np.ndarray:
    """Consistent 0/1/2 labels from a binary vessel(0)/aneurysm(1) labeling.

    Keeps the largest connected aneurysm region (smaller ones become vessel) and the largest vessel
    region (smaller islands become aneurysm), then marks as ostium (2) the aneurysm vertices with a
    vessel neighbour. Afterwards no face holds both a 0 and a 1 vertex.

    Parameters
    ----------
    faces : (m, 3) int
    labels01 : (n,) int

    Returns
    -------
    (n,) int8
    """
    lab = np.asarray(labels01, dtype=np.int8).copy()
    n = len(lab)
    A = vertex_adjacency(faces, n)
    for cls in (1, 0):
        mask = lab == cls
        if not mask.any():
            continue
        k, comp = region_components(A, mask)
        if k > 1:
            sizes = np.bincount(comp[mask], minlength=k)
            big = int(np.argmax(sizes))
            lab[mask & (comp != big)] = 1 - cls
    vessel = (lab == 0).astype(np.int8)
    touches = (A @ vessel) > 0
    lab[(lab == 1) & touches] = 2
    return lab


__all__ = ["transfer_face_labels", "raycast_labels", "make_consistent"]
