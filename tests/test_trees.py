"""Vessel trees: the ring spline basis, the tree representation and its files, trees from P1
centerlines, the 13 features."""

from __future__ import annotations

import numpy as np
import pytest

from synva_lite import SynVAFormatError, SynVAInputError, generate_vessel
from synva_lite.trees import (FEATURE_NAMES, N_CHANNELS, TreeStats, VesselTree, fit_ring, from_centerlines, load_tree,
                              ring_points, ring_radius, tree_features, tree_from_graph)
from synva_lite.trees.extraction.build import circle_ring
from synva_lite.trees.representation.rings import N_FREE
from tree_builders import line, tube_tree


def test_ring_fit_of_a_circle_and_an_ellipse():
    c = np.array([1.0, -2.0, 0.5])
    pts = circle_ring(c, [0.3, 0.2, 1.0], 2.0, 48)
    ctrl, knots = fit_ring(pts, center=c)
    assert ctrl.shape == (8, 3) and knots.shape == (12,)
    np.testing.assert_array_equal(ctrl[N_FREE:], ctrl[:3])  # the periodic redundancy
    back = ring_points(ctrl, knots, 200, center=c)
    rad = np.linalg.norm(back - c, axis=1)
    # 5 free cubic control points approximate a circle within about 1 % of its radius
    assert np.abs(rad / 2.0 - 1).max() < 0.015
    assert ring_radius(ctrl, knots) == pytest.approx(2.0, rel=0.01)
    # an ellipse of aspect 2 keeps its semi-axes within 10 % (5 free control points: a coarse basis;
    # measured 2.79 for 3.0 and 1.62 for 1.5)
    a = 2 * np.pi * np.arange(64) / 64
    ell = np.stack([3 * np.cos(a), 1.5 * np.sin(a), np.zeros(64)], axis=1)
    e = ring_points(*fit_ring(ell), 400)
    assert np.ptp(e[:, 0]) / 2 == pytest.approx(3.0, rel=0.1) and np.ptp(e[:, 1]) / 2 == pytest.approx(1.5, rel=0.1)
    assert np.ptp(e[:, 0]) > 1.7 * np.ptp(e[:, 1])
    with pytest.raises(SynVAInputError, match="contour"):
        fit_ring(ell[:3])


@pytest.fixture(scope="module")
def p1_trees():
    return [(v, from_centerlines(v.centerlines)) for v in (generate_vessel(seed=s) for s in range(3))]


def test_tree_from_p1_centerlines(p1_trees):
    for v, t in p1_trees:
        assert t.validate() == []
        k = t.child_count
        # one bifurcation (the junction) plus the root, which splits the longest path in two
        assert int((k == 2).sum()) == 2 and int((k == 0).sum()) == 3
        assert k[0] == 2
        # radii: the rings carry the branch radii
        radii = set(np.round(v.centerlines.radii, 6))
        assert all(min(abs(r - x) for x in radii) < 0.02 * max(radii) for r in t.radii)
        # pre-order: every parent precedes its children, depth and slot consistent
        assert np.all(t.parent[1:] < np.arange(1, len(t)))
        assert np.all(t.depth[1:] == t.depth[t.parent[1:]] + 1)
        assert set(t.child_slot[1:]) <= {1, 2}


def test_node_vectors_round_trip_and_files(p1_trees, tmp_path):
    _, t = p1_trees[0]
    x = t.node_vectors()
    assert x.shape == (len(t), N_CHANNELS) == (len(t), 39)
    back = VesselTree.from_node_vectors(t.parent, x)
    np.testing.assert_allclose(back.position, t.position, atol=1e-9)
    np.testing.assert_array_equal(back.control, t.control)
    path = t.save(tmp_path / "t.npz")
    u = load_tree(path)
    np.testing.assert_array_equal(u.position, t.position)
    assert u.meta == t.meta
    with np.load(path, allow_pickle=False) as z:  # readable without synva_lite
        assert set(z.files) == {"header", "parent", "position", "control", "knots"}
    (tmp_path / "bad.npz").write_bytes(b"nope")
    with pytest.raises(SynVAFormatError, match=r"not a synva_lite tree \(not a \.npz archive; expected a \.npz tree"):
        load_tree(tmp_path / "bad.npz")
    np.savez(tmp_path / "other.npz", x=np.zeros(3))  # an archive, but not a tree
    with pytest.raises(SynVAFormatError, match="not a synva_lite tree \\(KeyError"):
        load_tree(tmp_path / "other.npz")
    with pytest.raises(SynVAFormatError, match="no such file"):
        load_tree(tmp_path / "missing.npz")


