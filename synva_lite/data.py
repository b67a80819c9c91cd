"""The data root: one folder that holds every real dataset synva_lite reads, filled by ``synva fetch``.

Its place is ``$SYNVA_DATA`` when that is set, else the platform's per-user data folder
(``platformdirs.user_data_dir("synva_lite")``: ``~/.local/share/synva_lite`` on Linux,
``~/Library/Application Support/synva_lite`` on macOS, ``%LOCALAPPDATA%\\synva_lite`` on Windows).
Each dataset lives in ``<root>/<name>``, as ``synva fetch <name>`` leaves it (with its
``.synva-fetch.json`` record). Notebooks, tables, benchmarks and tests find it through
:func:`locate`; a dataset that is not there raises an error that gives the command that gets it.

>>> from synva_lite import data
>>> data.locate("intra") / "annotated" / "obj"          # doctest: +SKIP

From a shell, ``python -m synva_lite.data intra`` prints the folder (``python -m synva_lite.data``
the root), e.g. ``synva convert intra "$(python -m synva_lite.data intra)" out/intra``.
"""

from __future__ import annotations

import os
from pathlib import Path

from .errors import SynVAInputError

#: the environment variable that places the data root
ENV = "SYNVA_DATA"

#: per dataset: what a complete copy holds (paths relative to its folder; every one must exist) and
#: how to get it. ``manual`` datasets sit behind a form or a browser download: their archive or
#: unpacked folder is imported with ``--from``.
LAYOUTS = {
    "intra": {"expect": ["annotated/obj", "annotated/ad", "generated/vessel/obj"], "manual": True,
              "archive": "IntrA.zip"},
    "vmtk4aneurysms": {"expect": ["aneurysm_vascular_model.stl", "aneurysm_model_healthy_vasculature.stl"],
                       "manual": False},
    "aneurisk": {"expect": ["artery.vtp", "artery_test.stl"], "manual": False},
    "aneux": {"expect": [], "manual": False},  # AneuX and CMHA are read by ``synva convert``, which checks them
    "cmha": {"expect": [], "manual": True, "archive": "CMHA.zip"},
}

#: the file a finished fetch leaves in the dataset's folder
RECORD = ".synva-fetch.json"


def root() -> Path:
    """The data root (it need not exist yet).

    Returns
    -------
    Path
        ``$SYNVA_DATA`` (``~`` expanded) when set and not empty, else the per-user data folder.
    """
    env = os.environ.get(ENV, "").strip()
    if env:
        return Path(env).expanduser().absolute()
    import platformdirs

    return Path(platformdirs.user_data_dir("synva_lite", appauthor=False))


def fetch_command(name: str) -> str:
    """The command that puts dataset ``name`` into the data root.

    Parameters
    ----------
    name : str

    Returns
    -------
    str
    """
    lay = _layout(name)
    if lay["manual"]:
        return f"synva fetch {name} --from <{lay['archive']} or its unpacked folder>"
    return f"synva fetch {name}"


def missing_parts(name: str, folder) -> list[str]:
    """The parts of :data:`LAYOUTS` that ``folder`` lacks (empty: it is a complete copy of ``name``).

    Parameters
    ----------
    name : str
    folder : str or Path

    Returns
    -------
    list of str
    """
    folder = Path(folder)
    return [p for p in _layout(name)["expect"] if not (folder / p).exists()]


def find_copy(name: str, folder, depth: int = 3) -> Path | None:
    """The folder at or below ``folder`` (up to ``depth`` levels) that holds a complete ``name``.

    An archive unpacks with its own top folders (``IntrA.zip`` gives ``IntrA/...``), so the copy may
    sit a level or two down.

    Parameters
    ----------
    name : str
    folder : str or Path
    depth : int

    Returns
    -------
    Path or None
    """
    folder = Path(folder)
    level = [folder]
    for _ in range(depth + 1):
        for d in level:
            if not missing_parts(name, d):
                return d
        level = sorted(c for d in level for c in d.iterdir() if c.is_dir() and not c.name.startswith("."))
        if not level:
            break
    return None


def available(name: str) -> bool:
    """Whether dataset ``name`` has been fetched into the data root.

    Parameters
    ----------
    name : str

    Returns
    -------
    bool
    """
    try:
        locate(name)
    except SynVAInputError:
        return False
    return True


def locate(name: str) -> Path:
    """The folder of dataset ``name`` in the data root.

    Parameters
    ----------
    name : str
        One of :data:`LAYOUTS`.

    Returns
    -------
    Path
        The folder that holds the dataset's layout (e.g. IntrA's ``annotated/``, ``generated/``).

    Raises
    ------
    SynVAInputError
        When the dataset is not there; the message gives the command that fetches it.
    """
    _layout(name)
    base = root() / name
    if not (base / RECORD).is_file():
        raise SynVAInputError(f"the {name} data is not in the data root {root()} (set {ENV} to use another "
                              f"folder); get it with: {fetch_command(name)}")
    found = find_copy(name, base)
    if found is None:
        raise SynVAInputError(f"{base} does not hold a complete copy of {name} (missing "
                              f"{missing_parts(name, base)}); fetch it again with: {fetch_command(name)}")
    return found


def _layout(name: str) -> dict:
    if name not in LAYOUTS:
        raise SynVAInputError(f"dataset must be one of {sorted(LAYOUTS)}, got {name!r}")
    return LAYOUTS[name]


__all__ = ["ENV", "LAYOUTS", "RECORD", "root", "locate", "available", "fetch_command", "missing_parts", "find_copy"]


if __name__ == "__main__":  # python -m synva_lite.data NAME: print the dataset's folder (or how to get it)
    import sys

    try:
        print(locate(sys.argv[1]) if len(sys.argv) > 1 else root())
    except SynVAInputError as exc:
        print(exc, file=sys.stderr)
        sys.exit(2)
