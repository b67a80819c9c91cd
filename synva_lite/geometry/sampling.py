"""Farthest-point sampling (the point encoders of A1's vessel patch and A2's condition).

Hand-written: a dozen numpy lines, deterministic (it starts at the point nearest the origin and
breaks ties by the lowest index through ``argmax``); tested against a brute-force definition in
``tests/test_a2.py``.
"""

from __future__ import annotations

import numpy as np

from ..errors import SynVAInputError


def farthest_points(points, m: int) -> np.ndarray:
    """``min(m, n)`` farthest-point-sampling indices into ``points`` (n, 3).

    The first is the point nearest the origin; each next one maximises the distance to those
    already chosen.

    Parameters
    ----------
    points : (n, 3) float
    m : int

    Returns
    -------
    (min(m, n),) int64
    """
    p = np.asarray(points, float)
    if p.ndim != 2 or len(p) == 0:
        raise SynVAInputError(f"points must be a non-empty (n, d) array, got shape {p.shape}")
    m = min(int(m), len(p))
    idx = np.empty(m, np.int64)
    idx[0] = int(np.argmin((p ** 2).sum(1)))
    d = ((p - p[idx[0]]) ** 2).sum(1)
    for i in range(1, m):
        idx[i] = int(np.argmax(d))
        d = np.minimum(d, ((p - p[idx[i]]) ** 2).sum(1))
    return idx


__all__ = ["farthest_points"]