def test_validate_catches_broken_trees(p1_trees):
    _, t = p1_trees[0]
    bad = VesselTree(parent=t.parent.copy(), position=t.position, control=t.control, knots=t.knots)
    bad.parent[5] = 7  # a parent after its child
    assert any("pre-order" in p for p in bad.validate())
    tri = VesselTree(parent=[-1, 0, 0, 0], position=np.zeros((4, 3)), control=np.zeros((4, 8, 3)),
                     knots=np.tile(np.arange(12.0), (4, 1)))
    assert any("more than two children" in p for p in tri.validate())
    jump = VesselTree(parent=[-1, 0, 1, 0, 2], position=np.zeros((5, 3)), control=np.zeros((5, 8, 3)),
                      knots=np.tile(np.arange(12.0), (5, 1)))
    assert any("breaks the pre-order" in p for p in jump.validate())
    with pytest.raises(SynVAInputError, match="invalid tree"):
        tri.save("/tmp/never.npz")


def test_binarisation_of_a_star():
    # a node with four neighbours: binarised by zero-length copies
    pos = np.array([[0, 0, 0], [1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -2, 0], [2, 0, 0], [-2.5, 0, 0]], float)
    edges = [(0, 1), (0, 2), (0, 3), (0, 4), (1, 5), (2, 6)]
    rings = [circle_ring(p, [0, 0, 1], 0.2, 16) for p in pos]
    t = tree_from_graph(pos, edges, rings)
    assert t.validate() == [] and t.child_count.max() <= 2
    # the root (the longest path's midpoint) has four children: c0 + copy(c1 + copy(c2, c3)), two copies
    assert t.child_count[0] == 2 and len(t) == len(pos) + 2
    assert np.sum(np.all(t.position == 0, axis=1)) == 3  # the root and its two zero-length copies
    # one junction (the root with its copies) with the four neighbours, all three nodes bifurcating
    (head, nbrs), = t.junctions()
    assert head == 0 and len(nbrs) == 4 and np.allclose(np.sort(np.abs(t.position[nbrs]).max(axis=1)), [1, 1, 1, 2])
    assert np.array_equal(np.flatnonzero(t.bifurcating), np.flatnonzero(np.all(t.position == 0, axis=1)))


def test_stats_normalise_and_clip(p1_trees):
    trees = [t for _, t in p1_trees]
    st = TreeStats.fit(trees)
    z = st.normalize(trees[0].node_vectors())
    assert np.abs(z).max() <= 3.0
    np.testing.assert_allclose(st.denormalize(st.normalize(trees[1].node_vectors())), trees[1].node_vectors(),
                               atol=1e-9 + 1e-9 * np.abs(trees[1].node_vectors()).max())
    back = TreeStats.from_dict(st.to_dict())
    np.testing.assert_array_equal(back.scale, st.scale)


