"""Every entry point that takes a surface gives a result or a SynVAError that says what is wrong:
closed vessels, triangle soups, several pieces, non-manifold edges, NaN vertices, zero-area faces."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from synva_lite import SynVAError, SynVAInputError, editing, generate_vessel
from synva_lite.geometry.surface import largest_piece, piece_sizes, prepare_surface
from synva_lite.io import read_surface
from synva_lite.morphology import compute_morphology


@pytest.fixture(scope="module")
def closed_vessel():
    m = generate_vessel(seed=4).mesh
    return np.asarray(m.vertices), np.asarray(m.faces)


def _soup(v, f):
    return v[f].reshape(-1, 3), np.arange(3 * len(f)).reshape(-1, 3)


def _bad_inputs(v, f):
    """(name, vertices, faces, expected message) of surfaces that must be refused."""
    two = (np.vstack([v, v + [100.0, 0, 0]]), np.vstack([f, f + len(v)]))
    nm_v = np.vstack([v, v[f[0, :2]].mean(axis=0, keepdims=True) + [0, 0, 5.0]])
    nm_f = np.vstack([f, [[f[0, 0], f[0, 1], len(v)]]])  # a third face on an existing edge
    nan_v = v.copy()
    nan_v[7] = np.nan
    return [("two pieces", *two, "2 disconnected pieces"),
            ("non-manifold", nm_v, nm_f, "more than two faces"),
            ("NaN", nan_v, f, "not finite"),
            ("index", v, np.vstack([f, [[0, 1, len(v) + 3]]]), "faces index"),
            ("shape", v[:, :2], f, "shape")]


def test_prepare_surface_merges_a_soup_and_keeps_a_clean_mesh(closed_vessel):
    v, f = closed_vessel
    v2, f2, rep = prepare_surface(v, f)
    assert not rep.changed and np.array_equal(v2, v) and np.array_equal(f2, f)  # nothing to do: ids kept
    sv, sf = _soup(v, f)
    v3, f3, rep = prepare_surface(sv, sf)
    assert len(v3) == len(v) and rep.merged_vertices == len(sv) - len(v)
    assert trimesh.Trimesh(v3, f3, process=False).is_watertight
    assert np.array_equal(v3[rep.vertex_map], sv)  # every soup vertex maps to its merged copy
    # zero-area faces: one repeating a corner is dropped, a repeated face too
    v4, f4, rep = prepare_surface(v, np.vstack([f, [[0, 0, 1]], f[:1]]))
    assert len(f4) == len(f) and rep.dropped_faces == 2
    with pytest.raises(SynVAInputError, match="duplicate vertices"):
        prepare_surface(sv, sf, merge=False)


@pytest.mark.parametrize("case", range(5))
def test_bad_surfaces_are_refused_with_a_reason(closed_vessel, case):
    v, f = closed_vessel
    name, bv, bf, msg = _bad_inputs(v, f)[case]
    with pytest.raises(SynVAInputError, match=msg):
        prepare_surface(bv, bf)
    # the same reason from the editing entry points (arrays and trimesh alike)
    with pytest.raises(SynVAInputError, match=msg):
        editing.place_ostium((bv, bf), 0)
    if bv.shape[1] == 3 and bf.max() < len(bv):
        with pytest.raises(SynVAInputError, match=msg):
            editing.place_ostium(trimesh.Trimesh(bv, bf, process=False), 0)


def test_largest_piece(closed_vessel):
    v, f = closed_vessel
    _, bv, bf, _ = _bad_inputs(v, f)[0]
    lv, lf = largest_piece(np.vstack([bv, [[0, 0, 0]]]), bf[: len(f) + 10])
    assert len(lf) == len(f) and len(lv) == len(v)


def test_pieces_are_ranked_by_face_count_with_ties_in_vertex_order():
    big, mid, small = (trimesh.creation.icosphere(subdivisions=2), trimesh.creation.icosphere(subdivisions=1),
                       trimesh.creation.box())
    parts = [small, big, mid, mid]  # the two equal spheres: the one whose vertices come first ranks first
    shifts = [(0.0, 0, 0), (5.0, 0, 0), (10.0, 0, 0), (15.0, 0, 0)]
    v, f, n = [], [], 0
    for m, d in zip(parts, shifts):
        v.append(np.asarray(m.vertices) + d)
        f.append(np.asarray(m.faces) + n)
        n += len(m.vertices)
    v, f = np.vstack(v + [[[50.0, 0, 0]]]), np.vstack(f)  # and an unused vertex, which is no piece
    assert piece_sizes(v, f).tolist() == [320, 80, 80, 12]
    for rank, (x, nf) in enumerate([(5.0, 320), (10.0, 80), (15.0, 80), (0.0, 12)]):
        pv, pf = largest_piece(v, f, rank)
        assert len(pf) == nf and np.allclose(pv.mean(axis=0), [x, 0, 0], atol=1e-9)
    assert np.array_equal(largest_piece(v, f)[1], largest_piece(v, f, 0)[1])
    for bad in (4, -1, 1.0, True):
        with pytest.raises(SynVAInputError, match="rank must be an integer from 0 to 3"):
            largest_piece(v, f, bad)


def test_add_aneurysm_on_a_closed_vessel(closed_vessel):
    """A closed vessel is valid input (once crashed inside stitch, which expected other openings)."""
    v, f = closed_vessel
    o = editing.place_ostium((v, f), len(v) // 3)
    s = editing.add_aneurysm((v, f), o, rng=0)
    assert s.validate()["ok"]
    assert s.meta["expected_openings"] == 0 and (s.labels == 1).any()


def test_editing_a_triangle_soup_equals_editing_the_merged_mesh(closed_vessel):
    v, f = closed_vessel
    sv, sf = _soup(v, f)
    vid = len(v) // 3
    j, k = np.argwhere(f == vid)[0]
    soup_vid = int(3 * j + k)  # the soup's copy of vertex vid
    assert np.array_equal(sv[soup_vid], v[vid])
    o1 = editing.place_ostium((v, f), vid)
    o2 = editing.place_ostium((sv, sf), soup_vid)
    # the same surface point (ids differ: the merged soup keeps the soup's order of first copies)
    assert np.array_equal(o2.centroid, o1.centroid) and o2.contour_radius == pytest.approx(o1.contour_radius)
    np.testing.assert_allclose(o2.normal, o1.normal, atol=1e-9)


def test_morphology_refuses_unmerged_and_bad_arrays(closed_vessel):
    v, f = closed_vessel
    sv, sf = _soup(v, f)
    with pytest.raises(SynVAInputError, match="duplicate vertices"):
        compute_morphology(sv, sf, np.zeros(len(sv), np.int8))
    nan_v = v.copy()
    nan_v[0] = np.nan
    with pytest.raises(SynVAInputError, match="finite"):
        compute_morphology(nan_v, f, np.zeros(len(v), np.int8))


def test_one_reader_for_files(closed_vessel, tmp_path):
    v, f = closed_vessel
    trimesh.Trimesh(v, f, process=False).export(tmp_path / "v.stl")  # STL: one copy per triangle
    rv, rf = read_surface(tmp_path / "v.stl")
    assert len(rv) == len(v) and len(rf) == len(f)
    assert trimesh.Trimesh(rv, rf, process=False).is_watertight
    _, bv, bf, _ = _bad_inputs(v, f)[0]
    trimesh.Trimesh(bv, bf, process=False).export(tmp_path / "two.ply")
    with pytest.raises(SynVAInputError, match="disconnected pieces"):
        read_surface(tmp_path / "two.ply")
    (tmp_path / "junk.ply").write_text("not a mesh")
    with pytest.raises(SynVAError):
        read_surface(tmp_path / "junk.ply")
    with pytest.raises(SynVAInputError, match="does not exist"):
        read_surface(tmp_path / "missing.stl")


def test_vmtk4aneurysms_soup_edits(realdata):
    """trimesh.load(..., process=False) gives a soup (102,594 vertices for 34,198 faces): editing merges it."""
    p = realdata / "vmtk4aneurysms" / "aneurysm_model_healthy_vasculature.stl"
    if not p.is_file():
        pytest.skip("vmtk4aneurysms model not present")
    m = trimesh.load(p, process=False)
    assert len(m.vertices) == 3 * len(m.faces)
    o = editing.place_ostium(m, len(m.vertices) // 2)
    s = editing.add_aneurysm(m, o, rng=0)
    assert s.validate()["ok"] and (s.labels == 1).any()


def test_unpinch_splits_a_vertex_where_boundary_loops_touch(realdata):
    """Two fans meeting at one vertex (a bowtie of two triangles; IntrA AN140-18's ragged cut) get
    one vertex each: the boundary then reads as separate loops, with the same loops the pinched
    walk finds, every face keeps its corners' positions within a millionth of an edge, and the
    copy survives the merge of exact duplicates; a surface without pinches is returned as it is."""
    from synva_lite.geometry.surface import unpinch
    from synva_lite.geometry.topology import boundary_loops

    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [-1, 0, 0], [-1, -1, 0]], float)
    f = np.array([[0, 1, 2], [0, 3, 4]])
    with pytest.raises(SynVAInputError, match="non-manifold boundary"):
        boundary_loops(f)
    v2, f2, k = unpinch(v, f)
    assert k == 1 and len(v2) == 6 and f2[0, 0] == 0 and f2[1, 0] == 5
    np.testing.assert_allclose(v2[f2], v[f], atol=2e-6)
    assert sorted(map(len, boundary_loops(f2))) == [3, 3]
    assert len(prepare_surface(v2, f2, single_piece=False)[0]) == 6
    # a chain of three triangles pinched at two vertices, the middle one last: its second pinch
    # vertex is split after its first has become a copy
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [-1, 0, 0], [-1, -1, 0], [-2, 0, 0], [-2, 1, 0]], float)
    f = np.array([[0, 1, 2], [3, 5, 6], [0, 3, 4]])
    v2, f2, k = unpinch(v, f)
    assert k == 2 and f2[2].tolist() == [7, 8, 4]
    np.testing.assert_allclose(v2[f2], v[f], atol=3e-6)
    assert sorted(map(len, boundary_loops(f2))) == [3, 3, 3]
    path = realdata / "intra" / "generated" / "vessel" / "obj" / "ArteryObjAN140-18.obj"
    v, f = read_surface(path, repair=True)
    v2, f2, k = unpinch(v, f)
    assert k >= 1
    np.testing.assert_allclose(v2[f2], v[f], atol=1e-5)
    assert sorted(map(len, boundary_loops(f2))) == sorted(map(len, boundary_loops(f, pinched=True)))
    same = unpinch(v2, f2)
    assert same[2] == 0 and np.array_equal(same[1], f2)
