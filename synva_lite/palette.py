"""The colours of synva_lite's pictures and files, in one place (no rendering library imported).

Labels: vessel grey-blue, aneurysm red, ostium yellow (also the colours of ``pointcloud.ply``).
CFD boundary tags reuse them (wall = vessel, aneurysm = aneurysm) and add inlet green, outlet blue.
"""

from __future__ import annotations

import numpy as np

#: Label colours (RGB 0-255), indexed by label 0 vessel, 1 aneurysm, 2 ostium.
LABEL_COLORS = np.array([[170, 185, 205], [215, 60, 50], [250, 210, 40]], dtype=np.uint8)
LABEL_NAMES = ("vessel", "aneurysm", "ostium")
#: CFD boundary tag colours (RGB 0-255).
TAG_COLORS = {"wall": tuple(int(x) for x in LABEL_COLORS[0]), "aneurysm": tuple(int(x) for x in LABEL_COLORS[1]),
              "inlet": (40, 160, 70), "outlet": (60, 110, 220)}


def label_rgb(labels) -> np.ndarray:
    """Per-vertex RGB colours from labels.

    Parameters
    ----------
    labels : (n,) int
        0, 1 or 2.

    Returns
    -------
    (n, 3) uint8
    """
    return LABEL_COLORS[np.asarray(labels, dtype=int)]


__all__ = ["LABEL_COLORS", "LABEL_NAMES", "TAG_COLORS", "label_rgb"]
