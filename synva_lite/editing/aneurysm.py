"""Aneurysms on an opened vessel: SynVA-P1's sac at an edited ostium (:func:`p1_aneurysm`) and the
whole edit (:func:`add_aneurysm`) with any generator; see :mod:`synva_lite.editing`.
"""

from __future__ import annotations

import warnings

import numpy as np

from ..errors import SynVAGenerationError, SynVAInputError
from ..geometry.cut import cut_levelset
from ..geometry.surface import capped, keep_component, signed_distance
from ..geometry.topology import boundary_loops, k_ring, region_components, vertex_adjacency
from .generators import OpenedVessel, as_aneurysm_generator
from .ostium import EditOstium, as_arrays, clip_ostium
from .stitching import stitch
from .._rng import as_generator


def p1_aneurysm(vessel_vertices, vessel_faces, ostium: EditOstium, rng, params=None, *, attempts: int = 5):
    """The procedural sac for an edited ostium, and the vessel opened where the sac enters it.

    The sac is drawn with P1's law (``params``, an ``AneurysmParams``: radius factor times the local
    vessel radius, clipped below at 1.05 contour radii, stretch, noise, bleb) and placed with
    ``placement="dome"``: it rises as high above the wall as P1's sac of the same draws and meets
    the wall's tangent plane in a circle of the contour radius. It is remeshed to the vessel's local
    edge length; then the vessel is cut along its intersection with the sac (the patch inside the
    sac around the ostium vertex is removed) and the sac along its intersection with the vessel
    (the part inside the lumen is removed), both by level sets of signed distances. The two
    boundary loops then lie on the same curve, so the stitch moves vertices by a fraction of an
    edge. A draw that meets the vessel elsewhere too is redrawn (``attempts`` times).

    Parameters
    ----------
    vessel_vertices : (n, 3) float
    vessel_faces : (m, 3) int
    ostium : EditOstium
    rng : int or numpy.random.Generator
    params : AneurysmParams, optional
    attempts : int
        Sac draws before giving up.

    Returns
    -------
    opened_vertices, opened_faces, loop
        The vessel opened where the sac enters it, and the ordered opening.
    sac_vertices, sac_faces
        The sac with the part inside the lumen removed.
    info : dict
        The sac's draws and the attempt that succeeded.

    Raises
    ------
    SynVAGenerationError
        When no draw within ``attempts`` meets the vessel in one clean curve.
    """
    from dataclasses import replace

    from ..geometry.remesh import RemeshParams, isotropic_remesh
    from ..procedural.aneurysm import AneurysmParams, generate_sac

    params = AneurysmParams() if params is None else params
    rng = as_generator(rng)
    v = np.asarray(vessel_vertices, float)
    f = np.asarray(vessel_faces, np.int64)
    lo, hi = params.radius_factor
    lo = max(lo, 1.05 * ostium.contour_radius / ostium.vessel_radius)
    pr = replace(params, radius_factor=(lo, max(hi, lo)),
                 placement="dome", neck_fraction=float(np.clip(ostium.contour_radius / ostium.vessel_radius, 0.05, 0.95)))
    vessel_closed = capped(v, f)
    before = len(boundary_loops(f))
    problems = []
    eps = 1e-6 * ostium.edge_length
    for attempt in range(attempts):
        try:
            sac = generate_sac(ostium.as_p1(), np.random.default_rng(rng.integers(0, 2**63 - 1)), pr,
                               edge_length=ostium.edge_length)
        except SynVAGenerationError as exc:
            problems.append(str(exc))
            continue
        sac_mesh = isotropic_remesh(sac.mesh, ostium.edge_length, RemeshParams(iterations=3))
        if not sac_mesh.is_watertight:
            problems.append("remeshed sac not watertight")
            continue
        # the vessel: remove the patch inside the sac that holds the ostium vertex
        sv = signed_distance(v, sac_mesh)
        inside = sv > 0
        if not inside[ostium.vertex]:
            problems.append("the sac does not cover the ostium vertex")
            continue
        A = vertex_adjacency(f, len(v))
        _, comp = region_components(A, inside)
        patch = inside & (comp == comp[ostium.vertex])
        if (inside & ~patch).any():
            problems.append("the sac meets the vessel away from the ostium")
            continue
        grow = k_ring(A, np.flatnonzero(patch), 1)
        ov, of, _ = cut_levelset(v, f, np.zeros(len(v), np.int8), sv, grow[f].any(axis=1), eps=eps)
        loops = boundary_loops(of)
        if len(loops) != before + 1:
            problems.append(f"the vessel cut gave {len(loops) - before} openings")
            continue
        loop = loops[int(np.argmin([np.linalg.norm(ov[lp].mean(axis=0) - ostium.centroid) for lp in loops]))]
        # the sac: remove the part inside the vessel; keep the dome
        av, af = np.asarray(sac_mesh.vertices), np.asarray(sac_mesh.faces)
        sa = signed_distance(av, vessel_closed)
        cv, cf, _ = cut_levelset(av, af, np.zeros(len(av), np.int8), sa, eps=eps)
        if len(cf) == 0:  # a small sac on a wide, curved wall can lie wholly inside the vessel
            problems.append("the sac lies inside the vessel")
            continue
        top = int(np.argmax((cv - ostium.centroid) @ ostium.normal))
        cv, cf, _ = keep_component(cv, cf, top)
        try:
            aloops = boundary_loops(cf)
        except SynVAInputError as exc:
            problems.append(f"sac cut: {exc}")
            continue
        if len(aloops) != 1:
            problems.append(f"the sac cut by the vessel has {len(aloops)} boundary loops")
            continue
        info = {"radius": sac.radius, "draws": sac.draws, "attempts": attempt + 1}
        return ov, of, loop, cv, cf, info
    raise SynVAGenerationError(f"no valid sac for this ostium in {attempts} draws: {problems}")


