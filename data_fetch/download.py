"""Resumable, verified downloads and safe archive extraction (standard library only).

- :func:`download` streams to ``<dest>.part`` (resuming with an HTTP ``Range`` request when a
  partial file exists), checks the length the server announced and the SHA-256, then renames the
  file into place: a complete file at ``dest`` is always a verified one.
- :func:`extract` unpacks zip and tar archives (and rar through ``unrar``/``7z``/``bsdtar`` when one
  is installed) into a temporary folder, refusing any member that would land outside the
  destination (absolute paths, ``..``, links), then renames the folder into place.
"""

from __future__ import annotations

import logging
import os
import shutil
import subprocess
import tarfile
import urllib.error
import urllib.request
import zipfile
from pathlib import Path, PurePosixPath

from synva_lite.errors import SynVAError, SynVAInputError
from synva_lite.io import file_sha256
from synva_lite.output import mkdtemp

log = logging.getLogger(__name__)


class DownloadError(SynVAError, RuntimeError):
    """A download that failed, was truncated, or does not match its recorded checksum."""


#: the SHA-256 of a file (one implementation: :func:`synva_lite.io.file_sha256`)
sha256_file = file_sha256


def download(url: str, dest, *, sha256: str | None = None, resume: bool = True, progress: bool = True,
             timeout: float = 30.0, chunk: int = 1 << 20) -> Path:
    """Download ``url`` to ``dest``; returns ``dest``.

    Parameters
    ----------
    url : str
        http(s) or file URL.
    dest : path
        Final file. An existing file with the right checksum is kept (no request is made).
    sha256 : str, optional
        Expected SHA-256 (hex). A mismatch deletes the partial file and raises :class:`DownloadError`.
        Without one the file is accepted and its checksum logged (pin it in the registry).
    resume : bool
        Continue a previous partial download (``dest.part``) with a Range request.
    progress : bool
    timeout : float
        Seconds per network operation.
    chunk : int

    Returns
    -------
    Path
        ``dest``.
    """
    from tqdm.auto import tqdm

    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    if dest.is_file() and sha256 is not None and sha256_file(dest) == sha256.lower():
        return dest
    part = dest.with_name(dest.name + ".part")
    start = part.stat().st_size if (resume and part.is_file()) else 0
    req = urllib.request.Request(url, headers={"User-Agent": "synva_lite-data-fetch"})
    if start:
        req.add_header("Range", f"bytes={start}-")
    try:
        resp = urllib.request.urlopen(req, timeout=timeout)
    except urllib.error.HTTPError as exc:
        if exc.code == 416 and start:  # the partial file is already complete
            resp = None
        else:
            raise DownloadError(f"{url}: HTTP {exc.code} {exc.reason}") from exc
    except (urllib.error.URLError, OSError) as exc:
        raise DownloadError(f"{url}: cannot connect ({getattr(exc, 'reason', exc)}); check the network, or "
                            f"download the file by hand and pass it with --archive") from exc
    if resp is not None:
        with resp:
            status = getattr(resp, "status", 200)
            mode = "ab" if (start and status == 206) else "wb"
            if mode == "wb":
                start = 0
            length = resp.headers.get("Content-Length")
            total = start + int(length) if length is not None else None
            bar = tqdm(total=total, initial=start, unit="B", unit_scale=True, desc=dest.name, disable=not progress)
            got = start
            try:
                with open(part, mode) as f:
                    while True:
                        try:
                            block = resp.read(chunk)
                        except (OSError, urllib.error.URLError) as exc:
                            raise DownloadError(f"{url}: transfer interrupted after {got} bytes ({exc}); "
                                                f"rerun to resume") from exc
                        if not block:
                            break
                        f.write(block)
                        got += len(block)
                        bar.update(len(block))
            finally:
                bar.close()
            if total is not None and got != total:
                raise DownloadError(f"{url}: truncated ({got} of {total} bytes); rerun to resume")
    digest = sha256_file(part)
    if sha256 is not None and digest != sha256.lower():
        part.unlink()
        raise DownloadError(f"{url}: SHA-256 mismatch (got {digest}, expected {sha256}); the partial file was "
                            f"removed")
    if sha256 is None:
        log.warning("%s has no recorded checksum; its SHA-256 is %s", dest.name, digest)
    os.replace(part, dest)
    return dest


def _check_member(name: str, root: Path) -> Path:
    p = PurePosixPath(name.replace("\\", "/"))
    if p.is_absolute() or ".." in p.parts or (p.parts and p.parts[0].endswith(":")):
        raise SynVAInputError(f"archive member {name!r} would be written outside the destination; refusing")
    target = (root / Path(*p.parts)).resolve()
    if root.resolve() not in target.parents and target != root.resolve():
        raise SynVAInputError(f"archive member {name!r} escapes the destination; refusing")
    return target


def extract(archive, dest) -> Path:
    """Safely unpack ``archive`` (zip, tar[.gz|.bz2|.xz], rar) into the folder ``dest`` (created).

    Parameters
    ----------
    archive : str or Path
    dest : str or Path

    Returns
    -------
    Path
        ``dest``.
    """
    archive, dest = Path(archive), Path(dest)
    if not archive.is_file():
        raise SynVAInputError(f"archive {archive} does not exist")
    tmp = mkdtemp(dest)  # the umask's mode, like a plain mkdir
    try:
        name = archive.name.lower()
        if zipfile.is_zipfile(archive):
            with zipfile.ZipFile(archive) as z:
                for info in z.infolist():
                    _check_member(info.filename, tmp)
                    if (info.external_attr >> 16) & 0o170000 == 0o120000:
                        raise SynVAInputError(f"archive member {info.filename!r} is a symbolic link; refusing")
                z.extractall(tmp)
        elif tarfile.is_tarfile(archive):
            with tarfile.open(archive) as t:
                members = t.getmembers()
                for m in members:
                    _check_member(m.name, tmp)
                    if m.issym() or m.islnk() or m.isdev():
                        raise SynVAInputError(f"archive member {m.name!r} is a link or device; refusing")
                t.extractall(tmp, members=members)
        elif name.endswith(".rar"):
            _extract_rar(archive, tmp)
        else:
            raise SynVAInputError(f"{archive}: not a zip, tar or rar archive")
        if dest.exists():
            shutil.rmtree(dest)
        os.replace(tmp, dest)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return dest


def _extract_rar(archive: Path, tmp: Path):
    tools = [("unrar", ["unrar", "lb", str(archive)], ["unrar", "x", "-o+", "-idq", str(archive), str(tmp) + "/"]),
             ("7z", ["7z", "l", "-slt", "-ba", str(archive)], ["7z", "x", "-y", f"-o{tmp}", str(archive)]),
             ("bsdtar", ["bsdtar", "-tf", str(archive)], ["bsdtar", "-xf", str(archive), "-C", str(tmp)])]
    for tool, list_cmd, x_cmd in tools:
        if shutil.which(tool) is None:
            continue
        names = subprocess.run(list_cmd, capture_output=True, text=True, check=True).stdout.splitlines()
        if tool == "7z":
            names = [ln.split(" = ", 1)[1] for ln in names if ln.startswith("Path = ")]
        for n in names:
            _check_member(n.strip(), tmp)
        subprocess.run(x_cmd, capture_output=True, check=True)
        return
    raise SynVAInputError(f"{archive.name} is a rar archive and no extractor was found: install unrar, 7z "
                          f"(p7zip-full) or bsdtar (libarchive-tools), or unpack it by hand and pass the folder")


__all__ = ["download", "extract", "sha256_file", "DownloadError"]
