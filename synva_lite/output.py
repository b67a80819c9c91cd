"""The output rule: synva_lite never deletes, moves or overwrites anything it did not write.

Every command and library function that writes into a path the user names goes through this
module, before any work is done:

- :func:`check_output_file` for a single file (``synva vessel --out v.stl``, a checkpoint, a tet
  mesh): a folder or an unknown extension is refused; an existing file is replaced only when the
  caller passes ``overwrite=True`` (``--overwrite``).
- :func:`check_output_dir` for a folder. A folder synva_lite wrote carries a marker
  (:data:`MARKER`, a small JSON file; a sample folder's ``meta.json``, a dataset's
  ``dataset.json``). A new or empty folder is always fine; a non-empty folder without the marker,
  or a regular file, is refused with a :class:`~synva_lite.errors.SynVAInputError` that says what
  to do. A marked folder is replaced (``mode="replace"``) only with ``overwrite=True`` and only
  when it holds nothing but what synva_lite writes there; a resumable folder
  (``mode="update"``) is written into in place.
- :func:`replace_dir` puts a finished temporary folder in place: the old folder is renamed aside,
  the new one renamed in, and the old one removed; a failure puts the old one back.

New files and folders follow the umask (:func:`mkdtemp` and
:func:`synva_lite.io.write_bytes_atomic` give their temporary names the modes a plain ``open`` /
``mkdir`` would).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import tempfile
from pathlib import Path

from .errors import SynVAInputError
from .io import json_bytes, umask, write_bytes_atomic

#: The marker file of a folder synva_lite wrote (JSON: ``written_by``, ``kind``, ``version``).
MARKER = ".synva_lite.json"

_TMP = re.compile(r"^\..+\.(tmp|old)(\..+)?$")


def mkdtemp(beside: Path) -> Path:
    """A temporary sibling folder of ``beside`` (hidden, ``.NAME.XXXX.tmp``) with the umask's mode.

    Parameters
    ----------
    beside : Path
        The folder that the temporary one will replace; its parent is created if missing.

    Returns
    -------
    Path
    """
    beside = Path(beside)
    beside.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{beside.name}.", suffix=".tmp", dir=beside.parent))
    os.chmod(tmp, 0o777 & ~umask())
    return tmp


def _problem(arg: str, path: Path, what: str) -> SynVAInputError:
    return SynVAInputError(f"{arg}: {path} {what}")


def _writable_ancestor(path: Path, arg: str):
    """Refuse a path whose nearest existing ancestor is not a folder one can create files in."""
    anc = path.parent
    while not anc.exists():
        if anc.parent == anc:
            break
        anc = anc.parent
    if not anc.is_dir():
        raise _problem(arg, path, f"cannot be created: {anc} is not a folder")
    try:  # a real probe: os.access says yes to root on a read-only file system
        fd, probe = tempfile.mkstemp(prefix=".synva-probe.", dir=anc)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise _problem(arg, path, f"cannot be written: {anc} does not accept new files ({exc.strerror})") from None


def check_output_file(path, *, arg: str = "out", overwrite: bool = False, suffixes=None) -> Path:
    """Check a single output file before any work.

    Parameters
    ----------
    path : str or Path
    arg : str
        The argument's name in messages (``"--out"`` from the command line).
    overwrite : bool
        Replace an existing regular file.
    suffixes : sequence of str, optional
        The allowed extensions (lower case, with the dot); None allows any.

    Returns
    -------
    Path

    Raises
    ------
    SynVAInputError
        For an empty path, a folder, an extension not in ``suffixes``, an existing file without
        ``overwrite``, or a place that cannot be written.
    """
    if path is None or str(path).strip() == "":
        raise SynVAInputError(f"{arg}: expected a file name, got {path!r}")
    p = Path(path)
    if p.is_dir() or str(path).endswith(("/", os.sep)) or p.name in ("", ".", ".."):
        raise _problem(arg, p, "is a folder; expected a file name" + (f" ending in {', '.join(suffixes)}"
                                                                      if suffixes else ""))
    if suffixes is not None and p.suffix.lower() not in suffixes:
        raise _problem(arg, p, f"has the extension {p.suffix or '(none)'!r}; allowed: {', '.join(suffixes)}")
    if p.exists() or p.is_symlink():
        if not p.is_file():
            raise _problem(arg, p, "exists and is not a regular file; choose another name")
        if not overwrite:
            raise _problem(arg, p, "exists; choose another name, or pass --overwrite (overwrite=True) to replace it")
    _writable_ancestor(p, arg)
    return p


#: Folders of each resumable kind written before markers existed, recognised by what only synva_lite
#: writes there together (a work folder of ``segment protocol``, ``convert``, ``trees extract``).
_LEGACY = {
    "protocol": lambda d: (d / "split.json").is_file() and (d / "runs").is_dir(),
    "converted": lambda d: any(d.glob("convert_*.json")) and any(d.glob("index_*.parquet")),
    "trees": lambda d: (d / "index.parquet").is_file() and any(d.glob("*.npz")),
}


def read_marker(folder) -> dict | None:
    """The marker of a folder synva_lite wrote, or None.

    A sample folder is recognised by its ``meta.json`` (which holds ``synva_lite_version``), a
    dataset by its ``dataset.json`` card; folders written before markers existed by the files
    synva_lite writes there together (a protocol's ``split.json`` and ``runs/``, a conversion's
    ``convert_*.json`` and ``index_*.parquet``, trees' ``index.parquet`` and ``*.npz``, a demo's
    ``demo.png`` and sample folders only).

    Parameters
    ----------
    folder : str or Path

    Returns
    -------
    dict or None
        ``kind`` (``"sample"``, ``"dataset"``, ...) and what else the marker holds.
    """
    folder = Path(folder)
    for name, kind, key in ((MARKER, None, "written_by"), ("meta.json", "sample", "synva_lite_version"),
                            ("dataset.json", "dataset", "config")):
        f = folder / name
        if not f.is_file():
            continue
        try:
            data = json.loads(f.read_text())
        except (OSError, ValueError, UnicodeDecodeError):
            continue
        if isinstance(data, dict) and key in data:
            return {"kind": kind or data.get("kind"), **({} if kind else data)}
    # folders written before markers existed, by the files only synva_lite puts there together
    for kind, signature in _LEGACY.items():
        if folder.is_dir() and signature(folder):
            return {"kind": kind}
    # a demo folder written before markers existed: demo.png and sample folders only
    entries = list(folder.iterdir()) if folder.is_dir() else []
    if entries and any(e.name == "demo.png" for e in entries) and all(
            e.name == "demo.png" or (re.fullmatch(r"sample_\d+", e.name) and e.is_dir()
                                     and (read_marker(e) or {}).get("kind") == "sample") for e in entries):
        return {"kind": "demo"}
    return None


def write_marker(folder, kind: str) -> Path:
    """Mark ``folder`` as written by synva_lite (``kind`` names what it holds).

    Parameters
    ----------
    folder : str or Path
    kind : str

    Returns
    -------
    Path
        The marker file.
    """
    from .version import __version__

    return write_bytes_atomic(Path(folder) / MARKER, json_bytes({"written_by": "synva_lite", "kind": kind,
                                                                 "version": __version__}))


def _foreign(folder: Path, owned) -> list:
    """Entries of ``folder`` that synva_lite would not have written there (``owned``: a predicate)."""
    return sorted(p.name for p in folder.iterdir() if p.name != MARKER and not is_temporary(p.name)
                  and not owned(p))


def check_output_dir(path, *, kind: str, arg: str = "out", overwrite: bool = False, mode: str = "replace",
                     owned=None, probe: bool = True) -> Path:
    """Check an output folder before any work (the output rule of this module).

    Parameters
    ----------
    path : str or Path
    kind : str
        What the folder holds (``"sample"``, ``"demo"``, ``"dataset"``, ``"trees"``, ...); a
        marked folder of another kind is refused.
    arg : str
        The argument's name in messages.
    overwrite : bool
        With ``mode="replace"``: replace a folder synva_lite wrote.
    mode : {"replace", "update"}
        ``"replace"``: the folder will be replaced as a whole (:func:`replace_dir`);
        ``"update"``: a resumable folder, written into in place.
    owned : callable, optional
        ``owned(path) -> bool`` for the entries synva_lite writes into such a folder; with
        ``mode="replace"``, a marked folder that holds anything else is refused even with
        ``overwrite`` (those files are the user's).
    probe : bool
        Try creating a file where the folder goes (a read-only place is refused before any work);
        a caller that is about to write there anyway passes False.

    Returns
    -------
    Path

    Raises
    ------
    SynVAInputError
        Saying what is wrong and what to do.
    """
    if mode not in ("replace", "update"):
        raise SynVAInputError(f"mode must be 'replace' or 'update', got {mode!r}")
    if path is None or str(path).strip() == "":
        raise SynVAInputError(f"{arg}: expected a folder name, got {path!r}")
    p = Path(path)
    if p.resolve() == Path.cwd().resolve() or p.name in ("", ".", ".."):
        raise _problem(arg, p, f"is the current folder; name a new folder for the {kind}, "
                               f"for example {arg} my_{kind}")
    if p.exists() or p.is_symlink():
        if not p.is_dir() or p.is_symlink():
            raise _problem(arg, p, f"exists and is not a folder; choose a new folder name for the {kind}")
        entries = [e for e in p.iterdir() if not is_temporary(e.name)]
        if entries:
            marker = read_marker(p)
            if marker is None:
                shown = ", ".join(sorted(e.name for e in entries)[:3]) + (", ..." if len(entries) > 3 else "")
                raise _problem(arg, p, f"is not empty and was not written by synva_lite (it holds {shown}); "
                                       "synva_lite never deletes what it did not write: choose a new or empty folder")
            if marker.get("kind") != kind:
                raise _problem(arg, p, f"holds a {marker.get('kind')} written by synva_lite, not a {kind}; "
                                       "choose another folder")
            if mode == "replace":
                if not overwrite:
                    raise _problem(arg, p, f"holds a {kind} written by synva_lite; pass --overwrite "
                                           "(overwrite=True) to replace it, or choose another folder")
                foreign = _foreign(p, owned) if owned is not None else []
                if foreign:
                    raise _problem(arg, p, f"holds files synva_lite did not write ({', '.join(foreign[:3])}"
                                           f"{', ...' if len(foreign) > 3 else ''}); move them away first")
    if probe:
        _writable_ancestor(p / "x", arg)
    return p


def replace_dir(tmp, path) -> Path:
    """Move the finished folder ``tmp`` to ``path``, replacing what is there only at the last step.

    Parameters
    ----------
    tmp : Path
        A complete folder (from :func:`mkdtemp`).
    path : Path
        Its destination; an existing folder there is renamed aside, then removed once ``tmp`` is in
        place (put back if that fails).

    Returns
    -------
    Path
    """
    tmp, path = Path(tmp), Path(path)
    if not path.exists():
        os.replace(tmp, path)
        return path
    old = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".old", dir=path.parent))
    os.rmdir(old)
    os.replace(path, old)
    try:
        os.replace(tmp, path)
    except BaseException:
        os.replace(old, path)
        raise
    shutil.rmtree(old, ignore_errors=True)
    return path


def is_temporary(name: str) -> bool:
    """Whether ``name`` is one of synva_lite's temporary names (``.NAME.XXXX.tmp`` / ``.old``).

    Parameters
    ----------
    name : str
        A file or folder name.

    Returns
    -------
    bool
    """
    return bool(_TMP.match(name))


__all__ = ["MARKER", "mkdtemp", "check_output_file", "check_output_dir", "read_marker", "write_marker",
           "replace_dir", "is_temporary"]
