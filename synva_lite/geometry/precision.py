"""Results that do not depend on the CPU: rounding onto a binary grid before a chaotic stage.

numpy and OpenBLAS pick their SIMD kernels at run time (AVX-512, AVX2, ...), and kernels of
different widths round differently in the last bits (``np.exp``, ``np.einsum``, matrix products).
Continuous stages carry such a difference along unchanged, but some stages turn it into a
discrete one: pymeshlab's isotropic remeshing (splits, collapses and flips decided by comparing
lengths and angles) gave 2477 vertices on one CPU and 2476 on another from inputs that differed
by at most 3.6e-15.

The remedy used throughout synva_lite: round the input of such a stage onto a grid of spacing
``2**e`` (exact: a scaling by a power of two and ``rint``), with ``e`` derived from a length the
stage already knows, far coarser than the rounding noise and far finer than the geometry. Two
inputs that differ by ``delta`` then become bit-identical unless a coordinate lies within
``delta`` of a grid mid-point, which happens with probability about ``delta / 2**e`` per
coordinate (about 1e-8 at the defaults below).
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import SynVAInputError

#: Bits of resolution below the reference length (grid spacing about reference / 2**20, 1e-6 of it).
DEFAULT_BITS = 20


def grid_exponent(reference: float, *, bits: int = DEFAULT_BITS) -> int:
    """The exponent ``e`` of the grid ``2**e``: the power of two at or below ``reference``, less ``bits``.

    Parameters
    ----------
    reference : float
        A positive length of the stage (a target edge length, a radius), > 0.
    bits : int
        How many halvings below ``reference``.

    Returns
    -------
    int
    """
    if not (isinstance(reference, (int, float, np.floating)) and math.isfinite(reference) and reference > 0):
        raise SynVAInputError(f"reference must be a positive finite length, got {reference!r}")
    return math.frexp(float(reference))[1] - 1 - int(bits)


def snap(x, exponent: int) -> np.ndarray:
    """Round every value of ``x`` to the nearest multiple of ``2**exponent`` (exactly, ties to even).

    Parameters
    ----------
    x : array_like of float
    exponent : int
        Grid spacing ``2**exponent``.

    Returns
    -------
    ndarray of float64, same shape as ``x``.
    """
    a = np.asarray(x, dtype=np.float64)
    return np.ldexp(np.rint(np.ldexp(a, -int(exponent))), int(exponent))


def unit_scale(points, *, lo: float = 2.0 ** -4, hi: float = 2.0 ** 12, target: float = 64.0) -> float:
    """An exact power of two that brings a point set's size into the range where stages with
    absolute tolerances (voxel grids, embree's float32 rays, fTetWild) behave as at millimetre scale.

    Multiplying by a power of two is exact in floating point, so a caller scales in, works, and
    scales back without changing any bit it did not compute. Surfaces whose bounding-box diagonal
    already lies in ``[lo, hi]`` get 1 (their results are unchanged); others get the power of two
    that brings the diagonal nearest ``target``.

    Parameters
    ----------
    points : (n, 3) float
    lo, hi : float
        The diagonal range left as it is.
    target : float
        The diagonal others are brought to.

    Returns
    -------
    float
        ``2**k``; 1.0 for an empty or degenerate point set.
    """
    p = np.asarray(points, dtype=np.float64)
    if p.size == 0:
        return 1.0
    diag = float(np.linalg.norm(p.max(axis=0) - p.min(axis=0)))
    if not np.isfinite(diag) or diag == 0.0 or lo <= diag <= hi:
        return 1.0
    return float(2.0 ** round(math.log2(target / diag)))


__all__ = ["unit_scale", "snap", "grid_exponent", "DEFAULT_BITS"]
