"""Aneurysm editing on any vessel mesh: place an ostium, open it, stitch an aneurysm surface on.

The three steps, each usable on its own:

- :func:`place_ostium` -- an ostium at a surface point: centroid, outward/inward normals from the
  local geometry, the local vessel radius (the distance to the vessel's centerline, checked against
  the largest inscribed ball touching the wall there: :mod:`synva_lite.vessel_radius`), and the
  contour: the points of the surface at distance ``radius`` from the centroid's normal axis, on the
  near wall;
- :func:`clip_ostium` -- cut the surface exactly along that contour (a level-set cut, as
  vtkSelectPolyData + vtkClipPolyData do) and return the opening with its ordered boundary loop;
- :func:`stitch` -- join an open aneurysm surface to the opened vessel: the two boundary loops are
  brought to the same vertex count (boundary edge splits and collapses), matched by a KD-tree and a
  Hungarian assignment (scipy), aligned cyclically, snapped (the aneurysm side moves, the
  displacement fading over a few rings), merged with the duplicate vertices consolidated, and the
  seam smoothed by N-hop neighbourhood averaging.

:func:`add_aneurysm` composes them with a generator of open aneurysm surfaces: ``"p1"`` (the
procedural sac; the vessel and the sac are both cut along their intersection) or any callable ``generator(ostium, rng) -> (vertices,
faces)`` returning an open surface whose boundary is the ostium (the interface the learned A1/A2
generators plug into). Sizes are relative to the local vessel radius and edge length, so the same
call works on a P1 vessel in millimetres and on an IntrA case at ten times that scale.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from .errors import SynVAGenerationError, SynVAInputError, check_int, check_range
from .geometry.cut import cut_levelset
from .geometry.loops import match_loops, resample_loop
from .geometry.proximity import closest_faces
from .geometry.surface import capped, keep_component, outward_sign, self_intersections, signed_distance  # noqa: F401
from .geometry.topology import boundary_loops, k_ring, region_components, vertex_adjacency
from .vessel_radius import local_vessel_radius, vessel_radius_at

log = logging.getLogger(__name__)


@dataclass
class EditOstium:
    """An ostium placed on a vessel mesh (in the mesh's coordinates).

    Attributes
    ----------
    centroid : (3,) float
        The surface point the ostium is centred on.
    normal : (3,) float
        Outward unit normal (the growth direction); ``inward = -normal``.
    radius : float
        Contour radius (distance from the normal axis).
    local_radius : float
        Local vessel radius (:func:`synva_lite.vessel_radius.vessel_radius_at`: the centerline distance, or the
        largest inscribed ball touching the wall where no consistent centerline exists).
    vertex : int
        The mesh vertex nearest the centroid.
    edge_length : float
        Mean edge length around the ostium.
    """

    centroid: np.ndarray
    normal: np.ndarray
    radius: float
    local_radius: float
    vertex: int
    edge_length: float
    info: dict = field(default_factory=dict)

    @property
    def inward(self) -> np.ndarray:
        return -self.normal

    def as_p1(self):
        """The procedural generator's view of this ostium.

        Returns
        -------
        synva_lite.procedural.ostium.Ostium
            Its radius is the local vessel radius (what P1's sac law scales with); the contour
            radius goes into ``info``.
        """
        from .procedural.ostium import Ostium

        return Ostium(point=self.centroid, normal=self.normal, radius=self.local_radius, strategy="manual",
                      info={"vertex": self.vertex, "contour_radius": self.radius})


def _as_arrays(mesh, *, name: str = "mesh", report: bool = False):
    """Vertices and faces of a trimesh, a SynVASample or a (vertices, faces) pair, checked and with
    duplicate vertices merged (:func:`synva_lite.geometry.surface.prepare_surface`); with ``report``,
    also the vertex map from the given to the merged ids (``None`` when nothing was merged)."""
    from .geometry.surface import prepare_surface
    from .sample import SynVASample

    if isinstance(mesh, SynVASample):
        out = np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int64)
        return out + (None,) if report else out
    if isinstance(mesh, tuple) and len(mesh) == 2:
        v, f = mesh
    elif hasattr(mesh, "vertices") and hasattr(mesh, "faces"):
        v, f = mesh.vertices, mesh.faces
    else:
        raise SynVAInputError(f"{name} must be a trimesh, a SynVASample or a (vertices, faces) pair, got "
                              f"{type(mesh).__name__}")
    v, f, rep = prepare_surface(v, f, name=name)
    return (v, f, rep.vertex_map if rep.merged_vertices else None) if report else (v, f)


def place_ostium(mesh, vertex_or_point, radius: float | None = None, *, radius_factor: float = 0.7,
                 normal_radius: float = 0.5, centerline="auto") -> EditOstium:
    """Place an ostium on a vessel surface.

    Parameters
    ----------
    mesh : trimesh.Trimesh, SynVASample or (vertices, faces)
        A vessel surface (open ends allowed), consistently oriented.
    vertex_or_point : int or (3,) float
        A vertex index of ``mesh`` as given, or a point (snapped to the nearest vertex of its
        closest face). When ``mesh`` has duplicate vertices (a triangle soup) they are merged first,
        and ``EditOstium.vertex`` is the id in the merged surface, which :func:`add_aneurysm`
        rebuilds the same way from the same mesh.
    radius : float, optional
        Contour radius in mesh units; by default ``radius_factor`` times the local vessel radius.
    radius_factor : float
        Default contour radius over the local vessel radius (0.7, the P1 neck fraction).
    normal_radius : float
        The normal is the area-weighted mean of the face normals within this many local radii
        (estimated from a first, one-ring normal).
    centerline : "auto", None, VesselTree or (starts, ends)
        The local vessel radius is the distance to this centerline, checked against the inscribed
        ball (:func:`synva_lite.vessel_radius.vessel_radius_at`); ``"auto"`` extracts it from the
        mesh (0.2 to 1 s; pass a tree to edit many points of one mesh), None uses the ball alone.

    Returns
    -------
    EditOstium
        ``info["radius"]`` says which radius estimate was used and why.
    """
    v, f, vmap = _as_arrays(mesh, report=True)
    check_range("radius_factor", radius_factor, 0.0, 2.0, lo_open=True)
    check_range("normal_radius", normal_radius, 0.0, 5.0, lo_open=True)
    if isinstance(vertex_or_point, (int, np.integer)) and not isinstance(vertex_or_point, bool):
        n_given = len(v) if vmap is None else len(vmap)
        vid = check_int("vertex_or_point", vertex_or_point, lo=0, hi=n_given - 1)
        vid = vid if vmap is None else int(vmap[vid])  # an id of the given mesh -> of the merged one
    else:
        p = np.asarray(vertex_or_point, float)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise SynVAInputError(f"vertex_or_point must be a vertex index or a finite (3,) point, got {vertex_or_point!r}")
        fi, _ = closest_faces(p[None], v, f)
        tri = f[fi[0]]
        vid = int(tri[np.argmin(np.linalg.norm(v[tri] - p, axis=1))])
    tm = trimesh.Trimesh(v, f, process=False)
    sign = outward_sign(v, f)
    fn = np.asarray(tm.face_normals) * sign
    fa = np.asarray(tm.area_faces)
    A = vertex_adjacency(f, len(v))
    ring1 = k_ring(A, [vid], 1)
    faces1 = ring1[f].all(axis=1) | (f == vid).any(axis=1)
    n0 = (fn[faces1] * fa[faces1, None]).sum(0)
    n0 /= np.linalg.norm(n0)
    c = v[vid]
    edges = f[faces1][:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    h = float(np.linalg.norm(v[edges[:, 0]] - v[edges[:, 1]], axis=1).mean())
    r_loc = local_vessel_radius(tm, c, -n0, exclude=2.0 * h)
    cent = v[f].mean(axis=1)
    near = np.linalg.norm(cent - c, axis=1) < normal_radius * r_loc
    near |= faces1
    n = (fn[near] * fa[near, None]).sum(0)
    n /= np.linalg.norm(n)
    r_loc, rinfo = vessel_radius_at(tm, c, -n, exclude=2.0 * h, centerline=centerline)
    rad = radius_factor * r_loc if radius is None else check_range("radius", radius, 0.0, lo_open=True)
    if rad >= 1.5 * r_loc:
        raise SynVAInputError(f"radius {rad:.4g} is too large for the local vessel radius {r_loc:.4g} "
                              f"(at most 1.5 times it)")
    return EditOstium(centroid=c.copy(), normal=n, radius=float(rad), local_radius=r_loc, vertex=vid, edge_length=h,
                      info={"orientation_sign": sign, "radius": rinfo})


def _contour_function(v, f, ost: EditOstium):
    """Level set ``radius - distance to the normal axis`` (> 0 inside), on the near wall's patch."""
    rel = v - ost.centroid
    along = rel @ ost.normal
    perp = np.linalg.norm(rel - np.outer(along, ost.normal), axis=1)
    s = ost.radius - perp
    # the near wall only: the connected patch of the centre vertex among near-side vertices
    cand = (along > -0.9 * ost.local_radius) & (perp < ost.radius + 3 * ost.edge_length)
    A = vertex_adjacency(f, len(v))
    _, comp = region_components(A, cand)
    patch = cand & (comp == comp[ost.vertex])
    return s, patch


def clip_ostium(mesh, ostium: EditOstium, *, labels=None):
    """Remove the surface patch inside the ostium contour.

    Parameters
    ----------
    mesh : trimesh.Trimesh, SynVASample or (vertices, faces)
    ostium : EditOstium
    labels : (n,) int, optional
        Per-vertex labels carried through the cut (new vertices take their edge's label).

    Returns
    -------
    vertices : (k, 3) float
    faces : (j, 3) int
        The opened mesh.
    loop : (l,) int
        Ordered vertex ids of the new boundary loop (the opening).
    labels : (k,) int
        The carried labels (zeros when none were given).

    Raises
    ------
    SynVAInputError
        When the contour does not give exactly one new opening (a radius that reaches another
        opening or wraps around the vessel).
    """
    v, f = _as_arrays(mesh)
    lab = np.zeros(len(v), np.int8) if labels is None else np.asarray(labels)
    try:
        before = len(boundary_loops(f))
    except SynVAInputError as exc:
        raise SynVAInputError(f"mesh: {exc}") from exc
    s, patch = _contour_function(v, f, ostium)
    local = patch[f].all(axis=1)
    v2, f2, l2 = cut_levelset(v, f, lab, s, local, eps=1e-6 * ostium.edge_length)
    loops = boundary_loops(f2)
    if len(loops) != before + 1:
        raise SynVAInputError(f"clipping the ostium gave {len(loops) - before} new openings (expected 1): "
                              f"choose a smaller radius or a point farther from the vessel ends")
    d = [np.linalg.norm(v2[lp].mean(axis=0) - ostium.centroid) for lp in loops]
    loop = loops[int(np.argmin(d))]
    return v2, f2, loop, l2


# ---- stitching ---------------------------------------------------------------------------------

def stitch(vessel_vertices, vessel_faces, vessel_loop, an_vertices, an_faces, an_loop=None, *,
           smooth_hops: int | None = None, snap_hops: int | None = None):
    """Stitch an open aneurysm surface onto the opening ``vessel_loop`` of a vessel surface.

    Parameters
    ----------
    vessel_vertices, vessel_faces : arrays
        The opened vessel (kept; its vertices never move except in seam smoothing).
    vessel_loop : (k,) int
        Ordered vertex ids of the opening.
    an_vertices, an_faces : arrays
        The open aneurysm surface; its boundary loop is brought to ``k`` vertices, matched and
        snapped onto the opening.
    an_loop : (l,) int, optional
        The aneurysm's boundary loop; by default the boundary loop nearest the opening.
    smooth_hops, snap_hops : int, optional
        Rings around the seam averaged (default: about 0.15 contour radii in edges, at least 2), and
        rings of the aneurysm over which the snap displacement fades (default twice that).

    Returns
    -------
    dict with ``vertices``, ``faces``, ``labels`` (0 vessel, 1 aneurysm, 2 seam/ostium),
    ``ring`` (ordered ostium ids), ``match`` (see :func:`match_loops`), ``snap`` (max and mean
    snap distance).
    """
    vv = np.asarray(vessel_vertices, float)
    vf = np.asarray(vessel_faces, np.int64)
    vl = np.asarray(vessel_loop, np.int64)
    av, af = _as_arrays((an_vertices, an_faces))
    if an_loop is None:
        loops = boundary_loops(af)
        if not loops:
            raise SynVAInputError("the aneurysm surface has no boundary (it must be open at the ostium)")
        c = vv[vl].mean(axis=0)
        an_loop = loops[int(np.argmin([np.linalg.norm(av[lp].mean(axis=0) - c) for lp in loops]))]
    av, af, al = resample_loop(av, af, an_loop, len(vl))
    m = match_loops(vv[vl], av[al])
    al = al[m["order"]]  # al[i] now corresponds to vl[i]
    # orientation: the shared edges must run opposite ways in the two parts
    def direction(faces, loop):
        e = {(int(x), int(y)) for x, y in np.vstack([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])}
        return 1 if (int(loop[0]), int(loop[1])) in e else -1
    if direction(vf, vl) == direction(af, al):
        af = af[:, ::-1]
    # soft snap: the boundary moves onto the vessel loop, the displacement fading inwards
    disp = vv[vl] - av[al]
    radius = float(np.linalg.norm(vv[vl] - vv[vl].mean(axis=0), axis=1).mean())
    h = float(np.linalg.norm(vv[vl] - np.roll(vv[vl], -1, axis=0), axis=1).mean())
    smooth_hops = max(2, int(round(0.15 * radius / h))) if smooth_hops is None else check_int("smooth_hops", smooth_hops, lo=0)
    snap_hops = 2 * smooth_hops if snap_hops is None else check_int("snap_hops", snap_hops, lo=0)
    A = vertex_adjacency(af, len(av))
    hop = np.full(len(av), np.iinfo(np.int64).max)
    hop[al] = 0
    frontier = np.zeros(len(av), bool)
    frontier[al] = True
    for k in range(1, snap_hops + 1):
        nxt = (A @ frontier.astype(np.int64)) > 0
        new = nxt & (hop == np.iinfo(np.int64).max)
        hop[new] = k
        frontier = new
    # each aneurysm vertex takes the displacement of its nearest boundary vertex, weighted by hop
    near_b = al[cKDTree(av[al]).query(av)[1]]
    lookup = np.zeros((len(av), 3))
    lookup[al] = disp
    w = np.where(hop <= snap_hops, 1.0 - hop / (snap_hops + 1.0), 0.0)
    av = av + w[:, None] * lookup[near_b]
    av[al] = vv[vl]
    # merge: aneurysm boundary vertices become the vessel loop vertices
    keep = np.ones(len(av), bool)
    keep[al] = False
    new_id = np.full(len(av), -1, np.int64)
    new_id[keep] = len(vv) + np.arange(int(keep.sum()))
    new_id[al] = vl
    V = np.vstack([vv, av[keep]])
    F = np.vstack([vf, new_id[af]])
    labels = np.zeros(len(V), np.int8)
    labels[len(vv):] = 1
    labels[vl] = 2
    # seam smoothing: N-hop neighbourhood averaging, never moving the other openings
    AV = vertex_adjacency(F, len(V))
    region = k_ring(AV, vl, smooth_hops)
    try:
        loops = boundary_loops(F)
    except SynVAInputError as exc:
        raise SynVAGenerationError(f"the stitched mesh has a non-manifold boundary: {exc}") from exc
    other = np.unique(np.concatenate(loops)) if loops else np.zeros(0, np.int64)  # none on a closed vessel
    region[other] = False
    deg = np.asarray(AV.sum(axis=1)).ravel()
    for _ in range(3):
        avg = (AV @ V) / np.maximum(deg, 1)[:, None]
        V[region] = 0.5 * V[region] + 0.5 * avg[region]
    return {"vertices": V, "faces": F, "labels": labels, "ring": vl.copy(), "match": m,
            "snap": {"max": float(np.linalg.norm(disp, axis=1).max()), "mean": float(np.linalg.norm(disp, axis=1).mean()),
                     "smooth_hops": smooth_hops, "snap_hops": snap_hops}}


# ---- generators of open aneurysm surfaces ---------------------------------------------------------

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

    from .geometry.remesh import RemeshParams, isotropic_remesh
    from .procedural.aneurysm import AneurysmParams, generate_sac

    params = AneurysmParams() if params is None else params
    rng = np.random.default_rng(rng)
    v = np.asarray(vessel_vertices, float)
    f = np.asarray(vessel_faces, np.int64)
    lo, hi = params.radius_factor
    lo = max(lo, 1.05 * ostium.radius / ostium.local_radius)
    pr = replace(params, radius_factor=(lo, max(hi, lo)),
                 placement="dome", neck_fraction=float(np.clip(ostium.radius / ostium.local_radius, 0.05, 0.95)))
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


def add_aneurysm(mesh, ostium: EditOstium, generator="p1", rng=0, *, params=None, smooth_hops=None,
                 morphology: bool = True):
    """Grow an aneurysm at ``ostium`` on ``mesh`` and return a labeled :class:`SynVASample`.

    Parameters
    ----------
    mesh : trimesh.Trimesh, SynVASample or (vertices, faces)
        The healthy vessel (open ends allowed; they stay as they are).
    ostium : EditOstium
        From :func:`place_ostium`.
    generator : "p1" or callable
        ``"p1"``: the procedural sac (:func:`p1_aneurysm`) with ``params`` (an ``AneurysmParams``);
        the vessel is opened where the sac enters it. A callable ``generator(ostium, rng) ->
        (vertices, faces)`` must return an open aneurysm surface whose boundary is (near) the
        ostium contour; the vessel is opened along the contour (:func:`clip_ostium`). A generator
        with ``needs_vessel = True`` (SynVA-A2) is called as ``generator(ostium, rng,
        vessel=(vertices, faces, loop))`` with the opened vessel and its opening.
    rng : int or numpy.random.Generator
        Seeds the generator (default 0: the same aneurysm every call; never fresh OS entropy).
    params : AneurysmParams, optional
        P1's sac law for ``generator="p1"``.
    smooth_hops : int, optional
        Seam smoothing rings (see :func:`stitch`).
    morphology : bool
        Compute the morphological parameters of the new sample.

    Returns
    -------
    SynVASample
        Labeled, normalised and validated; ``meta["edit"]`` records the ostium, the match and the
        snap distances.
    """
    from .sample import SynVASample

    if not isinstance(ostium, EditOstium):
        raise SynVAInputError(f"ostium must be an EditOstium (from place_ostium), got {type(ostium).__name__}")
    v, f = _as_arrays(mesh)
    rng = np.random.default_rng(rng)
    if generator == "p1":
        ov, of, loop, av, af, info = p1_aneurysm(v, f, ostium, rng, params)
    elif callable(generator):
        ov, of, loop, _ = clip_ostium((v, f), ostium)
        if getattr(generator, "needs_vessel", False):  # SynVA-A2 conditions on the vessel around the opening
            out = generator(ostium, rng, vessel=(ov, of, loop))
        else:
            out = generator(ostium, rng)
        av, af = _as_arrays((out[0], out[1]))
        info = {"generator": getattr(generator, "__name__", "callable")}
    else:
        raise SynVAInputError(f"generator must be 'p1' or a callable(ostium, rng) -> (vertices, faces), got {generator!r}")
    st = stitch(ov, of, loop, av, af, smooth_hops=smooth_hops)
    meta = {"edit": {"vertex": ostium.vertex, "centroid": ostium.centroid.tolist(), "normal": ostium.normal.tolist(),
                     "contour_radius": ostium.radius, "local_radius": ostium.local_radius,
                     "match": {k: st["match"][k] for k in ("reversed", "shift", "hungarian_agreement")},
                     "snap": st["snap"], "sac": {k: info[k] for k in info if k != "draws"}},
            "strategy": "manual", "bleb": bool(info.get("draws", {}).get("bleb", False))}
    return SynVASample.from_labeled_mesh(st["vertices"], st["faces"], st["labels"],
                                         generator="edit/" + (generator if isinstance(generator, str) else "callable"),
                                         meta=meta, ring=st["ring"], ostium={"strategy": "manual"},
                                         morphology=morphology)


__all__ = ["EditOstium", "place_ostium", "clip_ostium", "stitch", "match_loops", "resample_loop", "add_aneurysm",
           "p1_aneurysm", "capped", "signed_distance", "local_vessel_radius", "self_intersections"]
