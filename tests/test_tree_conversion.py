"""Vessel trees from and to surfaces: the voxel inside test, pinched boundary loops, extraction on
analytic tubes, P1 vessels, procedural trees and real IntrA segments, reconstruction, the CLI."""

from __future__ import annotations

import re

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from synva_lite import SynVAInputError, TreeExtractionError, generate_vessel
from synva_lite.geometry.proximity import closest_faces
from synva_lite.geometry.sdf import segment_distance
from synva_lite.geometry.skeleton import inside_voxels
from synva_lite.geometry.topology import boundary_loops
from synva_lite.procedural.tree import TreeParams, generate_tree
from synva_lite.trees import from_mesh, load_tree, to_mesh
from synva_lite.trees.reconstruction.mesh import MeshParams
from synva_lite.trees.extraction.extract import ExtractParams
from tree_builders import line, tube_tree


def _truth_error(tree, polylines, radii):
    """Per node: distance to the nearest true centerline in its radius, and the radius error."""
    best = np.full(len(tree), np.inf)
    r = np.zeros(len(tree))
    for p, rr in zip(polylines, radii):
        d = segment_distance(tree.position, p[:-1], p[1:]).min(axis=1)
        b = d < best
        best[b], r[b] = d[b], rr
    return best / r, np.abs(tree.radii - r) / r


def test_inside_voxels_agree_with_trimesh_contains():
    m = generate_vessel(seed=1).mesh
    g = inside_voxels(m, 0.25)
    rng = np.random.default_rng(0)
    ijk = np.column_stack([rng.integers(0, s, 4000) for s in g.inside.shape])
    want = m.contains(g.centers(ijk))
    got = g.inside[tuple(ijk.T)]
    assert want.sum() > 200  # the sample hits the inside
    assert (want == got).mean() > 0.999


def test_inside_voxels_are_exact_where_columns_run_through_edges_and_vertices():
    """A box from -1 to 1 at pitch 0.25 puts grid columns exactly on its side faces, its vertical
    edges, its corners and the diagonals of its triangulated top and bottom: the symbolically
    perturbed column (x + e, y + e**2) is inside for x, y in [-1, 1) and the crossing at the top face
    belongs to the voxel below it, so exactly 8 x 8 x 8 centres are inside, every time (embree's
    rays, used before, read 648 here, and on IntrA AN209-3 gave one voxel more in a quarter of the
    runs). Rotated by an arbitrary angle, a
    box rasterises like point-by-point ``contains``. An open surface is refused."""
    from synva_lite.geometry.skeleton import _orientation, column_crossings

    box = trimesh.creation.box(extents=(2.0, 2.0, 2.0))
    grids = [inside_voxels(box, 0.25) for _ in range(3)]
    assert all(g.inside.sum() == 512 for g in grids)
    assert all(np.array_equal(g.inside, grids[0].inside) for g in grids)
    ijk = np.argwhere(grids[0].inside)
    c = grids[0].centers(ijk)
    assert c[:, :2].min() == -1.0 and c[:, :2].max() == 0.75 and c[:, 2].min() == -0.75 and c[:, 2].max() == 1.0
    col, _ = column_crossings(box.vertices, box.faces, -1.5, -1.5, 0.25, 13, 13)
    assert (np.bincount(col, minlength=169) % 2 == 0).all()
    # the orientation sign is exact where float64 rounds the determinant to 0
    e = 2.0 ** -52
    a = np.array([1 + e]), np.array([1.0])
    b = np.array([1 + 2 * e]), np.array([1 + e])
    assert (a[0] * b[1] - a[1] * b[0])[0] == 0.0 and _orientation(a[0], a[1], b[0], b[1])[0] == 1
    assert _orientation(b[0], b[1], a[0], a[1])[0] == -1
    rot = box.copy()
    rot.apply_transform(trimesh.transformations.rotation_matrix(0.4, [1.0, 2.0, 3.0]))
    g = inside_voxels(rot, 0.1)
    want = rot.contains(g.centers(np.argwhere(np.ones(g.inside.shape, bool))))
    assert abs(int(g.inside.sum()) - 8000) < 300 and (want == g.inside.ravel()).mean() > 0.9999
    with pytest.raises(SynVAInputError, match="closed surface"):
        top = int(np.argmax(box.face_normals[:, 2]))  # a vertical side face would not change the parity
        inside_voxels(trimesh.Trimesh(box.vertices, np.delete(box.faces, top, axis=0)), 0.25)


def test_points_inside_is_exact_on_rays_through_edges_and_vertices_and_agrees_with_contains():
    """``points_inside`` (the sign of ``signed_distance``): points of the box from -1 to 1 on a
    0.25 grid, whose vertical rays run along its side faces, edges, corners and the diagonals of its
    triangulated top, are inside exactly where the perturbed ray (x + e, y + e**2) is: -1 <= x, y < 1
    and |z| < 1. On random points around a P1 vessel it agrees with ``trimesh.contains`` (embree)
    away from the surface, in chunks of any size."""
    from synva_lite.geometry.skeleton import points_inside
    from synva_lite.geometry.surface import signed_distance

    box = trimesh.creation.box(extents=(2.0, 2.0, 2.0))
    g = np.arange(-1.5, 1.51, 0.25)
    x, y, z = (a.ravel() for a in np.meshgrid(g, g, [-1.5, -0.5, 0.0, 0.5, 0.875, 1.5], indexing="ij"))
    p = np.column_stack([x, y, z])
    want = (x >= -1) & (x < 1) & (y >= -1) & (y < 1) & (np.abs(z) < 1)
    assert np.array_equal(points_inside(p, box.vertices, box.faces), want)
    m = generate_vessel(seed=0).mesh
    rng = np.random.default_rng(0)
    q = rng.uniform(m.bounds[0] - 0.2, m.bounds[1] + 0.2, (6000, 3))
    got = points_inside(q, m.vertices, m.faces)
    assert 300 < got.sum() < 5700 and np.array_equal(got, m.contains(q))
    assert np.array_equal(points_inside(q, m.vertices, m.faces, max_pairs=500), got)
    sd = signed_distance(q, m)
    assert np.array_equal(sd > 0, got) and np.allclose(np.abs(sd), trimesh.proximity.closest_point(m, q)[1])


def test_pinched_boundary_loops():
    # two triangles touching at vertex 0: a bowtie boundary
    f = np.array([[0, 1, 2], [0, 3, 4]])
    with pytest.raises(SynVAInputError, match="non-manifold boundary"):
        boundary_loops(f)
    loops = boundary_loops(f, pinched=True)
    assert sorted(len(x) for x in loops) == [3, 3]
    assert sorted(map(sorted, (x.tolist() for x in loops))) == [[0, 1, 2], [0, 3, 4]]


