"""Directories of trees with an index file: every surface of a folder extracted, or procedural trees
generated with their ground truth.

``synva trees extract`` and ``synva trees generate`` call these functions; each writes ``index.parquet``.

The index has one row per case: ``case``, ``status`` (``ok`` or ``failed``), ``reason`` (empty when
ok), ``nodes``, ``bifurcations``, ``seconds`` and the ``tree`` file name. A case that fails never
leaves a tree file behind; files are written atomically, so an interrupted run leaves whole files only.
"""

from __future__ import annotations

import io
import time
from pathlib import Path

import numpy as np

from ..errors import SynVAError, SynVAInputError
from ..io import write_bytes_atomic, write_ply_atomic

SURFACE_SUFFIXES = (".ply", ".stl", ".obj", ".vtp", ".vtk")


def _write_index(rows, out: Path) -> Path:
    import pandas as pd

    buf = io.BytesIO()
    pd.DataFrame(rows, columns=["case", "status", "reason", "nodes", "bifurcations", "seconds", "tree"]).to_parquet(
        buf, index=False)
    return write_bytes_atomic(out / "index.parquet", buf.getvalue())


def extract_directory(src, out, params=None, *, progress: bool = True) -> dict:
    """Extract the spline tree of every surface file in ``src`` (or of one file) into ``out``.

    Parameters
    ----------
    src : str or Path
        A surface file or a folder searched recursively for ``.ply .stl .obj .vtp .vtk``.
    out : str or Path
        Receives ``<case>.npz`` per converted case and ``index.parquet``.
    params : ExtractParams, optional
    progress : bool
        Show a progress bar.

    Returns
    -------
    dict
        ``{"ok": int, "failed": int, "index": Path}``.
    """
    from tqdm.auto import tqdm

    from .extract import from_mesh

    src, out = Path(src), Path(out)
    if src.is_file():
        files = [src]
    elif src.is_dir():
        files = sorted(p for p in src.rglob("*") if p.suffix.lower() in SURFACE_SUFFIXES)
    else:
        raise SynVAInputError(f"src: {src} is neither a surface file nor a folder")
    if not files:
        raise SynVAInputError(f"src: no surface file ({', '.join(SURFACE_SUFFIXES)}) under {src}")
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for f in tqdm(files, desc="extract trees", unit="mesh", disable=not progress):
        t = time.perf_counter()
        case = f.stem
        try:
            tree = from_mesh(f, params, name=f.name)
            tree.save(out / f"{case}.npz")
            rows.append((case, "ok", "", len(tree), int(tree.meta["bifurcations"]), time.perf_counter() - t,
                         f"{case}.npz"))
        except (SynVAError, ValueError) as exc:
            rows.append((case, "failed", f"{type(exc).__name__}: {exc}", 0, 0, time.perf_counter() - t, ""))
    index = _write_index(rows, out)
    ok = sum(r[1] == "ok" for r in rows)
    return {"ok": ok, "failed": len(rows) - ok, "index": index}


def generate_directory(n: int, out, *, seed: int = 0, params=None, meshes: bool = True,
                       progress: bool = True) -> dict:
    """Generate ``n`` procedural trees with their ground truth into ``out``.

    The seeds run from ``seed`` to ``seed + n - 1``; each case writes its ground-truth tree
    ``<case>.npz`` and, with ``meshes``, its closed surface ``<case>.ply``; ``index.parquet`` lists
    them (see the module docstring).

    Parameters
    ----------
    n : int
    out : str or Path
    seed : int
        The first seed.
    params : TreeParams, optional
        :class:`~synva_lite.procedural.tree.TreeParams`.
    meshes : bool
        Also write each closed surface.
    progress : bool
        Show a progress bar.

    Returns
    -------
    dict
        ``{"ok": int, "failed": int, "index": Path}``.
    """
    from tqdm.auto import tqdm

    from ..procedural.tree import generate_tree

    if int(n) < 1:
        raise SynVAInputError(f"n must be a positive count, got {n!r}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for s in tqdm(range(int(seed), int(seed) + int(n)), desc="generate trees", unit="tree", disable=not progress):
        t = time.perf_counter()
        case = f"tree_{s:06d}"
        try:
            pt = generate_tree(s, params)
            tree = pt.to_tree()
            tree.save(out / f"{case}.npz")
            if meshes:
                write_ply_atomic(out / f"{case}.ply", np.asarray(pt.mesh.vertices), np.asarray(pt.mesh.faces))
            rows.append((case, "ok", "", len(tree), pt.n_bifurcations, time.perf_counter() - t, f"{case}.npz"))
        except SynVAError as exc:
            rows.append((case, "failed", f"{type(exc).__name__}: {exc}", 0, 0, time.perf_counter() - t, ""))
    index = _write_index(rows, out)
    ok = sum(r[1] == "ok" for r in rows)
    return {"ok": ok, "failed": len(rows) - ok, "index": index}


__all__ = ["extract_directory", "generate_directory", "SURFACE_SUFFIXES"]