def test_features_of_p1_trees(p1_trees):
    f = np.array([tree_features(t) for _, t in p1_trees])
    assert f.shape == (3, len(FEATURE_NAMES)) and np.all(np.isfinite(f))
    for (v, t), row in zip(p1_trees, f):
        d = dict(zip(FEATURE_NAMES, row))
        r0, r1, r2 = v.centerlines.radii
        # P1 radii follow Murray's law at the junction; the root's split is a continuation (same radius)
        assert d["radius_max"] == pytest.approx(r0, rel=0.02) and d["radius_min"] == pytest.approx(min(r1, r2), rel=0.02)
        assert d["total_length"] == pytest.approx(sum(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()
                                                      for p in v.centerlines.points), rel=0.02)
        assert d["tortuosity"] >= 1.0 and 0 < d["compactness"] <= 1.0
        assert d["mean_branch_length"] == pytest.approx(d["total_length"] / 3)  # three branches
        # one bifurcation (the root's split is not one): Murray's law holds there, and the angle is
        # the angle between the two child branches' first segments
        assert d["murray_deviation"] < 0.05
        assert d["symmetry"] == pytest.approx(min(r1, r2) / max(r1, r2), rel=0.03)
        d1, d2 = (np.asarray(p[1] - p[0]) for p in v.centerlines.points[1:])
        expect = np.degrees(np.arccos(d1 @ d2 / np.linalg.norm(d1) / np.linalg.norm(d2)))
        assert d["bifurcation_angle"] == pytest.approx(expect, abs=15)


def test_ring_alignment_reads_the_tilt_of_each_ring():
    """A straight tube of circular rings in planes tilted by a known angle against the axis gives
    |cos| of that angle at every node (analytic); the rings of a P1 vessel's true tree sit squarely
    (|cos| near 1)."""
    from scipy.spatial.transform import Rotation

    from synva_lite.trees import ring_alignment

    ang = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    circle = np.column_stack([np.cos(ang), np.sin(ang), np.zeros_like(ang)])  # plane normal z
    for tilt_deg in (0.0, 30.0, 60.0, 90.0):
        R = Rotation.from_euler("x", tilt_deg, degrees=True).as_matrix()
        ctrl, knots = fit_ring(circle @ R.T, center=np.zeros(3))
        n = 6
        tree = VesselTree(parent=np.arange(-1, n - 1), position=np.column_stack([np.zeros(n), np.zeros(n), np.arange(n)]),
                          control=np.repeat(ctrl[None], n, axis=0), knots=np.repeat(knots[None], n, axis=0))
        c = ring_alignment(tree)
        assert c.shape == (n - 1,)
        np.testing.assert_allclose(c, abs(np.cos(np.radians(tilt_deg))), atol=1e-6)
    t = from_centerlines(generate_vessel(seed=0).centerlines, spacing=1.0)
    assert np.median(ring_alignment(t)) > 0.97


# ---- centerline frames ------------------------------------------------------------------------------

def _planar_arc_tree(n=30, bend=2.0, r_arc=8.0):
    """A circular arc in the xz-plane, rings square to it; node 10 repeated (a zero-length edge)."""
    a = np.linspace(0.0, bend, n)
    pos = np.column_stack([r_arc * np.sin(a), np.zeros(n), r_arc * (1 - np.cos(a))])
    pos = np.insert(pos, 10, pos[10], axis=0)
    tan = np.gradient(pos, axis=0)
    tan[10] = tan[11] = tan[9]
    rings = [circle_ring(p, d, 1.0, 16) for p, d in zip(pos, tan)]
    return tree_from_graph(pos, [(i, i + 1) for i in range(len(pos) - 1)], rings)


