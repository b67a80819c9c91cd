"""Stitching and post-processing: the complete labeled SynVA-P1 sample.

Paper, Appendix SynVA-P1, "Stitching and Post-processing": union of vessel and sac, remeshing,
cleaning, smoothing; openings at the centerline ends; labels 0/1/2 and their consistency;
validation with retries; neck smoothing; normalisation to [-1, 1]; ostium centroid and normal from
the ostium vertices; sub-meshes; morphology.

Labels come from the union's per-triangle provenance (manifold3d), carried through remeshing by
closest-face transfer: exact by construction. The paper's centroid ray casting is available as
``labeling="raycast"`` for comparison.
"""

from __future__ import annotations

import logging
import time
import warnings
from dataclasses import dataclass

import numpy as np
import trimesh

from .._rng import stage_rng
from ..errors import SynVAGenerationError, SynVAInputError, check_int, check_range
from ..geometry.boolean import union_with_provenance
from ..geometry.cut import cut_plane
from ..geometry.meshing import as_mesh, clean_mesh
from ..geometry.noise import taubin
from ..geometry.remesh import isotropic_remesh
from ..geometry.topology import boundary_edges, boundary_loops, k_ring, region_components, vertex_adjacency
from ..labeled import normalize, ostium_ring
from ..params import to_dict
from ..sample import SynVASample
from .aneurysm import AneurysmParams, generate_sac
from .centerlines import Centerlines
from .labeling import make_consistent, raycast_labels, transfer_face_labels
from .ostium import Ostium, OstiumParams, select_ostium, vessel_curvature
from .placement_check import placement_problems
from .vessel import HealthyVessel, VesselParams, check_closed_surface, generate_vessel

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class AssembleParams:
    """Stitching and post-processing.

    Attributes
    ----------
    smooth_iterations : int
        Taubin (volume-preserving Laplacian) passes after the union remeshing (3).
    cut_offset : float
        Openings: the cut plane lies this many radii back from the centerline end (0.5), which
        removes the round end cap.
    local_cut_radius : float
        Openings: only faces with a vertex within this many radii of the end are cut (2, paper).
    min_ostium_vertices : int
        Validation: fewest ostium-ring vertices of a valid sample (12).
    neck_rings : int
        Neck smoothing: vertices within this many edges of the ostium (3).
    neck_iterations : int
        Neck smoothing: Taubin passes (10).
    labeling : str
        ``"provenance"`` (default, exact) or ``"raycast"`` (the paper's method).
    raycast_tolerance : float
        Ray-casting tolerance, in sac radii (0.05).
    """

    smooth_iterations: int = 3
    cut_offset: float = 0.5
    local_cut_radius: float = 2.0
    min_ostium_vertices: int = 12
    neck_rings: int = 3
    neck_iterations: int = 10
    labeling: str = "provenance"
    raycast_tolerance: float = 0.05

    def __post_init__(self):
        check_range("cut_offset", self.cut_offset, 0.0, 2.0)
        check_range("local_cut_radius", self.local_cut_radius, 0.5)
        if self.labeling not in ("provenance", "raycast"):
            raise SynVAInputError(f"labeling must be 'provenance' or 'raycast', got {self.labeling!r}")
        check_int("min_ostium_vertices", self.min_ostium_vertices, 3)


@dataclass(frozen=True)
class SampleParams:
    """Everything that defines a P1 sample; defaults are the paper's.

    Attributes
    ----------
    aneurysm_attempts : int
        Ostium and sac draws per vessel before the vessel is redrawn (8). With the paper's sac
        placement about a third of the draws are rejected (mostly sacs large enough to swallow the
        vessel or reach out of its far wall), and the paper regenerates until a sample is valid.
    vessel_attempts : int
        Vessels drawn before the seed is given up (3).
    """

    vessel: VesselParams = VesselParams()
    ostium: OstiumParams = OstiumParams()
    aneurysm: AneurysmParams = AneurysmParams()
    assemble: AssembleParams = AssembleParams()
    aneurysm_attempts: int = 8
    vessel_attempts: int = 3

    def __post_init__(self):
        for name, cls in (("vessel", VesselParams), ("ostium", OstiumParams), ("aneurysm", AneurysmParams),
                          ("assemble", AssembleParams)):
            if not isinstance(getattr(self, name), cls):
                raise SynVAInputError(f"{name} must be a {cls.__name__}, got {type(getattr(self, name)).__name__}")
        for name in ("aneurysm_attempts", "vessel_attempts"):
            v = getattr(self, name)
            if int(v) != v or v < 1:
                raise SynVAInputError(f"{name} must be a positive integer, got {v!r}")


