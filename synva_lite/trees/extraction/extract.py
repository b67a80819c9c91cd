"""Mesh to spline tree without VMTK (paper, Appendix "SynVA-V1", "Data Pre-processing").

The paper extracts centerlines with VMTK's ``vmtknetworkextraction`` (it failed on 40 of its 100
test vessels and does not install on our Python). :func:`from_mesh` replaces it by a voxel
skeleton (:mod:`synva_lite.geometry.skeleton`) and then follows the paper's steps:

1. **Voxelise** the surface with open ends capped, at ``pitch = r_min / voxels_per_radius``; the
   smallest radius is estimated from the openings (their loop radius) and from ``2 V / A`` (exact
   for a long tube), so thin branches get enough voxels; the grid is capped at ``max_voxels``.
2. **Skeletonise** (scikit-image) and take radii from the distance transform; keep the largest
   connected skeleton piece, and join to it the pieces of vessel that a wall between touching
   vessels cut off (``reattach_length``, ``reattach_wall``;
   :func:`synva_lite.trees.extraction.network.reattach_pieces`).
3. **Prune** spurious branches with the paper's length filter. A terminal branch (an end to a
   junction) is kept when its *reach* beyond the parent wall, ``length + r_tip - r_junction``,
   exceeds ``prune_terminal`` (1.0) local radii: a wall bump's skeleton spur runs from the centre to
   the wall and has reach about 0. Junction-to-junction branches shorter than ``prune_internal``
   (0.30) local radii are contracted (the paper's bifurcation-point merging). Cycles (touching
   vessels, loops) are broken at their thinnest branch: the whole branch when it runs inside the
   other tubes, else only its end at one node, so that a loop or a crossing vessel stays
   (``cycle_inside``; :func:`synva_lite.trees.extraction.network.cycle_cut`).
4. **Resample** each smoothed branch with node spacing ``spacing`` local radii, ``dense_spacing``
   within ``dense_zone`` radii of a junction and where the radius changes faster than
   ``radius_change`` per unit length.
5. **Cross-sections**: cut the surface with the plane through each node orthogonal to the local
   tangent (:func:`trimesh.intersections.mesh_plane`), keep the contour component closest to the
   node, order its points by angle in the plane's own basis, drop radial outliers (``outlier_mad``
   scaled MADs), resample to ``ring_points`` at equal arc length and fit the periodic cubic
   B-spline. The node moves to the contour's area centroid and the cut is repeated
   (``refine_iterations``): that puts the centerline at sub-voxel accuracy. Bifurcation points and
   the nodes within ``dense_zone`` radii of them come from a union of tubes fitted to the surface
   around each bifurcation, anchored at each branch's first reliable node
   (:mod:`synva_lite.trees.extraction.tubes`, :func:`synva_lite.trees.extraction.junctions.fit_junctions`); a zone node
   whose cut is rejected gets a circle of the fitted tube's radius there. Where no sensible
   contour exists (junction nodes, where the plane cuts several branches) the ring is the circle of
   the distance-transform radius; their number is recorded in ``meta["circle_rings"]``. Near a
   junction both the cut (through the merged lumen of two branches) and the distance transform (the
   junction's inscribed ball) overstate a branch: a junction-zone ring more than
   ``zone_ring_ratio`` off its branch's first reliable ring becomes a circle whose
   distance-transform radius is clipped to within that factor of the branch's ring; a junction's
   circle takes the radius of its widest branch's ring. A chain ring that spikes against its
   neighbours is cut again or replaced (``chain_ring_ratio``).
6. **Ends**: an end node near an opening is extended to the opening's centre, whose ring is the
   opening's boundary loop, after its branch is cut where it comes closest to that centre
   (``open_end_trim``). At a closed end the skeleton stops up to two radii short of the tip; the end
   node goes along its tangent to one end radius before the wall that a ray meets
   (the centre of a hemispherical cap; ``closed_end_extension``).
7. **The tree**: :func:`synva_lite.trees.extraction.build.tree_from_graph` (nodes with more than two children
   binarised, the root at the midpoint of the longest path, pre-order).

A case that cannot be converted raises :class:`TreeExtractionError` with the reason.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.ndimage import gaussian_filter1d

from ...errors import SynVAInputError, TreeExtractionError, check_int, check_range
from ...geometry.precision import unit_scale
from ...geometry.skeleton import inside_voxels, skeleton_graph
from ...geometry.surface import capped, ranked_piece
from .coverage import COVERAGE_WITHIN, surface_coverage
from .pieces import prepared_surface
from .build import circle_ring, tree_from_graph
from ..representation.frames import unit_or_none
from .junctions import JUNCTION_POINTS, fit_junctions
from .network import openings_of, path_length, prune_skeleton, resample_branch, trim_open_ends, voxel_pitch
from .sections import FaceIndex, chain_consistency, area_centroid, cross_section, resample_closed, ring_agrees
from ..representation.tree import VesselTree


@dataclass(frozen=True)
class ExtractParams:
    """Settings of :func:`from_mesh` (see the module docstring for each step).

    Attributes
    ----------
    voxels_per_radius : float
        Voxels across the smallest radius (4).
    max_voxels : int
        Largest grid (bounding box) in voxels; the pitch grows to stay under it.
    prune_terminal : float
        Terminal branches need a reach above this many local radii (paper: 1.0).
    prune_internal : float
        Junction-to-junction branches shorter than this many local radii are contracted (paper: 0.30).
    spacing, dense_spacing : float
        Node spacing in local radii, normal and near junctions or radius changes.
    dense_zone : float
        Radii from a junction within which ``dense_spacing`` applies.
    radius_change : float
        ``|dr/ds|`` above which ``dense_spacing`` applies.
    smoothing : float
        Gaussian smoothing of the voxel path, sigma in local radii.
    ring_points : int
        Contour points per cross-section before the spline fit.
    outlier_mad, outlier_floor : float
        Contour points further than ``outlier_mad`` scaled MADs from the median radius are dropped,
        the MAD taken as at least ``outlier_floor`` of that radius (``sections.cross_section``).
    refine_iterations : int
        Re-centring passes (node to contour centroid, then re-cut).
    open_end_snap : float
        An end node within this many radii of an opening's centre is extended to it.
    zone_ring_ratio : float
        A junction-zone ring whose area-equivalent radius differs from its branch's first reliable
        ring (outside the zone) by more than this factor is replaced by a circle (a cut through the
        merged lumen of two branches); the circles there keep their distance-transform radius
        within this factor of the branch's ring; a junction's circle takes its widest branch's.
        A junction-zone cut is also replaced when its centroid is more than ``zone_ring_ratio - 1``
        reference radii off the node or a point of it more than ``zone_ring_ratio ** 2`` away (a
        cut that takes in part of the sibling's lumen).
    cut_elongation : float
        Any cut with a point more than this many area-equivalent radii from its centroid is rejected, for
        re-centring too (0: off; procedural tree 12's first cut after a narrow bifurcation took in the
        sibling's lumen and moved its node 0.55 radii off; 1.5625 accepts a 2.4 : 1 ellipse).
    closed_end_extension, open_end_trim : bool
        Extend an end without an opening to one end radius before the wall; cut the branch of an
        end joined to an opening where it comes closest to its centre (step 6).
    junction_fit_nodes : int
        Reliable nodes per branch that the junction fit uses (step 5).
    junction_point : {"tubes", "curves", "skeleton", "axis"}
        Each bifurcation point: (the default) the meeting point of the union of tubes fitted to the
        surface around it (:mod:`synva_lite.trees.extraction.tubes`), the mean of its branches' fitted curves,
        the skeleton's junction node, or that node projected onto a T junction's bar
        (:func:`synva_lite.trees.extraction.junctions.fit_junctions`, which gives the measured trade-offs).
    chain_ring_ratio : float
        A chain ring missing or more than this factor off its neighbours on both sides is cut
        again, or becomes a circle (0: off; :func:`synva_lite.trees.extraction.sections.chain_consistency`).
    reattach_length, reattach_wall : float
        A skeleton piece apart from the largest one is joined to it when it extends at least
        ``reattach_length`` times its median radius (0: never) and the bridge to it leaves the surface
        by at most ``reattach_wall`` radii (:func:`synva_lite.trees.extraction.network.reattach_pieces`).
    cycle_inside : float
        A branch that closes a cycle goes whole when it runs within this many radii of the rest of
        the skeleton (inside the other tubes); one that leaves them is only cut at one end
        (:func:`synva_lite.trees.extraction.network.cycle_cut`; a very large value: the old rule).
    """

    voxels_per_radius: float = 4.0
    max_voxels: int = 8_000_000
    prune_terminal: float = 1.0
    prune_internal: float = 0.30
    spacing: float = 1.0
    dense_spacing: float = 0.5
    dense_zone: float = 1.5
    radius_change: float = 0.1
    smoothing: float = 0.5
    ring_points: int = 48
    outlier_mad: float = 3.0
    outlier_floor: float = 0.05
    refine_iterations: int = 2
    open_end_snap: float = 2.5
    zone_ring_ratio: float = 1.25
    cut_elongation: float = 1.5625
    closed_end_extension: bool = True
    open_end_trim: bool = True
    junction_fit_nodes: int = 4
    junction_point: str = "tubes"
    chain_ring_ratio: float = 1.5
    reattach_length: float = 3.0
    reattach_wall: float = 0.75
    cycle_inside: float = 2.0

    def __post_init__(self):
        check_range("voxels_per_radius", self.voxels_per_radius, 1.0)
        check_int("max_voxels", self.max_voxels, 1000)
        check_range("prune_terminal", self.prune_terminal, 0.0)
        check_range("prune_internal", self.prune_internal, 0.0)
        check_range("spacing", self.spacing, 0.0, lo_open=True)
        check_range("dense_spacing", self.dense_spacing, 0.0, lo_open=True)
        check_range("dense_zone", self.dense_zone, 0.0)
        check_range("radius_change", self.radius_change, 0.0, lo_open=True)
        check_range("smoothing", self.smoothing, 0.0)
        check_int("ring_points", self.ring_points, 8)
        check_range("outlier_mad", self.outlier_mad, 0.0, lo_open=True)
        check_range("outlier_floor", self.outlier_floor, 0.0)
        check_int("refine_iterations", self.refine_iterations, 0)
        check_range("open_end_snap", self.open_end_snap, 0.0)
        check_range("zone_ring_ratio", self.zone_ring_ratio, 1.0)
        check_range("cut_elongation", self.cut_elongation, 0.0)
        check_int("junction_fit_nodes", self.junction_fit_nodes, 2)
        if self.chain_ring_ratio != 0:
            check_range("chain_ring_ratio (0 or more than 1)", self.chain_ring_ratio, 1.0, lo_open=True)
        check_range("reattach_length", self.reattach_length, 0.0)
        check_range("reattach_wall", self.reattach_wall, 0.0)
        check_range("cycle_inside", self.cycle_inside, 0.0)
        if self.junction_point not in JUNCTION_POINTS:
            raise SynVAInputError(f"junction_point must be one of {JUNCTION_POINTS}, got {self.junction_point!r}")


# ---- the whole pipeline ---------------------------------------------------------------------------

def from_mesh(mesh, params: ExtractParams | None = None, *, name: str = "mesh", piece: int = 0) -> VesselTree:
    """The spline tree of a vessel surface.

    Parameters
    ----------
    mesh : trimesh.Trimesh, (vertices, faces) or path
        Closed or open (open ends are capped for voxelisation). Only one connected piece is used:
        the largest, or the one ``piece`` names.
    params : ExtractParams, optional
    name : str
        Used in messages and stored as ``meta["source"]``.
    piece : int
        Which connected piece, by decreasing face count (0: the largest). A whole vessel model is
        several pieces (IntrA's complete models: 1 to 4 with at least 5 % of the largest one's
        faces, AN171's second 78 % of its first); :func:`synva_lite.trees.vessel_pieces` lists
        them, and ``synva trees extract --pieces all`` extracts each.

    Returns
    -------
    VesselTree
        ``meta`` holds the pitch, pruning counts, the circle-ring count, per-stage ``timings``, the
        ``piece`` used, the surface's number of ``pieces`` and ``piece_share``, the piece's share of
        the surface's faces (below 1 when the other pieces were left out).

    Raises
    ------
    TreeExtractionError
        With the reason, when the surface cannot be converted.
    """
    params = ExtractParams() if params is None else params
    if not isinstance(params, ExtractParams):
        raise SynVAInputError(f"params must be an ExtractParams, got {type(params).__name__}")
    timings: dict = {}
    t0 = time.perf_counter()
    v, f, removed, name = prepared_surface(mesh, name)
    v, f, sizes = ranked_piece(v, f, piece, arg="piece", name=name)
    v = v * (scale := unit_scale(v))  # exact (a power of two); 1 for millimetre-sized vessels
    surface = trimesh.Trimesh(v, f, process=False)
    closed = capped(v, f)
    openings = openings_of(v, f, 2.0 * abs(closed.volume) / closed.area)
    if not closed.is_watertight:
        raise TreeExtractionError(f"{name}: not watertight after capping its {len(openings)} openings")
    pitch, r_min = voxel_pitch(closed, openings, params, name)
    timings["prepare"] = time.perf_counter() - t0

    t = time.perf_counter()
    grid = inside_voxels(closed, pitch)
    timings["voxelise"] = time.perf_counter() - t
    t = time.perf_counter()
    skel = skeleton_graph(grid)
    timings["skeleton"] = time.perf_counter() - t
    if len(skel.points) < 3:
        raise TreeExtractionError(f"{name}: the skeleton has {len(skel.points)} voxels (pitch {pitch:.3g} too coarse?)")

    t = time.perf_counter()
    report: dict = {}
    bg = prune_skeleton(skel, params, report, surface=(closed.vertices, closed.faces))
    deg = bg.degree()
    node_pos = np.array([skel.points[vox].mean(axis=0) for vox in bg.node_voxels])
    node_r = np.array([skel.radius[vox].max() for vox in bg.node_voxels])
    # contract short junction-to-junction branches (union-find over event nodes)
    uf = list(range(len(node_pos)))

    def find(i):
        while uf[i] != i:
            uf[i] = uf[uf[i]]
            i = uf[i]
        return i

    branches = []
    for a, b, path in bg.branches:
        L = path_length(skel.points[path])
        if deg[a] >= 3 and deg[b] >= 3 and L < params.prune_internal * max(node_r[a], node_r[b]):
            uf[find(a)] = find(b)
            report["junctions_merged"] = report.get("junctions_merged", 0) + 1
        else:
            branches.append((a, b, path))
    roots = sorted({find(i) for i in range(len(node_pos))})
    for rt in roots:
        members = [i for i in range(len(node_pos)) if find(i) == rt]
        node_pos[rt] = node_pos[members].mean(axis=0)
    branches = [(find(a), find(b), p) for a, b, p in branches]
    if not branches:
        raise TreeExtractionError(f"{name}: the skeleton reduced to a single point (a blob, not a vessel)")
    deg2 = np.zeros(len(node_pos), int)
    for a, b, _ in branches:
        deg2[a] += 1
        deg2[b] += 1
    if params.open_end_trim:
        branches = trim_open_ends(branches, node_pos, node_r, deg2, openings, skel, params, report)
    timings["graph"] = time.perf_counter() - t

    # nodes: event nodes first, then the interior nodes of each branch
    t = time.perf_counter()
    positions = [node_pos[i] for i in range(len(node_pos))]
    radius = [float(node_r[i]) for i in range(len(node_pos))]
    kind = ["junction" if deg2[i] >= 3 else "end" for i in range(len(node_pos))]
    tangent = [None] * len(node_pos)
    edges = []
    chains = []
    used_nodes = set()
    for a, b, path in branches:
        used_nodes.update((a, b))
        pts = skel.points[path].copy()
        pts[0], pts[-1] = node_pos[a], node_pos[b]
        rr = skel.radius[path]
        sig = params.smoothing * float(np.median(rr)) / pitch
        if sig > 0 and len(pts) > 4:
            sm = gaussian_filter1d(pts, sig, axis=0, mode="nearest")
            w = np.clip(np.minimum(np.arange(len(pts)), np.arange(len(pts))[::-1]) / max(sig, 1e-9), 0, 1)[:, None]
            pts = w * sm + (1 - w) * pts
            rr = gaussian_filter1d(rr, sig, mode="nearest")
        s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))]
        q = resample_branch(pts, rr, params, deg2[a] >= 3, deg2[b] >= 3)
        qp = np.stack([np.interp(q, s, pts[:, d]) for d in range(3)], axis=1)
        qr = np.interp(q, s, rr)
        ids = [a]
        for j in range(1, len(q) - 1):
            positions.append(qp[j])
            radius.append(float(qr[j]))
            kind.append("chain")
            tangent.append(None)
            ids.append(len(positions) - 1)
        ids.append(b)
        edges.extend(zip(ids[:-1], ids[1:]))
        # the junction zone: nodes within dense_zone radii (by arc length) of a junction
        zone = np.array([(deg2[a] >= 3 and q[k] < params.dense_zone * node_r[a])
                         or (deg2[b] >= 3 and q[-1] - q[k] < params.dense_zone * node_r[b]) for k in range(len(q))])
        chains.append((a, b, ids, q, zone))
        for k, i in enumerate(ids):  # end tangents point along the branch away from the node
            if tangent[i] is None or kind[i] == "end":
                nb = ids[1] if k == 0 else ids[-2] if k == len(ids) - 1 else None
                if nb is not None and kind[i] == "end":
                    tangent[i] = positions[i] - positions[nb]
    positions = np.asarray(positions, float)
    ring_override = {}
    extensions = {}  # old end node -> [it, the nodes added, the new end]

    def extend(i, target, r_target, end_tangent):
        """Chain nodes from end node ``i`` to a new end node at ``target``; returns the new end."""
        nonlocal positions
        gap = target - positions[i]
        nstep = int(np.floor(float(np.linalg.norm(gap)) / (params.spacing * r_target)))
        chain = [i]
        for k in range(1, nstep + 2):
            fr = k / (nstep + 1)
            positions = np.vstack([positions, positions[i] + fr * gap])
            radius.append(float((1 - fr) * radius[i] + fr * r_target))
            kind.append("chain" if k <= nstep else "end")
            tangent.append(None if k <= nstep else end_tangent)
            chain.append(len(positions) - 1)
        edges.extend(zip(chain[:-1], chain[1:]))
        kind[i] = "chain"  # the old end becomes a chain node
        extensions[i] = chain
        return chain[-1]

    # open ends: extend an end node to a nearby opening's centre, whose ring is the opening's loop
    for o in openings:
        ends = [i for i in range(len(node_pos)) if kind[i] == "end" and i in used_nodes]
        if not ends:
            break
        d = np.array([np.linalg.norm(positions[i] - o["center"]) for i in ends])
        i = ends[int(np.argmin(d))]
        if d.min() <= params.open_end_snap * max(radius[i], o["radius"]):
            ring_override[extend(i, o["center"], o["radius"], o["normal"])] = o["points"]
            report["openings_joined"] = report.get("openings_joined", 0) + 1
    # closed ends: the skeleton stops short of a rounded end; the end node goes to one end radius
    # before the wall that a ray along the end tangent meets (the centre of a hemispherical cap)
    if params.closed_end_extension:
        from trimesh.ray.ray_triangle import RayMeshIntersector  # numpy, deterministic (not embree)

        caster = None
        for i in [i for i in range(len(node_pos)) if kind[i] == "end" and i in used_nodes]:
            tt = unit_or_none(np.asarray(tangent[i], float))
            caster = caster or RayMeshIntersector(closed)
            loc, _, _ = caster.intersects_location(positions[i][None], tt[None], multiple_hits=False)
            if not len(loc):
                continue
            nb = next(b if a == i else a for a, b in edges if i in (a, b))
            r_end = max(radius[i], radius[nb])  # the distance transform shrinks towards the tip
            gap = float(np.linalg.norm(loc[0] - positions[i])) - r_end
            if gap > 0.25 * r_end:
                extend(i, positions[i] + gap * tt, r_end, tt)
                report["closed_ends_extended"] = report.get("closed_ends_extended", 0) + 1
    n = len(positions)
    nbrs = [[] for _ in range(n)]
    for a, b in edges:
        nbrs[a].append(b)
        nbrs[b].append(a)
    keep = np.array([len(nb) > 0 for nb in nbrs])
    timings["nodes"] = time.perf_counter() - t

    t = time.perf_counter()  # cross-sections, with re-centring
    kd = FaceIndex(surface)
    radius = np.asarray(radius)
    rings = [None] * n
    circle = 0

    def node_tangent(i):
        nb = nbrs[i]
        if kind[i] == "end" and tangent[i] is not None:
            tt = np.asarray(tangent[i], float)
        elif len(nb) == 2:
            tt = positions[nb[0]] - positions[nb[1]]
            # orient consistently along the chain (either direction is the same plane)
        elif len(nb) == 1:
            tt = positions[i] - positions[nb[0]]
        else:  # junction: the widest neighbour's direction
            w = max(nb, key=lambda j: (radius[j], -j))
            tt = positions[w] - positions[i]
        nrm = np.linalg.norm(tt)
        return tt / nrm if nrm > 0 else np.array([0.0, 0.0, 1.0])

    in_zone = np.zeros(n, bool)
    for _, _, ids, _, zone in chains:
        in_zone[np.asarray(ids)[1:-1][zone[1:-1]]] = True

    def cut(i, strict):
        tt = node_tangent(i)
        c = cross_section(surface, kd, positions[i], tt, radius[i], params)
        if c is None:
            return None, None
        ctr, area = area_centroid(c, tt)
        r_eq = np.sqrt(area / np.pi)
        lo, hi = (0.6, 1.5) if strict else (0.5, 2.0)
        off = np.linalg.norm(ctr - positions[i]) > (0.5 if strict else 1.0) * radius[i]
        elongated = 0 < params.cut_elongation * r_eq < np.linalg.norm(c - ctr, axis=1).max()  # a sibling's lumen
        if off or elongated or not (lo * radius[i] <= r_eq <= hi * radius[i] + 2 * pitch):
            return None, None
        return c, ctr

    for _ in range(params.refine_iterations):  # re-centre the nodes outside junction zones
        new_pos = positions.copy()
        for i in range(n):
            if keep[i] and kind[i] == "chain" and not in_zone[i]:
                _, ctr = cut(i, False)
                if ctr is not None:
                    new_pos[i] = ctr
        positions = new_pos
    # bifurcation points and the junction-zone nodes from the branches' reliable nodes
    tube_r = fit_junctions(positions, chains, deg2, radius, params.junction_fit_nodes, report,
                           point=params.junction_point, vertices=v)
    for i in range(n):
        if keep[i] and kind[i] != "junction" and i not in ring_override:
            c, _ = cut(i, bool(in_zone[i]))
            if c is not None:
                rings[i] = c
    for i, pts in ring_override.items():
        rings[i] = resample_closed(pts, params.ring_points)
    # next to a junction the plane cuts the merged lumen of two branches, and the distance transform
    # there measures the junction's inscribed ball: both overstate the branch. A junction-zone node is
    # held to the radius of its branch's first reliable ring (outside the zone), a junction to its
    # widest branch's
    ref_r = {}
    for a, b, ids, q, zone in chains:
        for end, seq, zs in ((a, ids, zone), (b, ids[::-1], zone[::-1])):
            rel = [k for k in range(1, len(seq) - 1) if not zs[k]]
            if deg2[end] < 3 or not rel or rings[seq[rel[0]]] is None:
                continue
            r_rel = float(np.sqrt(area_centroid(rings[seq[rel[0]]], node_tangent(seq[rel[0]]))[1] / np.pi))
            ref_r[end] = max(ref_r.get(end, 0.0), r_rel)
            for k in range(1, rel[0]):
                ref_r.setdefault(seq[k], r_rel)
    for i, r_ref in ref_r.items():
        if rings[i] is not None and kind[i] != "junction" and i not in ring_override:
            # a cut that also takes in the sibling's lumen: too large, off the node, or elongated
            if not ring_agrees(rings[i], node_tangent(i), positions[i], r_ref, params.zone_ring_ratio):
                rings[i] = None
                report["zone_rings_replaced"] = report.get("zone_rings_replaced", 0) + 1
    chain_ref = chain_consistency(chains, extensions, rings, kind, keep, ring_override, node_tangent, params, report,
                                   lambda i, r0: cross_section(surface, kd, positions[i], node_tangent(i), r0, params),
                                   positions)
    for i in range(n):
        if keep[i] and rings[i] is None:
            r_c = radius[i]
            if i in chain_ref:  # a chain ring off its neighbours: their median radius
                r_c = chain_ref[i]
            elif i in tube_r:  # a zone node placed by the tube fit: its radius there
                r_c = tube_r[i]
            elif i in ref_r and kind[i] == "junction":  # the inscribed ball overstates every branch
                r_c = ref_r[i]
            elif i in ref_r:  # the distance-transform radius, held within zone_ring_ratio of the branch's
                r_c = float(np.clip(r_c, ref_r[i] / params.zone_ring_ratio, ref_r[i] * params.zone_ring_ratio))
            rings[i] = circle_ring(positions[i], node_tangent(i), r_c, params.ring_points)
            circle += 1
    timings["sections"] = time.perf_counter() - t

    t = time.perf_counter()
    idx = np.flatnonzero(keep)
    remap = -np.ones(n, int)
    remap[idx] = np.arange(len(idx))
    e = np.array([(remap[a], remap[b]) for a, b in edges])
    e = np.unique(np.sort(e[e[:, 0] != e[:, 1]], axis=1), axis=0)
    if len(e) != len(idx) - 1:  # a parallel pair of short branches left a cycle: keep the shortest tree
        import networkx as nx

        G = nx.Graph()
        G.add_nodes_from(range(len(idx)))
        G.add_weighted_edges_from((int(a), int(b), float(np.linalg.norm(positions[idx[a]] - positions[idx[b]])))
                                  for a, b in e)
        if not nx.is_connected(G):
            raise TreeExtractionError(f"{name}: the centerline graph fell apart into pieces")
        e = np.array(sorted(nx.minimum_spanning_tree(G).edges()))
        report["cycles_broken"] = report.get("cycles_broken", 0) + 1
    meta = {"source": name, "extractor": "voxel skeleton", "repair_removed_faces": removed,
            "pitch": float(pitch), "r_min_estimate": float(r_min),
            "voxels": int(grid.inside.size), "openings": len(openings), "circle_rings": circle,
            "piece": int(piece), "pieces": int(len(sizes)),
            "piece_share": round(float(sizes[piece] / sizes.sum()), 4), **report}
    try:
        tree = tree_from_graph(positions[idx], e, [rings[i] for i in idx], meta=meta)
    except SynVAInputError as exc:
        raise TreeExtractionError(f"{name}: {exc}") from None
    timings["tree"] = time.perf_counter() - t
    timings["total"] = time.perf_counter() - t0
    tree.meta["timings"] = {k: round(float(x), 4) for k, x in timings.items()}
    problems = tree.validate()
    if problems:
        raise TreeExtractionError(f"{name}: invalid tree: " + "; ".join(problems))
    tree.meta.update(tree.counts())  # nodes, bifurcations, ends: read from the returned tree, not the skeleton
    t = time.perf_counter()
    tree.meta["coverage"] = round(surface_coverage(tree, v, f, within=COVERAGE_WITHIN)["share"], 4)
    tree.meta["timings"]["coverage"] = round(time.perf_counter() - t, 4)
    return tree if scale == 1.0 else tree.scaled(1.0 / scale, meta={"unit_scale": scale})  # input units, exactly


__all__ = ["from_mesh", "ExtractParams", "TreeExtractionError"]
