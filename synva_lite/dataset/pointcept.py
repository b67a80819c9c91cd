"""``synva export pointcept``: the folder layout Pointcept's ``DefaultDataset`` reads.

Pointcept (the codebase of Point Transformer V3) reads one folder per scene under one folder per
split, each with ``coord.npy`` (n, 3) float32, ``normal.npy`` (n, 3) float32 and ``segment.npy``
(n,) int32, the class per point. Our three classes are 0 vessel, 1 aneurysm, 2 ostium. The export
also writes ``synva_pointcept.json`` (class names, counts, the source dataset) next to the splits.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np

from ..errors import SynVAInputError
from ..io import json_bytes, npy_bytes, write_bytes_atomic
from ..output import mkdtemp
from ..sample import read_point_cloud

CLASSES = ("vessel", "aneurysm", "ostium")


SPLITS = ("train", "val", "test")


def export_pointcept(root, out, *, split: dict | None = None, progress: bool = True) -> dict:
    """Write the ok samples of ``root`` to ``out/{train,val,test}/<id>/{coord,normal,segment}.npy``.

    Parameters
    ----------
    root : path
        A dataset folder, or converted real cases (``synva convert``; their ``index_<name>.parquet``).
    out : path
        New folder (an existing one is an error: exports are never merged). Built in a temporary
        folder and renamed when complete.
    split : dict, optional
        ``{"train": ids, "val": ids, "test": ids}`` (``val`` optional; other keys ignored); by
        default ``root/split.json``, or every sample under ``train`` when there is none.
    progress : bool

    Returns
    -------
    dict
        ``{"train": n, "val": n, "test": n, "points": n, "class_counts": [...], ...}`` (also written
        as ``out/synva_pointcept.json``).
    """
    from tqdm.auto import tqdm

    from .folders import sample_folders

    root, out = Path(root), Path(out)
    if out.exists():
        raise SynVAInputError(f"out: {out} already exists; choose a new folder (exports are never merged)")
    folders = sample_folders(root)
    if split is None:
        sp = root / "split.json"
        split = json.loads(sp.read_text()) if sp.is_file() else {"train": sorted(folders), "test": []}
    if not isinstance(split, dict) or not all(isinstance(split.get(k, []), list) for k in SPLITS):
        raise SynVAInputError(f"split must be a dict of id lists under {', '.join(SPLITS)}, got {type(split).__name__}")
    named = [i for k in SPLITS for i in split.get(k, [])]
    unknown = sorted(set(named) - set(folders))
    if unknown:
        raise SynVAInputError(f"split names ids that are not ok samples of {root}: {unknown[:5]}")
    if len(named) != len(set(named)):
        raise SynVAInputError("split: an id appears in more than one part")
    tmp = mkdtemp(out)  # the umask's mode, like a plain mkdir
    counts = np.zeros(len(CLASSES), np.int64)
    jobs = [(name, sid) for name in SPLITS for sid in sorted(split.get(name, []))]
    try:
        for name, sid in tqdm(jobs, desc="pointcept", unit="sample", disable=not progress):
            pts, nrm, lab = read_point_cloud(folders[sid])
            d = tmp / name / sid
            d.mkdir(parents=True)
            (d / "coord.npy").write_bytes(npy_bytes(pts.astype(np.float32)))
            (d / "normal.npy").write_bytes(npy_bytes(nrm.astype(np.float32)))
            (d / "segment.npy").write_bytes(npy_bytes(lab.astype(np.int32)))
            counts += np.bincount(lab, minlength=len(CLASSES))[: len(CLASSES)]
        summary = {**{k: len(split.get(k, [])) for k in SPLITS},
                   "points": int(counts.sum()), "class_counts": counts.tolist(), "classes": list(CLASSES),
                   "num_classes": len(CLASSES), "source": str(root.resolve()),
                   "layout": "<split>/<id>/{coord,normal,segment}.npy (Pointcept DefaultDataset)",
                   "config": "configs/pointcept/synva_ptv3.py"}
        write_bytes_atomic(tmp / "synva_pointcept.json", json_bytes(summary))
        os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return summary


__all__ = ["export_pointcept", "CLASSES", "SPLITS"]
