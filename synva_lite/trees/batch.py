"""Directories of trees with an index file: every surface of a folder extracted, or procedural trees
generated with their ground truth.

``synva trees extract`` and ``synva trees generate`` call these functions; each writes ``index.parquet``.

The index has one row per case: ``case``, ``status``, ``reason`` (empty when ok), ``nodes``,
``bifurcations``, ``seconds``, the ``tree`` file name, and for extracted surfaces the connected
``piece`` it came from (0: the largest), the file's number of vessel ``pieces``
(:func:`synva_lite.trees.vessel_pieces`; a whole vessel model has several), the tree's vessel
``ends``, its ``coverage`` (the share of the surface within 1.5 local radii of the tree's tubes,
:func:`synva_lite.trees.extraction.coverage.surface_coverage`), the ``skeleton_pieces_dropped`` and the
``skeleton_pieces_reattached`` (pieces a wall between touching vessels had cut off, joined back).
``status`` is ``ok``, ``partial`` (a tree was written but covers less than ``min_coverage`` of the
surface: the reason says how much and what the skeleton lost) or ``failed``. Counts are read from
the written tree. A case that fails never
leaves a tree file behind; files are written atomically, so an interrupted run leaves whole files only.
"""

from __future__ import annotations

import io
import time
from pathlib import Path

import numpy as np

from .._rng import check_seed
from ..errors import SynVAError, SynVAInputError, check_int, check_range
from ..io import SURFACE_SUFFIXES, write_bytes_atomic, write_ply_atomic
from ..output import check_output_dir, write_marker


_COLUMNS = ["case", "status", "reason", "nodes", "bifurcations", "seconds", "tree"]
_EXTRACT_COLUMNS = ("piece", "pieces", "ends", "coverage", "skeleton_pieces_dropped", "skeleton_pieces_reattached")

#: below this share of the surface within 1.5 local radii of its tree, an extracted tree is "partial"
#: (set from the 151 IntrA healthy segments: see :func:`extract_directory`)
MIN_COVERAGE = 0.95


def _write_index(rows, out: Path, extra: tuple = ()) -> Path:
    import pandas as pd

    buf = io.BytesIO()
    pd.DataFrame(rows, columns=_COLUMNS + list(extra)).to_parquet(buf, index=False)
    return write_bytes_atomic(out / "index.parquet", buf.getvalue())


def extract_directory(src, out, params=None, *, pieces: str = "largest", min_fraction: float = 0.05,
                      min_coverage: float = MIN_COVERAGE, progress: bool = True) -> dict:
    """Extract the spline tree of every surface file in ``src`` (or of one file) into ``out``.

    Parameters
    ----------
    src : str or Path
        A surface file or a folder searched recursively for ``.ply .stl .obj .vtp .vtk``.
    out : str or Path
        Receives ``<case>.npz`` per converted case and ``index.parquet``.
    params : ExtractParams, optional
    pieces : {"largest", "all"}
        ``"largest"``: one tree per file, of its largest connected piece (case = the file's stem).
        ``"all"``: one tree per vessel piece (:func:`synva_lite.trees.vessel_pieces`), cases
        ``<stem>_piece<k>``; for whole vessel models, which come in several pieces.
    min_fraction : float
        Which pieces count as vessel pieces: those with at least this fraction of the largest one's
        faces (``pieces`` says how many there are either way).
    min_coverage : float
        A tree whose coverage is below this is reported ``partial`` (its file is still written).
    progress : bool
        Show a progress bar.

    Returns
    -------
    dict
        ``{"ok": int, "partial": int, "failed": int, "index": Path, "several_pieces": [file stems]}``; the last
        lists the files with more than one vessel piece (with ``"largest"``: whose other pieces were
        left out).
    """
    from tqdm.auto import tqdm

    if pieces not in ("largest", "all"):
        raise SynVAInputError(f"pieces must be 'largest' or 'all', got {pieces!r}")
    check_range("min_fraction", min_fraction, 0.0, 1.0, lo_open=True)  # before any file is read
    check_range("min_coverage", min_coverage, 0.0, 1.0)
    src, out = Path(src), Path(out)
    if src.is_file():
        if src.suffix.lower() not in SURFACE_SUFFIXES:
            raise SynVAInputError(f"src: {src} has the extension {src.suffix or '(none)'!r}; surface files: "
                                  f"{', '.join(SURFACE_SUFFIXES)}")
        files = [src]
    elif src.is_dir():
        files = sorted(p for p in src.rglob("*") if p.suffix.lower() in SURFACE_SUFFIXES)
    else:
        raise SynVAInputError(f"src: {src} is neither a surface file nor a folder")
    if not files:
        raise SynVAInputError(f"src: no surface file ({', '.join(SURFACE_SUFFIXES)}) under {src}")
    check_output_dir(out, kind="trees", arg="out", mode="update")
    out.mkdir(parents=True, exist_ok=True)
    write_marker(out, "trees")
    rows, several = [], []
    bar = tqdm(total=len(files), desc="extract trees", unit="mesh", disable=not progress)
    try:
        _extract_files(files, out, params, pieces, min_fraction, min_coverage, rows, several, bar)
    finally:  # the index of what was done, whatever stopped the loop
        bar.close()
        index = _write_index(rows, out, _EXTRACT_COLUMNS)
    n = {s: sum(r[1] == s for r in rows) for s in ("ok", "partial", "failed")}
    return {**n, "index": index, "several_pieces": several}


