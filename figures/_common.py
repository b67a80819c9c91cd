"""Shared arguments of the figure scripts: output folder and picture scale."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
os.environ.setdefault("OMP_NUM_THREADS", "1")

HERE = Path(__file__).resolve().parent


def parse(description: str, **extra):
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--out", default=str(HERE), help="output folder (default: figures/)")
    ap.add_argument("--scale", type=float, default=1.0, help="picture size factor (the test uses 0.5)")
    for name, (kind, default, help_) in extra.items():
        ap.add_argument(f"--{name}", type=kind, default=default, help=help_)
    return ap.parse_args()


def size(w: int, h: int, scale: float):
    return (max(100, int(w * scale)), max(80, int(h * scale)))


def record_checkpoint(path: Path, description: str) -> str:
    """Enter ``path`` in ``models/README.md`` (its size, ``description``, its SHA-256), replacing
    that file's earlier entry and keeping every other one; the README is rewritten atomically.
    Returns the digest."""
    import hashlib
    import re

    path = Path(path)
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    readme = path.parent / "README.md"
    text = readme.read_text() if readme.is_file() else "# Small checkpoints the notebooks load\n"
    entry = f"- `{path.name}` ({path.stat().st_size / 1e6:.1f} MB): {description} SHA-256 `{digest}`."
    text = re.sub(rf"^- `{re.escape(path.name)}`.*$\n?", "", text, flags=re.M).rstrip("\n") + "\n" + entry + "\n"
    tmp = readme.with_name(readme.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(readme)
    return digest


def real_data(name: str = "intra") -> Path:
    """The folder of a real dataset in the data root (:func:`synva_lite.data.locate`), or a stop up front
    that gives the command that fetches it (a table never silently drops its real rows)."""
    from synva_lite import data
    from synva_lite.errors import SynVAInputError

    try:
        return data.locate(name)
    except SynVAInputError as exc:
        raise SystemExit(f"this table needs real data: {exc}") from None