# ---------------------------------------------------------------------------------------------
# openings
# ---------------------------------------------------------------------------------------------

def cut_openings(vertices, faces, labels, centerlines: Centerlines, params: AssembleParams):
    """One opening per centerline end: a plane along the end tangent, local to ``2 r`` of the end.

    Only the piece beyond the plane that holds the end's cap is cut (``cut_plane(connected=True)``):
    a branch that passes near the end keeps its wall.

    Parameters
    ----------
    vertices, faces, labels
        The closed labeled surface.
    centerlines : Centerlines
        Their ``open_ends()`` give the end point, tangent and radius of each opening.
    params : AssembleParams
        ``cut_offset`` (plane behind the end, in radii) and ``local_cut_radius``.

    Returns
    -------
    vertices, faces, labels
        The opened surface.
    """
    return cut_ends(vertices, faces, labels, centerlines.open_ends(), params)


def cut_ends(vertices, faces, labels, ends, params: AssembleParams):
    """:func:`cut_openings` at the given ends.

    Parameters
    ----------
    vertices, faces, labels
    ends : list of (point (3,), unit tangent (3,), radius)
    params : AssembleParams

    Returns
    -------
    vertices, faces, labels
    """
    v, f, lab = vertices, faces, labels
    for end, tangent, r in ends:
        origin = end - params.cut_offset * r * tangent
        v, f, lab = cut_plane(v, f, lab, origin=origin, normal=tangent, local_center=end,
                              local_radius=params.local_cut_radius * r, connected=True)
    return v, f, lab


# ---------------------------------------------------------------------------------------------
# assembly
# ---------------------------------------------------------------------------------------------

def union_and_remesh(vessel: HealthyVessel, sac_mesh: trimesh.Trimesh, params: SampleParams, timings: dict):
    """Union, remeshing, label transfer and smoothing of vessel + sac (closed, physical units).

    Returns ``(mesh, labels01)``.
    """
    t = time.perf_counter()
    union, source = union_with_provenance([vessel.mesh, sac_mesh])
    timings["union"] = time.perf_counter() - t
    t = time.perf_counter()
    r0 = vessel.centerlines.reference_radius
    L = params.vessel.remesh.relative_edge_length * r0
    mesh = isotropic_remesh(union, L, params.vessel.remesh)
    mesh = clean_mesh(mesh, merge_tol=1e-9 * r0)
    timings["remesh_union"] = time.perf_counter() - t
    t = time.perf_counter()
    if params.assemble.labeling == "provenance":
        labels = transfer_face_labels(mesh.vertices, union.vertices, union.faces, source)
    else:
        R = float(np.linalg.norm(np.asarray(sac_mesh.vertices) - np.asarray(sac_mesh.vertices).mean(0), axis=1).mean())
        labels = raycast_labels(mesh.vertices, mesh.faces, sac_mesh,
                                tolerance=params.assemble.raycast_tolerance * R)
    timings["labels"] = time.perf_counter() - t
    taubin(mesh, iterations=params.assemble.smooth_iterations)
    return mesh, labels