def _extract_files(files, out, params, pieces, min_fraction, min_coverage, rows, several, bar):
    """The loop of :func:`extract_directory`: a file that fails is a row with its reason, never a stop."""
    from .extraction.extract import from_mesh
    from .extraction.pieces import vessel_pieces

    for f in files:
        t = time.perf_counter()
        try:
            count = len(vessel_pieces(f, name=f.name, min_fraction=min_fraction))
        except Exception as exc:  # noqa: BLE001  (any failure of one file is recorded as that file's reason)
            rows.append((f.stem, "failed", f"{type(exc).__name__}: {exc}", 0, 0, time.perf_counter() - t, "", 0, 0,
                         0, 0.0, 0, 0))
            bar.update()
            continue
        if count > 1:
            several.append(f.stem)
        for k in range(count if pieces == "all" else 1):
            case = f.stem if pieces == "largest" else f"{f.stem}_piece{k}"
            try:
                tree = from_mesh(f, params, name=f.name if pieces == "largest" else f"{f.name} piece {k}", piece=k)
                tree.save(out / f"{case}.npz")
                m = tree.meta  # from_mesh put the tree's counts and coverage there
                status, reason = "ok", ""
                if m["coverage"] < min_coverage:
                    status = "partial"
                    reason = (f"covers {m['coverage']:.1%} of the surface (< {min_coverage:.0%}); the skeleton lost "
                              f"{m['skeleton_pieces_dropped']} pieces ({m['skeleton_voxels_dropped']} voxels)")
                rows.append((case, status, reason, m["nodes"], m["bifurcations"], time.perf_counter() - t,
                             f"{case}.npz", k, count, m["ends"], float(m["coverage"]), int(m["skeleton_pieces_dropped"]),
                             int(m.get("skeleton_pieces_reattached", 0))))
            except Exception as exc:  # noqa: BLE001  (recorded as this piece's reason)
                rows.append((case, "failed", f"{type(exc).__name__}: {exc}", 0, 0, time.perf_counter() - t, "",
                             k, count, 0, 0.0, 0, 0))
            t = time.perf_counter()
        bar.update()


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

    n = check_int("n", n, lo=1)
    check_seed(seed)
    out = check_output_dir(out, kind="trees", arg="out", mode="update")
    out.mkdir(parents=True, exist_ok=True)
    write_marker(out, "trees")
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