def add_aneurysm(mesh, ostium: EditOstium, sac="p1", rng=0, *, params=None, smooth_hops=None,
                 morphology: bool = True, generator=None):
    """Grow an aneurysm at ``ostium`` on ``mesh`` and return a labeled :class:`SynVASample`.

    Parameters
    ----------
    mesh : trimesh.Trimesh, SynVASample or (vertices, faces)
        The healthy vessel (open ends allowed; they stay as they are).
    ostium : EditOstium
        From :func:`place_ostium`.
    sac : "p1", AneurysmGenerator or callable
        The sac generator. ``"p1"``: the procedural sac (:func:`p1_aneurysm`) with ``params`` (an
        ``AneurysmParams``); the vessel is opened where the sac enters it. Otherwise the vessel is
        opened along the contour (:func:`clip_ostium`) and the sac comes from an
        :class:`~synva_lite.editing.generators.AneurysmGenerator` (SynVA-A1, SynVA-A2: called as
        ``sac(ostium, rng, vessel=OpenedVessel(...))`` when it ``needs_vessel``) or a plain
        ``callable(ostium, rng) -> (vertices, faces)``; either returns an open surface whose
        boundary is (near) the ostium contour.
    rng : int or numpy.random.Generator
        Seeds the generator (default 0: the same aneurysm every call; never fresh OS entropy).
    params : AneurysmParams, optional
        P1's sac law for ``generator="p1"``.
    smooth_hops : int, optional
        Seam smoothing rings (see :func:`stitch`).
    morphology : bool
        Compute the morphological parameters of the new sample.
    generator : optional
        Deprecated name of ``sac``.

    Returns
    -------
    SynVASample
        Labeled, normalised and validated; ``meta["edit"]`` records the ostium, the match and the
        snap distances.
    """
    from ..sample import SynVASample

    if not isinstance(ostium, EditOstium):
        raise SynVAInputError(f"ostium must be an EditOstium (from place_ostium), got {type(ostium).__name__}")
    if generator is not None:
        warnings.warn("add_aneurysm(generator=...) is now sac=...", DeprecationWarning, stacklevel=2)
        sac = generator
    v, f = as_arrays(mesh)
    rng = as_generator(rng)
    if isinstance(sac, str) and sac == "p1":
        ov, of, loop, av, af, info = p1_aneurysm(v, f, ostium, rng, params)
    else:
        gen = as_aneurysm_generator(sac)  # refuses any other string, naming what sac may be
        ov, of, loop, _ = clip_ostium((v, f), ostium)
        out = gen(ostium, rng, vessel=OpenedVessel(ov, of, loop) if gen.needs_vessel else None)
        av, af = as_arrays((out[0], out[1]))
        info = {"generator": getattr(sac, "__name__", "callable")}
    st = stitch(ov, of, loop, av, af, smooth_hops=smooth_hops)
    meta = {"edit": {"vertex": ostium.vertex, "centroid": ostium.centroid.tolist(), "normal": ostium.normal.tolist(),
                     "contour_radius": ostium.contour_radius, "local_radius": ostium.vessel_radius,
                     "match": {k: st["match"][k] for k in ("reversed", "shift", "hungarian_agreement")},
                     "snap": st["snap"], "sac": {k: info[k] for k in info if k != "draws"}},
            "strategy": "manual", "bleb": bool(info.get("draws", {}).get("bleb", False))}
    return SynVASample.from_labeled_mesh(st["vertices"], st["faces"], st["labels"],
                                         generator="edit/" + (sac if isinstance(sac, str) else "callable"),
                                         meta=meta, ring=st["ring"], ostium={"strategy": "manual"},
                                         morphology=morphology)


__all__ = ["p1_aneurysm", "add_aneurysm"]