def test_cylinder_gives_one_straight_branch():
    m = trimesh.creation.cylinder(radius=1.0, height=12.0, sections=64)
    t = from_mesh(m)
    assert t.meta["bifurcations"] == 0
    inner = np.abs(t.position[:, 2]) < 4.0  # away from the flat ends
    assert inner.sum() >= 5
    np.testing.assert_allclose(t.position[inner, :2], 0.0, atol=0.05)
    np.testing.assert_allclose(t.radii[inner], 1.0, rtol=0.03)
    assert t.validate() == []


def test_a_blob_is_refused_with_a_reason():
    with pytest.raises(TreeExtractionError, match="blob|skeleton"):
        from_mesh(trimesh.creation.icosphere(subdivisions=3, radius=2.0))


@pytest.fixture(scope="module")
def p1_extracted():
    out = []
    for s in range(3):
        v = generate_vessel(seed=s)
        out.append((v, from_mesh(v.mesh)))
    return out


def test_p1_vessels_extract_within_tolerance(p1_extracted):
    for v, t in p1_extracted:
        cl = v.centerlines
        assert t.meta["bifurcations"] == 1
        err, rad = _truth_error(t, cl.points, cl.radii)
        far = np.min([np.linalg.norm(t.position - p[-1], axis=1) / r for p, r in zip(cl.points, cl.radii)], axis=0) > 1
        assert err[far].mean() < 0.1, err[far].mean()
        assert err[far].max() < 0.5, err[far].max()
        assert np.median(rad[far]) < 0.05
        assert sum(t.meta["timings"][k] for k in ("voxelise", "skeleton", "sections")) < 5.0


@pytest.mark.parametrize("fast", [False, True], ids=["default", "v1_fail_fast"])
def test_round_trip_mesh_tree_mesh(p1_extracted, fast):
    """The round trip holds the issue's targets with the default meshing and with V1's faster one
    (a Poisson octree no finer than a quarter reference radius a cell, complete to depth 3)."""
    from synva_lite.v1.generator import FAIL_FAST

    v, t = p1_extracted[0]
    rep = {}
    m = to_mesh(t, FAIL_FAST if fast else None, report=rep)
    assert m.is_watertight and m.is_winding_consistent and m.volume > 0
    assert rep["poisson"] is True
    # the cell rule: the coarsest depth whose cell is at most 0.25 reference radii, and no coarser
    if fast:
        ext = 1.1 * np.ptp(m.vertices, axis=0).max()
        r_ref = max(t.radii.min(), 0.25 * t.radii.max())
        d = rep["poisson_depth"]
        assert d < 8 and ext / 2 ** d <= 0.25 * r_ref * 1.05 and ext / 2 ** (d - 1) > 0.25 * r_ref * 0.95, d
    else:
        assert rep["poisson_depth"] == 8
    a = trimesh.sample.sample_surface(v.mesh, 8000, seed=0)[0]
    b = trimesh.sample.sample_surface(m, 8000, seed=0)[0]
    cl = v.centerlines
    P = np.concatenate(cl.points)
    R = np.concatenate([np.full(len(p), r) for p, r in zip(cl.points, cl.radii)])
    ends = [(p[-1], r) for p, r in zip(cl.points, cl.radii)]

    def rel(x, y):
        d = closest_faces(x, y.vertices, y.faces)[1]  # point to surface, exact
        r = R[cKDTree(P).query(x)[1]]
        keep = np.min([np.linalg.norm(x - e, axis=1) / re for e, re in ends], axis=0) > 1.5
        return (d / r)[keep]

    e = np.r_[rel(a, m), rel(b, v.mesh)]
    # the targets (5 % and 30 % of the local radius); measured 0.023 and 0.23
    assert e.mean() < 0.05, e.mean()
    assert e.max() < 0.3, e.max()


def test_cut_ends_gives_one_opening_per_end(p1_extracted):
    _, t = p1_extracted[1]
    m = to_mesh(t, MeshParams(poisson_depth=0), cut_ends=True)
    ends = int((t.child_count == 0).sum()) + int(t.child_count[0] == 1)
    assert len(boundary_loops(m.faces)) == ends


def test_procedural_trees_are_deterministic_and_extract_exactly():
    p = TreeParams(generations=(2, 3))
    a, b = generate_tree(5, p), generate_tree(5, p)
    np.testing.assert_array_equal(a.mesh.vertices, b.mesh.vertices)
    assert a.n_bifurcations >= 2
    # Murray's law at every bifurcation of the true tree (end radius of the parent branch)
    for k, br in enumerate(a.branches):
        kids = [c for c in a.branches if c.parent == k]
        if kids:
            assert br.r_end ** 3 == pytest.approx(sum(c.r_start ** 3 for c in kids), rel=1e-9)
    t = from_mesh(a.mesh)
    assert t.meta["bifurcations"] == a.n_bifurcations
    truth = a.to_tree()
    assert truth.validate() == [] and int((truth.child_count == 2).sum()) >= a.n_bifurcations
    P, R = a.true_centerline()
    d, i = cKDTree(P).query(t.position)
    assert np.mean(d / R[i]) < 0.15


def test_real_intra_segments_convert(realdata):
    files = sorted((realdata / "intra" / "generated" / "vessel" / "obj").glob("*.obj"))[::15]
    assert len(files) >= 10
    ok, secs = 0, []
    for f in files:
        t = from_mesh(f)
        ok += t.validate() == []
        secs.append(t.meta["timings"]["total"])
    assert ok == len(files)
    # quiet, one core: median 0.7 s, 0.14 to 3.2 s (AN137-8: its distance transform and
    # skeletonisation). Beside make test's other processes the slowest took 10.4 s: the median
    # guards the speed, the maximum only catches a case gone wrong
    assert np.median(secs) < 3 and max(secs) < 20, secs


def test_a_real_segment_that_loops_gives_branch_contacts_and_no_genus_0_surface(realdata):
    """IntrA AN34-17 is a segment whose vessels meet (its surface has genus 1: two vessels that
    touch in the scan); its tree cannot hold the loop, but the tubes of the two branches overlap
    where they met, branch_contacts finds that place, and the reconstruction has the handle. A
    genus-0 segment (AN1-0) has no contact and meshes."""
    from synva_lite import SynVAGenerationError
    from synva_lite.trees import branch_contacts

    def genus(path):
        m = trimesh.load(path, process=False)
        chi = len(m.vertices) - len(m.edges_unique) + len(m.faces)
        return (2 * len(m.split(only_watertight=False)) - chi - len(boundary_loops(m.faces, pinched=True))) // 2

    base = realdata / "intra" / "generated" / "vessel" / "obj"
    loop, plain = base / "ArteryObjAN34-17.obj", base / "ArteryObjAN1-0.obj"
    assert genus(loop) == 1 and genus(plain) == 0
    t = from_mesh(loop)
    c = branch_contacts(t)
    assert len(c) > 10
    with pytest.raises(SynVAGenerationError, match=f"genus.*the tree has {len(c)} branch contacts"):
        to_mesh(t)
    t = from_mesh(plain)
    assert len(branch_contacts(t)) == 0 and to_mesh(t).is_watertight


