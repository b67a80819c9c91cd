"""Cross-section rings as closed periodic cubic B-splines on a fixed basis (paper, "Data Pre-processing").

Each ring is stored the way the paper's 39-channel node vector holds it: 8 control points (24
numbers) and 12 knots, in SciPy's convention for a periodic cubic spline (``scipy.interpolate.BSpline``
with ``extrapolate="periodic"``): with ``k = 3`` and 12 knots there are ``12 - k - 1 = 8`` coefficients,
of which the last ``k = 3`` repeat the first three. So a ring has **5 free control points (15
numbers)**, and of its 12 knots the first and last 3 are the interior knots shifted by one period:
**6 knots span the period, 4 of them free** (the two ends are 0 and 1). That is 19 free numbers in
36 channels; the layout keeps the redundant ones because the paper's model predicts all 39.

The fixed basis uses uniform knots on the period ``[0, 1)``; a contour is fitted by least squares
at its normalised arc-length parameters, starting at the point of largest angle ``atan2`` in the
ring's own plane basis (the paper's "Align" variant rotates every ring to a common start angle,
:func:`align_start`).
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import BSpline

from ...errors import SynVAInputError
from ...geometry.caps import plane_fit

DEGREE = 3
N_CONTROL = 8
N_KNOTS = 12
N_FREE = N_CONTROL - DEGREE  # 5 distinct control points


def uniform_knots() -> np.ndarray:
    """The 12 knots of the fixed periodic basis: ``(-3..8) / 5``.

    Returns
    -------
    (12,) float
    """
    return np.arange(-DEGREE, N_KNOTS - DEGREE, dtype=float) / N_FREE


def _basis(u, knots) -> np.ndarray:
    """(len(u), 5) periodic basis values at parameters ``u`` in [0, 1) (coefficients folded mod 5)."""
    t = np.asarray(knots, float)
    x = t[DEGREE] + np.mod(np.asarray(u, float) - t[DEGREE], t[N_KNOTS - DEGREE - 1] - t[DEGREE])
    full = np.stack([BSpline(t, np.eye(N_CONTROL)[j], DEGREE, extrapolate=False)(x) for j in range(N_CONTROL)], 1)
    full = np.nan_to_num(full)
    out = full[:, :N_FREE].copy()
    out[:, :DEGREE] += full[:, N_FREE:]
    return out


def plane_frame(points) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Centroid and an orthonormal frame of a roughly planar point set (SVD).

    Parameters
    ----------
    points : (m, 3) float

    Returns
    -------
    center, e1, e2, normal : (3,) float
    """
    c, vt = plane_fit(points)
    e1, e2 = vt[0], vt[1]
    n = np.cross(e1, e2)
    return c, e1, e2, n / np.linalg.norm(n)


def order_contour(points, center, e1, e2) -> np.ndarray:
    """The contour points ordered by angle in the plane basis ``(e1, e2)`` around ``center``, starting
    at the smallest angle in ``(-pi, pi]``.

    Parameters
    ----------
    points : (m, 3) float
    center, e1, e2 : (3,) float

    Returns
    -------
    (m, 3) float
    """
    rel = np.asarray(points, float) - center
    ang = np.arctan2(rel @ e2, rel @ e1)
    return np.asarray(points, float)[np.argsort(ang, kind="stable")]