def assemble_sample(vessel: HealthyVessel, sac_mesh, params: SampleParams, *, timings: dict):
    """Stitch (when a sac is given), cut openings, label, validate, smooth the neck, normalise.

    Returns ``(SynVASample-ready dict, problems)``; problems is empty when the sample is valid.
    """
    if sac_mesh is not None:
        mesh, lab01 = union_and_remesh(vessel, sac_mesh, params, timings)
    else:
        mesh, lab01 = vessel.mesh.copy(), np.zeros(len(vessel.mesh.vertices), np.int8)
    closed_problems = check_closed_surface(mesh)
    t = time.perf_counter()
    v, f, lab01 = cut_openings(mesh.vertices, mesh.faces, lab01, vessel.centerlines, params.assemble)
    timings["openings"] = time.perf_counter() - t
    problems = [f"before cuts: {p}" for p in closed_problems]
    A = vertex_adjacency(f, len(v)) if sac_mesh is not None else None
    if sac_mesh is not None:
        # One sac region, around the ostium. A second one means the sac also surfaces elsewhere:
        # through the lumen and out of the opposite wall, or onto another branch. make_consistent
        # would quietly relabel it as vessel; the sample is rejected and regenerated instead.
        n_sac, _ = region_components(A, np.asarray(lab01) == 1)
        if n_sac != 1:
            problems.append(f"{n_sac} sac regions on the surface (expected 1): the sac reaches the vessel wall "
                            "away from the ostium (through the opposite wall or onto another branch)")
    labels = make_consistent(f, lab01) if sac_mesh is not None else lab01.astype(np.int8)
    try:
        nloops = len(boundary_loops(f))
    except SynVAInputError as exc:
        nloops = -1
        problems.append(str(exc))
    n_ends = len(vessel.centerlines.open_ends())
    if nloops != n_ends:
        problems.append(f"{nloops} boundary loops after the cuts (expected {n_ends})")
    ring = None
    if sac_mesh is not None:
        ring, p2 = ostium_ring(f, labels, min_vertices=params.assemble.min_ostium_vertices)
        problems += [p + (": the sac surrounds the vessel (it reaches around the lumen and out of the far wall)"
                          if "ostium rings (expected 1)" in p else "") for p in p2]
    if problems:
        return None, problems
    out = as_mesh(v, f)
    if sac_mesh is not None and params.assemble.neck_iterations > 0:
        mask = k_ring(A, np.flatnonzero(labels == 2), params.assemble.neck_rings)
        mask[np.unique(boundary_edges(f))] = False  # never move the openings
        taubin(out, iterations=params.assemble.neck_iterations, mask=mask)
    vn, center, scale = normalize(out.vertices)
    return dict(vertices=vn, faces=np.asarray(out.faces), labels=labels, ring=ring, center=center,
                scale=scale, watertight_before_cuts=not closed_problems), []


def _check_ostium_tuple(ostium):
    """Parse a manual ``(point, normal[, radius])`` ostium; a clear error before any generation work."""
    try:
        if len(ostium) < 2:
            raise ValueError
        return tuple(np.asarray(x, dtype=float).reshape(3) for x in ostium[:2])
    except (TypeError, ValueError, IndexError):
        raise SynVAInputError("ostium must be an Ostium or a (point (3,), normal (3,)[, radius]) tuple, "
                              f"got {ostium!r}") from None


def _ostium_from_arg(ostium, vessel: HealthyVessel) -> Ostium:
    if isinstance(ostium, Ostium):
        return ostium
    point, normal = _check_ostium_tuple(ostium)
    if len(ostium) > 2:
        radius = float(ostium[2])
    else:  # local radius: the nearest branch
        d = [np.min(np.linalg.norm(np.asarray(p) - point, axis=1)) for p in vessel.centerlines.points]
        radius = float(vessel.centerlines.radii[int(np.argmin(d))])
    return Ostium(point=point, normal=normal, vessel_radius=radius, strategy="manual")


