"""The SynVA-P1 healthy vessel: centerlines -> SDF -> marching cubes -> noise -> remeshing.

Paper, Appendix SynVA-P1, "Healthy Vessel Generation". :func:`generate_vessel` composes the
stages; each stage is a plain function of its own module with its own frozen parameters.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from .._rng import stage_rng
from ..errors import SynVAGenerationError, SynVAInputError, check_int
from ..geometry.meshing import check_closed_surface, clean_mesh, marching_cubes
from ..geometry.noise import NoiseParams, apply_noise
from ..geometry.remesh import RemeshParams, isotropic_remesh
from ..geometry.sdf import SDFParams, narrow_band_sdf
from .centerlines import CenterlineParams, Centerlines, sample_centerlines

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class VesselParams:
    """All parameters of the healthy vessel; defaults are the paper's.

    Override one field with :func:`synva_lite.params.override`, e.g.
    ``override(VesselParams(), **{"noise.iterations": 0})``.

    Attributes
    ----------
    centerlines : CenterlineParams
        The Murray's-law bifurcation draws.
    sdf : SDFParams
        The capsule SDF grid.
    noise : NoiseParams
        Simplex noise along the normals.
    remesh : RemeshParams
        Isotropic remeshing.
    max_attempts : int
        Vessel draws before giving up.
    """

    centerlines: CenterlineParams = CenterlineParams()
    sdf: SDFParams = SDFParams()
    noise: NoiseParams = NoiseParams()
    remesh: RemeshParams = RemeshParams()
    max_attempts: int = 5

    def __post_init__(self):
        for name, cls in (("centerlines", CenterlineParams), ("sdf", SDFParams), ("noise", NoiseParams),
                          ("remesh", RemeshParams)):
            if not isinstance(getattr(self, name), cls):
                raise SynVAInputError(f"{name} must be a {cls.__name__}, got {type(getattr(self, name)).__name__}")
        check_int("max_attempts", self.max_attempts, 1)


@dataclass
class HealthyVessel:
    """A closed healthy bifurcation.

    Attributes
    ----------
    mesh : trimesh.Trimesh
        Watertight, genus-0, outward-oriented surface (physical units, mm-like).
    centerlines : Centerlines
        Branch polylines (parent first) and constant radii.
    seed : int
    attempt : int
        The attempt (0-based) that produced this vessel.
    draws : dict
        Sampled values (centerline draws and noise draws).
    timings : dict
        Seconds per stage.
    """

    mesh: trimesh.Trimesh
    centerlines: Centerlines
    seed: int
    attempt: int = 0
    draws: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)

    @property
    def radii(self) -> np.ndarray:
        return self.centerlines.radii


def local_radius(vertices, centerlines: Centerlines, *, softness: float = 0.5) -> np.ndarray:
    """Smoothly blended branch radius at each vertex.

    Weights ``exp(-(d_k - d_min) / (softness * r_parent))`` over the distances ``d_k`` to the
    branches avoid a jump of the noise amplitude where the children meet the parent.

    Parameters
    ----------
    vertices : (n, 3) float
    centerlines : Centerlines
    softness : float
        The blend's length scale, in parent radii.

    Returns
    -------
    (n,) float
    """
    v = np.asarray(vertices, float)
    d = np.stack([cKDTree(p).query(v)[0] for p in centerlines.points], axis=1)
    w = np.exp(-(d - d.min(axis=1, keepdims=True)) / (softness * centerlines.radii[0]))
    return (w * centerlines.radii[None, :]).sum(axis=1) / w.sum(axis=1)


def mesh_centerlines(centerlines: Centerlines, params: VesselParams, noise_rng, timings: dict,
                     draws: dict, *, reference_radius: float | None = None) -> trimesh.Trimesh:
    """Mesh given centerlines: SDF, marching cubes, cleaning, noise, remeshing (stages timed).

    Parameters
    ----------
    centerlines : Centerlines
    params : VesselParams
    noise_rng : numpy.random.Generator
        Draws the noise field.
    timings : dict
        Seconds per stage are added to it.
    draws : dict
        The noise draws are recorded in it.
    reference_radius : float, optional
        Sets the noise frequency and the remeshing edge length (default: the first branch's
        radius); trees with thin distal branches pass a smaller one.

    Returns
    -------
    trimesh.Trimesh
        Closed, outward oriented.
    """
    t = time.perf_counter()
    grid = narrow_band_sdf(centerlines.points, centerlines.radii, params.sdf)
    timings["sdf"] = time.perf_counter() - t
    t = time.perf_counter()
    mesh = clean_mesh(marching_cubes(grid), merge_tol=1e-6 * params.sdf.voxel)
    timings["marching_cubes"] = time.perf_counter() - t
    t = time.perf_counter()
    rec: list = []
    r0 = float(centerlines.radii[0]) if reference_radius is None else float(reference_radius)
    apply_noise(mesh, noise_rng, params.noise, reference_radius=r0,
                local_radius=local_radius(mesh.vertices, centerlines), record=rec)
    draws["noise"] = rec
    timings["noise"] = time.perf_counter() - t
    t = time.perf_counter()
    mesh = isotropic_remesh(mesh, params.remesh.relative_edge_length * r0, params.remesh)
    mesh = clean_mesh(mesh, merge_tol=1e-9 * r0)
    timings["remesh"] = time.perf_counter() - t
    return mesh


def generate_vessel(seed: int = 0, params: VesselParams | None = None, *, attempt_offset: int = 0) -> HealthyVessel:
    """Generate one SynVA-P1 healthy bifurcation.

    Parameters
    ----------
    seed : int
        Non-negative seed; the same seed and parameters give identical arrays.
    params : VesselParams, optional
        Defaults to the paper's values.
    attempt_offset : int, optional
        First attempt number (used by the sample generator when it resamples the vessel).

    Returns
    -------
    HealthyVessel

    Raises
    ------
    SynVAGenerationError
        When no attempt within ``params.max_attempts`` yields a closed genus-0 surface.

    Examples
    --------
    >>> import synva_lite
    >>> v = synva_lite.generate_vessel(seed=0)
    >>> v.mesh.is_watertight
    True
    """
    params = VesselParams() if params is None else params
    if not isinstance(params, VesselParams):
        raise SynVAInputError(f"params must be a VesselParams, got {type(params).__name__}")
    problems: list = []
    for k in range(params.max_attempts):
        attempt = attempt_offset + k
        timings: dict = {}
        t = time.perf_counter()
        cl = sample_centerlines(seed, params.centerlines, attempt=attempt)
        timings["centerlines"] = time.perf_counter() - t
        draws = dict(cl.draws)
        mesh = mesh_centerlines(cl, params, stage_rng(seed, "vessel_noise", attempt=attempt), timings, draws)
        problems = check_closed_surface(mesh)
        if not problems:
            timings["total"] = sum(timings.values())
            return HealthyVessel(mesh=mesh, centerlines=cl, seed=seed, attempt=attempt, draws=draws, timings=timings)
        log.info("seed %s attempt %s: vessel rejected (%s)", seed, attempt, "; ".join(problems))
    raise SynVAGenerationError(
        f"no valid vessel for seed={seed} after {params.max_attempts} attempts; last problems: {problems}")


__all__ = ["VesselParams", "HealthyVessel", "local_radius", "check_closed_surface", "mesh_centerlines",
           "generate_vessel"]
