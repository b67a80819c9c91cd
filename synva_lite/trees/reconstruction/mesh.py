"""Spline tree to surface (paper, Appendix "SynVA-V1", mesh reconstruction): five stages.

1. **Rings**: each node's ring is sampled at ``ring_points`` (64) points. (Linear blends between two
   rings lie inside the hull of the pair, so the paper's arc-length interpolation of rings adds
   nothing to a hull sweep.)
2. **Per-segment surfaces**: the convex hull of each edge's two rings; an edge that leaves a
   bifurcation starts with the child's own ring shape moved to the bifurcation point, so no end cap
   of another branch sits inside it (:func:`ring_pairs`). The paper fits a screened-Poisson surface
   per segment instead; a loft through the rings self-intersected where consecutive rings tilt,
   convex pieces cannot, and their union is closed by construction.
3. **Boolean union** of the pieces (manifold3d, :func:`synva_lite.geometry.boolean.hull_sweep`)
   with a convex filler per bifurcation (:func:`junction_hulls`, ``junction_fillers``): the edge
   hulls alone leave the crotch between the branches under-filled (and sometimes a small tunnel),
   and the fillers halved the round-trip Hausdorff distance there (``benchmarks/bench_trees.py``).
   The union is then remeshed isotropically (``union_remesh_iterations``): the hulls' long
   facets make Laplacian smoothing drift by up to a radius, where the paper smooths the regular
   meshes of its per-segment Poisson surfaces.
4. **Local smoothing**: Laplacian then Taubin smoothing of the vertices within ``smooth_radii`` (3)
   local radii of each bifurcation, which rounds the union's creases. The Laplacian pass is the
   HC variant (Vollmer, Mencl and Mueller 1999, ``trimesh.smoothing.filter_humphrey``), which pulls
   each vertex back towards where it was and so does not shrink a thin branch; Taubin's pass does
   not shrink either.
5. **Global pass**: screened Poisson reconstruction (pymeshlab) from the smoothed surface's points
   and normals, then isotropic remeshing (P1's remesher, see ``MeshParams.edge_length``); if the
   Poisson surface is not a closed genus-0 piece, the union is remeshed instead
   (``report["poisson"]`` says which). If neither is, stages 3b to 5 are retried from the same
   union with other iteration counts of its remeshing (``retry_union_remesh``,
   ``report["retries"]``), except for a tree whose branches touch; if none of those gives a
   full-depth surface, the Poisson pass is retried at coarser depths on each of them in turn
   (``coarser_poisson``, ``report["poisson_depth"]``), which close a handle of the union; such a
   surface is kept only if it still holds every node of the tree (``coarser_tolerance``). Full
   depth comes first because each coarser try costs a Poisson pass and a remeshing: IntrA
   AN203-19, whose first two remeshings of the union fail, took 17 s when each of them went
   through its coarser depths before the next remeshing was tried, 9.9 s now. The surface kept
   differs only where a coarser depth of an earlier remeshing was kept before (of the 151 IntrA
   segments AN208-15: depth 8 after two iterations instead of depth 7 after one, median 0.031
   local radii from the scan either way, mean 0.075 against 0.073).

With ``cut_ends=True`` every open end (leaves and the root) is cut flat ``cut_offset`` radii before
the end node, as P1 cuts its openings, so the result can go into the ostium strategies, sac
synthesis and stitching.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import trimesh

from ...errors import SynVAGenerationError, SynVAInputError, check_int, check_range
from ..representation.rings import ring_points
from ..representation.tree import VesselTree


@dataclass(frozen=True)
class MeshParams:
    """Settings of :func:`to_mesh`.

    Attributes
    ----------
    ring_points : int
        Points per ring (the paper: 64).
    smooth_radii : float
        Radius of the smoothing balls around bifurcations, in local radii (paper: 3).
    laplacian_iterations, taubin_iterations : int
        Smoothing passes inside those balls (HC Laplacian, then Taubin).
    poisson_depth : int
        Octree depth of the global screened-Poisson pass (0 switches the pass off).
    poisson_cell : float
        When positive, the Poisson pass uses the smallest octree depth, up to ``poisson_depth``,
        whose cell (1.1 times the union's largest extent over ``2**depth``, pymeshlab's box) is at
        most this many reference radii wide; 0: always ``poisson_depth``. Depth 8 gives cells of
        0.05 to 0.16 reference radii on most V1 trees, far finer than the final edges (0.3): on 25
        of them, depth 7 moved the surface by 0.06 to 0.63 smallest radii at most and 0.005 to 0.07
        on average (:data:`synva_lite.v1.generator.FAIL_FAST` uses 0.25).
    poisson_full_depth : int
        The depth up to which the Poisson octree is complete (pymeshlab's ``fulldepth``; its default
        5). The complete levels cost 0.36 s of a depth-6 pass's 0.6 s on a V1 tree (3: 0.24 s in
        all); 4 moved the surface by about 0.001 smallest radii at the 95th percentile (the levels
        only matter far from the points). With 3 and ``poisson_cell`` 0.25 together, 40 V1 trees
        moved by 0.21 radii at most (:data:`synva_lite.v1.generator.FAIL_FAST`).
    edge_length : float
        Target edge length of the final remeshing, as a fraction (0.3) of the reference radius
        ``max(smallest node radius, a quarter of the largest)``.
    cut_offset : float
        Open ends are cut this many end radii before the end node (only with ``cut_ends``).
    junction_fillers : bool
        Add the convex filler of every bifurcation to the union (False: only where the edge hulls
        leave a tunnel).
    union_remesh_iterations : int
        Iterations of the isotropic remeshing of the union before the local smoothing (0: none).
        One is enough to give the smoothing and the Poisson pass regular triangles: against three
        (the final remeshing's number), the largest procedural trees reconstruct in 7 to 8 s
        instead of 10 to 12.7 s, the round trip's mean distance grows by about 0.002 local radii
        (``benchmarks/bench_trees.py``; the design notes with their measurements are in docs/guide/trees_design.md).
    retry_union_remesh : tuple of int
        When the surface fails (not one closed genus-0 piece that holds the tree, coarser depths
        included), retry the stages after the union with these iteration counts of its remeshing:
        another triangulation of the same union gives another Poisson surface, and whether a
        borderline case closes is chaotic in it (IntrA AN142-17 closes after 2 iterations, not
        after 1 or 3; AN203-19 after 3, not 1 or 2). Skipped for trees with branch contacts
        (:func:`synva_lite.trees.branch_contacts`), whose union has a real handle. ``()``: no retry.
    coarser_poisson : int
        When neither the Poisson surface nor the remeshed union is one closed genus-0 piece for any
        remeshing of the union (the union has a handle, typically where two branches touch or
        junctions crowd), retry the Poisson pass at up to this many coarser octree depths
        (``poisson_depth - 1``, ...) on each remeshing in turn, which close a handle thinner than
        their cells; 0 raises at once.
    coarser_tolerance : float
        A coarser surface is kept only if every node of the tree lies inside it or at most this many
        of its radii outside: a cell wider than a thin branch can drop the branch (IntrA AN188-8 at
        depth 6 left nodes 7 radii outside; the retried surfaces kept on AN121-9, AN32-8 and
        AN190-9, with their trees from before the open-end cut, have no node more than 0.3 radii out).
    """

    ring_points: int = 64
    smooth_radii: float = 3.0
    laplacian_iterations: int = 3
    taubin_iterations: int = 10
    poisson_depth: int = 8
    poisson_cell: float = 0.0
    poisson_full_depth: int = 5
    edge_length: float = 0.3
    cut_offset: float = 0.0
    junction_fillers: bool = True
    union_remesh_iterations: int = 1
    retry_union_remesh: tuple = (2, 3)
    coarser_poisson: int = 2
    coarser_tolerance: float = 0.5

    def __post_init__(self):
        check_int("ring_points", self.ring_points, 8)
        check_range("smooth_radii", self.smooth_radii, 0.0)
        check_int("laplacian_iterations", self.laplacian_iterations, 0)
        check_int("taubin_iterations", self.taubin_iterations, 0)
        check_int("union_remesh_iterations", self.union_remesh_iterations, 0)
        if not isinstance(self.retry_union_remesh, tuple):
            raise SynVAInputError("retry_union_remesh must be a tuple of iteration counts, "
                                  f"got {type(self.retry_union_remesh).__name__}")
        for i in self.retry_union_remesh:
            check_int("retry_union_remesh", i, 0)
        check_int("poisson_depth", self.poisson_depth, 0, 12)
        check_range("poisson_cell", self.poisson_cell, 0.0)
        check_int("poisson_full_depth", self.poisson_full_depth, 1, 12)
        check_range("edge_length", self.edge_length, 0.0, lo_open=True)
        check_range("cut_offset", self.cut_offset, 0.0)
        check_int("coarser_poisson", self.coarser_poisson, 0)
        check_range("coarser_tolerance", self.coarser_tolerance, 0.0)


def ring_pairs(tree: VesselTree, params: MeshParams | None = None) -> list:
    """Stage 1: the 64-point rings of every edge's two ends, absolute coordinates.

    An edge leaving a bifurcation (:attr:`VesselTree.bifurcating`) starts with the child's own ring
    shape moved to that node, so each branch reaches into the bifurcation with its own cross-section
    and no cap of another branch sits inside it. Other edges, including those leaving a root in the
    middle of a vessel, run between their two nodes' rings (a root next to a bifurcation took the
    bifurcation's wide ring onto the thinner branch: 0.32 radii of extra surface on P1 seed 1).
    Zero-length edges (binarisation copies) are skipped.

    Parameters
    ----------
    tree : VesselTree
    params : MeshParams, optional

    Returns
    -------
    list of ((p, 3), (p, 3)) float
        The two rings of each edge.
    """
    params = MeshParams() if params is None else params
    pos = tree.position
    rings = [ring_points(c, t, params.ring_points) for c, t in zip(tree.control, tree.knots)]
    bif = tree.bifurcating
    pairs = []
    for c in range(1, len(tree)):
        p = tree.parent[c]
        if np.linalg.norm(pos[c] - pos[p]) <= 1e-9:
            continue
        start = rings[c] if bif[p] else rings[p]
        pairs.append((start + pos[p], rings[c] + pos[c]))
    if not pairs:
        raise SynVAInputError("tree: no edge of positive length to mesh")
    return pairs


def junction_hulls(tree: VesselTree, params: MeshParams | None = None) -> list:
    """Per bifurcation (:meth:`VesselTree.junctions`), its ring with the rings of the nodes next to it
    as one point set (the convex filler :func:`to_mesh` adds).

    Parameters
    ----------
    tree : VesselTree
    params : MeshParams, optional

    Returns
    -------
    list of ((p, 3), (q, 3)) float
        Per bifurcation: its own ring, and its neighbours' rings stacked.
    """
    params = MeshParams() if params is None else params
    out = []
    for j, nb in tree.junctions():
        pts = [ring_points(tree.control[i], tree.knots[i], params.ring_points) + tree.position[i] for i in [j, *nb]]
        out.append((np.vstack(pts[:1]), np.vstack(pts[1:])))
    return out


def to_mesh(tree: VesselTree, params: MeshParams | None = None, *, cut_ends: bool = False,
            report: dict | None = None) -> trimesh.Trimesh:
    """Reconstruct a vessel surface from a spline tree (see the module docstring).

    Parameters
    ----------
    tree : VesselTree
    params : MeshParams, optional
    cut_ends : bool
        Cut every open end flat (one boundary loop per end); otherwise the surface is closed.
    report : dict, optional
        Receives per-stage ``timings``, whether the Poisson pass was used (``poisson``) and at which
        octree depth (``poisson_depth``, 0 for the remeshed union), the union's remeshing iterations
        that gave the surface (``union_remesh_iterations``) and the failed tries before it, in the
        order they were made (``retries``: each remeshing of the union at full depth, then their
        coarser depths; absent when the first one held).

    Returns
    -------
    trimesh.Trimesh
        One outward-oriented manifold piece; closed unless ``cut_ends``.

    Raises
    ------
    SynVAGenerationError
        When the union or the remeshing does not give one closed piece.
    """
    params = MeshParams() if params is None else params
    if not isinstance(tree, VesselTree):
        raise SynVAInputError(f"tree must be a VesselTree, got {type(tree).__name__}")
    problems = tree.validate()
    if problems:
        raise SynVAInputError("tree is invalid: " + "; ".join(problems))
    rep = {} if report is None else report
    timings = rep.setdefault("timings", {})
    t = time.perf_counter()
    pairs = ring_pairs(tree, params)
    timings["rings"] = time.perf_counter() - t
    t = time.perf_counter()
    mesh = _union(tree, pairs, params, rep)
    timings["union"] = time.perf_counter() - t
    tries = [params.union_remesh_iterations]
    tries += [i for i in params.retry_union_remesh if i not in tries]
    # full depth first: the depth-``poisson_depth`` surface of each remeshing of the union, then
    # the coarser depths of each (every coarser try costs a Poisson pass and a finishing remesh)
    smoothed, failed, kept, contacts = [], [], None, None
    for k, iterations in enumerate(tries):
        if k == 1 and (contacts := _contacts(tree)):
            break  # a tree whose branches touch has a real handle: another remeshing cannot close it
        s = _smoothed_union(tree, mesh, iterations, params, rep)
        final, bad = _full_depth_surface(tree, s, params, rep)
        if not bad:
            kept = iterations
            break
        smoothed.append((iterations, s, bad))
        failed.append(f"union remeshed {iterations}x: " + "; ".join(bad))
    for iterations, s, bad in smoothed if kept is None else ():
        final, bad = _coarser_surface(tree, s, params, rep, bad)
        if not bad:
            kept = iterations
            break
        failed.append(f"union remeshed {iterations}x, coarser depths: " + "; ".join(bad))
    if kept is None:
        contacts = _contacts(tree) if contacts is None else contacts
        why = (f" (the tree has {contacts} branch contacts, trees.branch_contacts: vessels that touch, whose "
               "union has a real handle)") if contacts else ""
        # every try, in order: the last alone hid the cause (a whole IntrA model with 10 branch
        # contacts read "1657 tree nodes outside the surface", the coarser depth's problem)
        raise SynVAGenerationError("tree reconstruction is not one closed genus-0 surface that holds the tree: "
                                   + "; ".join(failed) + why)
    rep["union_remesh_iterations"] = kept
    if failed:
        rep["retries"] = failed
    if cut_ends:
        t = time.perf_counter()
        final = _cut_ends(final, tree, params)
        timings["cut_ends"] = time.perf_counter() - t
    return final


def _contacts(tree: VesselTree) -> int:
    from ..representation.features import branch_contacts

    return int(len(branch_contacts(tree)))


def _clock(rep: dict, stage: str, t: float) -> None:
    timings = rep.setdefault("timings", {})
    timings[stage] = timings.get(stage, 0.0) + time.perf_counter() - t


def _reference_radius(tree: VesselTree) -> float:
    radii = tree.radii
    return float(max(np.min(radii), 0.25 * np.max(radii)))


def _smoothed_union(tree: VesselTree, mesh: trimesh.Trimesh, iterations: int, params: MeshParams,
                    rep: dict) -> trimesh.Trimesh:
    """Stages 3b and 4 from the union: its remeshing (``iterations``) and the local smoothing
    (a new mesh; the union is left as it is). Per-stage timings add up over the retries."""
    from ...geometry.noise import taubin
    from ...geometry.remesh import RemeshParams, isotropic_remesh

    radii = tree.radii
    if not iterations:
        mesh = mesh.copy()  # the smoothing below works in place; a retry starts from the union
    else:
        t = time.perf_counter()
        mesh = isotropic_remesh(mesh, params.edge_length * _reference_radius(tree),
                                RemeshParams(iterations=iterations))
        _clock(rep, "union_remesh", t)
    t = time.perf_counter()
    bif = np.array([j for j, _ in tree.junctions()], np.int64)
    if len(bif) and (params.laplacian_iterations or params.taubin_iterations):
        from scipy.spatial import cKDTree

        d, k = cKDTree(tree.position[bif]).query(mesh.vertices)
        mask = d < params.smooth_radii * radii[bif][k]
        if params.laplacian_iterations:
            keep = np.asarray(mesh.vertices)[~mask].copy()
            # HC Laplacian: trimesh's filter_laplacian with its volume constraint rescaled the whole
            # mesh about its centre of mass, which moved the smoothed vertices far from the centre
            # sideways (procedural tree 12: a thin daughter under-filled by 0.38 of its radius)
            trimesh.smoothing.filter_humphrey(mesh, alpha=0.1, beta=0.5, iterations=params.laplacian_iterations)
            v = np.asarray(mesh.vertices).copy()
            v[~mask] = keep
            mesh.vertices = v
        taubin(mesh, iterations=params.taubin_iterations, mask=mask)
    _clock(rep, "smooth", t)
    return mesh


def _finish(surface: trimesh.Trimesh, tree: VesselTree, params: MeshParams) -> trimesh.Trimesh:
    """The final isotropic remeshing and cleaning."""
    from ...geometry.meshing import clean_mesh
    from ...geometry.remesh import RemeshParams, isotropic_remesh

    r_ref = _reference_radius(tree)
    return clean_mesh(isotropic_remesh(surface, params.edge_length * r_ref, RemeshParams()), merge_tol=1e-9 * r_ref)


def _full_depth_surface(tree: VesselTree, mesh: trimesh.Trimesh, params: MeshParams, rep: dict):
    """Stage 5 at full depth: the Poisson surface of the smoothed union or, when that is not one
    closed genus-0 piece, the union itself, remeshed. Returns (surface or None, problems)."""
    from ...geometry.meshing import euler_characteristic
    from ...geometry.meshing import check_closed_surface

    t = time.perf_counter()
    rep["poisson"], rep["poisson_depth"] = False, 0
    depth = _depth(tree, mesh, params)
    out = _poisson(mesh, depth, params.poisson_full_depth) if depth else None
    _clock(rep, "poisson", t)
    if out is None and mesh.is_watertight and euler_characteristic(mesh) != 2:
        # the remeshing keeps the topology of a closed surface (its collapses test the link
        # condition), so a union with a handle or a second piece is not remeshed for nothing (over
        # the 171 IntrA and procedural trees' smoothed unions, 1 to 3 remeshing iterations each, the
        # remeshing changed only the winding: procedural tree 11's, which it made consistent)
        return None, check_closed_surface(mesh)
    t = time.perf_counter()
    final = _finish(out if out is not None else mesh, tree, params)
    _clock(rep, "remesh", t)
    bad = check_closed_surface(final)
    if not bad and out is not None:
        rep["poisson"], rep["poisson_depth"] = True, depth
    return final, bad


def _depth(tree: VesselTree, mesh: trimesh.Trimesh, params: MeshParams) -> int:
    """The Poisson pass's full octree depth (``poisson_depth``, or less by ``poisson_cell``)."""
    if not params.poisson_depth or not params.poisson_cell:
        return params.poisson_depth
    cells = 1.1 * float(np.ptp(np.asarray(mesh.vertices), axis=0).max()) / (params.poisson_cell * _reference_radius(tree))
    return int(min(params.poisson_depth, max(1, np.ceil(np.log2(max(cells, 2.0))))))


# local radii by which the final remeshing may move the surface past a node, at most (a bound with
# a wide margin: the remesher keeps its vertices on the surface and its edges at 0.3 reference radii)
_REMESH_MARGIN = 0.5


def _coarser_surface(tree: VesselTree, mesh: trimesh.Trimesh, params: MeshParams, rep: dict, bad: list):
    """Stage 5 at the coarser depths (``coarser_poisson``): the first surface that is one closed
    genus-0 piece and holds the tree. Returns (surface or None, problems): the problems of the last
    depth tried, ``bad`` (those at full depth) when none was."""
    from ...geometry.meshing import check_closed_surface

    top = _depth(tree, mesh, params)
    if not top:
        return None, bad
    for depth in range(top - 1, max(top - 1 - params.coarser_poisson, 0), -1):
        t = time.perf_counter()
        out = _poisson(mesh, depth, params.poisson_full_depth)
        if out is not None:
            # a node far outside the raw surface stays outside the remeshed one (the remeshing
            # moves the surface by a small fraction of an edge): refused before the remeshing
            bad = _lost_nodes(out, tree, params.coarser_tolerance + _REMESH_MARGIN)
            if not bad:
                final = _finish(out, tree, params)
                bad = check_closed_surface(final) or _lost_nodes(final, tree, params.coarser_tolerance)
        _clock(rep, "coarser_poisson", t)
        if not bad:
            rep["poisson"], rep["poisson_depth"] = True, depth
            return final, bad
    return None, bad


def _union(tree: VesselTree, pairs: list, params: MeshParams, rep: dict) -> trimesh.Trimesh:
    """Stage 3: the union of the edge hulls (and the junction fillers), enclosed pockets filled.

    Overlapping pieces around a bifurcation can leave a small tunnel (three convex pieces that meet
    pairwise but not all together): the fillers close it. The convex pieces can also enclose a
    pocket between them (an inward-facing shell of the union, which would count as a second
    component): it is part of the vessel's solid and is filled (``hull_sweep(fill_voids=True)``).
    Measured on the 151 IntrA segments (``python benchmarks/bench_trees.py --p1 0 --trees 0 --intra
    --intra-mesh``): one of the 16 that did not re-mesh (ArteryObjAN215-6, two pockets) does now;
    the unions of the benchmark's P1 vessels and procedural trees have no pockets.
    """
    from ...geometry.boolean import hull_sweep
    from ...geometry.meshing import euler_characteristic

    fill = params.junction_fillers and bool(tree.bifurcating.any())
    mesh = hull_sweep(pairs + (junction_hulls(tree, params) if fill else []), fill_voids=True)
    if euler_characteristic(mesh) != 2 and not fill:
        mesh = hull_sweep(pairs + junction_hulls(tree, params), fill_voids=True)
        fill = True
    rep["junction_fillers"] = fill
    return mesh


def _lost_nodes(mesh: trimesh.Trimesh, tree: VesselTree, tolerance: float) -> list:
    """A problem (list of one message) when a node of the tree lies more than ``tolerance`` of its
    radii outside the closed surface (a branch the surface dropped); else an empty list."""
    from ...geometry.surface import signed_distance

    out = -signed_distance(tree.position, mesh) / tree.radii  # positive outside
    worst = int(np.argmax(out))
    if out[worst] > tolerance:
        return [f"{int((out > tolerance).sum())} tree nodes outside the surface (node {worst}: "
                f"{out[worst]:.1f} radii out)"]
    return []


def _poisson(mesh: trimesh.Trimesh, depth: int, full_depth: int):
    """Screened Poisson surface from the mesh's vertices and normals; None unless closed genus 0."""
    import pymeshlab

    from ...geometry.meshing import clean_mesh
    from ...geometry.meshing import check_closed_surface

    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(np.asarray(mesh.vertices, float), v_normals_matrix=np.asarray(mesh.vertex_normals)))
    # threads=1: with its default of 2 threads, pymeshlab 2025.7's screened Poisson gave different
    # surfaces for the same points in different processes (and left the remeshing after it
    # different too); one thread gives the same bytes everywhere
    ms.generate_surface_reconstruction_screened_poisson(depth=int(depth), fulldepth=int(full_depth), preclean=True,
                                                        threads=1)
    m = ms.current_mesh()
    from ...geometry.surface import largest_piece

    v, f = largest_piece(m.vertex_matrix(), m.face_matrix())
    out = clean_mesh(trimesh.Trimesh(v, f, process=False))
    if check_closed_surface(out):
        return None
    return out


def _cut_ends(mesh: trimesh.Trimesh, tree: VesselTree, params: MeshParams) -> trimesh.Trimesh:
    from ...geometry.cut import cut_plane

    leaves = [i for i in range(len(tree)) if tree.child_count[i] == 0]
    ends = list(leaves)
    if tree.child_count[0] == 1:
        ends.append(0)
    v, f = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    lab = np.zeros(len(v), np.int64)
    r = tree.radii
    for i in ends:
        nb = tree.parent[i] if i != 0 else 1
        t = tree.position[i] - tree.position[nb]
        t /= np.linalg.norm(t)
        origin = tree.position[i] - params.cut_offset * r[i] * t
        v, f, lab = cut_plane(v, f, lab, origin=origin, normal=t, local_center=tree.position[i],
                              local_radius=3.0 * r[i])
    return trimesh.Trimesh(v, f, process=False)


__all__ = ["to_mesh", "ring_pairs", "junction_hulls", "MeshParams"]
