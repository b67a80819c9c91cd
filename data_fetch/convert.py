"""Converters: IntrA, AneuX and CMHA cases -> SynVA sample folders, with an index of every case.

Every case ends as one row of ``OUT/index.parquet`` with its status: ``ok`` (a sample folder under
``OUT/samples/<dataset>_<case>/``), ``excluded`` (a filter of the paper, with its reason) or
``failed`` (it could not be converted, with the error). Nothing is dropped silently.

The unified preprocessing (paper, "Datasets"): per-vertex labels 0 vessel / 1 aneurysm / 2 ostium,
normalisation into [-1, 1] (the transform kept in ``meta.json``), the ostium ring, its centroid and
normal towards the aneurysm, the vessel and aneurysm sub-meshes, and the morphological parameters
(in the case's own units under ``morphology.json["physical"]``).

Layouts read (searched recursively below the source folder, so an extra top folder does not matter):

- IntrA: ``annotated/obj/AN<k>_full.obj`` with ``annotated/ad/AN<k>-_norm.ad`` (rows ``x y z nx ny
  nz label``, row i = vertex i); with ``include_generated``, ``generated/{vessel,aneurysm}/obj/*.obj``
  with ``.../ad/*.ad`` (rows matched to vertices by coordinates; vertices without a row are 0).
  Filter: more than one aneurysm (connected label-1 regions).
- AneuX: ``clinical.csv`` (``dataset``, ``vesselFileID`` ...), vessel surfaces ``<vesselFileID>.vtp``
  under ``models/vessels/original``, dome surfaces ``<dataset>_dome.vtp`` under
  ``models/aneurysms/original``; the dome is projected onto the vessel (label 1, its rim label 2).
  ``morpho-per-cut.csv`` (three header rows) is joined for the dome cut. Filter: ``exclude`` ids.
- CMHA: one folder per patient with the artery+aneurysm STL and an aneurysm STL (``*aneurysm*``);
  the morphology CSV (its second row holds variable codes) is joined by patient id. Filter: more
  than one ostium ring.
"""

from __future__ import annotations

import logging
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from synva_lite.errors import SynVAError, SynVAFormatError, SynVAInputError

from .readers import _aneurysm_regions, label_by_dome, read_ad, read_obj, read_surface

log = logging.getLogger(__name__)


@dataclass
class Case:
    case_id: str
    load: Callable  # () -> (vertices, faces, labels, meta)
    published: dict = field(default_factory=dict)


class Excluded(Exception):
    """A case removed by one of the paper's filters (recorded with its reason)."""


# ---- datasets --------------------------------------------------------------------------------------

def _find(root: Path, pattern: str):
    # hidden files and folders below root are skipped (root itself may be a relative path like ../data)
    return sorted(p for p in root.rglob(pattern) if not any(part.startswith(".") for part in p.relative_to(root).parts))


def intra_cases(src, *, include_generated: bool = False):
    """The cases of an IntrA folder, each loaded on demand.

    Parameters
    ----------
    src : str or Path
    include_generated : bool
        Also the generated vessel segments with aneurysms (``generated/aneurysm``).

    Yields
    ------
    Case
    """
    src = Path(src)
    objs = _find(src, "annotated/obj/*.obj")
    if not objs:
        raise SynVAInputError(f"src: no IntrA annotated/obj/*.obj under {src}")
    ads = {p.name: p for p in _find(src, "annotated/ad/*.ad")}
    for obj in objs:
        m = re.match(r"(.+?)_full$", obj.stem)
        key = m.group(1) if m else obj.stem
        ad = ads.get(f"{key}-_norm.ad") or ads.get(f"{key}.ad")

        def load(obj=obj, ad=ad, key=key):
            if ad is None:
                raise SynVAFormatError(f"no .ad label file for {obj.name} (expected {key}-_norm.ad)")
            v, f = read_obj(obj)
            a = read_ad(ad)
            if len(a) != len(v):
                raise SynVAFormatError(f"{ad.name}: {len(a)} label rows for {len(v)} vertices of {obj.name}")
            lab = a[:, 6].astype(np.int8)
            if _aneurysm_regions(f, lab) > 1:
                raise Excluded("more than one aneurysm")
            return v, f, lab, {"files": [obj.name, ad.name], "kind": "annotated"}

        yield Case(f"annotated_{key}", load)
    if include_generated:
        for obj in _find(src, "generated/*/obj/*.obj"):
            ad = obj.parent.parent / "ad" / (obj.stem + ".ad")

            def load(obj=obj, ad=ad):
                from scipy.spatial import cKDTree

                v, f = read_obj(obj)
                lab = np.zeros(len(v), np.int8)
                if ad.is_file():
                    a = read_ad(ad)
                    d, i = cKDTree(v).query(a[:, :3])
                    ok = d < 1e-4 * float(np.ptp(v, axis=0).max())
                    lab[i[ok]] = a[ok, 6].astype(np.int8)
                if _aneurysm_regions(f, lab) > 1:
                    raise Excluded("more than one aneurysm")
                return v, f, lab, {"files": [obj.name, ad.name if ad.is_file() else None],
                                   "kind": f"generated/{obj.parent.parent.name}"}

            yield Case(f"generated_{obj.parent.parent.name}_{obj.stem}", load)


