"""Atomic file writing and a small, exact binary PLY writer/reader.

Files are written to a temporary name in the same folder and renamed, so that a reader never sees
a half-written file. The PLY files are plain ``binary_little_endian 1.0`` with float64 vertex
coordinates, which trimesh, meshio, MeshLab, ParaView and Open3D read.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import tempfile
import warnings
from pathlib import Path

import numpy as np

from .errors import SynVAFormatError, SynVAInputError
from .filecheck import check_surface_file

#: Surface formats :func:`write_surface` writes, chosen by the file's extension.
SURFACE_SUFFIXES = (".ply", ".stl", ".obj", ".vtp", ".vtk")

_PLY_TYPES = {np.dtype("<f8"): "double", np.dtype("<f4"): "float", np.dtype("u1"): "uchar",
              np.dtype("i1"): "char", np.dtype("<i4"): "int", np.dtype("<u4"): "uint"}
_PLY_NAMES = {v: k for k, v in _PLY_TYPES.items()}
_PLY_NAMES.update({"float64": np.dtype("<f8"), "float32": np.dtype("<f4"), "uint8": np.dtype("u1"),
                   "int8": np.dtype("i1"), "int32": np.dtype("<i4"), "uint32": np.dtype("<u4")})


def umask() -> int:
    """The process umask (read from ``/proc`` where possible, so that no thread sees it changed).

    Returns
    -------
    int
        The mask, e.g. ``0o022``.
    """
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    old = os.umask(0o022)
    os.umask(old)
    return old


def write_bytes_atomic(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file and an atomic rename.

    A reader never sees a half-written file, and an existing file is replaced only once the new
    bytes are complete on disk. The file gets the mode a plain ``open`` would give it (``0o666``
    less the umask), not the temporary file's ``0o600``.

    Parameters
    ----------
    path : str or Path
    data : bytes

    Returns
    -------
    Path
    """
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return path