def fit_ring(points, *, center=None, knots=None) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares periodic cubic B-spline through an ordered closed contour.

    Parameters
    ----------
    points : (m, 3) float
        Ordered around the ring (m >= 5), not repeating the first point at the end.
    center : (3,) float, optional
        Subtracted from the control points (the node position); default the origin.
    knots : (12,) float, optional
        Default :func:`uniform_knots`.

    Returns
    -------
    control : (8, 3) float
        Control points relative to ``center``; rows 5-7 repeat rows 0-2.
    knots : (12,) float
    """
    p = np.asarray(points, float)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < N_FREE:
        raise SynVAInputError(f"points must be an ordered (m >= {N_FREE}, 3) contour, got shape {p.shape}")
    t = uniform_knots() if knots is None else np.asarray(knots, float)
    if t.shape != (N_KNOTS,) or np.any(np.diff(t) <= 0):
        raise SynVAInputError(f"knots must be {N_KNOTS} strictly increasing values")
    seg = np.linalg.norm(np.diff(np.vstack([p, p[:1]]), axis=0), axis=1)
    u = np.r_[0.0, np.cumsum(seg)[:-1]] / seg.sum()
    B = _basis(t[DEGREE] + u * (t[N_KNOTS - DEGREE - 1] - t[DEGREE]), t)
    c0 = np.zeros(3) if center is None else np.asarray(center, float)
    free, *_ = np.linalg.lstsq(B, p - c0, rcond=None)
    return np.vstack([free, free[:DEGREE]]), t


def ring_points(control, knots, n: int = 64, *, center=None) -> np.ndarray:
    """Points of the closed ring, uniform in the spline parameter.

    Parameters
    ----------
    control : (8, 3) float
    knots : (12,) float
    n : int
    center : (3,) float, optional
        Added to the points (the node position).

    Returns
    -------
    (n, 3) float
    """
    c = np.asarray(control, float)
    t = np.asarray(knots, float)
    u = t[DEGREE] + np.arange(n) / n * (t[N_KNOTS - DEGREE - 1] - t[DEGREE])
    pts = BSpline(t, c, DEGREE, extrapolate="periodic")(u)
    return pts + (0.0 if center is None else np.asarray(center, float))


def ring_radius(control, knots, n: int = 64) -> float:
    """Mean distance of the ring points from their centroid (the node's cross-section radius).

    Parameters
    ----------
    control : (8, 3) float
    knots : (12,) float
    n : int

    Returns
    -------
    float
    """
    p = ring_points(control, knots, n)
    return float(np.linalg.norm(p - p.mean(axis=0), axis=1).mean())


def align_start(control, knots, *, reference=None) -> np.ndarray:
    """The ring's control points cyclically shifted so that the first free one lies nearest the
    reference direction (default: the ring plane's ``e1``), the Align variant's rotation of the
    ring to a common start angle. The spline's shape is unchanged only for uniform knots.

    Parameters
    ----------
    control : (8, 3) float
    knots : (12,) float
    reference : (3,) float, optional

    Returns
    -------
    (8, 3) float
    """
    c = np.asarray(control, float)[:N_FREE]
    _, e1, e2, _ = plane_frame(c)
    ref = e1 if reference is None else np.asarray(reference, float)
    ang = np.arctan2(c @ e2, c @ e1) - np.arctan2(ref @ e2, ref @ e1)
    k = int(np.argmin(np.abs(np.angle(np.exp(1j * ang)))))
    free = np.roll(c, -k, axis=0)
    return np.vstack([free, free[:DEGREE]])


def counterclockwise(control, axis) -> np.ndarray:
    """The same ring traversed counterclockwise about ``axis``: the free control points in reverse
    order when the control polygon winds clockwise (negative signed area seen from the tip of
    ``axis``), else unchanged. For uniform knots the spline is the same curve, run backwards
    (the uniform cubic B-spline basis is symmetric). SynVA-V1's Align data use it in centerline
    frames (``axis`` the frame's tangent), where the cut-plane bases of the extraction leave about
    half of the IntrA rings clockwise: without it two equal rings in a row can be different numbers.

    Parameters
    ----------
    control : (8, 3) float
    axis : (3,) float

    Returns
    -------
    (8, 3) float
    """
    c = np.asarray(control, float)[:N_FREE]
    a = np.asarray(axis, float)
    area = np.cross(c, np.roll(c, -1, axis=0)).sum(axis=0) @ a
    free = c[::-1] if area < 0 else c
    return np.vstack([free, free[:DEGREE]])


__all__ = ["fit_ring", "ring_points", "ring_radius", "uniform_knots", "align_start", "counterclockwise", "plane_frame",
           "order_contour", "N_CONTROL", "N_KNOTS", "N_FREE", "DEGREE"]