def read_aneux_morphology(path):
    """``morpho-per-cut.csv``: three header rows (type, group, index); returns a DataFrame.

    Columns are named by their last non-empty header cell (prefixed by the group when two columns
    would share a name); the first columns hold ``source``, ``dataset`` and ``cutType``.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    pandas.DataFrame
    """
    import pandas as pd

    raw = pd.read_csv(path, header=None, dtype=str, keep_default_na=False)
    if len(raw) < 4:
        raise SynVAFormatError(f"{path}: expected three header rows and data")
    head = raw.iloc[:3]
    names, seen = [], set()
    for j in range(raw.shape[1]):
        cells = [c for c in head.iloc[:, j].tolist() if c]
        name = cells[-1] if cells else f"col{j}"
        if name in seen and len(cells) > 1:
            name = f"{cells[-2]}/{name}"
        seen.add(name)
        names.append(name)
    df = raw.iloc[3:].reset_index(drop=True)
    df.columns = names
    for k in ("source", "dataset", "cutType"):
        if k not in df.columns:
            raise SynVAFormatError(f"{path}: no {k!r} column among the headers")
    return df


def aneux_cases(src, *, exclude=()):
    """The cases of an AneuX folder, each loaded on demand.

    Parameters
    ----------
    src : str or Path
    exclude : iterable of str
        Case ids to leave out.

    Yields
    ------
    Case
    """
    import pandas as pd

    src = Path(src)
    clin = _find(src, "clinical.csv")
    if not clin:
        raise SynVAInputError(f"src: no AneuX clinical.csv under {src}")
    df = pd.read_csv(clin[0], dtype=str)
    for k in ("dataset", "vesselFileID"):
        if k not in df.columns:
            raise SynVAFormatError(f"{clin[0]}: no {k!r} column")
    morpho = {}
    mp = _find(src, "morpho-per-cut.csv")
    if mp:
        m = read_aneux_morphology(mp[0])
        for _, row in m[m.cutType == "dome"].iterrows():
            morpho[row["dataset"]] = {f"published_{k}": row[k] for k in m.columns if k not in ("source", "dataset",
                                                                                             "cutType")}
    vessels = {p.stem: p for p in _find(src, "vessels/original/*.vtp")}
    domes = {p.stem: p for p in _find(src, "aneurysms/original/*_dome.vtp")}
    excluded = set(exclude)
    for _, row in df.iterrows():
        cid = str(row["dataset"])

        def load(cid=cid, vid=str(row["vesselFileID"])):
            if cid in excluded:
                raise Excluded("listed in exclude (qualitative inspection)")
            if vid not in vessels:
                raise SynVAFormatError(f"vessel file {vid}.vtp not found")
            if f"{cid}_dome" not in domes:
                raise SynVAFormatError(f"dome file {cid}_dome.vtp not found")
            v, f = read_surface(vessels[vid])
            dv, df_ = read_surface(domes[f"{cid}_dome"])
            lab = label_by_dome(v, f, dv, df_)
            return v, f, lab, {"files": [vessels[vid].name, domes[f"{cid}_dome"].name], "vessel": vid}

        yield Case(cid, load, morpho.get(cid, {}))


