"""What a real vessel's tree keeps: skeleton pieces joined across a wall between touching vessels, and
cycles cut at one end instead of losing a branch (issue 48, item 2)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.sparse import coo_matrix

from synva_lite.geometry.skeleton import Skeleton
from synva_lite.trees import from_mesh
from synva_lite.trees.extraction.extract import ExtractParams
from synva_lite.trees.extraction.network import reattach_pieces

#: the extraction before this change: the largest skeleton piece only, a cycle's branch dropped whole
OLD_RULE = ExtractParams(reattach_length=0, cycle_inside=1e9)


def _two_axes(gap):
    """Two parallel skeleton chains along z, 0.25 apart, radius 1, the second ``gap`` away in x (and
    shorter, so the first is the largest piece), and the two unit cylinders around them as one
    surface."""
    z1, z2 = np.arange(-4.0, 4.01, 0.25), np.arange(-3.0, 3.01, 0.25)
    pts = np.r_[np.c_[0 * z1, 0 * z1, z1], np.c_[0 * z2 + gap, 0 * z2, z2]]
    n1 = len(z1)
    i = np.r_[np.arange(n1 - 1), n1 + np.arange(len(z2) - 1)]
    adj = coo_matrix((np.full(2 * len(i), 0.25), (np.r_[i, i + 1], np.r_[i + 1, i])), shape=(len(pts),) * 2).tocsr()
    comp = np.r_[np.zeros(n1, int), np.ones(len(z2), int)]
    cyl = [trimesh.creation.cylinder(radius=1.0, height=10.0, sections=64) for _ in range(2)]
    cyl[1].apply_translation((gap, 0.0, 0.0))
    both = trimesh.util.concatenate(cyl)
    return Skeleton(pts, np.ones(len(pts)), adj), comp, (both.vertices, both.faces)


@pytest.mark.parametrize("gap, joined", [(1.8, True), (2.6, True), (5.0, False)])
def test_a_piece_is_joined_across_a_wall_and_not_across_open_space(gap, joined):
    """Overlapping tubes (1.8 apart: the overlap reads as outside, 0.1 from the walls), tubes 0.6 apart
    (0.3 from a wall at most) are joined; tubes 3 apart (1.5 from any wall) are not."""
    skel, comp, surface = _two_axes(gap)
    report = {}
    out, alive = reattach_pieces(skel, comp, 0, ExtractParams(), report, surface)
    assert alive.all() == joined and report["skeleton_pieces_reattached"] == int(joined)
    added = (out.adjacency != skel.adjacency).nnz
    assert added == (2 if joined else 0)  # one symmetric edge, between the closest voxels
    if joined:
        a, b = sorted(np.unique((out.adjacency - skel.adjacency).nonzero()[0]))
        assert out.points[a][0] == 0.0 and out.points[b][0] == gap
        assert abs(out.points[a][2]) <= 3.0 and out.points[a][2] == out.points[b][2]
        assert (skel.adjacency != _two_axes(gap)[0].adjacency).nnz == 0  # the input is not changed
    # without the surface nothing is joined (the old behaviour)
    assert not reattach_pieces(skel, comp, 0, ExtractParams(), {}, None)[1].all()


def test_a_crossing_vessel_cut_off_in_the_skeleton_is_joined_back(realdata):
    """IntrA AN157-7: a crossing vessel's skeleton is a separate piece of 216 voxels; the old rule
    dropped it and the tree covered 61 % of the surface."""
    path = realdata / "intra" / "generated" / "vessel" / "obj" / "ArteryObjAN157-7.obj"
    old, new = from_mesh(path, OLD_RULE), from_mesh(path)
    assert old.meta["skeleton_pieces_dropped"] == 1 and old.meta["coverage"] < 0.65
    assert new.meta["skeleton_pieces_reattached"] == 1 and new.meta["skeleton_pieces_dropped"] == 0
    assert new.meta["coverage"] >= 0.98 and new.meta["ends"] > old.meta["ends"]


def test_a_loop_is_cut_at_one_end_not_dropped(realdata):
    """IntrA AN173-8: a vessel that loops back to its bifurcation closes a skeleton cycle; dropping the
    loop's branch left 57 % covered; cutting it where it meets the junction keeps all of it."""
    path = realdata / "intra" / "generated" / "vessel" / "obj" / "ArteryObjAN173-8.obj"
    old, new = from_mesh(path, OLD_RULE), from_mesh(path)
    assert old.meta["cycles_broken"] == new.meta["cycles_broken"] == 1
    assert old.meta["coverage"] < 0.6 and new.meta["coverage"] >= 0.99
    assert not new.validate() and new.meta["ends"] == old.meta["ends"] + 1


def test_the_one_end_cut_leaves_p1_trees_alone():
    """A procedural tree has no cycle or stray piece: the new rules give the same tree, node for node."""
    from synva_lite.procedural.tree import generate_tree

    t = generate_tree(seed=3)
    a, b = from_mesh(t.mesh, OLD_RULE), from_mesh(t.mesh)
    assert np.array_equal(a.position, b.position) and np.array_equal(a.radii, b.radii)