def test_missing_rings_before_an_oblique_opening_take_their_chain_neighbours(realdata):
    """IntrA AN120-8: before two of its three openings both last cuts fail (the plane crosses the
    opening's rim). The node next to the end had one valid ring in a window of two positions, no
    reference, and kept the distance-transform circle, which shrinks towards the capped opening
    (0.63 and 0.43 between rings of 1.6 and 1.3, ends of 2.1 and 1.43). With the nearest valid rings
    as its neighbours every ring of the last 5 nodes before an end is within 2.5 times the end's
    and within 1.5 times of the ring before it."""
    t = from_mesh(realdata / "intra" / "generated" / "vessel" / "obj" / "ArteryObjAN120-8.obj")
    r = t.radii
    leaves = np.flatnonzero(t.child_count == 0)
    assert len(leaves) == 3 and t.meta["openings_joined"] == 3
    for leaf in leaves:
        chain = [int(t.parent[leaf])]
        while len(chain) < 5 and t.child_count[chain[-1]] == 1:
            chain.append(int(t.parent[chain[-1]]))
        rc = r[chain]
        assert r[leaf] <= 2.5 * rc.min(), (leaf, r[leaf], rc)
        assert np.all(np.abs(np.log(rc[:-1] / rc[1:])) < np.log(1.5)), rc


def test_a_handle_of_the_union_is_closed_by_a_coarser_poisson_pass(realdata):
    """IntrA AN208-8's tree extracted without the elongated-cut check (``cut_elongation=0``) has no
    branch contact, but the union of its convex pieces holds a handle that the depth-8 Poisson
    surface keeps; the depth-6 pass closes it and stays close to the scan (caps included: median
    0.047, mean 0.092 local radii; segments that mesh at depth 8 read 0.024 to 0.064 away from the
    open ends). With three iterations of the union's remeshing instead of one, and before the HC
    Laplacian, depth 7 closed it (median 0.031, mean 0.077). Without the retry the reconstruction
    fails. (AN190-9, then AN6-7, then AN208-8 with
    the default settings were this test's case until the open-end spurs were cut, the root's ring and
    the contour outlier floor were fixed, and elongated cuts refused: no default IntrA tree needs the
    coarser retry now; 137 of 151 mesh at depth 8, 7 from the remeshed union (2 of the 144 after a
    retry of the union's remeshing), the other 7 hold contacts.)"""
    from synva_lite.trees import branch_contacts

    path = realdata / "intra" / "generated" / "vessel" / "obj" / "ArteryObjAN208-8.obj"
    t = from_mesh(path, ExtractParams(cut_elongation=0))
    assert len(branch_contacts(t)) == 0
    rep = {}
    m = to_mesh(t, report=rep)
    assert rep["poisson"] and rep["poisson_depth"] == 6
    assert m.is_watertight and m.euler_number == 2 and len(m.split(only_watertight=False)) == 1
    orig = trimesh.load(path, process=False)
    x = trimesh.sample.sample_surface(m, 6000, seed=0)[0]
    d = closest_faces(x, orig.vertices, orig.faces)[1] / t.radii[cKDTree(t.position).query(x)[1]]
    assert np.median(d) < 0.06 and np.mean(d) < 0.1, (np.median(d), np.mean(d))
    # without the retry the reconstruction fails: every remeshing of the union was tried at full
    # depth, and failed on the handle, before a coarser depth (what MeshParams(coarser_poisson=0)
    # would raise; test_every_remeshing_of_the_union_is_tried_at_full_depth_before_a_coarser_one
    # checks that order, so the report of this one run says it without a second reconstruction)
    tries = {MeshParams().union_remesh_iterations, *MeshParams().retry_union_remesh}
    full = [f for f in rep["retries"] if "coarser" not in f]
    euler = [int(re.search(r"Euler characteristic (-?\d+)", f).group(1)) for f in full]
    assert len(full) == len(tries) and max(euler) < 2, rep["retries"]


def test_a_coarser_surface_that_drops_a_branch_is_refused(realdata):
    """A coarse octree can close a handle by dropping a thin branch: IntrA AN188-8 (branch contacts)
    re-meshed at depth 6 left 27 of its tree's nodes outside the surface, up to 7 radii; that
    surface is refused and the reconstruction fails, as it did before the retry. The criterion on a
    capsule: its own tree lies inside it, and inside a capsule half as long its end nodes do not."""
    from synva_lite import SynVAGenerationError
    from synva_lite.trees.reconstruction.mesh import _lost_nodes

    # its tree without the elongated-cut check (with it the tree has no handle and re-meshes at depth 8);
    # with three iterations of the union's remeshing: after one (the default) the coarsest surface is
    # not genus 0 either and the reconstruction fails on the genus instead (after three: 17 nodes out)
    t = from_mesh(realdata / "intra" / "generated" / "vessel" / "obj" / "ArteryObjAN188-8.obj",
                  ExtractParams(cut_elongation=0))
    with pytest.raises(SynVAGenerationError, match="tree nodes outside the surface"):
        to_mesh(t, MeshParams(union_remesh_iterations=3))
    m = trimesh.creation.capsule(height=10.0, radius=1.0, count=[48, 48])
    t = from_mesh(m)
    assert _lost_nodes(m, t, 0.5) == []
    short = trimesh.creation.capsule(height=5.0, radius=1.0, count=[48, 48])
    lost = _lost_nodes(short, t, 0.5)
    assert len(lost) == 1 and "radii out" in lost[0]


def test_a_failed_surface_is_retried_with_another_remeshing_of_the_union(realdata):
    """IntrA AN142-17 (no branch contact): after one iteration of the union's remeshing no Poisson
    depth gives a genus-0 surface that holds the tree (31 nodes out at the coarser depths); after two
    the depth-8 surface does. Without the retry the reconstruction fails; the retry list is checked."""
    from synva_lite import SynVAGenerationError

    t = from_mesh(realdata / "intra" / "generated" / "vessel" / "obj" / "ArteryObjAN142-17.obj")
    rep = {}
    m = to_mesh(t, report=rep)
    assert rep["union_remesh_iterations"] == 2 and rep["poisson_depth"] == 8
    assert len(rep["retries"]) == 1 and rep["retries"][0].startswith("union remeshed 1x")
    assert m.is_watertight and m.euler_number == 2
    with pytest.raises(SynVAGenerationError, match="nodes outside") as e:
        to_mesh(t, MeshParams(retry_union_remesh=()))
    assert "branch contacts" not in str(e.value)
    with pytest.raises(SynVAInputError, match="retry_union_remesh"):
        MeshParams(retry_union_remesh=[2, 3])


