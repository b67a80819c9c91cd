"""``synva fetch NAME --dest DIR``: download (or take a local archive), verify, unpack."""

from __future__ import annotations

import json
import logging
import shutil
from pathlib import Path

from synva_lite.errors import SynVAInputError
from synva_lite.io import json_bytes, write_bytes_atomic
from synva_lite.output import check_output_dir, mkdtemp, replace_dir, write_marker

from .download import DownloadError, download, extract, sha256_file
from .registry import dataset_info

log = logging.getLogger(__name__)


def fetch(name: str, dest, *, archive=None, mirror: str | None = None, allow_unpinned: bool = False,
          progress: bool = True, timeout: float = 30.0) -> Path:
    """Fetch dataset ``name`` into ``dest/name`` and return that folder.

    Parameters
    ----------
    archive : path, optional
        A local archive (zip, tar, rar) or an already unpacked folder: used instead of downloading
        (the way in for datasets behind a form).
    mirror : str, optional
        Base URL serving the registry's file names (a lab mirror; the tests use a local server).
    allow_unpinned : bool
        Accept files whose checksum is not recorded in the registry (their SHA-256 is printed and
        stored in ``dest/name/.synva-fetch.json``).
    name : {"aneux", "intra", "cmha"}
    dest : str or Path
    progress : bool
    timeout : float

    Returns
    -------
    Path
        ``dest/name``.
    """
    info = dataset_info(name)
    dest = Path(dest)
    root = dest / name
    marker = root / ".synva-fetch.json"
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


def _fetch(name, info, dest, root, marker, archive, mirror, allow_unpinned, progress, timeout) -> Path:
    """The body of :func:`fetch`, once ``root`` is known to be new or synva_lite's."""
    record = {"dataset": name, "files": {}}
    if archive is not None:
        a = Path(archive)
        if a.is_dir():
            tmp = mkdtemp(root)  # copied beside and renamed: a half-copied folder never lands as ROOT
            try:
                shutil.copytree(a, tmp, dirs_exist_ok=True)
                replace_dir(tmp, root)
            except BaseException:
                shutil.rmtree(tmp, ignore_errors=True)
                raise
            record["source"] = f"folder {a}"
        elif a.is_file():
            write_marker(root, "fetch")
            extract(a, root / a.name.split(".")[0])
            record["files"][a.name] = sha256_file(a)
            record["source"] = f"archive {a}"
        else:
            raise SynVAInputError(f"archive: {a} does not exist")
        write_bytes_atomic(marker, json_bytes(record))
        return root
    if info["manual"] and mirror is None:
        raise SynVAInputError(f"{name} cannot be downloaded automatically: {info['note']}")
    downloads = dest / ".downloads"
    for fi in info["files"]:
        url = (mirror.rstrip("/") + "/" + fi["name"]) if mirror else fi["url"]
        if fi["sha256"] is None and not allow_unpinned:
            raise DownloadError(f"{fi['name']} has no checksum recorded in data_fetch/registry.py; rerun with "
                                f"--allow-unpinned to accept it (its SHA-256 will be printed for pinning)")
        path = download(url, downloads / fi["name"], sha256=fi["sha256"], progress=progress, timeout=timeout)
        record["files"][fi["name"]] = sha256_file(path)
    write_marker(root, "fetch")
    for fname in record["files"]:
        extract(downloads / fname, root / fname.split(".")[0])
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
    p = Path(dest) / name / ".synva-fetch.json"
    return json.loads(p.read_text()) if p.is_file() else None


__all__ = ["fetch", "fetched"]
