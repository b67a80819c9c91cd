"""Marching cubes and mesh cleaning (paper, Appendix SynVA-P1, "Meshing")."""

from __future__ import annotations

import numpy as np
import trimesh
from skimage import measure

from ..errors import SynVAInputError
from .sdf import Grid
from .topology import extract_submesh


def as_mesh(vertices, faces) -> trimesh.Trimesh:
    """A :class:`trimesh.Trimesh` that keeps the given vertex order (``process=False``).

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int

    Returns
    -------
    trimesh.Trimesh
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if v.ndim != 2 or v.shape[1] != 3:
        raise SynVAInputError(f"vertices must have shape (n, 3), got {v.shape}")
    if f.ndim != 2 or f.shape[1] != 3:
        raise SynVAInputError(f"faces must have shape (m, 3), got {f.shape}")
    if f.size and (f.min() < 0 or f.max() >= len(v)):
        raise SynVAInputError(f"faces index vertices 0..{len(v) - 1}, got indices {f.min()}..{f.max()}")
    return trimesh.Trimesh(v, f, process=False)


def marching_cubes(grid: Grid, *, level: float = 0.0) -> trimesh.Trimesh:
    """Extract the ``level`` iso-surface of a grid (negative inside) as an outward-oriented mesh.

    Parameters
    ----------
    grid : Grid
        Field values on a regular lattice; the iso-surface must not touch the grid border.
    level : float
        Iso-value, 0 for the SDF surface.

    Returns
    -------
    trimesh.Trimesh
    """
    vals = grid.values
    if vals.ndim != 3 or min(vals.shape) < 2:
        raise SynVAInputError(f"grid.values must be a 3-D array with >= 2 points per axis, got {vals.shape}")
    border = np.concatenate([vals[[0, -1]].ravel(), vals[:, [0, -1]].ravel(), vals[:, :, [0, -1]].ravel()])
    if np.any(border <= level):
        raise SynVAInputError("the surface touches the grid border; enlarge the grid (pad) so it is closed")
    verts, faces, _, _ = measure.marching_cubes(vals, level=level, spacing=(grid.voxel,) * 3,
                                                gradient_direction="ascent", allow_degenerate=True)
    mesh = as_mesh(verts + grid.origin, faces)
    if mesh.volume < 0:  # orientation guard (skimage conventions have changed between releases)
        mesh.invert()
    return mesh


def unique_rows(a) -> tuple[np.ndarray, np.ndarray]:
    """``np.unique(a, axis=0, return_index=True, return_inverse=True)`` for an integer (n, k) array,
    without the unique rows themselves: ``(first, inverse)``.

    The same lexicographic order and the same first occurrences (a stable sort), through
    ``np.lexsort`` instead of numpy's structured-view sort, which is about five times slower on the
    vertex keys of a marching-cubes mesh.

    Parameters
    ----------
    a : (n, k) int

    Returns
    -------
    first : (u,) int64
        Index of the first occurrence of each distinct row, in the rows' sorted order.
    inverse : (n,) int64
        Position of each row's value among the distinct rows.
    """
    a = np.asarray(a)
    if len(a) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    order = np.lexsort(a.T[::-1])
    s = a[order]
    new = np.ones(len(a), bool)
    new[1:] = (s[1:] != s[:-1]).any(axis=1)
    inverse = np.empty(len(a), np.int64)
    inverse[order] = np.cumsum(new) - 1
    return order[new].astype(np.int64), inverse


def clean_mesh(mesh: trimesh.Trimesh, *, merge_tol: float = 1e-6) -> trimesh.Trimesh:
    """Merge close vertices, drop degenerate and duplicate faces, unreferenced vertices, non-finite
    values; fix the winding so that normals point outwards; recompute vertex normals.

    Parameters
    ----------
    mesh : trimesh.Trimesh
    merge_tol : float
        Vertices closer than this (absolute units, via rounding) are merged.

    Returns
    -------
    trimesh.Trimesh
        A new mesh (the input is left untouched).

    Notes
    -----
    Faces that become degenerate by index (two corners merged) are removed; collinear slivers with
    three distinct corners are kept, since deleting them would open the surface (remeshing removes
    them later).
    """
    v = np.asarray(mesh.vertices, dtype=float)
    f = np.asarray(mesh.faces, dtype=np.int64)
    finite = np.all(np.isfinite(v), axis=1)
    if not finite.all():
        f = f[finite[f].all(axis=1)]
    key = np.round(v / merge_tol).astype(np.int64)
    key[~finite] = np.iinfo(np.int64).min
    first, inverse = unique_rows(key)
    f = inverse[f]
    v = v[first]
    ok = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])
    f = f[ok]
    uniq, _ = unique_rows(np.sort(f, axis=1))
    f = f[np.sort(uniq)]
    out = as_mesh(*extract_submesh(v, f)[:2])
    if out.is_watertight:
        # trimesh.repair.fix_normals, with the volume's sign from the divergence theorem (sum of
        # v0 . (v1 - v0) x (v2 - v0)) instead of mesh.volume's full mass properties (a third of
        # clean_mesh's time); the sign is the same unless the volume is within rounding of zero
        trimesh.repair.fix_winding(out)
        tri = out.triangles
        if np.einsum("ij,ij->", tri[:, 0], np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])) < 0.0:
            out.invert()
    else:
        trimesh.repair.fix_winding(out)
    out._cache.clear()
    return out


def euler_characteristic(mesh: trimesh.Trimesh) -> int:
    """``V - E + F`` counting unique edges.

    Parameters
    ----------
    mesh : trimesh.Trimesh

    Returns
    -------
    int
        2 for a closed genus-0 surface.
    """
    return int(len(mesh.vertices) - len(mesh.edges_unique) + len(mesh.faces))


def check_closed_surface(mesh: trimesh.Trimesh) -> list[str]:
    """Problems that make a vessel unusable.

    Parameters
    ----------
    mesh : trimesh.Trimesh

    Returns
    -------
    list of str
        Empty when the mesh is watertight, consistently wound, one piece and genus 0.
    """
    problems = []
    if not mesh.is_watertight:
        problems.append("not watertight")
    if not mesh.is_winding_consistent:
        problems.append("inconsistent winding")
    ncomp = int(trimesh.graph.connected_components(mesh.edges, nodes=np.arange(len(mesh.vertices)),
                                                   min_len=1).__len__())
    if ncomp != 1:
        problems.append(f"{ncomp} connected components")
    chi = euler_characteristic(mesh)
    if chi != 2:
        problems.append(f"Euler characteristic {chi} (genus-0 needs 2)")
    if not mesh.is_watertight or mesh.volume <= 0:
        problems.append("normals not outward (non-positive volume)")
    return problems


__all__ = ["unique_rows", "as_mesh", "marching_cubes", "clean_mesh", "euler_characteristic", "check_closed_surface"]
