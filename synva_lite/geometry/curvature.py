"""Per-vertex mean curvature by algebraic point set surfaces (APSS) through pymeshlab.

pymeshlab's APSS 'Mean' is ``k1 + k2`` (twice the mean curvature); we return ``H = (k1 + k2) / 2``,
positive where the surface is convex for outward normals (a sphere of radius R gives 1/R). Its
'K1'/'K2' types crash the process, and the default ``filterscale=2`` is noisy on fine meshes, so
we use 4.

pymeshlab's APSS is not bit-reproducible: the same mesh gave values differing by up to 1e-4
(relative) between processes running side by side, whatever ``OMP_NUM_THREADS`` and
``OMP_THREAD_LIMIT`` say, and that flipped the chosen ostium vertex of some samples between runs.
:func:`measure_mean_curvature` (trimesh's discrete mean-curvature measure) is reproducible and is the
default of the ostium strategies; APSS stays available as ``OstiumParams(curvature_method="apss")``.
"""

from __future__ import annotations

import numpy as np
import trimesh

from ..errors import check_range
from .remesh import to_meshset


def apss_mean_curvature(mesh: trimesh.Trimesh, *, filter_scale: float = 4.0) -> np.ndarray:
    """Mean curvature ``H`` (n,) at every vertex.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Outward-oriented surface.
    filter_scale : float
        APSS ``filterscale`` (neighbourhood size in average edge lengths); 4 to 8 are stable.

    Returns
    -------
    (n,) float
    """
    check_range("filter_scale", filter_scale, 0.0, lo_open=True)
    ms = to_meshset(mesh)
    ms.compute_curvature_and_color_apss_per_vertex(filterscale=float(filter_scale), curvaturetype="Mean")
    q = np.asarray(ms.current_mesh().vertex_scalar_array(), dtype=float) / 2.0
    bad = ~np.isfinite(q)
    if bad.any():  # APSS can fail on isolated vertices: fill from the neighbours' median
        nb = mesh.vertex_neighbors
        for i in np.flatnonzero(bad):
            vals = q[list(nb[i])]
            vals = vals[np.isfinite(vals)]
            q[i] = np.median(vals) if len(vals) else 0.0
    return q



def measure_mean_curvature(mesh: trimesh.Trimesh, *, radius: float, points=None) -> np.ndarray:
    """Mean curvature ``H`` per vertex (or at ``points`` on the surface) from trimesh's discrete
    mean-curvature measure.

    The measure integrates the mean curvature over a ball of ``radius`` around each vertex
    (Cohen-Steiner and Morvan); dividing by the disc area ``pi radius^2`` gives ``H`` (a sphere of
    radius R gives 1/R; it agrees with APSS to a correlation of 0.97 on our vessels). Unlike APSS it
    is bit-reproducible, which is why the ostium strategies use it by default.

    Parameters
    ----------
    mesh : trimesh.Trimesh
    radius : float
    points : (k, 3) float, optional
        Surface points to evaluate at (default: every vertex).

    Returns
    -------
    (n,) or (k,) float
    """
    check_range("radius", radius, 0.0, lo_open=True)
    v = np.asarray(mesh.vertices) if points is None else np.asarray(points, dtype=float).reshape(-1, 3)
    return trimesh.curvature.discrete_mean_curvature_measure(mesh, v, float(radius)) / (np.pi * radius**2)


def mean_curvature(mesh: trimesh.Trimesh, *, method: str = "measure", radius: float | None = None,
                   filter_scale: float = 4.0) -> np.ndarray:
    """Per-vertex mean curvature by ``"measure"`` (reproducible, default) or ``"apss"`` (the paper's).

    Parameters
    ----------
    mesh : trimesh.Trimesh
    method : {"measure", "apss"}
    radius : float
        The measure's ball radius.
    filter_scale : float
        APSS's ``filterscale``.

    Returns
    -------
    (n,) float
    """
    from ..errors import SynVAInputError

    if method == "apss":
        return apss_mean_curvature(mesh, filter_scale=filter_scale)
    if method == "measure":
        if radius is None:
            raise SynVAInputError("radius is required for method='measure'")
        return measure_mean_curvature(mesh, radius=radius)
    raise SynVAInputError(f"method must be 'measure' or 'apss', got {method!r}")


__all__ = ["apss_mean_curvature", "measure_mean_curvature", "mean_curvature"]