def read_cmha_table(path):
    """The CMHA morphology CSV: first row names, second row codes (dropped, kept as ``codes``).

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    pandas.DataFrame
    """
    import pandas as pd

    raw = pd.read_csv(path, header=None, dtype=str, keep_default_na=False)
    if len(raw) < 3:
        raise SynVAFormatError(f"{path}: expected a name row, a code row and data")
    df = raw.iloc[2:].reset_index(drop=True)
    df.columns = raw.iloc[0].tolist()
    df.attrs["codes"] = dict(zip(raw.iloc[0].tolist(), raw.iloc[1].tolist()))
    return df


def cmha_cases(src):
    """The cases of a CMHA folder (artery and dome STL per patient), each loaded on demand.

    Parameters
    ----------
    src : str or Path

    Yields
    ------
    Case
    """
    src = Path(src)
    stls = _find(src, "*.stl") + _find(src, "*.STL")
    by_dir: dict = {}
    for p in stls:
        by_dir.setdefault(p.parent, []).append(p)
    if not by_dir:
        raise SynVAInputError(f"src: no CMHA STL files under {src}")
    table = {}
    csvs = [p for p in _find(src, "*.csv")]
    if csvs:
        t = read_cmha_table(csvs[0])
        key = t.columns[0]
        for _, row in t.iterrows():
            table[str(row[key])] = {f"published_{k}": row[k] for k in t.columns[1:]}
    for d, files in sorted(by_dir.items()):
        cid = d.name

        def load(files=files, cid=cid):
            an = [p for p in files if "aneurysm" in p.stem.lower()]
            full = [p for p in files if p not in an]
            if len(an) != 1 or len(full) != 1:
                raise SynVAFormatError(f"expected one artery+aneurysm STL and one aneurysm STL, got "
                                       f"{[p.name for p in files]}")
            v, f = read_surface(full[0])
            dv, df_ = read_surface(an[0])
            lab = label_by_dome(v, f, dv, df_)
            return v, f, lab, {"files": [full[0].name, an[0].name]}

        yield Case(cid, load, table.get(cid, {}))


CONVERTERS = {"intra": intra_cases, "aneux": aneux_cases, "cmha": cmha_cases}


# ---- the unified preprocessing ---------------------------------------------------------------------

def to_sample(vertices, faces, labels, *, dataset: str, case_id: str, meta: dict | None = None):
    """A :class:`SynVASample` from a labeled real mesh (labels kept exactly as given).

    A case whose aneurysm has several ostium rings is :class:`Excluded` (the paper's filter). A small
    hole of the surface inside the aneurysm (IntrA AN27's dome misses one triangle) is not an ostium
    ring: holes of up to ``synva_lite.labeled.MAX_HOLE`` edges are filled with a fan
    (``meta["filled_holes"]`` gives their sizes).

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    labels : (n,) int
    dataset : str
    case_id : str
    meta : dict, optional

    Returns
    -------
    SynVASample
    """
    from synva_lite.geometry.topology import check_labels
    from synva_lite.labeled import aneurysm_holes, fill_holes, ostium_ring
    from synva_lite.sample import SynVASample

    v = np.asarray(vertices, float)
    f = np.asarray(faces, np.int64)
    if not np.all(np.isfinite(v)):
        raise SynVAInputError("non-finite vertex coordinates")
    lab = check_labels(labels, len(v))
    healthy = not (lab >= 1).any()
    ring = None
    filled = []
    if not healthy:
        holes = aneurysm_holes(f, lab)
        if holes:
            f = fill_holes(f, holes)
            filled = [len(h) for h in holes]
        ring, problems = ostium_ring(f, lab)
        if ring is None:
            if any("ostium rings" in p for p in problems):
                raise Excluded(problems[0])
            raise SynVAInputError("no ostium ring: " + "; ".join(problems))
    return SynVASample.from_labeled_mesh(v, f, lab, generator=f"real/{dataset}", ring=ring,
                                         meta={"dataset": dataset, "case_id": case_id, "source": meta or {},
                                               "healthy": healthy, **({"filled_holes": filled} if filled else {})})


