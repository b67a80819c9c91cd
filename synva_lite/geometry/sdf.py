"""Signed distance field of a union of capsule chains (paper, Appendix SynVA-P1, "SDF").

``phi(p) = min_k (min_i |p - q_{k,i}| - r_k)``: distance to the nearest segment of polyline ``k``
minus its radius, minimum over the branches. The paper samples it on a dense 200^3 grid over
[-20, 20]^3, where the vessel fills about 1 % of the box. :func:`narrow_band_sdf` evaluates the
same lattice (same voxel size, same grid-point positions) but only in a tight box around the
vessel, and exactly only within a narrow band of the surface; elsewhere it only keeps the sign.
Because ``phi`` is 1-Lipschitz, every grid point next to a zero crossing has ``|phi| <= voxel``,
so marching cubes sees exactly the values a dense evaluation gives (tested).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from ..errors import SynVAInputError, check_int, check_range


@dataclass(frozen=True)
class SDFParams:
    """Grid of the signed distance field (paper: 200 points per axis over [-20, 20]^3).

    Attributes
    ----------
    bound : float
        Half-width of the paper's box; with ``resolution`` it fixes the lattice (voxel size
        ``2 bound / (resolution - 1)``, one grid point at ``-bound``). The tight box is a window of
        this lattice; it may extend past ``bound`` when a vessel does (the dense grid would clip it).
    resolution : int
        Grid points per axis of the paper's box, 200.
    band : float
        Half-width of the exactly evaluated band, in voxels (>= 1.5; 2 by default).
    pad : int
        Extra voxels around the tight box, so that the surface is closed (>= 2).
    """

    bound: float = 20.0
    resolution: int = 200
    band: float = 2.0
    pad: int = 2

    def __post_init__(self):
        check_range("bound", self.bound, 0.0, lo_open=True)
        check_int("resolution", self.resolution, 2)
        check_range("band", self.band, 1.5)
        check_int("pad", self.pad, 2)

    @property
    def voxel(self) -> float:
        return 2.0 * self.bound / (self.resolution - 1)


@dataclass(frozen=True)
class Grid:
    """A window of the lattice: ``values[i, j, k]`` is the field at ``origin + voxel * (i, j, k)``.

    Attributes
    ----------
    values : (nx, ny, nz) float
    origin : (3,) float
    voxel : float
    """

    values: np.ndarray
    origin: np.ndarray
    voxel: float

    def coordinates(self) -> np.ndarray:
        """All grid-point coordinates.

        Returns
        -------
        numpy.ndarray
            Shape ``values.shape + (3,)``.
        """
        axes = [self.origin[d] + self.voxel * np.arange(n) for d, n in enumerate(self.values.shape)]
        return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)


def _check_polylines(polylines, radii):
    if len(polylines) == 0:
        raise SynVAInputError("polylines must hold at least one polyline")
    radii = np.asarray(radii, dtype=float).reshape(-1)
    if radii.shape[0] != len(polylines):
        raise SynVAInputError(f"radii must have one entry per polyline ({len(polylines)}), got {radii.shape[0]}")
    if np.any(~np.isfinite(radii)) or np.any(radii <= 0):
        raise SynVAInputError(f"radii must be finite and > 0, got {radii.tolist()}")
    out = []
    for i, p in enumerate(polylines):
        p = np.asarray(p, dtype=float)
        if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] < 2:
            raise SynVAInputError(f"polylines[{i}] must have shape (n >= 2, 3), got {p.shape}")
        if not np.all(np.isfinite(p)):
            raise SynVAInputError(f"polylines[{i}] holds non-finite coordinates")
        out.append(p)
    return out, radii


def segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances from points to segments.

    Parameters
    ----------
    points : (n, 3) float
    a, b : (m, 3) float
        The segments ``a[j] b[j]``.

    Returns
    -------
    (n, m) float
    """
    ab = b - a
    ab2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300)
    d = points[:, None, :] - a[None, :, :]
    t = np.clip(np.einsum("nmk,mk->nm", d, ab) / ab2, 0.0, 1.0)
    diff = d - t[..., None] * ab[None]
    return np.sqrt(np.einsum("nmk,nmk->nm", diff, diff))


def capsule_sdf(points, polylines, radii, *, chunk: int = 4096) -> np.ndarray:
    """Exact capsule-union SDF at arbitrary points (dense evaluation, every segment).

    Parameters
    ----------
    points : (n, 3) float
    polylines : sequence of (m_k, 3) float
    radii : (k,) float
    chunk : int
        Points per evaluation block.

    Returns
    -------
    phi : (n,) float
        Negative inside, zero on the surface, positive outside.
    """
    polylines, radii = _check_polylines(polylines, radii)
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    phi = np.full(len(pts), np.inf)
    for p, r in zip(polylines, radii):
        a, b = p[:-1], p[1:]
        for s in range(0, len(pts), chunk):
            phi[s:s + chunk] = np.minimum(phi[s:s + chunk], segment_distance(pts[s:s + chunk], a, b).min(axis=1) - r)
    return phi