def generate_sample(seed: int = 0, params: SampleParams | None = None, *, aneurysm: bool = True,
                    ostium=None, strategy: str | None = None, morphology: bool = True,
                    keep_parts: bool = False, vessel: str = "p1", tree_params=None,
                    precheck: bool = True) -> SynVASample:
    """Generate one complete labeled SynVA-P1 sample.

    Parameters
    ----------
    seed : int
        Non-negative seed; the same seed and parameters give identical bytes on disk.
    params : SampleParams, optional
        Defaults to the paper's values.
    aneurysm : bool
        ``False`` gives a healthy sample (labels all 0) in the same format.
    ostium : Ostium or (point, normal[, radius]), optional
        Place the aneurysm here instead of using a strategy (physical vessel coordinates).
    strategy : {"bifurcation", "curvature"}, optional
        Force an ostium strategy.
    morphology : bool
        Compute the morphological parameters.
    keep_parts : bool
        Attach the intermediate parts as ``sample.parts`` (healthy vessel, ostium, sac; physical
        units; not saved to disk), for teaching and for tests.
    vessel : {"p1", "tree"}
        ``"tree"`` grows a multi-bifurcation tree (:func:`synva_lite.procedural.tree.generate_tree`)
        instead of P1's single bifurcation; the bifurcation strategy then works at one of its
        bifurcations, drawn uniformly per vessel attempt, and every tree end gets an opening.
    tree_params : TreeParams, optional
        With ``vessel="tree"``; by default ``TreeParams(vessel=params.vessel)``.
    precheck : bool
        Reject a sac that would surface away from its ostium before the union
        (:mod:`synva_lite.procedural.placement_check`; about 10 ms against 0.15 s for the union and
        its checks). It is meant to reject only draws the assembly rejects too, so that the accepted
        sample is the same: on 500 consecutive P1 seeds it rejected 266 draws, none of which the
        assembly accepts, and gave the same 500 samples (``benchmarks/bench_placement_check.py``).
        ``False`` lets the assembly alone decide (for comparison).

    Returns
    -------
    SynVASample
        Normalised, labeled and validated; ``meta`` records the seed, parameters, draws, attempts
        and timings.

    Raises
    ------
    SynVAGenerationError
        When no valid sample results within ``aneurysm_attempts`` per vessel and
        ``vessel_attempts`` vessels.
    """
    params = SampleParams() if params is None else params
    if not isinstance(params, SampleParams):
        raise SynVAInputError(f"params must be a SampleParams, got {type(params).__name__}")
    if strategy is not None:
        from ..params import override

        params = override(params, **{"ostium.strategy": strategy})
    if ostium is not None and not isinstance(ostium, Ostium):
        _check_ostium_tuple(ostium)
    if vessel not in ("p1", "tree"):
        raise SynVAInputError(f"vessel must be 'p1' or 'tree', got {vessel!r}")
    kind = vessel
    if kind == "tree":
        from .tree import TreeParams

        tree_params = TreeParams(vessel=params.vessel) if tree_params is None else tree_params
        if not isinstance(tree_params, TreeParams):
            raise SynVAInputError(f"tree_params must be a TreeParams, got {type(tree_params).__name__}")
    t_all = time.perf_counter()
    history = []
    for va in range(params.vessel_attempts):
        timings: dict = {}
        if kind == "tree":
            from .tree import generate_tree

            tree = generate_tree(seed, tree_params, attempt_offset=va * tree_params.max_attempts)
            pick = stage_rng(seed, "tree", attempt=tree.attempt, sub=1_000_000)
            vessel = tree.as_vessel(int(pick.integers(tree.n_bifurcations)))
        else:
            vessel = generate_vessel(seed, params.vessel, attempt_offset=va * params.vessel.max_attempts)
        timings.update({f"vessel_{k}": x for k, x in vessel.timings.items()})
        got = _aneurysm_attempts(seed, params, vessel, va, history, timings, t_all, aneurysm=aneurysm,
                                 ostium=ostium, morphology=morphology, precheck=precheck)
        if got is None:
            continue
        s, ost, sac = got
        if kind == "tree":
            s.meta["tree_params"] = to_dict(tree_params)
        if keep_parts:
            s.parts = dict(vessel=vessel, ostium=ost, sac=sac)
        return s
    raise SynVAGenerationError(f"no valid sample for seed={seed} after {len(history)} attempts; last problems: "
                               f"{history[-1]['problems']}")


def _aneurysm_attempts(seed, params, vessel, va, history, timings, t_all, *, aneurysm=True, ostium=None,
                       morphology=True, generator="SynVA-P1", precheck=True):
    """Up to ``params.aneurysm_attempts`` ostia and sacs on one vessel: ``(sample, ostium, sac)`` or None."""
    curv = None
    n_an = params.aneurysm_attempts if aneurysm else 1
    for aa in range(n_an):
        attempt = va * params.aneurysm_attempts + aa
        ost, sac = None, None
        try:
            if aneurysm:
                t = time.perf_counter()
                if ostium is not None:
                    ost = _ostium_from_arg(ostium, vessel)
                else:
                    if curv is None:
                        curv = vessel_curvature(vessel.mesh, vessel.centerlines, params.ostium)
                    ost = select_ostium(vessel.mesh, vessel.centerlines, params.ostium,
                                        rng=stage_rng(seed, "ostium", attempt=attempt), curv=curv)
                timings["ostium"] = time.perf_counter() - t
                t = time.perf_counter()
                sac = generate_sac(ost, stage_rng(seed, "aneurysm", attempt=attempt), params.aneurysm,
                                   bleb_rng=stage_rng(seed, "bleb", attempt=attempt),
                                   edge_length=params.vessel.remesh.relative_edge_length
                                   * vessel.centerlines.reference_radius)
                timings["aneurysm"] = time.perf_counter() - t
            problems = []
            if precheck and sac is not None:
                t = time.perf_counter()
                problems = placement_problems(vessel.mesh, sac.mesh)
                timings["precheck"] = time.perf_counter() - t
            if problems:
                built = None
            else:
                built, problems = assemble_sample(vessel, sac.mesh if sac else None, params, timings=timings)
        except SynVAGenerationError as exc:
            built, problems = None, [str(exc)]
        history.append(dict(vessel_attempt=va, aneurysm_attempt=aa, problems=problems))
        if built is None:
            log.info("seed %s: attempt %s/%s rejected: %s", seed, va, aa, "; ".join(problems))
            continue
        s = _finish(seed, params, vessel, ost, sac, built, history, timings, t_all, morphology, aneurysm,
                    generator=generator)
        return s, ost, sac
    return None