def convert(name: str, src, out, *, progress: bool = True, include_generated: bool = False, exclude=()) -> dict:
    """Convert every case of dataset ``name`` found under ``src`` into ``out``.

    Parameters
    ----------
    name : {"intra", "aneux", "cmha"}
    src : str or Path
    out : str or Path
    progress : bool
    include_generated : bool
        IntrA: also the generated segments.
    exclude : iterable of str
        Case ids to leave out.

    Returns
    -------
    dict
        The summary (counts of ok / excluded / failed, the reasons, the index file), also written
        as ``out/convert_<name>.json``.
    """
    import pandas as pd
    from tqdm.auto import tqdm

    from synva_lite.io import json_bytes, write_bytes_atomic
    from synva_lite.morphology import PARAMETERS
    from synva_lite.output import check_output_dir, write_marker

    if name not in CONVERTERS:
        raise SynVAInputError(f"dataset must be one of {sorted(CONVERTERS)}, got {name!r}")
    src, out = Path(src), Path(out)
    if not src.exists():
        raise SynVAInputError(f"src: {src} does not exist")
    check_output_dir(out, kind="converted", arg="out", mode="update")
    out.mkdir(parents=True, exist_ok=True)
    write_marker(out, "converted")
    kw = {"include_generated": include_generated} if name == "intra" else ({"exclude": exclude} if name == "aneux"
                                                                             else {})
    cases = list(CONVERTERS[name](src, **kw))
    rows = []
    for case in tqdm(cases, desc=f"convert {name}", unit="case", disable=not progress):
        row = {"dataset": name, "case_id": case.case_id, "status": "ok", "reason": None, "n_vertices": 0,
               "sample": None}
        try:
            v, f, lab, meta = case.load()
            s = to_sample(v, f, lab, dataset=name, case_id=case.case_id, meta=meta)
            folder = out / "samples" / f"{name}_{case.case_id}"
            s.save(folder)
            rep = s.meta["validation"]
            row.update(n_vertices=len(v), sample=str(folder.relative_to(out)), healthy=s.meta["healthy"],
                       label_problems="; ".join(rep["problems"]) or None,
                       **{k: (s.morphology["physical"][k] if s.morphology else np.nan) for k in PARAMETERS})
        except Excluded as exc:
            row.update(status="excluded", reason=str(exc))
        except (SynVAError, ValueError, OSError) as exc:
            row.update(status="failed", reason=f"{type(exc).__name__}: {exc}")
        row.update(case.published)
        rows.append(row)
    df = pd.DataFrame(rows)
    out.mkdir(parents=True, exist_ok=True)
    idx = out / f"index_{name}.parquet"
    tmp = out / f".index_{name}.parquet.tmp"
    df.to_parquet(tmp, index=False)
    os.replace(tmp, idx)
    summary = {"dataset": name, "source": str(src), "cases": len(df),
               "counts": {k: int((df.status == k).sum()) for k in ("ok", "excluded", "failed")},
               "excluded": {r["case_id"]: r["reason"] for r in rows if r["status"] == "excluded"},
               "failed": {r["case_id"]: r["reason"] for r in rows if r["status"] == "failed"},
               "index": idx.name}
    write_bytes_atomic(out / f"convert_{name}.json", json_bytes(summary))
    for r in rows:
        if r["status"] != "ok":
            log.warning("%s %s %s: %s", name, r["case_id"], r["status"], r["reason"])
    return summary


def convert_trees(name: str, src, out, *, progress: bool = True) -> dict:
    """Spline trees of a fetched dataset's healthy vessel segments (IntrA's
    ``generated/vessel/obj/*.obj``), the same extraction as ``synva trees extract``: ``out`` gets one
    ``.npz`` per segment and ``index.parquet`` with status and reason per case.

    Parameters
    ----------
    name : str
    src : str or Path
    out : str or Path
    progress : bool

    Returns
    -------
    dict
        ``{"ok", "failed", "index"}`` of :func:`synva_lite.trees.batch.extract_directory`.
    """
    from synva_lite.trees.batch import extract_directory

    if name != "intra":
        raise SynVAInputError(f"dataset: trees are converted from IntrA's healthy segments only, got {name!r}")
    folders = sorted({p.parent for p in _find(Path(src), "generated/vessel/obj/*.obj")})
    if not folders:
        raise SynVAInputError(f"src: no IntrA generated/vessel/obj/*.obj under {src}")
    return extract_directory(folders[0], out, progress=progress)


__all__ = ["convert", "convert_trees", "to_sample", "intra_cases", "aneux_cases", "cmha_cases", "read_aneux_morphology",
           "read_cmha_table", "CONVERTERS", "Excluded"]