def test_centerline_frames_of_a_planar_arc_stay_in_its_plane():
    """Analytic: along a planar curve the rotation-minimising frame does not spin, so ``v`` stays
    the plane's normal (+-y) at every node and ``u`` lies in the plane; a zero-length edge takes its
    parent's frame; every frame is a rotation (orthonormal, det +1)."""
    from synva_lite.trees.representation.frames import node_frames

    tree = _planar_arc_tree()
    F = node_frames(tree)
    np.testing.assert_allclose(np.einsum("nij,nkj->nik", F, F), np.broadcast_to(np.eye(3), F.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(F), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.abs(F[:, 1, 1]), 1.0, atol=1e-9)  # v = +-y everywhere
    assert len(set(np.sign(F[:, 1, 1]))) == 1  # ... and never flips
    np.testing.assert_allclose(F[:, 0, 1], 0.0, atol=1e-9)  # u in the xz-plane
    # t is the edge into each node (the root: the edge to its child)
    d = tree.position[1:] - tree.position[tree.parent[1:]]
    ok = np.linalg.norm(d, axis=1) > 0
    np.testing.assert_allclose(F[1:][ok, 2], d[ok] / np.linalg.norm(d[ok], axis=1)[:, None], atol=1e-12)
    assert (~ok).sum() == 1
    zero = int(np.flatnonzero(~ok)[0]) + 1
    np.testing.assert_array_equal(F[zero], F[tree.parent[zero]])


def test_ring_coordinates_in_centerline_frames_turn_with_the_vessel():
    """Rotating a tree (positions and rings) leaves its node-frame ring coordinates unchanged, on a
    P1 vessel and a multi-bifurcation procedural tree; to_frame and from_frame are inverse; the
    tangential coordinate of a true ring is small against its radius, the world coordinates are not."""
    from scipy.spatial.transform import Rotation

    from synva_lite.procedural.tree import generate_tree
    from synva_lite.trees.representation.frames import from_frame, to_frame

    for tree in (from_centerlines(generate_vessel(seed=3).centerlines, spacing=1.0), generate_tree(2).to_tree()):
        local = to_frame(tree)
        assert local.meta["ring_frame"] == "centerline"
        np.testing.assert_allclose(from_frame(local).control, tree.control, atol=1e-12)
        for s in range(3):
            R = Rotation.random(random_state=s).as_matrix()
            turned = VesselTree(parent=tree.parent, position=tree.position @ R.T, control=tree.control @ R.T,
                                knots=tree.knots)
            np.testing.assert_allclose(to_frame(turned).control, local.control, atol=1e-9)
        r = tree.radii[:, None]
        assert np.median(np.abs(local.control[:, :N_FREE, 2]) / r) < 0.1


def test_counterclockwise_runs_the_same_ring_backwards():
    """A clockwise ring (seen from the tip of the axis) gets its control points reversed and then
    winds counterclockwise, tracing the same curve (dense samples coincide); a counterclockwise ring
    is left as it is."""
    from scipy.spatial import cKDTree

    from synva_lite.trees.representation.rings import counterclockwise

    a = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    pts = np.column_stack([2 * np.cos(a), np.sin(a) + 0.3 * np.cos(2 * a), 0.1 * np.sin(3 * a)])
    ccw, knots = fit_ring(pts)
    cw, _ = fit_ring(pts[::-1])
    np.testing.assert_array_equal(counterclockwise(ccw, [0, 0, 1]), ccw)
    turned = counterclockwise(cw, [0, 0, 1])
    assert np.abs(turned - cw).max() > 0.5
    np.testing.assert_array_equal(counterclockwise(turned, [0, 0, 1]), turned)
    np.testing.assert_array_equal(turned[5:], turned[:3])  # periodic copies kept
    p0, p1 = ring_points(cw, knots, 400), ring_points(turned, knots, 400)
    assert max(cKDTree(p0).query(p1)[0].max(), cKDTree(p1).query(p0)[0].max()) < 1e-9
    x, y = turned[:5, 0], turned[:5, 1]
    assert (x * np.roll(y, -1) - np.roll(x, -1) * y).sum() > 0


def test_steps_in_parent_frames_of_a_planar_arc():
    """Analytic: along a circular arc every step is a chord ``c = 2 r sin(d / 2)`` turned by the
    angle ``d`` between successive chords, so in its parent's step frame it is ``(+-c sin d, 0,
    c cos d)`` (the arc lies in the xz-plane, the root's frame is the world axes, so ``v = y``); the
    zero-length edge is the step 0 and the step after it still turns by ``d``; decode_steps inverts."""
    from synva_lite.trees.representation.frames import decode_steps, encode_steps

    a = np.linspace(0.0, 2.0, 30)
    pos = np.column_stack([8.0 * np.sin(a), np.zeros(30), 8.0 * (1 - np.cos(a))])
    pos = np.insert(pos, 10, pos[10], axis=0)  # node 11 repeats node 10
    n = len(pos)
    tree = VesselTree(parent=np.arange(-1, n - 1), position=pos, control=np.zeros((n, 8, 3)),
                      knots=np.tile(np.arange(12.0), (n, 1)))
    e = encode_steps(tree)
    np.testing.assert_allclose(decode_steps(tree.parent, e), tree.position, atol=1e-12)
    d = 2.0 / 29
    c = 2 * 8.0 * np.sin(d / 2)
    np.testing.assert_allclose(e[11], 0.0, atol=1e-15)
    rows = [i for i in range(2, len(tree)) if i != 11]
    np.testing.assert_allclose(e[rows, 2], c * np.cos(d), atol=1e-9)
    np.testing.assert_allclose(e[rows, 1], 0.0, atol=1e-9)
    np.testing.assert_allclose(np.abs(e[rows, 0]), c * np.sin(d), atol=1e-9)
    np.testing.assert_allclose(e[1], tree.position[1] - tree.position[0], atol=1e-12)  # the root's frame: world axes


def test_steps_in_parent_frames_turn_with_the_vessel():
    """Turning a tree about its root: the root's own steps turn with it, every other step keeps its
    third coordinate and its length across (one roll per branch off the root); RotatedSteps gives
    what encode_steps gives on the turned tree, on a P1 vessel and on a multi-bifurcation
    procedural tree (which has zero-length copies from binarisation); decode_steps inverts both."""
    from scipy.spatial.transform import Rotation

    from synva_lite.procedural.tree import generate_tree
    from synva_lite.trees.representation.frames import RotatedSteps, decode_steps, encode_steps

    for tree in (from_centerlines(generate_vessel(seed=3).centerlines, spacing=1.0), generate_tree(2).to_tree()):
        tree = VesselTree(parent=tree.parent, position=tree.position - tree.position[0], control=tree.control,
                          knots=tree.knots)
        zero = np.linalg.norm(tree.position[1:] - tree.position[tree.parent[1:]], axis=1) < 1e-12
        e, fast = encode_steps(tree), RotatedSteps(tree)
        world = tree.parent == 0
        for s in range(3):
            R = Rotation.random(random_state=s).as_matrix()
            turned = VesselTree(parent=tree.parent, position=tree.position @ R.T, control=tree.control,
                                knots=tree.knots)
            e2 = encode_steps(turned)
            np.testing.assert_allclose(fast(R), e2, atol=1e-9)
            np.testing.assert_allclose(decode_steps(tree.parent, e2), turned.position, atol=1e-9)
            np.testing.assert_allclose(e2[world], e[world] @ R.T, atol=1e-9)
            inner = ~world & (tree.parent >= 0) & ~np.r_[False, zero][np.maximum(tree.parent, 0)]
            np.testing.assert_allclose(e2[inner, 2], e[inner, 2], atol=1e-9)
            np.testing.assert_allclose(np.linalg.norm(e2[inner, :2], axis=1), np.linalg.norm(e[inner, :2], axis=1),
                                       atol=1e-9)
            assert np.abs(e2[inner, :2] - e[inner, :2]).max() > 1e-3  # ... but it does roll


def test_branch_contacts_find_loops_and_crossings_but_not_fused_daughters():
    from synva_lite.trees import branch_contacts
    from synva_lite.trees.representation.features import segment_pair_distance

    straight = tube_tree([line([0, 0, 0], [20, 0, 0])])
    assert branch_contacts(straight).shape == (0, 2)
    # a helix of radius 5 over 400 degrees, rising 0.8 per turn: its last 40 degrees run over its
    # first 40, 0.8 apart, less than two tube radii
    a = np.radians(np.linspace(0, 400, 140))
    helix = tube_tree([np.column_stack([5 * np.sin(a), 5 * (1 - np.cos(a)), 0.8 * a / (2 * np.pi)])])
    c = branch_contacts(helix)
    assert len(c) > 0
    ang = helix.position[:, 2] / 0.8 * 360  # the helix angle of each node
    lo, hi = np.minimum(ang[c[:, 0]], ang[c[:, 1]]), np.maximum(ang[c[:, 0]], ang[c[:, 1]])
    assert np.all((lo < 50) & (hi > 350))  # one side at the start, the other at the end, over it
    # a planar 355-degree ring: its two ends are 0.44 apart, so the capsules of the end edges
    # overlap, but each end is cut flat and the end discs face each other with a gap of 0.38-0.55
    a = np.radians(np.linspace(0, 355, 120))
    ring = tube_tree([np.column_stack([5 * np.sin(a), 5 * (1 - np.cos(a)), 0 * a])])
    ends = np.flatnonzero(ring.child_count == 0)
    assert np.linalg.norm(ring.position[ends[0]] - ring.position[ends[1]]) < 0.5
    assert branch_contacts(ring).shape == (0, 2)
    # daughters 20 degrees apart stay fused (their tubes touch) for 5.8 units past the junction,
    # beyond the near zone of 2 x 2 radii; the contact slides back to the junction: no handle
    d = np.radians(10)
    up, down = 20 * np.array([np.cos(d), np.sin(d), 0]), 20 * np.array([np.cos(d), -np.sin(d), 0])
    fused = tube_tree([line([0, 0, 0], [-10, 0, 0]), line([0, 0, 0], up), line([0, 0, 0], down)])
    s = 4.0
    assert segment_pair_distance([up * s / 20], [up * (s + 0.5) / 20], [down * s / 20], [down * (s + 0.5) / 20])[0] < 2
    assert branch_contacts(fused).shape == (0, 2)
    # daughters at right angles, the second turning back across the first: one crossing
    h = 6 / np.sqrt(2)
    cross = tube_tree([line([0, 0, 0], [-10, 0, 0]), line([0, 0, 0], [14, 14, 0]),
                       np.vstack([line([0, 0, 0], [h, -h, 0]), line([h, -h, 0], [h, 10, 0])[1:]])])
    c = branch_contacts(cross)
    assert len(c) > 0
    hit = cross.position[np.unique(c)]
    # all at the crossing: tubes of radius 1 meeting at 45 degrees touch up to 2 / sin 45 = 2.83 from
    # it, and an edge's far node lies up to one step (0.5) beyond
    assert np.all(np.linalg.norm(hit[:, :2] - [h, h], axis=1) < 3.4)
    with pytest.raises(SynVAInputError, match="reach"):
        branch_contacts(straight, reach=-1.0)


def test_segment_pair_distance_matches_dense_sampling():
    from synva_lite.trees.representation.features import segment_pair_distance

    rng = np.random.default_rng(3)
    a0, a1, b0, b1 = (rng.normal(size=(400, 3)) for _ in range(4))
    b1[:40] = b0[:40]  # a point and a segment
    a1[40:80] = a0[40:80]
    a1[80:100], b1[80:100] = a0[80:100], b0[80:100]  # two points
    b1[100:140] = b0[100:140] + 0.7 * (a1[100:140] - a0[100:140])  # parallel segments
    d = segment_pair_distance(a0, a1, b0, b1)
    s = np.linspace(0, 1, 801)[:, None]
    ref = np.array([np.linalg.norm((a0[k] + s * (a1[k] - a0[k]))[:, None] - (b0[k] + s * (b1[k] - b0[k]))[None],
                                   axis=2).min() for k in range(400)])
    # sampling overestimates by at most half a step of the longer segment; never below the exact value
    assert np.all(ref >= d - 1e-12) and np.all(ref - d < 0.01)
    np.testing.assert_allclose(d[80:100], np.linalg.norm(a0[80:100] - b0[80:100], axis=1), rtol=1e-12)