def generate_sample_on(healthy=None, params: SampleParams | None = None, *, seed: int = 0, aneurysm: bool = True,
                       morphology: bool = True, generator: str = "SynVA-P1", vessel=None,
                       precheck: bool = True) -> SynVASample:
    """A labeled sample on a given healthy vessel (a HealthyVessel: closed mesh and centerlines).

    The same stages as :func:`generate_sample` after the vessel: ostium strategy, sac, stitching,
    openings (``healthy.centerlines.open_ends()``), labels, validation, with up to
    ``params.aneurysm_attempts`` ostia. Learned vessel generators (SynVA-V1) use it.

    Parameters
    ----------
    healthy : HealthyVessel
        The vessel (``vessel=`` before; in :func:`generate_sample` ``vessel`` names a vessel source).
    params : SampleParams, optional
    seed : int
        Seeds the ostium and sac draws.
    aneurysm : bool
        False gives a healthy sample.
    morphology : bool
        Compute the morphological parameters.
    generator : str
        Recorded as the sample's generator.
    vessel : HealthyVessel, optional
        Deprecated name of ``healthy``.
    precheck : bool
        As for :func:`generate_sample`.

    Returns
    -------
    SynVASample

    Raises
    ------
    SynVAGenerationError
        When no attempt gives a valid sample.
    """
    if vessel is not None:
        warnings.warn("generate_sample_on(vessel=...) is now healthy=...", DeprecationWarning, stacklevel=2)
        healthy = vessel
    if not isinstance(healthy, HealthyVessel):
        raise SynVAInputError(f"healthy must be a HealthyVessel (closed mesh and centerlines), got {type(healthy).__name__}")
    vessel = healthy
    params = SampleParams() if params is None else params
    history: list = []
    got = _aneurysm_attempts(seed, params, vessel, 0, history, {}, time.perf_counter(), aneurysm=aneurysm,
                             morphology=morphology, generator=generator, precheck=precheck)
    if got is None:
        raise SynVAGenerationError(f"no valid sample on this vessel after {len(history)} attempts; last problems: "
                                   f"{history[-1]['problems']}")
    return got[0]


def _finish(seed, params, vessel, ost, sac, built, history, timings, t_all, want_morphology, aneurysm, *,
            generator="SynVA-P1"):
    center, scale = built["center"], built["scale"]
    meta = dict(
        seed=int(seed),
        params=to_dict(params),
        strategy=(ost.strategy if ost is not None else None),
        ostium_info=(ost.info if ost is not None else {}),
        bleb=bool(sac.draws.get("bleb")) if sac is not None else False,
        aneurysm_draws=(sac.draws if sac is not None else {}),
        vessel_draws=vessel.draws,
        attempts=dict(total=len(history), vessel=history[-1]["vessel_attempt"] + 1,
                      aneurysm=history[-1]["aneurysm_attempt"] + 1, rejected=[h for h in history[:-1]]),
        watertight_before_cuts=built["watertight_before_cuts"],
    )
    extra = (dict(initial_point=((ost.point - center) / scale).tolist(), initial_normal=ost.normal.tolist(),
                  strategy=ost.strategy) if aneurysm else None)
    t = time.perf_counter()
    s = SynVASample.from_labeled_mesh(built["vertices"], built["faces"], built["labels"], generator=generator,
                                      meta=meta, ring=built["ring"] if aneurysm else None, ostium=extra,
                                      centerlines=vessel.centerlines.points, radii=vessel.centerlines.radii,
                                      expected_openings=len(vessel.centerlines.open_ends()), morphology=want_morphology,
                                      normalized=(center, scale), frame="labels")
    if want_morphology and aneurysm:
        timings["morphology"] = time.perf_counter() - t
    timings["total"] = time.perf_counter() - t_all
    s.meta["timings_seconds"] = {k: round(float(x), 4) for k, x in timings.items()}
    return s


__all__ = ["SampleParams", "AssembleParams", "generate_sample", "generate_sample_on", "cut_plane", "cut_openings",
           "cut_ends"]