def test_every_remeshing_of_the_union_is_tried_at_full_depth_before_a_coarser_one(realdata, monkeypatch):
    """IntrA AN208-15 (no branch contact): after one iteration of the union's remeshing neither the
    depth-8 Poisson surface nor the union is genus 0 (the union holds a handle), and depth 7 of that
    remeshing closes it; after two, depth 8 does. The full-depth surfaces of all remeshings come
    first, so the depth-8 one is kept, and the union with its handle is not remeshed for nothing:
    the finishing remeshing runs once (it ran twice, with depth 7 kept, when each remeshing went
    through its coarser depths before the next was tried). Without the retry list depth 7 is kept."""
    import synva_lite.trees.reconstruction.mesh as tm

    t = from_mesh(realdata / "intra" / "generated" / "vessel" / "obj" / "ArteryObjAN208-15.obj")
    finish = tm._finish
    calls = []
    monkeypatch.setattr(tm, "_finish", lambda *a: calls.append(1) or finish(*a))
    rep = {}
    m = to_mesh(t, report=rep)
    assert (rep["poisson_depth"], rep["union_remesh_iterations"]) == (8, 2)
    assert len(rep["retries"]) == 1 and "Euler characteristic" in rep["retries"][0]
    assert len(calls) == 1 and m.is_watertight and m.euler_number == 2
    rep = {}
    to_mesh(t, MeshParams(retry_union_remesh=()), report=rep)
    assert (rep["poisson_depth"], rep["union_remesh_iterations"]) == (7, 1)
    assert len(calls) == 2


def test_pockets_of_the_union_are_filled(realdata):
    """The convex pieces of IntrA AN215-6 enclose two pockets (inward-facing shells of the union):
    they are part of the solid and are filled, so the segment re-meshes as one closed genus-0 piece
    (before, the union read as 3 components and the reconstruction failed). ``_drop_shells`` with
    ``voids`` drops an inverted inner box and keeps a second, separate outward box (a disconnected
    tree must still fail); without ``voids`` the inner box stays."""
    from synva_lite.geometry.boolean import _drop_shells, hull_sweep
    from synva_lite.geometry.meshing import euler_characteristic
    from synva_lite.trees.reconstruction.mesh import junction_hulls, ring_pairs

    # with the curves' bifurcation points and without the open-end cut, the chain-ring check, the
    # elongated-cut check and the one-end cycle cut: the tree whose union holds the two pockets
    t = from_mesh(realdata / "intra" / "generated" / "vessel" / "obj" / "ArteryObjAN215-6.obj",
                  ExtractParams(junction_point="curves", open_end_trim=False, chain_ring_ratio=0, cut_elongation=0,
                                cycle_inside=1e9))
    pieces = ring_pairs(t) + junction_hulls(t)
    vols = sorted(float(p.volume) for p in hull_sweep(pieces).split(only_watertight=False))
    assert len(vols) == 3 and vols[0] < 0 and vols[1] < 0 < vols[2]
    filled = hull_sweep(pieces, fill_voids=True)
    assert len(filled.split(only_watertight=False)) == 1 and euler_characteristic(filled) == 2
    assert filled.volume == pytest.approx(vols[2])
    m = to_mesh(t)
    assert m.is_watertight and m.is_winding_consistent and len(m.split(only_watertight=False)) == 1
    assert m.euler_number == 2 and m.volume > 0

    box, inner = trimesh.creation.box(), trimesh.creation.box(extents=(0.2, 0.2, 0.2))
    inner.invert()
    other = trimesh.creation.box()
    other.apply_translation((3.0, 0.0, 0.0))
    both = trimesh.util.concatenate([box, inner, other])
    v, f = _drop_shells(np.asarray(both.vertices), np.asarray(both.faces), voids=True)
    out = trimesh.Trimesh(v, f, process=False)
    assert len(out.faces) == 2 * len(box.faces) and out.volume == pytest.approx(2.0)
    assert len(_drop_shells(np.asarray(both.vertices), np.asarray(both.faces))[1]) == len(both.faces)


def test_cli_extract_writes_an_index_with_reasons(tmp_path):
    import pandas as pd

    from synva_lite.cli import main

    src = tmp_path / "src"
    src.mkdir()
    v = generate_vessel(seed=0)
    v.mesh.export(src / "good.ply")
    trimesh.creation.icosphere(subdivisions=2).export(src / "blob.ply")
    assert main(["trees", "extract", str(src), "--out", str(tmp_path / "out")]) == 1  # one of two failed
    idx = pd.read_parquet(tmp_path / "out" / "index.parquet").set_index("case")
    assert idx.loc["good", "status"] == "ok" and idx.loc["good", "bifurcations"] == 1
    assert idx.loc["blob", "status"] == "failed" and "TreeExtractionError" in idx.loc["blob", "reason"]
    assert not (tmp_path / "out" / "blob.npz").exists()
    t = load_tree(tmp_path / "out" / "good.npz")
    assert t.validate() == []


