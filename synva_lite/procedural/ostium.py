"""Ostium positioning: bifurcation and curvature strategies (paper, Appendix SynVA-P1, "Ostium Positioning").

An ostium here is a surface point plus a unit normal (the initial growth direction of the sac) and
the local vessel radius there.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from .._moved import renamed_fields
from ..errors import SynVAGenerationError, SynVAInputError, check_range
from ..geometry.curvature import mean_curvature, measure_mean_curvature
from .centerlines import Centerlines, curvature
from .._rng import as_generator

STRATEGIES = ("bifurcation", "curvature")


@dataclass(frozen=True)
class OstiumParams:
    """Ostium selection.

    Attributes
    ----------
    p_bifurcation : float
        Probability of the bifurcation strategy (0.5); otherwise curvature.
    strategy : str or None
        Force ``"bifurcation"`` or ``"curvature"`` (``None``: draw with ``p_bifurcation``).
    flow_points : int
        Centerline points averaged for the parent flow direction (5).
    max_deviation_deg : float
        Largest angle between the junction->vertex direction and the flow direction (45).
    bifurcation_search : float
        Search radius around the junction, in parent radii (2.5; not given in the paper).
    p_outward : float
        Curvature strategy: probability of the maximal-curvature (outward) vertex, 0.9.
    end_margin : float
        Curvature strategy: centerline points closer than this many local radii to either end
        of a branch are excluded (3; the openings cut within 2 r of the far end).
    curvature_search : float
        Curvature strategy: vertices within this many local radii of the chosen centerline point
        and within half a radius of its cross-section plane are candidates (1.6).
    curvature_method : str
        ``"measure"`` (default: trimesh's discrete mean-curvature measure, bit-reproducible) or
        ``"apss"`` (the paper's APSS through pymeshlab, which is not reproducible run to run).
    curvature_radius : float
        Ball radius of the ``"measure"`` method, in parent radii (0.4).
    filter_scale : float
        APSS filter scale (4).
    """

    p_bifurcation: float = 0.5
    strategy: str | None = None
    flow_points: int = 5
    max_deviation_deg: float = 45.0
    bifurcation_search: float = 2.5
    p_outward: float = 0.9
    end_margin: float = 3.0
    curvature_search: float = 1.6
    curvature_method: str = "measure"
    curvature_radius: float = 0.4
    filter_scale: float = 4.0

    def __post_init__(self):
        check_range("p_bifurcation", self.p_bifurcation, 0.0, 1.0)
        if self.strategy is not None and self.strategy not in STRATEGIES:
            raise SynVAInputError(f"strategy must be one of {STRATEGIES} or None, got {self.strategy!r}")
        check_range("max_deviation_deg", self.max_deviation_deg, 0.0, 180.0)
        check_range("bifurcation_search", self.bifurcation_search, 0.0, lo_open=True)
        check_range("p_outward", self.p_outward, 0.0, 1.0)
        check_range("end_margin", self.end_margin, 0.0)
        check_range("curvature_search", self.curvature_search, 0.0, lo_open=True)
        if self.curvature_method not in ("measure", "apss"):
            raise SynVAInputError(f"curvature_method must be 'measure' or 'apss', got {self.curvature_method!r}")
        check_range("curvature_radius", self.curvature_radius, 0.0, lo_open=True)


@renamed_fields({"radius": "vessel_radius"})
@dataclass
class Ostium:
    """A chosen ostium.

    Attributes
    ----------
    point : (3,) float
        Surface point (a mesh vertex for the automatic strategies).
    normal : (3,) float
        Unit growth direction (outward from the vessel).
    vessel_radius : float
        Local vessel radius at the ostium (``radius`` before).
    strategy : str
        ``"bifurcation"``, ``"curvature"`` or ``"manual"``.
    info : dict
        Details (vertex id, inward/outward choice, branch, curvature value).
    """

    point: np.ndarray
    normal: np.ndarray
    vessel_radius: float
    strategy: str = "manual"
    info: dict = field(default_factory=dict)

    def __post_init__(self):
        self.point = np.asarray(self.point, dtype=float).reshape(3)
        n = np.asarray(self.normal, dtype=float).reshape(3)
        if not np.all(np.isfinite(self.point)) or not np.all(np.isfinite(n)):
            raise SynVAInputError("ostium point and normal must be finite")
        nn = np.linalg.norm(n)
        if nn < 1e-12:
            raise SynVAInputError("ostium normal must be a non-zero vector")
        self.normal = n / nn
        check_range("ostium vessel_radius", self.vessel_radius, 0.0, lo_open=True)


def bifurcation_ostium(mesh, centerlines: Centerlines, curv, params: OstiumParams) -> Ostium:
    """Minimal-curvature vertex near the junction within ``max_deviation_deg`` of the flow direction.

    Parameters
    ----------
    mesh : trimesh.Trimesh
    centerlines : Centerlines
    curv : CurvatureField or (n,) float
    params : OstiumParams

    Returns
    -------
    Ostium
        Its radius is the mean child radius.
    """
    j = centerlines.junction
    flow = centerlines.flow_direction(params.flow_points)
    v = np.asarray(mesh.vertices)
    d = v - j
    dist = np.linalg.norm(d, axis=1)
    r0 = float(centerlines.radii[0])
    cosang = (d @ flow) / np.maximum(dist, 1e-12)
    ok = (dist < params.bifurcation_search * r0) & (cosang >= np.cos(np.radians(params.max_deviation_deg)))
    if not ok.any():
        raise SynVAGenerationError("bifurcation strategy: no vertex within the search cone")
    idx = np.flatnonzero(ok)
    i = int(idx[np.argmin(curv[idx])])
    normal = v[i] - j
    # local radius at the carina: the mean of the two child radii
    return Ostium(point=v[i], normal=normal, vessel_radius=float(np.mean(centerlines.radii[1:])),
                  strategy="bifurcation", info=dict(vertex=i))


def curvature_ostium(mesh, centerlines: Centerlines, curv, params: OstiumParams, rng) -> Ostium:
    """Vertex of maximal (p_outward) or minimal curvature at the most curved centerline point.

    Parameters
    ----------
    mesh : trimesh.Trimesh
    centerlines : Centerlines
    curv : CurvatureField or (n,) float
    params : OstiumParams
    rng : int or numpy.random.Generator
        Draws outward or inward.

    Returns
    -------
    Ostium
    """
    best = (-np.inf, None, None)
    for b, (p, r) in enumerate(zip(centerlines.points, centerlines.radii)):
        p = np.asarray(p)
        seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        margin = params.end_margin * r
        # near the junction the branches overlap: keep clear of the parent radius there too
        keep = (s > max(margin, params.end_margin * centerlines.radii[0])) & (s < s[-1] - margin)
        if not keep.any():
            continue
        score = curvature(p) * r
        k = np.flatnonzero(keep)[np.argmax(score[keep])]
        if score[k] > best[0]:
            best = (float(score[k]), b, int(k))
    if best[1] is None:
        raise SynVAGenerationError("curvature strategy: every centerline point lies within the end margins")
    _, b, k = best
    p = np.asarray(centerlines.points[b])
    r = float(centerlines.radii[b])
    c = p[k]
    t = p[min(k + 1, len(p) - 1)] - p[max(k - 1, 0)]
    t /= np.linalg.norm(t)
    v = np.asarray(mesh.vertices)
    d = v - c
    # candidates: the ring of wall around c that belongs to this branch
    own = cKDTree(np.concatenate(centerlines.points)).query(v)[1]
    offsets = np.cumsum([0] + [len(q) for q in centerlines.points])
    ok = (np.linalg.norm(d, axis=1) < params.curvature_search * r) & (np.abs(d @ t) < 0.5 * r)
    ok &= (own >= offsets[b]) & (own < offsets[b + 1])
    if not ok.any():
        raise SynVAGenerationError("curvature strategy: no surface vertex near the chosen centerline point")
    idx = np.flatnonzero(ok)
    outward = bool(as_generator(rng).random() < params.p_outward)
    i = int(idx[np.argmax(curv[idx])] if outward else idx[np.argmin(curv[idx])])
    return Ostium(point=v[i], normal=v[i] - c, vessel_radius=r, strategy="curvature",
                  info=dict(vertex=i, outward=outward, branch=int(b),
                            centerline_index=k, score=best[0]))


class CurvatureField:
    """Per-vertex mean curvature of a vessel, computed on first use and only where it is read.

    ``field[idx]`` returns the curvature of the vertices ``idx``. The ``"measure"`` method is local,
    so only the candidate vertices of a strategy are evaluated (a few hundred of a few thousand);
    ``"apss"`` is computed for the whole mesh once.

    Parameters
    ----------
    mesh : trimesh.Trimesh
    centerlines : Centerlines
        Their parent radius sets the measure's ball.
    params : OstiumParams
        ``curvature_method``, ``curvature_radius``, ``filter_scale``.
    """

    def __init__(self, mesh, centerlines: Centerlines, params: OstiumParams | None = None):
        params = OstiumParams() if params is None else params
        self.mesh = mesh
        self.params = params
        self.radius = params.curvature_radius * float(centerlines.radii[0])
        self.values = np.full(len(mesh.vertices), np.nan)

    def __getitem__(self, idx):
        idx = np.atleast_1d(np.asarray(idx, dtype=np.int64))
        missing = idx[np.isnan(self.values[idx])]
        if len(missing):
            if self.params.curvature_method == "apss":
                self.values[:] = mean_curvature(self.mesh, method="apss", filter_scale=self.params.filter_scale)
            else:
                missing = np.unique(missing)
                self.values[missing] = measure_mean_curvature(self.mesh, radius=self.radius,
                                                              points=np.asarray(self.mesh.vertices)[missing])
        return self.values[idx]


def vessel_curvature(mesh, centerlines: Centerlines, params: OstiumParams | None = None) -> CurvatureField:
    """Lazy per-vertex mean curvature of a vessel with the method and scale of ``params``.

    Parameters
    ----------
    mesh : trimesh.Trimesh
    centerlines : Centerlines
    params : OstiumParams

    Returns
    -------
    CurvatureField
    """
    params = OstiumParams() if params is None else params
    return CurvatureField(mesh, centerlines, params)


def select_ostium(mesh, centerlines: Centerlines, params: OstiumParams | None = None, *, rng=0,
                  curv=None) -> Ostium:
    """Choose the ostium of a healthy vessel by the bifurcation or the curvature strategy.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        The closed healthy vessel.
    centerlines : Centerlines
    params : OstiumParams
    rng : numpy.random.Generator or int
        Draws the strategy (unless forced) and the inward/outward choice (default 0: the same
        ostium every call; never fresh OS entropy).
    curv : CurvatureField or (n,) float, optional
        Mean curvature, indexable by vertex ids (see :func:`vessel_curvature`); reuse one field
        across retries on the same vessel.

    Returns
    -------
    Ostium

    Notes
    -----
    An unbranched vessel (centerlines with one branch, e.g. a SynVA-V1 draw without bifurcation)
    always gets the curvature strategy; forcing ``"bifurcation"`` on it is an input error.
    """
    params = OstiumParams() if params is None else params
    rng = as_generator(rng)
    u_strategy, u_side = rng.random(), rng.integers(0, 2**31 - 1)
    strategy = params.strategy or ("bifurcation" if u_strategy < params.p_bifurcation else "curvature")
    if len(centerlines.points) < 3:  # no bifurcation to place the ostium at
        if params.strategy == "bifurcation":
            raise SynVAInputError(f"params.strategy: 'bifurcation' needs a bifurcation, but the centerlines have "
                                  f"{len(centerlines.points)} branch(es)")
        strategy = "curvature"
    if curv is None:
        curv = vessel_curvature(mesh, centerlines, params)
    if strategy == "bifurcation":
        return bifurcation_ostium(mesh, centerlines, curv, params)
    return curvature_ostium(mesh, centerlines, curv, params, u_side)


__all__ = ["STRATEGIES", "OstiumParams", "Ostium", "bifurcation_ostium", "curvature_ostium", "CurvatureField",
           "vessel_curvature", "select_ostium"]