def tight_box(polylines, radii, params: SDFParams | None = None):
    """The window of the paper's lattice that holds the vessel plus ``pad``.

    Parameters
    ----------
    polylines : sequence of (m_k, 3) float
    radii : (k,) float
    params : SDFParams

    Returns
    -------
    lo : (3,) int
        The window's first lattice index.
    shape : (3,) int
    """
    params = SDFParams() if params is None else params
    polylines, radii = _check_polylines(polylines, radii)
    h = params.voxel
    lo_xyz = np.min([p.min(axis=0) - r for p, r in zip(polylines, radii)], axis=0)
    hi_xyz = np.max([p.max(axis=0) + r for p, r in zip(polylines, radii)], axis=0)
    lo = np.floor((lo_xyz + params.bound) / h).astype(int) - params.pad
    hi = np.ceil((hi_xyz + params.bound) / h).astype(int) + params.pad
    return lo, hi - lo + 1


def narrow_band_sdf(polylines, radii, params: SDFParams | None = None) -> Grid:
    """Capsule-union SDF on a tight window of the paper's lattice, exact within the band.

    Each segment updates only the grid points in its bounding box grown by ``radius + band``
    (a numba loop): inside points and band points get exact values; points farther than the
    band keep a positive value (at least ``band``), so the sign is right everywhere.

    Parameters
    ----------
    polylines : sequence of (m_k, 3) float
    radii : (k,) float
    params : SDFParams

    Returns
    -------
    Grid
        ``values`` are clipped to at most ``band * voxel``.
    """
    params = SDFParams() if params is None else params
    polylines, radii = _check_polylines(polylines, radii)
    h = params.voxel
    lo, shape = tight_box(polylines, radii, params)
    origin = -params.bound + h * lo
    cap = params.band * h
    values = np.full(tuple(int(x) for x in shape), cap)
    for p, r in zip(polylines, radii):
        _band_update(values, np.ascontiguousarray(p), float(r), origin.astype(np.float64), float(h), float(cap))
    return Grid(values=values, origin=origin, voxel=h)


@njit(cache=True)
def _band_update(values, poly, r, origin, h, cap):
    """values = min(values, dist(grid point, segment) - r) over the boxes of each segment."""
    nx, ny, nz = values.shape
    reach = r + cap
    for s in range(poly.shape[0] - 1):
        ax, ay, az = poly[s, 0], poly[s, 1], poly[s, 2]
        bx, by, bz = poly[s + 1, 0], poly[s + 1, 1], poly[s + 1, 2]
        ex, ey, ez = bx - ax, by - ay, bz - az
        ee = max(ex * ex + ey * ey + ez * ez, 1e-300)
        i0 = max(int(np.floor((min(ax, bx) - reach - origin[0]) / h)), 0)
        i1 = min(int(np.ceil((max(ax, bx) + reach - origin[0]) / h)) + 1, nx)
        j0 = max(int(np.floor((min(ay, by) - reach - origin[1]) / h)), 0)
        j1 = min(int(np.ceil((max(ay, by) + reach - origin[1]) / h)) + 1, ny)
        k0 = max(int(np.floor((min(az, bz) - reach - origin[2]) / h)), 0)
        k1 = min(int(np.ceil((max(az, bz) + reach - origin[2]) / h)) + 1, nz)
        for i in range(i0, i1):
            px = origin[0] + h * i - ax
            for j in range(j0, j1):
                py = origin[1] + h * j - ay
                for k in range(k0, k1):
                    pz = origin[2] + h * k - az
                    t = (px * ex + py * ey + pz * ez) / ee
                    t = min(max(t, 0.0), 1.0)
                    dx, dy, dz = px - t * ex, py - t * ey, pz - t * ez
                    d = np.sqrt(dx * dx + dy * dy + dz * dz) - r
                    if d < values[i, j, k]:
                        values[i, j, k] = d


def dense_sdf(polylines, radii, params: SDFParams | None = None, *, window=None) -> Grid:
    """Dense reference: every grid point of a window, every segment (the paper's computation).

    Parameters
    ----------
    window : tuple (lo, shape) or None
        Lattice index window; ``None`` is the paper's full ``resolution^3`` box.
    polylines : sequence of (m_k, 3) float
    radii : (k,) float
    params : SDFParams

    Returns
    -------
    Grid
    """
    params = SDFParams() if params is None else params
    polylines, radii = _check_polylines(polylines, radii)
    h = params.voxel
    if window is None:
        lo, shape = np.zeros(3, int), np.full(3, params.resolution)
    else:
        lo, shape = (np.asarray(w, dtype=int) for w in window)
    origin = -params.bound + h * lo
    g = Grid(values=np.empty(tuple(shape)), origin=origin, voxel=h)
    g.values[...] = capsule_sdf(g.coordinates().reshape(-1, 3), polylines, radii).reshape(tuple(shape))
    return g


__all__ = ["SDFParams", "Grid", "segment_distance", "capsule_sdf", "tight_box", "narrow_band_sdf", "dense_sdf"]
