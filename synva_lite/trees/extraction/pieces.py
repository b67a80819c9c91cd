"""Surfaces in pieces: a whole vessel model is several connected surfaces in one file (the
segmentation leaves arteries that do not meet in the scan apart); :func:`synva_lite.trees.from_mesh`
converts one of them, by rank (``piece``), and :func:`vessel_pieces` says which are vessels."""

from __future__ import annotations

import numpy as np
import trimesh

from ...errors import check_range
from ...geometry.surface import piece_sizes


def prepared_surface(mesh, name: str = "mesh"):
    """A surface as :func:`synva_lite.trees.from_mesh` reads it: non-manifold edges repaired, duplicate
    vertices merged, all pieces kept.

    Parameters
    ----------
    mesh : trimesh.Trimesh, (vertices, faces) or path
    name : str
        Used in messages (a path's own name replaces the default).

    Returns
    -------
    vertices : (n, 3) float
    faces : (m, 3) int
    removed : int
        Faces the manifold repair removed.
    name : str
    """
    if isinstance(mesh, trimesh.Trimesh):
        v, f = np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int64)
    elif isinstance(mesh, (tuple, list)) and len(mesh) == 2:
        v, f = np.asarray(mesh[0], float), np.asarray(mesh[1], np.int64)
    else:
        from ...io import read_surface

        v, f = read_surface(mesh, name=name, single_piece=False, repair=True)
        name = str(mesh) if name == "mesh" else name
    from ...geometry.surface import prepare_surface, repair_manifold

    v, f, removed = repair_manifold(v, f)
    v, f, _ = prepare_surface(v, f, name=name, single_piece=False)
    return v, f, removed, name


def vessel_pieces(mesh, *, name: str = "mesh", min_fraction: float = 0.05) -> np.ndarray:
    """Face counts of a surface's vessel pieces: its connected pieces with at least ``min_fraction``
    of the largest one's faces, largest first; piece ``k`` of the result is ``from_mesh(..., piece=k)``.

    IntrA's six complete models have 10 to 44 pieces each (after the merge of duplicate vertices);
    1 to 4 of them hold 5 % of the largest one's faces or more: the main trees (1,155 to 1,859
    nodes) and trees of 0 to 13 bifurcations. The next ones (0.3 to 4.6 % of the largest) are
    smaller vessels on their own, at most about 30 units across; the 10 of them tried all convert,
    with 0 to 2 bifurcations each. Lower ``min_fraction`` to keep them.

    Parameters
    ----------
    mesh : trimesh.Trimesh, (vertices, faces) or path
    name : str
        Used in messages.
    min_fraction : float
        In (0, 1].

    Returns
    -------
    (k,) int
    """
    check_range("min_fraction", min_fraction, 0.0, 1.0, lo_open=True)
    v, f, _, _ = prepared_surface(mesh, name)
    sizes = piece_sizes(v, f)
    return sizes[sizes >= min_fraction * sizes[0]]


__all__ = ["vessel_pieces", "prepared_surface"]
