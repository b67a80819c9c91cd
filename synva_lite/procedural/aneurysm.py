"""The SynVA-P1 aneurysm sac and bleb (paper, Appendix SynVA-P1, "Aneurysm Generation").

Icosphere (4 subdivisions) of radius ``r_local * U[0.8, 2.0]``, stretched along the ostium normal by
``U[0, 0.7]``, perturbed with the vessel's OpenSimplex noise; with probability 0.3 a bleb: a ray from
the sac centroid along the normal, a random vertex near the hit as the bleb centroid, the bleb normal
from the sac centroid to it, radius factor ``U[0.2, 0.4]``, built like the sac and merged by a
boolean union, then remeshed, cleaned and Laplacian-smoothed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import trimesh

from ..errors import SynVAGenerationError, SynVAInputError, check_int, check_interval, check_range
from ..geometry.boolean import union_with_provenance
from ..geometry.meshing import as_mesh, clean_mesh
from ..geometry.noise import NoiseParams, apply_noise, taubin
from ..geometry.remesh import RemeshParams, isotropic_remesh
from .ostium import Ostium
from .._rng import as_generator


@dataclass(frozen=True)
class AneurysmParams:
    """Sac and bleb parameters (paper values where it gives them).

    Attributes
    ----------
    subdivisions : int
        Icosphere subdivisions, 4.
    radius_factor : (2,) float
        Sac radius over the local vessel radius, ``[0.8, 2.0]``.
    stretch : (2,) float
        Stretch along the normal, ``[0, 0.7]`` (semi-axis ``R (1 + s)``).
    noise : NoiseParams
        As for the vessel, with the sac radius as the reference radius.
    p_bleb : float
        Probability of a bleb, 0.3.
    bleb_radius_factor : (2,) float
        Bleb radius over the sac radius, ``[0.2, 0.4]``.
    bleb_search : float
        Radius (in sac radii) of the region around the ray hit where the bleb centroid is drawn
        (0.35; "a predefined local search region" in the paper).
    bleb_stretch : (2,) float
        Stretch of the bleb along its normal (as the sac, ``[0, 0.7]``).
    placement : {"paper", "neck", "dome"}
        Where the sac sphere sits along the ostium normal. ``"paper"`` (default): centred at the
        ostium point, as the paper describes it; half of the stretched sphere lies inside the
        vessel and disappears in the union, which gives the broad necks and the sacs wider than
        tall that the paper's dataset shows. A large stretched sac can then reach through the lumen
        and out of the opposite wall: validation detects the second sac region this leaves and the
        sample is regenerated (the paper's regenerate-and-retry rule). ``"neck"`` (synva_lite's
        earlier default): the centre moves outwards until the sac meets the vessel wall plane in a
        circle of radius ``neck_fraction * min(R, r_local)``, so the sac never reaches more than
        about one vessel radius into the lumen, at the price of narrow necks and tall sacs.
        ``"dome"`` (what editing uses): the same neck circle, with the sphere's extent along the
        normal shrunk so that the sac rises ``R (1 + stretch)`` above the ostium plane, as the
        visible half of a ``"paper"`` sac does: P1's lateral radius and height, on a neck of the
        chosen size (the sphere is oblate, semi-axis ``R (1 + stretch) / (1 + k)`` along the
        normal, ``k = sqrt(1 - (neck / R)^2)``).
    neck_fraction : float
        Neck radius over ``min(R, r_local)`` for ``placement="neck"`` and ``"dome"`` (0.7).
    relative_edge_length : float
        Remeshing target after the bleb union, in sac radii (0.12).
    smooth_iterations : int
        Laplacian (Taubin, volume-preserving) smoothing passes after the bleb union (5).
    """

    subdivisions: int = 4
    radius_factor: tuple = (0.8, 2.0)
    stretch: tuple = (0.0, 0.7)
    noise: NoiseParams = NoiseParams()
    p_bleb: float = 0.3
    bleb_radius_factor: tuple = (0.2, 0.4)
    bleb_search: float = 0.35
    bleb_stretch: tuple = (0.0, 0.7)
    placement: str = "paper"
    neck_fraction: float = 0.7
    relative_edge_length: float = 0.12
    smooth_iterations: int = 5

    def __post_init__(self):
        check_int("subdivisions", self.subdivisions, 1, 6)
        check_interval("radius_factor", self.radius_factor, 0.0, lo_open=True)
        check_interval("stretch", self.stretch, 0.0, 5.0)
        check_range("p_bleb", self.p_bleb, 0.0, 1.0)
        check_interval("bleb_radius_factor", self.bleb_radius_factor, 0.0, 1.0, lo_open=True)
        check_range("bleb_search", self.bleb_search, 0.0, lo_open=True)
        check_interval("bleb_stretch", self.bleb_stretch, 0.0, 5.0)
        if self.placement not in ("paper", "neck", "dome"):
            raise SynVAInputError(f"placement must be 'paper', 'neck' or 'dome', got {self.placement!r}")
        check_range("neck_fraction", self.neck_fraction, 0.0, 1.0, lo_open=True, hi_open=True)
        check_range("relative_edge_length", self.relative_edge_length, 0.0, lo_open=True)
        if not isinstance(self.noise, NoiseParams):
            raise SynVAInputError(f"noise must be a NoiseParams, got {type(self.noise).__name__}")


@dataclass
class Sac:
    """A closed aneurysm sac, in vessel coordinates.

    Attributes
    ----------
    mesh : trimesh.Trimesh
    center : (3,) float
        Centre of the (unperturbed) ellipsoid.
    radius : float
        Sac radius ``R`` (perpendicular semi-axis).
    draws : dict
        Sampled values (radius factor, stretch, bleb ...).
    """

    mesh: trimesh.Trimesh
    center: np.ndarray
    radius: float
    draws: dict = field(default_factory=dict)


def stretched_sphere(center, radius: float, normal, stretch: float, *, subdivisions: int = 4) -> trimesh.Trimesh:
    """Icosphere of ``radius`` at ``center`` stretched along ``normal`` by ``1 + stretch``.

    Each vertex moves by ``stretch * ((v - c) . n) n``: semi-axis ``R (1 + stretch)`` along n, ``R``
    across.

    Parameters
    ----------
    center : (3,) float
    radius : float
    normal : (3,) float
    stretch : float
        More than -1 (negative: oblate).
    subdivisions : int
        Of the icosphere.

    Returns
    -------
    trimesh.Trimesh
    """
    n = np.asarray(normal, float)
    n = n / np.linalg.norm(n)
    s = trimesh.creation.icosphere(subdivisions=int(subdivisions), radius=float(radius))
    v = np.asarray(s.vertices)
    v = v + float(stretch) * (v @ n)[:, None] * n[None, :]
    return as_mesh(v + np.asarray(center, float), s.faces)


def sac_offset(radius: float, stretch: float, local_radius: float, neck_fraction: float, *,
               placement: str = "neck") -> float:
    """Distance from the ostium point to the sac centre along the normal (see ``AneurysmParams.placement``).

    0 for ``placement="paper"``; for ``"neck"``, the offset at which the stretched sphere cuts the
    plane through the ostium point in a circle of radius ``neck_fraction * min(radius, local_radius)``.
    (``"dome"`` computes its own offset in :func:`generate_sac`.)

    Parameters
    ----------
    radius, stretch : float
        The sac sphere's radius and stretch.
    local_radius : float
        The vessel radius at the ostium.
    neck_fraction : float
    placement : {"paper", "neck"}

    Returns
    -------
    float
    """
    if placement == "paper":
        return 0.0
    rho = neck_fraction * min(radius, local_radius)
    a = radius * (1.0 + stretch)
    return a * np.sqrt(max(0.0, 1.0 - (rho / radius) ** 2))


def _ray_hit(mesh: trimesh.Trimesh, origin, direction) -> np.ndarray:
    locs, _, _ = mesh.ray.intersects_location(np.asarray([origin]), np.asarray([direction]), multiple_hits=False)
    if len(locs) == 0:
        raise SynVAGenerationError("bleb placement: the ray from the sac centroid does not hit the sac")
    return np.asarray(locs[0])


def generate_sac(ostium: Ostium, rng, params: AneurysmParams | None = None, *, bleb_rng=None,
                 edge_length: float | None = None) -> Sac:
    """Generate the closed sac (with an optional bleb) for an ostium.

    Parameters
    ----------
    ostium : Ostium
        Point, outward normal and local vessel radius.
    rng : numpy.random.Generator or int
        Sac draws.
    bleb_rng : numpy.random.Generator or int, optional
        Bleb draws (its own stream, so that bleb settings never change the sac); defaults to ``rng``.
    edge_length : float, optional
        Remeshing target after the bleb union (absolute); defaults to ``relative_edge_length * R``.
        The sample generator passes the vessel's edge length, since the stitched mesh is remeshed
        at that length anyway.
    params : AneurysmParams

    Returns
    -------
    Sac
        The closed sac mesh, its radius and every draw.
    """
    params = AneurysmParams() if params is None else params
    rng = as_generator(rng)
    bleb_rng = rng if bleb_rng is None else np.random.default_rng(bleb_rng)
    n = ostium.normal
    R = float(ostium.vessel_radius * rng.uniform(*params.radius_factor))
    s = float(rng.uniform(*params.stretch))
    noise_rng = np.random.default_rng(rng.integers(0, 2**63 - 1))
    shape = s
    if params.placement == "dome":  # P1's dome (lateral radius R, height R (1 + s)) on a narrower neck
        k = float(np.sqrt(max(0.0, 1.0 - (params.neck_fraction * min(R, ostium.vessel_radius) / R) ** 2)))
        shape = (1.0 + s) / (1.0 + k) - 1.0
        offset = R * (1.0 + shape) * k
    else:
        offset = sac_offset(R, s, ostium.vessel_radius, params.neck_fraction, placement=params.placement)
    center = ostium.point + offset * n
    mesh = stretched_sphere(center, R, n, shape, subdivisions=params.subdivisions)
    rec: list = []
    apply_noise(mesh, noise_rng, params.noise, reference_radius=R, record=rec)
    draws = dict(radius=R, radius_factor=R / ostium.vessel_radius, stretch=s, offset=offset, noise=rec, bleb=False)
    if params.placement == "dome":
        draws["shape_stretch"] = shape

    u_bleb = bleb_rng.random()
    if u_bleb < params.p_bleb:
        centroid = np.asarray(mesh.vertices).mean(axis=0)
        hit = _ray_hit(mesh, centroid, n)
        v = np.asarray(mesh.vertices)
        near = np.flatnonzero(np.linalg.norm(v - hit, axis=1) < params.bleb_search * R)
        if len(near) == 0:
            near = np.array([int(np.argmin(np.linalg.norm(v - hit, axis=1)))])
        bc = v[int(bleb_rng.choice(near))]
        bn = bc - centroid
        bn /= np.linalg.norm(bn)
        br = float(R * bleb_rng.uniform(*params.bleb_radius_factor))
        bs = float(bleb_rng.uniform(*params.bleb_stretch))
        bleb = stretched_sphere(bc, br, bn, bs, subdivisions=params.subdivisions)
        brec: list = []
        apply_noise(bleb, np.random.default_rng(bleb_rng.integers(0, 2**63 - 1)), params.noise,
                    reference_radius=br, record=brec)
        merged, _ = union_with_provenance([clean_mesh(mesh), clean_mesh(bleb)])
        L = params.relative_edge_length * R if edge_length is None else float(edge_length)
        merged = isotropic_remesh(merged, min(L, 0.5 * br), RemeshParams(iterations=3))
        mesh = clean_mesh(merged, merge_tol=1e-9 * R)
        taubin(mesh, iterations=params.smooth_iterations)
        draws.update(bleb=True, bleb_center=bc.tolist(), bleb_normal=bn.tolist(), bleb_radius=br,
                     bleb_stretch=bs, bleb_noise=brec)
    mesh = clean_mesh(mesh, merge_tol=1e-9 * R)
    if not mesh.is_watertight:
        raise SynVAGenerationError("the aneurysm sac is not watertight")
    return Sac(mesh=mesh, center=center, radius=R, draws=draws)


__all__ = ["AneurysmParams", "Sac", "stretched_sphere", "sac_offset", "generate_sac"]
