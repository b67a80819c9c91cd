"""``synva fetch NAME [--from PATH] [--dest DIR]``: download (or import a local copy), verify, unpack
into the data root (:mod:`synva_lite.data`)."""

from __future__ import annotations

import json
import logging
import os
import shutil
from pathlib import Path

from synva_lite import data
from synva_lite.errors import SynVAInputError
from synva_lite.io import json_bytes, write_bytes_atomic
from synva_lite.output import check_output_dir, mkdtemp, replace_dir, write_marker

from .download import DownloadError, download, extract, sha256_file
from .registry import dataset_info

log = logging.getLogger(__name__)

#: first-seen checksums of files the registry does not pin, per data root
CHECKSUMS = ".synva-checksums.json"


def fetch(name: str, dest=None, *, archive=None, mirror: str | None = None, allow_unpinned: bool = False,
          progress: bool = True, timeout: float = 30.0) -> Path:
    """Fetch dataset ``name`` into ``dest/name`` (the data root by default) and return that folder.

    Parameters
    ----------
    name : str
        A dataset of :data:`data_fetch.registry.DATASETS`.
    dest : str or Path, optional
        The data root to fill; default :func:`synva_lite.data.root` (``$SYNVA_DATA``).
    archive : path, optional
        A local copy, imported instead of downloading (``--from``; the way in for datasets behind a
        form): an archive (zip, tar, rar) or an unpacked folder. It must hold the dataset's layout
        (:data:`synva_lite.data.LAYOUTS`), possibly a level or two down; only that part is copied.
    mirror : str, optional
        Base URL serving the registry's file names (a lab mirror; the tests use a local server).
    allow_unpinned : bool
        Accept files whose checksum is neither in the registry nor recorded in the data root yet
        (their SHA-256 is printed and recorded, and later fetches are checked against it).
    progress : bool
    timeout : float

    Returns
    -------
    Path
        ``dest/name``.
    """
    info = dataset_info(name)
    dest = data.root() if dest is None else Path(dest)
    root = dest / name
    marker = root / data.RECORD
    if marker.is_file():
        log.info("%s already fetched into %s", name, root)
        return root
    check_output_dir(root, kind="fetch", arg="dest", mode="update")  # never into a folder of the user's
    new_dest, new_root = not dest.exists(), not root.exists()
    try:
        return _fetch(name, info, dest, root, marker, archive, mirror, allow_unpinned, progress, timeout)
    except BaseException:  # a failed fetch takes back the folders it made (partial downloads stay: resumable)
        if new_root:
            shutil.rmtree(root, ignore_errors=True)
        if new_dest and dest.is_dir() and not any(dest.iterdir()):
            dest.rmdir()
        raise


def _import_copy(name: str, a: Path, root: Path, record: dict) -> None:
    """Import the local copy ``a`` (folder or archive) of ``name`` into ``root``, layout checked."""
    unpacked = None
    try:
        if a.is_dir():
            src = a
            record["source"] = f"folder {a.resolve()}"
        elif a.is_file():
            unpacked = mkdtemp(root)  # beside ROOT, removed in any case
            src = extract(a, unpacked / "x")
            record["files"][a.name] = sha256_file(a)
            record["source"] = f"archive {a.resolve()}"
        else:
            raise SynVAInputError(f"archive: {a} does not exist")
        found = data.find_copy(name, src)
        if found is None:
            raise SynVAInputError(f"archive: {a} does not hold the {name} layout (missing "
                                  f"{data.missing_parts(name, src)}, at its top or up to 3 folders down)")
        record["surfaces"] = _case_count(found)
        if name == "intra":
            record["missing_split_cases"] = missing = missing_split_cases(found)
            if missing:
                log.warning("intra: %d of the annotated cases data_fetch/splits/intra_annotated.json names are not in "
                            "%s: %s (the segmentation split needs them)", len(missing), a, ", ".join(missing))
        tmp = mkdtemp(root)  # copied beside and renamed: a half-copied folder never lands as ROOT
        try:
            _copy_files(found, tmp)
            replace_dir(tmp, root)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
    finally:
        if unpacked is not None:
            shutil.rmtree(unpacked, ignore_errors=True)


