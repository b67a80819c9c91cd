"""Readers of the public datasets' files (IntrA ``.obj`` and ``.ad``, any surface meshio or trimesh
reads) and the projection of a separate dome surface onto its vessel (AneuX, CMHA).
"""

from __future__ import annotations

import numpy as np

from synva_lite.errors import SynVAFormatError, SynVAInputError


def read_obj(path):
    """Vertices and triangles of an OBJ (``f a/b/c`` forms accepted), in file order.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    vertices : (n, 3) float
    faces : (m, 3) int64
    """
    v, f = [], []
    with open(path) as fh:
        for ln in fh:
            if ln.startswith("v "):
                v.append([float(x) for x in ln.split()[1:4]])
            elif ln.startswith("f "):
                idx = [int(tok.split("/")[0]) for tok in ln.split()[1:]]
                if len(idx) < 3:
                    raise SynVAFormatError(f"{path}: a face with fewer than 3 vertices")
                for k in range(1, len(idx) - 1):  # fan-triangulate polygons
                    f.append([idx[0], idx[k], idx[k + 1]])
    if not v or not f:
        raise SynVAFormatError(f"{path}: no vertices or faces")
    f = np.asarray(f, np.int64)
    f = np.where(f < 0, len(v) + f, f - 1)
    return np.asarray(v, float), f


def read_ad(path):
    """An IntrA ``.ad`` file.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    (n, 7) float
        Rows ``x y z nx ny nz label``.
    """
    try:
        a = np.loadtxt(path, ndmin=2)
    except (OSError, ValueError) as exc:
        raise SynVAFormatError(f"{path}: not an IntrA .ad file ({exc})") from exc
    if a.shape[1] != 7:
        raise SynVAFormatError(f"{path}: rows must have 7 columns (x y z nx ny nz label), got {a.shape[1]}")
    lab = a[:, 6]
    if not np.all(np.isin(lab, (0, 1, 2))):
        raise SynVAFormatError(f"{path}: labels must be 0, 1 or 2")
    return a


def read_surface(path):
    """Vertices and triangles of a surface file: :func:`synva_lite.io.read_surface` (one reader for all).

    Several pieces are allowed here: the converters apply the paper's filters (more than one
    aneurysm, more than one ostium ring) themselves and record them as exclusions.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    vertices, faces
    """
    from synva_lite.io import read_surface as _read

    return _read(path, name="surface", single_piece=False)


def label_by_dome(vertices, faces, dome_vertices, dome_faces, *, tolerance: float | None = None):
    """Labels on a vessel from a separate dome surface: 1 on the dome, 2 on its rim, 0 elsewhere.

    A vessel vertex is on the dome when it lies within ``tolerance`` of the dome surface (default:
    a quarter of the vessel's mean edge length); :func:`make_consistent` then keeps the largest
    region and marks the rim.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    dome_vertices : (k, 3) float
    dome_faces : (j, 3) int
    tolerance : float, optional

    Returns
    -------
    (n,) int8
    """
    from synva_lite.geometry.proximity import closest_faces
    from synva_lite.procedural.labeling import make_consistent

    v = np.asarray(vertices, float)
    f = np.asarray(faces, np.int64)
    if tolerance is None:
        tolerance = 0.25 * float(np.linalg.norm(v[f[:, 0]] - v[f[:, 1]], axis=1).mean())
    _, d = closest_faces(v, dome_vertices, dome_faces)
    lab01 = (d <= tolerance).astype(np.int8)
    if not lab01.any():
        raise SynVAInputError("the dome surface does not lie on the vessel surface (no vertex within tolerance)")
    return make_consistent(f, lab01)


def _aneurysm_regions(faces, labels) -> int:
    from synva_lite.geometry.topology import region_components, vertex_adjacency

    A = vertex_adjacency(faces, len(labels))
    k, _ = region_components(A, np.asarray(labels) >= 1)
    return int(k)


__all__ = ["read_obj", "read_ad", "read_surface", "label_by_dome"]