def test_each_vessel_piece_of_a_surface_gives_its_own_tree(tmp_path, capsys):
    """A surface in two pieces (two P1 vessels side by side, as a whole vessel model holds several
    trees): ``piece=k`` extracts exactly the tree of the k-th largest piece alone, ``meta`` says what
    was left out, and ``synva trees extract`` names the file and extracts both with ``--pieces all``."""
    import pandas as pd

    from synva_lite.cli import main
    from synva_lite.trees import vessel_pieces
    from synva_lite.trees.batch import extract_directory

    a, b = generate_vessel(seed=0).mesh, generate_vessel(seed=1).mesh
    a, b = (a, b) if len(a.faces) >= len(b.faces) else (b, a)
    b = b.copy()
    b.apply_translation((200.0, 0.0, 0.0))
    both = (np.vstack([b.vertices, a.vertices]), np.vstack([b.faces, a.faces + len(b.vertices)]))
    assert vessel_pieces(both).tolist() == [len(a.faces), len(b.faces)]
    assert vessel_pieces(both, min_fraction=min(1.0, 1.01 * len(b.faces) / len(a.faces))).tolist() == [len(a.faces)]
    for k, alone in enumerate((a, b)):
        t, want = from_mesh(both, piece=k), from_mesh(alone)
        assert np.array_equal(t.position, want.position) and np.array_equal(t.control, want.control)
        assert t.meta["piece"] == k and t.meta["pieces"] == 2
        assert t.meta["piece_share"] == pytest.approx(len(alone.faces) / len(both[1]), abs=1e-4)
    with pytest.raises(SynVAInputError, match="piece must be an integer from 0 to 1"):
        from_mesh(both, piece=2)
    src = tmp_path / "src"
    src.mkdir()
    trimesh.Trimesh(*both, process=False).export(src / "two.ply")
    assert main(["trees", "extract", str(src), "--out", str(tmp_path / "one")]) == 0
    assert "1 file holds more than one vessel piece" in capsys.readouterr().out
    idx = pd.read_parquet(tmp_path / "one" / "index.parquet")
    assert idx.case.tolist() == ["two"] and idx.pieces.tolist() == [2] and idx.piece.tolist() == [0]
    assert main(["trees", "extract", str(src), "--out", str(tmp_path / "all"), "--pieces", "all"]) == 0
    idx = pd.read_parquet(tmp_path / "all" / "index.parquet")
    assert idx.case.tolist() == ["two_piece0", "two_piece1"] and idx.status.tolist() == ["ok", "ok"]
    assert idx.piece.tolist() == [0, 1] and idx.pieces.tolist() == [2, 2]
    for bad in (0.0, 1.5):
        with pytest.raises(SynVAInputError, match="min_fraction"):
            extract_directory(src, tmp_path / "bad", min_fraction=bad)
    with pytest.raises(SynVAInputError, match="pieces must be 'largest' or 'all'"):
        extract_directory(src, tmp_path / "bad", pieces="every")
    assert not (tmp_path / "bad").exists()  # refused before anything is written
    t1 = load_tree(tmp_path / "all" / "two_piece1.npz")
    assert np.allclose(t1.position, from_mesh(b).position, atol=1e-4)  # trimesh writes float32 PLY vertices


def test_whole_intra_models_come_in_vessel_pieces_that_each_convert(realdata):
    """IntrA's six complete models: 1 to 4 pieces with 5 % of the largest one's faces (AN171's second
    is 78 % of its first). The second piece of AN166, a tree of 10 junctions (the skeleton graph
    counted 6 before its junctions were fitted; meta now reads the tree), converts, and all its nodes lie
    inside that piece and far from the other."""
    from synva_lite.geometry.surface import capped, largest_piece, signed_distance
    from synva_lite.trees import vessel_pieces
    from synva_lite.trees.extraction.pieces import prepared_surface

    base = realdata / "intra" / "complete"
    counts = {p.stem: len(vessel_pieces(p)) for p in sorted(base.glob("*.obj"))}
    assert counts == {"ArteryObjAN161": 1, "ArteryObjAN166": 2, "ArteryObjAN171": 2, "ArteryObjAN172": 2,
                      "ArteryObjAN192": 4, "ArteryObjAN211": 3}
    t = from_mesh(base / "ArteryObjAN166.obj", piece=1)
    assert t.validate() == [] and t.meta["bifurcations"] == len(t.junctions()) == 10 and t.meta["pieces"] == 40
    v, f, _, _ = prepared_surface(base / "ArteryObjAN166.obj", "AN166")
    own, other = (capped(*largest_piece(v, f, k)) for k in (1, 0))  # open ends capped
    assert (signed_distance(t.position, own) > -0.5 * t.radii).all()  # inside, or within half a radius
    assert (-signed_distance(t.position, other) > 3.0 * t.radii).all()  # outside the main tree


def test_extraction_follows_the_surface_under_scale_shift_rotation_and_orientation(tmp_path):
    """The tree of a surface moves with it: ten times larger (every threshold is in local radii or
    pitches, none absolute), shifted far from the origin, with its faces wound the other way round
    (the extraction orients the surface itself), as a float32 STL triangle soup, and rotated (another
    voxel grid, so other nodes: the centerline itself stays; measured 0.005 radii median, 0.12 max)."""
    from synva_lite.geometry.sdf import segment_distance

    m = generate_vessel(seed=2).mesh
    t0 = from_mesh(m)
    shift = np.array([1000.0, -500.0, 250.0])
    for v, f, scale, move, tol in ((m.vertices * 10.0, m.faces, 10.0, 0.0, 1e-9),
                                   (m.vertices + shift, m.faces, 1.0, shift, 1e-9),
                                   (m.vertices, m.faces[:, ::-1], 1.0, 0.0, 0.0)):
        t = from_mesh((v, f))
        assert len(t) == len(t0) and np.array_equal(t.parent, t0.parent)
        assert np.abs(t.position - (t0.position * scale + move)).max() <= tol * max(1.0, np.abs(move).max())
        assert np.allclose(t.radii, t0.radii * scale, rtol=1e-9)
    m.export(tmp_path / "v.stl")
    t = from_mesh(tmp_path / "v.stl")
    assert len(t) == len(t0) and np.abs(t.position - t0.position).max() < 1e-5  # float32 vertices
    rot = trimesh.transformations.rotation_matrix(0.7, [1.0, 2.0, 3.0])[:3, :3]
    t = from_mesh((m.vertices @ rot.T, m.faces))
    assert t.meta["bifurcations"] == 1 and abs(len(t) - len(t0)) <= 3
    e, p = t0.edges, t0.position @ rot.T
    d = segment_distance(t.position, p[e[:, 0]], p[e[:, 1]])
    rel = d.min(axis=1) / t0.radii[e[d.argmin(axis=1), 1]]
    assert np.median(rel) < 0.02 and rel.max() < 0.25


def test_labeled_samples_on_procedural_trees():
    from synva_lite import generate_sample
    from synva_lite.procedural.tree import generate_tree

    for seed in (0, 1):
        s = generate_sample(seed, vessel="tree", morphology=False)
        rep = s.validate()
        assert rep["ok"], rep["problems"]
        d = s.meta["vessel_draws"]
        tree = generate_tree(seed, attempt_offset=0)
        if s.meta["attempts"]["vessel"] == 1:
            assert d["n_bifurcations"] == tree.n_bifurcations
            assert rep["boundary_loops"] == len(tree.ends())  # one opening per tree end
        assert 0 <= d["bifurcation"] < d["n_bifurcations"]
        assert set(np.unique(s.labels)) == {0, 1, 2}
    a = generate_sample(0, vessel="tree", morphology=False)
    b = generate_sample(0, vessel="tree", morphology=False)
    np.testing.assert_array_equal(a.vertices, b.vertices)
    np.testing.assert_array_equal(a.labels, b.labels)
    with pytest.raises(SynVAInputError, match="vessel must be"):
        generate_sample(0, vessel="vmtk")