@contextlib.contextmanager
def atomic_path(path, *, keep_suffix: bool = False):
    """A temporary name beside ``path`` to write to; renamed to ``path`` when the block ends well.

    The file gets the mode a plain ``open`` would give it (``0o666`` less the umask); on an error
    the temporary file is removed and ``path`` is left as it was.

    Parameters
    ----------
    path : str or Path
    keep_suffix : bool
        End the temporary name in ``path``'s extension (for writers that pick the format by it).

    Yields
    ------
    Path
        The temporary file (it exists, empty).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp" + (path.suffix if keep_suffix else ""),
                               dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o666 & ~umask())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def file_sha256(path, *, chunk: int = 1 << 20) -> str:
    """The SHA-256 of a file's bytes, read in blocks of ``chunk`` bytes.

    Parameters
    ----------
    path : str or Path
    chunk : int

    Returns
    -------
    str
        Hex digest.
    """
    import hashlib

    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(chunk), b""):
            h.update(block)
    return h.hexdigest()


def json_bytes(obj) -> bytes:
    """Deterministic JSON (sorted keys, NumPy scalars and arrays as numbers and lists).

    Parameters
    ----------
    obj : JSON-like
        Dicts, lists, numbers, strings, NumPy scalars and arrays.

    Returns
    -------
    bytes
        UTF-8, indented by 2, with a final newline.
    """
    return (json.dumps(obj, indent=2, sort_keys=True, default=_json_default) + "\n").encode()


def _json_default(o):
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"{type(o).__name__} is not JSON serialisable")


def npy_bytes(arr) -> bytes:
    """The bytes of ``arr`` in NumPy's ``.npy`` format (no pickles).

    Parameters
    ----------
    arr : array_like

    Returns
    -------
    bytes
    """
    import io

    buf = io.BytesIO()
    np.save(buf, np.asarray(arr), allow_pickle=False)
    return buf.getvalue()


def ply_bytes(vertices, faces=None, *, normals=None, colors=None, scalars=None) -> bytes:
    """A binary little-endian PLY file's bytes.

    Parameters
    ----------
    vertices : (n, 3) float
        Written as float64 ``x y z``.
    faces : (m, 3) int, optional
        Triangles (``vertex_indices``, int32); None for a point cloud.
    normals : (n, 3) float, optional
        ``nx ny nz`` (float64).
    colors : (n, 3) uint8, optional
        ``red green blue``.
    scalars : dict of str to (n,) array, optional
        Extra per-vertex properties, in their own dtypes.

    Returns
    -------
    bytes
    """
    v = np.asarray(vertices, dtype="<f8")
    cols = [("x", v[:, 0]), ("y", v[:, 1]), ("z", v[:, 2])]
    if normals is not None:
        n = np.asarray(normals, dtype="<f8")
        cols += [("nx", n[:, 0]), ("ny", n[:, 1]), ("nz", n[:, 2])]
    if colors is not None:
        c = np.asarray(colors, dtype="u1")
        cols += [("red", c[:, 0]), ("green", c[:, 1]), ("blue", c[:, 2])]
    for name, arr in (scalars or {}).items():
        a = np.asarray(arr)
        a = a.astype("<i4") if a.dtype.kind in "iub" else a.astype("<f8")
        cols.append((name, a))
    vt = np.dtype([(name, a.dtype.newbyteorder("<") if a.dtype.itemsize > 1 else a.dtype) for name, a in cols])
    rec = np.empty(len(v), dtype=vt)
    for name, a in cols:
        rec[name] = a
    header = ["ply", "format binary_little_endian 1.0", "comment synva_lite", f"element vertex {len(v)}"]
    header += [f"property {_PLY_TYPES[np.dtype(vt[name])]} {name}" for name, _ in cols]
    body = rec.tobytes()
    if faces is not None:
        f = np.asarray(faces, dtype="<i4")
        header += [f"element face {len(f)}", "property list uchar int vertex_indices"]
        frec = np.empty(len(f), dtype=np.dtype([("n", "u1"), ("i", "<i4", (3,))]))
        frec["n"] = 3
        frec["i"] = f
        body += frec.tobytes()
    header.append("end_header")
    return ("\n".join(header) + "\n").encode("ascii") + body


def write_ply_atomic(path, vertices, faces=None, **kw) -> Path:
    """Write a binary PLY atomically.

    Parameters
    ----------
    path : str or Path
    vertices, faces
        As in :func:`ply_bytes`.
    **kw
        ``normals``, ``colors``, ``scalars`` of :func:`ply_bytes`.

    Returns
    -------
    Path
    """
    return write_bytes_atomic(path, ply_bytes(vertices, faces, **kw))


def read_ply(path) -> dict:
    """Read a PLY written by :func:`ply_bytes` (binary little endian, triangles).

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    dict
        ``vertex`` (a structured array of the vertex properties) and ``faces`` ((m, 3) int64, or
        None for a point cloud).

    Raises
    ------
    SynVAFormatError
        Naming the file, when it is missing, truncated or not such a PLY.
    """
    path = Path(path)
    if not path.is_file():
        raise SynVAFormatError(f"missing file: {path}")
    data = path.read_bytes()
    end = data.find(b"end_header\n")
    if not data.startswith(b"ply\n") or end < 0:
        raise SynVAFormatError(f"{path}: not a PLY file (no header)")
    lines = data[:end].decode("ascii", "replace").splitlines()
    if "format binary_little_endian 1.0" not in lines:
        raise SynVAFormatError(f"{path}: only binary_little_endian PLY is supported here")
    elements, cur = [], None
    for ln in lines:
        parts = ln.split()
        if parts[:1] == ["element"]:
            cur = [parts[1], int(parts[2]), []]
            elements.append(cur)
        elif parts[:1] == ["property"] and cur is not None:
            if parts[1] == "list":
                cur[2].append(("__list__", parts[2], parts[3], parts[4]))
            else:
                if parts[1] not in _PLY_NAMES:
                    raise SynVAFormatError(f"{path}: unsupported PLY property type {parts[1]!r}")
                cur[2].append((parts[2], _PLY_NAMES[parts[1]]))
    off = end + len(b"end_header\n")
    out = {"vertex": None, "faces": None}
    for name, count, props in elements:
        if props and props[0][0] == "__list__":
            dt = np.dtype([("n", _PLY_NAMES[props[0][1]]), ("i", _PLY_NAMES[props[0][2]], (3,))])
        else:
            dt = np.dtype(props)
        nbytes = dt.itemsize * count
        if off + nbytes > len(data):
            raise SynVAFormatError(f"{path}: truncated ({len(data)} bytes, the header announces more)")
        arr = np.frombuffer(data, dtype=dt, count=count, offset=off)
        off += nbytes
        if name == "vertex":
            out["vertex"] = arr
        elif name == "face":
            if count and np.any(arr["n"] != 3):
                raise SynVAFormatError(f"{path}: only triangle faces are supported")
            out["faces"] = arr["i"].astype(np.int64)
    if out["vertex"] is None:
        raise SynVAFormatError(f"{path}: no vertex element")
    return out


def ply_xyz(rec) -> np.ndarray:
    """The coordinates of a PLY vertex record array.

    Parameters
    ----------
    rec : structured array
        With fields ``x``, ``y``, ``z`` (the ``vertex`` of :func:`read_ply`).

    Returns
    -------
    (n, 3) float64
    """
    return np.stack([rec["x"], rec["y"], rec["z"]], axis=1).astype(np.float64)


def read_surface(path, *, name: str = "mesh", single_piece: bool = True, repair: bool = False):
    """Vertices and triangles of a surface file (PLY, STL, OBJ, VTP, VTK ... through pyvista), checked.

    The one surface reader of synva_lite: the file's vertex order is kept, except that exact
    duplicate vertices (an STL stores one copy per triangle) are merged, and the surface goes
    through :func:`synva_lite.geometry.surface.prepare_surface` (clear errors for non-finite
    coordinates, several pieces, non-manifold edges).

    Parameters
    ----------
    path : str or Path
    name : str
        The argument name used in error messages.
    single_piece : bool
        Refuse a surface in several disconnected pieces (``False`` for parts such as a dome
        surface, whose pieces a caller checks itself).
    repair : bool
        Repair non-manifold edges and vertices first
        (:func:`synva_lite.geometry.surface.repair_manifold`; it removes faces, so the vertex order
        is not kept); by default such a surface is refused with an error.

    Returns
    -------
    vertices : (n, 3) float
    faces : (m, 3) int
    """
    import pyvista as pv

    from .geometry.surface import prepare_surface

    p = Path(path)
    if not p.is_file():
        raise SynVAInputError(f"{name}: {p} does not exist or is not a file")
    check_surface_file(p, name=name)
    vtk_log = logging.getLogger()  # pyvista forwards VTK's reader errors to the root logger
    level = vtk_log.level
    try:
        vtk_log.setLevel(logging.CRITICAL)
        with warnings.catch_warnings(record=True) as caught, pv.vtk_verbosity("off"):
            warnings.simplefilter("always")
            m = pv.read(p)
            if not isinstance(m, pv.PolyData):
                m = m.extract_surface(algorithm=None)
            m = m.triangulate()
    except Exception as exc:  # vtk readers raise various errors
        if "not able to be automatically read" in str(exc):
            raise SynVAFormatError(f"{name}: {p}: no surface reader for the extension {p.suffix or '(none)'!r} "
                                   f"(surface files: {', '.join(SURFACE_SUFFIXES)}, ...)") from None
        raise SynVAFormatError(f"{name}: cannot read {p} as a surface ({exc})") from exc
    finally:
        vtk_log.setLevel(level)
    failed = [str(w.message).splitlines()[0] for w in caught if "error while reading" in str(w.message)]
    if failed:
        raise SynVAFormatError(f"{name}: {p} is damaged (VTK's reader failed: {failed[0]})")
    faces = np.asarray(m.faces)
    if faces.size == 0:
        raise SynVAFormatError(f"{name}: {p} holds no triangles")
    v, f = np.asarray(m.points, float), faces.reshape(-1, 4)[:, 1:]
    if repair:
        from .geometry.surface import repair_manifold

        v, f, _ = repair_manifold(v, f)
    v, f, _ = prepare_surface(v, f, name=f"{name} ({p.name})", single_piece=single_piece)
    return v, f


def write_surface(path, vertices, faces, *, normals=None) -> Path:
    """Write a triangle surface in the format its extension names, atomically.

    ``.ply`` is synva_lite's binary PLY (float64, with normals when given); ``.stl`` binary STL,
    ``.obj`` Wavefront OBJ (both through trimesh, vertex order kept); ``.vtp`` / ``.vtk`` VTK's
    XML and legacy poly data (through pyvista).

    Parameters
    ----------
    path : str or Path
        Its extension (case-insensitive) picks the format: one of :data:`SURFACE_SUFFIXES`.
    vertices : (n, 3) float
    faces : (m, 3) int
    normals : (n, 3) float, optional
        Per-vertex normals (written to PLY, OBJ and VTK files; STL stores face normals only).

    Returns
    -------
    Path

    Raises
    ------
    SynVAInputError
        For an extension that is not a surface format, before anything is written.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SURFACE_SUFFIXES:
        raise SynVAInputError(f"path: {path} has the extension {path.suffix or '(none)'!r}; "
                              f"surface formats: {', '.join(SURFACE_SUFFIXES)}")
    v, f = np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64)
    if suffix == ".ply":
        return write_ply_atomic(path, v, f, normals=normals)
    if suffix in (".stl", ".obj"):
        import trimesh

        kw = {} if normals is None else {"vertex_normals": np.asarray(normals, dtype=np.float64)}
        m = trimesh.Trimesh(v, f, process=False, **kw)
        data = m.export(file_type=suffix[1:], **({"include_normals": normals is not None} if suffix == ".obj" else {}))
        return write_bytes_atomic(path, data if isinstance(data, bytes) else data.encode())
    import pyvista as pv

    pd = pv.PolyData(v, np.column_stack([np.full(len(f), 3), f]).ravel())
    if normals is not None:
        pd.point_data["Normals"] = np.asarray(normals, dtype=np.float64)
    with atomic_path(path, keep_suffix=True) as tmp:
        pd.save(tmp, binary=True)
    return path


__all__ = ["SURFACE_SUFFIXES", "umask", "atomic_path", "write_surface", "check_surface_file", "write_bytes_atomic", "json_bytes", "npy_bytes", "ply_bytes", "write_ply_atomic", "read_ply",
           "ply_xyz", "read_surface", "file_sha256"]