def missing_split_cases(folder) -> list[str]:
    """IntrA case ids (``AN1``, ``AN119-1``) that the shipped split names but ``folder/annotated/obj`` lacks.

    The split is by IntrA's own case ids, so a copy with all 116 annotated cases gives the same 80-case
    split; a copy with fewer cases is told which are missing.

    Parameters
    ----------
    folder : str or Path
        An IntrA copy (with ``annotated/obj/<case>_full.obj``).

    Returns
    -------
    list of str
    """
    split = json.loads((Path(__file__).parent / "splits" / "intra_annotated.json").read_text())
    wanted = [i.removeprefix("intra_annotated_") for i in [*split["train"], *split["test"]]]
    have = {p.name.removesuffix("_full.obj") for p in (Path(folder) / "annotated" / "obj").glob("*_full.obj")}
    return sorted((c for c in wanted if c not in have), key=lambda c: (len(c), c))


def _copy_files(src: Path, dst: Path) -> None:
    """Copy the files under ``src`` into ``dst`` with the umask's modes (a read-only source, such as a
    shared copy, must not give a read-only data root that no later fetch can update)."""
    for d, _, files in os.walk(src):
        out = dst / Path(d).relative_to(src)
        out.mkdir(parents=True, exist_ok=True)
        for f in files:
            shutil.copyfile(Path(d) / f, out / f)


def _case_count(folder: Path) -> int:
    return sum(1 for p in folder.rglob("*") if p.is_file() and p.suffix.lower() in (".obj", ".stl", ".vtp", ".vtk", ".ply"))


def _fetch(name, info, dest, root, marker, archive, mirror, allow_unpinned, progress, timeout) -> Path:
    """The body of :func:`fetch`, once ``root`` is known to be new or synva_lite's."""
    record = {"dataset": name, "files": {}}
    if archive is not None:
        _import_copy(name, Path(archive), root, record)
        write_bytes_atomic(marker, json_bytes(record))
        return root
    if info["manual"] and mirror is None:
        raise SynVAInputError(f"{name} cannot be downloaded automatically: {info['note']}")
    downloads = dest / ".downloads"
    seen_path = dest / CHECKSUMS
    seen = json.loads(seen_path.read_text()) if seen_path.is_file() else {}
    for fi in info["files"]:
        url = (mirror.rstrip("/") + "/" + fi["name"]) if mirror else fi["url"]
        key = f"{name}/{fi['name']}"
        expected = fi["sha256"] or seen.get(key)
        if expected is None and not allow_unpinned:
            raise DownloadError(f"{fi['name']} has no checksum recorded in data_fetch/registry.py or in {seen_path}; "
                                f"rerun with --allow-unpinned to accept it (its SHA-256 will be printed and "
                                f"recorded, and checked on every later fetch)")
        path = download(url, downloads / fi["name"], sha256=expected, progress=progress, timeout=timeout)
        record["files"][fi["name"]] = sha256_file(path)
        if fi["sha256"] is None and key not in seen:
            seen[key] = record["files"][fi["name"]]
            write_bytes_atomic(seen_path, json_bytes(seen))
    write_marker(root, "fetch")
    for fi in info["files"]:
        fname = fi["name"]
        if fi.get("extract", True):
            extract(downloads / fname, root / fname.split(".")[0])
        else:
            tmp = root / f".{fname}.tmp"
            shutil.copyfile(downloads / fname, tmp)
            tmp.replace(root / fname)
    if data.find_copy(name, root) is None:
        raise SynVAInputError(f"{name}: the downloaded files do not give the expected layout "
                              f"(missing {data.missing_parts(name, root)})")
    record["source"] = mirror or "registry"
    write_bytes_atomic(marker, json_bytes(record))
    for fname, digest in record["files"].items():
        log.warning("%s: %s  sha256 %s", name, fname, digest)
    return root


def fetched(dest, name: str) -> dict | None:
    """The record of a finished fetch.

    Parameters
    ----------
    dest : str or Path
    name : str

    Returns
    -------
    dict or None
        ``dest/name/.synva-fetch.json``, None when the dataset was not fetched there.
    """
    p = Path(dest) / name / data.RECORD
    return json.loads(p.read_text()) if p.is_file() else None


__all__ = ["fetch", "fetched", "missing_split_cases", "CHECKSUMS"]
