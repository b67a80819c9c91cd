"""A private copy of the notebooks for one nbval pass: ``python tools/nb_sandbox.py DIR`` prints DIR/notebooks.

The notebooks write their working files under their own folder (``out/``, the PNGs they render),
and some start by clearing their part of ``out/``. Two passes over the same notebook at the same
time (``make test`` runs the emulated-CPU and other-torch-kernel passes beside the default one)
would then clear or overwrite each other's files. Each side pass runs on its own copy instead:
DIR/notebooks holds the stored notebooks, ``images/`` and ``sanitize.cfg``, and DIR/models,
DIR/figures and DIR/data_fetch link to the repository's, so the notebooks' ``../models/...`` paths
read the same files. DIR is emptied first.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
LINKED = ("models", "figures", "data_fetch")


def make(dest: Path) -> Path:
    """Build the sandbox at ``dest`` and return its notebook folder."""
    dest = Path(dest).resolve()
    if ROOT not in dest.parents:
        raise SystemExit(f"nb_sandbox: {dest} must lie inside the repository ({ROOT})")
    if dest.exists():
        shutil.rmtree(dest)
    nb = dest / "notebooks"
    nb.mkdir(parents=True)
    src = ROOT / "notebooks"
    for p in src.glob("*.ipynb"):
        shutil.copy2(p, nb / p.name)
    shutil.copy2(src / "sanitize.cfg", nb / "sanitize.cfg")
    shutil.copytree(src / "images", nb / "images")
    for name in LINKED:
        (dest / name).symlink_to(ROOT / name, target_is_directory=True)
    return nb


if __name__ == "__main__":
    if len(sys.argv) != 2:
        raise SystemExit("usage: python tools/nb_sandbox.py DIR")
    print(make(Path(sys.argv[1])))
