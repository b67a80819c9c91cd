"""Writers of the datasets' on-disk layouts (IntrA OBJ + .ad, CMHA STL pairs).

For tests and lessons that need a case in a dataset's exact layout, and for users who want to
hand SynVA samples to tools written for those datasets.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from synva_lite.geometry.topology import check_labels


def write_obj(path, vertices, faces):
    """Write vertices and triangles as a minimal OBJ (1-based indices), the layout IntrA uses.

    Parameters
    ----------
    path : str or Path
    vertices : (n, 3) float
    faces : (m, 3) int

    Returns
    -------
    Path
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    v = np.asarray(vertices, float)
    f = np.asarray(faces, np.int64) + 1
    lines = [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in v] + [f"f {a} {b} {c}" for a, b, c in f]
    path.write_text("\n".join(lines) + "\n")
    return path


def write_ad(path, vertices, labels, normals=None):
    """Write an IntrA ``.ad`` file: rows ``x y z nx ny nz label``.

    Parameters
    ----------
    path : str or Path
    vertices : (n, 3) float
    labels : (n,) int
    normals : (n, 3) float, optional
        Default: zeros.

    Returns
    -------
    Path
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    v = np.asarray(vertices, float)
    n = np.tile([0.0, 0.0, 1.0], (len(v), 1)) if normals is None else np.asarray(normals, float)
    lab = check_labels(labels, len(v)) if len(labels) == len(v) else np.asarray(labels)
    np.savetxt(path, np.column_stack([v, n, lab]), fmt=["%.6f"] * 6 + ["%d"])
    return path


def write_intra_case(root, key: str, vertices, faces, labels, normals=None):
    """Write ``root/annotated/obj/<key>_full.obj`` and ``root/annotated/ad/<key>-_norm.ad``.

    Parameters
    ----------
    root : str or Path
    key : str
    vertices : (n, 3) float
    faces : (m, 3) int
    labels : (n,) int
    normals : (n, 3) float, optional

    Returns
    -------
    (Path, Path)
        The OBJ and the ``.ad`` file.
    """
    root = Path(root)
    return (write_obj(root / "annotated" / "obj" / f"{key}_full.obj", vertices, faces),
            write_ad(root / "annotated" / "ad" / f"{key}-_norm.ad", vertices, labels, normals))


def write_cmha_case(root, patient: str, vertices, faces, dome_vertices, dome_faces):
    """Write ``root/<patient>/<patient>.stl`` (artery + aneurysm) and ``<patient>_aneurysm.stl``.

    Parameters
    ----------
    root : str or Path
    patient : str
    vertices : (n, 3) float
    faces : (m, 3) int
    dome_vertices : (k, 3) float
    dome_faces : (j, 3) int

    Returns
    -------
    Path
        The patient folder.
    """
    import trimesh

    d = Path(root) / patient
    d.mkdir(parents=True, exist_ok=True)
    trimesh.Trimesh(vertices, faces, process=False).export(d / f"{patient}.stl")
    trimesh.Trimesh(dome_vertices, dome_faces, process=False).export(d / f"{patient}_aneurysm.stl")
    return d


__all__ = ["write_obj", "write_ad", "write_intra_case", "write_cmha_case"]