def test_reconstruction_gives_the_same_bytes_in_every_process(tmp_path):
    """``synva trees mesh`` on one tree in two fresh processes, and to_mesh here after other
    reconstructions, give the same file. (pymeshlab's two-thread screened Poisson gave a different
    surface in each process, 3 of 3 runs, until the pass was pinned to one thread.)"""
    import subprocess
    import sys

    tree = from_mesh(generate_vessel(seed=1).mesh)
    tree.save(tmp_path / "t.npz")
    outs = []
    for k in range(2):
        out = tmp_path / f"m{k}.ply"
        r = subprocess.run([sys.executable, "-m", "synva_lite.cli", "trees", "mesh", str(tmp_path / "t.npz"), "--out",
                            str(out)], capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr[-2000:]
        assert "faces; Poisson depth 8 (" in r.stdout, r.stdout
        outs.append(trimesh.load(out, process=False))
    here = [to_mesh(tree) for _ in range(2)]
    for m in outs[1:] + here:
        np.testing.assert_array_equal(m.faces, outs[0].faces)
        np.testing.assert_array_equal(np.asarray(m.vertices, np.float32), np.asarray(outs[0].vertices, np.float32))


def test_walk_loop_orders_shuffled_segments():
    from synva_lite.trees.extraction.sections import walk_loop

    rng = np.random.default_rng(0)
    n = 40
    segs = np.column_stack([np.arange(n), (np.arange(n) + 1) % n])
    perm = rng.permutation(n)  # relabel the vertices and shuffle and flip the segments
    s = perm[segs][rng.permutation(n)]
    flip = rng.random(n) < 0.5
    s[flip] = s[flip][:, ::-1]
    order = walk_loop(s)
    assert sorted(order.tolist()) == list(range(n))
    inv = np.argsort(perm)[order]  # back to the original labels: consecutive up to direction
    step = np.diff(np.r_[inv, inv[:1]]) % n
    assert np.all(step == 1) or np.all(step == n - 1)
    assert walk_loop(segs[:-1]) is None  # an open chain
    two = np.vstack([segs[:3] * 0 + [[0, 1], [1, 2], [2, 0]], [[3, 4], [4, 5], [5, 3]]])
    assert walk_loop(two) is None  # two loops


def test_a_cut_through_a_non_star_shaped_lumen_keeps_its_area():
    """A C-shaped prism cut square to its axis: the contour in its own order has the C's area
    (analytic); sorted by angle about its centroid it would zig-zag across the gap."""
    from shapely.geometry import Polygon

    from synva_lite.trees import ExtractParams
    from synva_lite.trees.extraction.sections import FaceIndex, area_centroid, cross_section

    a = np.linspace(0.25 * np.pi, 1.75 * np.pi, 60)
    outer = np.column_stack([2 * np.cos(a), 2 * np.sin(a)])
    inner = np.column_stack([1.2 * np.cos(a[::-1]), 1.2 * np.sin(a[::-1])])
    poly = Polygon(np.vstack([outer, inner]))
    mesh = trimesh.creation.extrude_polygon(poly, 4.0)
    c = cross_section(mesh, FaceIndex(mesh), np.array([0.0, 0.0, 2.0]), np.array([0.0, 0.0, 1.0]), 1.6,
                      ExtractParams(ring_points=400, outlier_mad=1e6))
    _, area = area_centroid(c, np.array([0.0, 0.0, 1.0]))
    assert area == pytest.approx(poly.area, rel=0.02)


def test_the_sweep_union_has_no_flat_shells():
    """Consecutive hulls share their ring exactly; the union left zero-volume shells there (29
    pieces for this tree) that read as extra components and holes. Now one closed genus-0 piece; a
    real inner void (an inverted tetrahedron inside a box) is kept."""
    from synva_lite.geometry.boolean import _drop_shells, hull_sweep
    from synva_lite.geometry.meshing import euler_characteristic
    from synva_lite.trees.reconstruction.mesh import ring_pairs

    m = hull_sweep(ring_pairs(from_mesh(generate_tree(2).mesh)))
    assert len(m.split(only_watertight=False)) == 1 and euler_characteristic(m) == 2
    box = trimesh.creation.box()
    tet = trimesh.creation.box(extents=(0.2, 0.2, 0.2))
    flat = trimesh.Trimesh([[3, 0, 0], [4, 0, 0], [3, 1, 0], [4, 1, 0]], [[0, 1, 2], [1, 3, 2], [0, 2, 1], [1, 2, 3]],
                           process=False)
    v = np.vstack([box.vertices, tet.vertices, flat.vertices])
    f = np.vstack([box.faces, tet.faces[:, ::-1] + 8, flat.faces + 16])
    v2, f2 = _drop_shells(v, f)
    assert len(f2) == len(box.faces) + len(tet.faces) and len(v2) == 16


def test_closed_ends_reach_the_centre_of_their_cap():
    # the skeleton of a capsule stops short of one cap (z = 4.74 here); the end nodes go to one end
    # radius before the wall, the centres of the hemispheres at z = +-5
    m = trimesh.creation.capsule(height=10.0, radius=1.0, count=[48, 48])
    t = from_mesh(m)
    ends = np.flatnonzero(t.child_count == 0).tolist() + ([0] if t.child_count[0] == 1 else [])
    assert len(ends) == 2
    np.testing.assert_allclose(np.sort(t.position[ends, 2]), [-5.0, 5.0], atol=0.05)
    np.testing.assert_allclose(t.radii[ends], 1.0, rtol=0.03)
    short = from_mesh(m, ExtractParams(closed_end_extension=False))
    ends = np.flatnonzero(short.child_count == 0).tolist() + ([0] if short.child_count[0] == 1 else [])
    assert np.abs(short.position[ends, 2]).min() < 4.8  # without the extension one end is short


@pytest.mark.parametrize("seed", [0, 12, 18])
def test_procedural_tree_round_trip_holds_the_surface_at_its_bifurcations(seed):
    # seed 0 (three bifurcations): with straight-line junction fits the round trip missed the surface
    # by 0.64 local radii next to a bifurcation; seed 18 (a wide trunk) misses it by 0.51 with the
    # bifurcation point on the branches' curves (junction_point="curves") and holds it (0.17) with
    # the skeleton's node ("axis" and "skeleton"); the default "tubes" holds it too; seed 12 (a thin
    # daughter of a wide parent, far from the tree's centre): the volume-constrained Laplacian
    # smoothing under-filled the daughter by 0.38 local radii, the HC Laplacian holds it (Hausdorff
    # 0.18 in benchmarks/bench_trees.py --per-case); the bound is 0.3
    tree = generate_tree(seed)
    t = from_mesh(tree.mesh)
    m = to_mesh(t)
    P, R = tree.true_centerline(0.02)
    ends = [(e[0], e[2]) for e in tree.ends()]
    kd = cKDTree(P)
    e = []
    for x, y in ((trimesh.sample.sample_surface(tree.mesh, 8000, seed=0)[0], m),
                 (trimesh.sample.sample_surface(m, 8000, seed=0)[0], tree.mesh)):
        d = closest_faces(x, y.vertices, y.faces)[1] / R[kd.query(x)[1]]
        keep = np.min([np.linalg.norm(x - p, axis=1) / r for p, r in ends], axis=0) > 1.5
        e.append(d[keep])
    e = np.concatenate(e)
    assert e.mean() < 0.05, e.mean()
    assert e.max() < 0.3, e.max()


def test_an_elongated_cut_after_a_narrow_bifurcation_does_not_move_its_node():
    """Procedural tree 12: the first cut outside a narrow bifurcation's junction zone took in the
    sibling's lumen (points 0.48 to 1.78 radii from the node) and re-centring moved the node 0.55
    local radii off the true centerline. A cut with a point more than ``cut_elongation`` (1.5625) of
    its area-equivalent radius from its centroid is rejected: 0.12 (benchmarks/bench_trees.py)."""
    tree = generate_tree(12)
    t = from_mesh(tree.mesh)
    P, R = tree.true_centerline(0.02)
    d, i = cKDTree(P).query(t.position)
    far = np.min([np.linalg.norm(t.position - p, axis=1) / r for p, _, r in tree.ends()], axis=0) > 1.0
    assert np.max(d[far] / R[i[far]]) < 0.3, np.max(d[far] / R[i[far]])


def test_the_bifurcation_point_of_a_t_junction_lies_on_the_bar():
    """At a T junction the skeleton's junction node is pulled into the junction, below the bar's axis;
    the branches' curves put the bifurcation point back on it, and so do the projection onto the
    bar of ``junction_point="axis"`` and the union-of-tubes fit (the default ``"tubes"``; the
    documented trade-offs of ``ExtractParams.junction_point``)."""
    from test_editing import _t_junction

    v, f = _t_junction(R=1.0, r_bar=1.2)  # bar axis: the line z = 2, y = 0
    off = {}
    for point in ("tubes", "curves", "skeleton", "axis"):
        t = from_mesh((v, f), ExtractParams(junction_point=point))
        assert t.meta["bifurcations"] == 1
        j = t.position[(t.child_count == 2) & (t.parent >= 0)]  # the root splits a chain
        assert len(j) == 1
        off[point] = float(np.hypot(j[0, 1], j[0, 2] - 2.0)) / 1.2
    # measured 0.051, 0.162 and 0.0005 bar radii, and 0.0005 for the tubes
    assert max(off["curves"], off["axis"], off["tubes"]) < 0.1 < off["skeleton"], off
    with pytest.raises(SynVAInputError, match="junction_point"):
        ExtractParams(junction_point="mean")


def test_chain_outliers_flags_a_spike_and_a_missing_ring_but_not_a_step():
    """A tapering chain (radii 1.0 down by 2 % a node) with one ring cut twice too wide and one cut
    missing: exactly those two are flagged, against the median of their two neighbours on either
    side; a step (the vessel narrowing to a third) is not a spike; the ratio bound is inclusive."""
    from synva_lite.trees.extraction.sections import chain_outliers

    r = 0.98 ** np.arange(10)
    r[3], r[6] = 2.0 * r[3], np.nan
    ref, off = chain_outliers(r, 1.5)
    assert off.tolist() == [i in (3, 6) for i in range(10)]
    assert ref[3] == pytest.approx(np.median(0.98 ** np.array([1, 2, 4, 5])))
    assert ref[6] == pytest.approx(np.median(0.98 ** np.array([4, 5, 7, 8])))
    assert ref[5] == pytest.approx(np.median([r[3], r[4], r[7], r[8]]))  # the missing one skipped
    step = np.r_[np.full(5, 1.5), np.full(5, 0.5)]
    step[5] = 0.55
    assert not chain_outliers(step, 1.5)[1].any()
    one = np.array([1.0, 1.0, 1.5, 1.0, 1.0])
    assert not chain_outliers(one, 1.5)[1][2] and chain_outliers(one, 1.49)[1][2]
    assert not chain_outliers(np.array([3.0, 1.0, 1.0]), 1.5)[1][0]  # one side only: no spike
    ref, off = chain_outliers(np.array([1.0, np.nan, np.nan]), 1.5)  # fewer than two neighbours
    assert np.isnan(ref).all() and not off.any()
    # two failed cuts in a row at the chain's end (IntrA AN120-8, before an opening): the last one
    # takes the nearest two valid rings, not the one left in a window of two positions
    ref, off = chain_outliers(np.array([1.6, 1.8, 1.7, 1.6, np.nan, np.nan]), 1.5)
    assert off[4:].all() and ref[5] == pytest.approx(1.65) and ref[4] == pytest.approx(1.65)
    with pytest.raises(SynVAInputError, match="chain_ring_ratio"):
        ExtractParams(chain_ring_ratio=1.0)


def _bumped_tube(amp=0.08, n=160, m=41):
    """An open tube along z (0 to 4) whose cross-section is the unit circle with a smooth bump
    ``amp * exp(-((theta - pi) / 0.35)^2)``; returns the mesh and the analytic radius function."""
    def radius(th):
        return 1.0 + amp * np.exp(-((np.mod(th, 2 * np.pi) - np.pi) / 0.35) ** 2)

    th = 2 * np.pi * np.arange(n) / n
    z = np.linspace(0.0, 4.0, m)
    v = np.array([[radius(a) * np.cos(a), radius(a) * np.sin(a), h] for h in z for a in th])
    f = []
    for i in range(m - 1):
        for j in range(n):
            a, b, c, d = i * n + j, i * n + (j + 1) % n, (i + 1) * n + j, (i + 1) * n + (j + 1) % n
            f += [(a, b, d), (a, d, c)]
    return trimesh.Trimesh(v, np.array(f), process=False), radius


def test_a_smooth_bump_of_the_contour_is_not_cut_off_as_an_outlier():
    """A clean cut through a circle with a bump of 8 % of the radius: every ring point lies on the
    wall (within the chord error of 160 facets). With the MAD alone (``outlier_floor=0``) the bump's
    points are dropped and the resampling bridges them by a chord well inside the wall."""
    from synva_lite.trees.extraction.sections import FaceIndex, cross_section

    mesh, radius = _bumped_tube()
    kd = FaceIndex(mesh)

    def wall_error(params):
        c = cross_section(mesh, kd, np.array([0.0, 0.0, 2.0]), np.array([0.0, 0.0, 1.0]), 1.0, params)
        return np.abs(np.hypot(c[:, 0], c[:, 1]) - radius(np.arctan2(c[:, 1], c[:, 0]))).max()

    assert wall_error(ExtractParams()) < 0.005
    assert wall_error(ExtractParams(outlier_floor=0.0)) > 0.03


def test_a_root_beside_a_bifurcation_keeps_its_own_ring():
    """A Y whose root (the longest path's midpoint) is the thin daughter's node one unit from the
    bifurcation: the edge from the root to the bifurcation runs between their own rings, so the
    surface stays on the capsule union; taking the bifurcation's wide ring to the root (as every
    edge leaving a node with two children once did) put 0.32 radii of extra surface on P1 seed 1.
    Measured 0.08 radii outside near the root (0.08 to 0.11 as the rings' point count and the
    bifurcation ring's orientation change), 0.39 with the old rule."""
    from synva_lite.geometry.sdf import capsule_sdf

    trunk, thin, side = (line([0, 0, 0], end, 1.0) for end in ([0, 0, -6], [8, 0, 0], [0, 3, 0]))
    t = tube_tree([trunk, thin, side], [1.5, 0.6, 0.9])
    j = int(np.flatnonzero(np.all(np.abs(t.position) < 1e-9, axis=1))[0])
    assert t.child_count[0] == 2 and t.parent[j] == 0 and t.radii[0] == pytest.approx(0.6, rel=0.02)
    assert list(np.flatnonzero(t.bifurcating)) == [j]
    m = to_mesh(t)
    out = capsule_sdf(np.asarray(m.vertices), [trunk, thin, side], [1.5, 0.6, 0.9])
    near = np.linalg.norm(m.vertices - t.position[0], axis=1) < 1.5
    assert out[near].max() < 0.2 * 0.6, out[near].max()


def _without_subtree(tree, child):
    """The tree with the subtree rooted at ``child`` removed (pre-order: one contiguous block)."""
    from synva_lite.trees import VesselTree

    n, parent = len(tree), tree.parent
    end = child + 1
    while end < n and parent[end] >= child:  # descendants follow their root in pre-order
        end += 1
    keep = np.r_[0:child, end:n]
    remap = -np.ones(n, int)
    remap[keep] = np.arange(len(keep))
    newp = np.array([-1] + [remap[parent[i]] for i in keep[1:]])
    return VesselTree(newp, tree.position[keep], tree.control[keep], tree.knots[keep], dict(tree.meta))


def test_coverage_holds_a_whole_vessel_and_drops_when_a_branch_is_lost(tmp_path, monkeypatch):
    """A P1 vessel's tree covers its surface; the same tree without one daughter branch covers much
    less, and `synva trees extract` then reports it partial, with the share, instead of ok."""
    import pandas as pd

    from synva_lite.trees.extraction import extract as X
    from synva_lite.trees.extraction.coverage import surface_coverage

    v = generate_vessel(seed=0)
    t = from_mesh(v.mesh)
    assert t.meta["coverage"] >= 0.99
    assert t.meta["skeleton_pieces_dropped"] == 0 and t.meta["skeleton_voxels_dropped"] == 0
    # the daughter branch: the child of the junction with the smaller subtree
    j = t.junctions()[0][0]
    kids = [c for c in range(1, len(t)) if t.parent[c] == j]
    sizes = [len(_without_subtree(t, c)) for c in kids]
    gone = kids[int(np.argmax(sizes))]
    cut = _without_subtree(t, gone)  # keeps the most nodes: drops the smaller branch
    lost = surface_coverage(cut, v.mesh.vertices, v.mesh.faces)["share"]
    assert 0.5 < lost < 0.9, lost
    # independently: what went missing is at most the surface nearest to the removed branch's nodes (by
    # brute force over all nodes; near the junction some of that is still within reach of the parent)
    # and most of it
    from scipy.spatial.distance import cdist

    removed = np.setdiff1d(np.arange(len(t)), [i for i in range(len(t)) if not (gone <= i < gone + len(t) - len(cut))])
    nearest = cdist(np.asarray(v.mesh.vertices), t.position).argmin(axis=1)
    area = v.mesh.area_faces.repeat(3) / 3.0
    near_removed = np.bincount(v.mesh.faces.ravel(), weights=area, minlength=len(v.mesh.vertices))[
        np.isin(nearest, removed)].sum() / v.mesh.area
    assert 0.6 * near_removed < 1 - lost <= near_removed, (1 - lost, near_removed)
    assert cut.counts()["ends"] == 2 and t.counts() == {"nodes": len(t), "bifurcations": 1, "ends": 3}

    real_from_mesh = X.from_mesh

    def lossy(*a, **k):
        tr = real_from_mesh(*a, **k)
        jj = tr.junctions()[0][0]
        kk = [c for c in range(1, len(tr)) if tr.parent[c] == jj]
        out = _without_subtree(tr, kk[int(np.argmax([len(_without_subtree(tr, c)) for c in kk]))])
        out.meta.update(out.counts(), coverage=round(surface_coverage(out, v.mesh.vertices, v.mesh.faces)["share"], 4))
        return out

    monkeypatch.setattr(X, "from_mesh", lossy)
    src = tmp_path / "src"
    src.mkdir()
    v.mesh.export(src / "vessel.ply")
    from synva_lite.cli import main

    assert main(["trees", "extract", str(src), "--out", str(tmp_path / "out")]) == 0
    row = pd.read_parquet(tmp_path / "out" / "index.parquet").set_index("case").loc["vessel"]
    assert row.status == "partial" and "of the surface (< 95%)" in row.reason
    assert row.coverage == pytest.approx(lost, abs=1e-3) and row.bifurcations == 0 and row.ends == 2


def test_counts_in_meta_and_index_are_the_returned_trees(tmp_path):
    """meta["bifurcations"] and the index read the tree: its junctions and ends, not the skeleton's."""
    import pandas as pd

    from synva_lite.trees.batch import extract_directory

    src = tmp_path / "src"
    src.mkdir()
    for s in (0, 3):
        generate_vessel(seed=s).mesh.export(src / f"v{s}.ply")
    r = extract_directory(src, tmp_path / "out", progress=False)
    assert r["ok"] == 2 and r["partial"] == 0
    idx = pd.read_parquet(r["index"]).set_index("case")
    for case in ("v0", "v3"):
        t = load_tree(tmp_path / "out" / f"{case}.npz")
        leaves = int((t.child_count == 0).sum()) + int(t.child_count[0] == 1)
        assert t.meta["bifurcations"] == len(t.junctions()) == idx.loc[case, "bifurcations"]
        assert t.meta["ends"] == leaves == idx.loc[case, "ends"] and idx.loc[case, "nodes"] == len(t)
        assert idx.loc[case, "coverage"] == pytest.approx(t.meta["coverage"])
