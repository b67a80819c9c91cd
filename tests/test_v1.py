"""SynVA-V1: the topology grammar (exact round trips, the mask), the GPT (training and sampling)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from synva_lite import SynVAInputError
from synva_lite.v1 import topology as T


def _random_binary_tree(rng, n_bif):
    """A random pre-order parent array with ``n_bif`` bifurcations and chains of 0..9 nodes."""
    cc = []
    slots = 1
    first = True
    bif_left = n_bif
    while slots:
        chain = int(rng.integers(0, 10))
        if first:
            d = 1 if rng.random() < 0.3 else (2 if bif_left else 0)
            cc.append(d)
            first = False
        else:
            cc += [1] * chain
            d = 2 if (bif_left and rng.random() < 0.6) else 0
            cc.append(d)
        bif_left -= d == 2
        slots += d - 1
    return T.parent_from_child_counts(cc)


def test_events_round_trip_exactly_on_random_trees():
    rng = np.random.default_rng(0)
    for k in range(300):
        par = _random_binary_tree(rng, int(rng.integers(0, 8)))
        tok = T.encode(par)
        assert tok[0] == T.BOS and tok[-1] == T.EOS and tok[1] == 0
        np.testing.assert_array_equal(T.decode(tok), par)
        ev = T.events_from_child_counts(T.child_counts_from_parent(par))
        assert sum(d - 1 for _, d in ev) == -1  # the slot count closes exactly at the end
        assert all(d != 1 for _, d in ev[1:])


def test_grammar_errors_are_clear():
    with pytest.raises(SynVAInputError, match="chain of 70"):
        T.events_from_child_counts([1] * 71 + [0])
    with pytest.raises(SynVAInputError, match="open child slots"):
        T.parent_from_child_counts([2, 0])
    with pytest.raises(SynVAInputError, match="length without"):
        T.decode([T.BOS, 0, 66, 3])


def test_mask_on_hand_made_prefixes():
    m = T.allowed_mask(torch.tensor([[T.BOS]]), max_events=10)
    assert m[0].nonzero().flatten().tolist() == [0]  # only length 0 first
    m = T.allowed_mask(torch.tensor([[T.BOS, 0]]), max_events=10)
    assert m[0].nonzero().flatten().tolist() == [64, 65, 66]  # degree 1 only at the root
    m = T.allowed_mask(torch.tensor([[T.BOS, 0, 66]]), max_events=10)
    assert m[0, :64].all() and not m[0, T.EOS]  # two slots open: no EOS
    m = T.allowed_mask(torch.tensor([[T.BOS, 0, 64]]), max_events=10)
    assert m[0].nonzero().flatten().tolist() == [T.EOS]  # a single leaf closes the tree
    m = T.allowed_mask(torch.tensor([[T.BOS, 0, 66, 2]]), max_events=10)
    assert m[0].nonzero().flatten().tolist() == [64, 66]  # no second continuation
    m = T.allowed_mask(torch.tensor([[T.BOS, 0, 66, 2]]), max_events=3)
    assert m[0].nonzero().flatten().tolist() == [64]  # the budget forces leaves


@pytest.fixture(scope="module")
def tiny_model():
    rng = np.random.default_rng(1)
    parents = [_random_binary_tree(rng, int(rng.integers(1, 5))) for _ in range(24)]
    p = T.TopologyParams(n_layer=2, n_embd=32, n_head=2, epochs=10, batch_size=8, lr=3e-3, seed=3)
    return parents, p, T.train_topology(parents, p, progress=False)


def test_training_lowers_the_loss_and_repeats(tiny_model):
    parents, p, (model, hist) = tiny_model
    assert hist["loss"][-1] < 0.8 * hist["loss"][0]
    again, hist2 = T.train_topology(parents, p, progress=False)
    assert hist2["loss"] == hist["loss"]
    for a, b in zip(model.state_dict().values(), again.state_dict().values()):
        assert torch.equal(a, b)


def test_ten_thousand_draws_are_valid_trees(tiny_model):
    _, _, (model, _) = tiny_model
    draws = T.sample_topologies(model, 10_000, seed=0, max_events=24, batch_size=2500)
    assert len(draws) == 10_000
    for par in draws:
        cc = T.child_counts_from_parent(par)
        assert par[0] == -1 and np.all(par[1:] < np.arange(1, len(par))) and cc.max() <= 2
    assert len({len(p) for p in draws}) > 5  # not one fixed shape
    a = T.sample_topologies(model, 300, seed=5, max_events=24, batch_size=100)
    b = T.sample_topologies(model, 300, seed=5, max_events=24, batch_size=100)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))


@pytest.fixture(scope="module")
def small_v1():
    from synva_lite import generate_vessel
    from synva_lite.trees import from_centerlines
    from synva_lite.v1 import FlowParams, V1Generator, train_flow

    trees = [from_centerlines(generate_vessel(seed=s).centerlines, spacing=1.5) for s in range(12)]
    tp = T.TopologyParams(n_layer=2, n_embd=32, n_head=2, epochs=60, batch_size=8, lr=3e-3)
    topo, _ = T.train_topology([t.parent for t in trees], tp, progress=False)
    fp = FlowParams(width=48, layers=4, epochs=100, lr=2e-3, warmup_steps=20, batch_trees=4, group_size=4)
    flow, stats, hist = train_flow(trees, fp, progress=False)
    return trees, fp, hist, V1Generator(topo, tp, flow, fp, stats)


def test_flow_loss_falls_and_training_repeats(small_v1):
    from synva_lite.v1 import FlowParams, train_flow

    trees, _, hist, _ = small_v1
    assert hist["fm"][-1] < 0.5 * hist["fm"][0]
    p = FlowParams(width=16, layers=3, epochs=2, batch_trees=4, group_size=2, seed=7)
    m1, s1, h1 = train_flow(trees[:4], p, progress=False)
    m2, s2, h2 = train_flow(trees[:4], p, progress=False)
    assert h1 == h2
    np.testing.assert_array_equal(s1.scale, s2.scale)
    for a, b in zip(m1.state_dict().values(), m2.state_dict().values()):
        assert torch.equal(a, b)


def test_radius_consistency_counts_only_continuation_edges():
    """The term is zero for radii that change only into and out of a bifurcation (the data's
    convention gives the bifurcation node a daughter's ring), and for a step along a daughter it is
    that step's squared relative change over the counted edges, roots of a two-tree batch included."""
    from synva_lite.v1.losses import radius_consistency

    # tree A: 0 - 1 - 2 (bifurcation) -> 3 - 4 (leaf) and 5 (leaf); tree B: 6 - 7 - 8
    parent = torch.tensor([-1, 0, 1, 2, 3, 2, -1, 6, 7])
    r = torch.tensor([1.0, 1.0, 0.85, 0.8, 0.8, 0.55, 2.0, 2.0, 2.0])
    assert float(radius_consistency(r, parent)) == 0.0
    # counted: 0->1, 3->4, 6->7, 7->8 (not 1->2 into the bifurcation, not 2->3 or 2->5 out of it)
    r[4] = 0.88
    assert float(radius_consistency(r, parent)) == pytest.approx((0.08 / 0.801) ** 2 / 4, rel=1e-5)
    r[4], r[2] = 0.8, 0.5  # a bifurcation node's own radius is free
    assert float(radius_consistency(r, parent)) == 0.0
    assert float(radius_consistency(r[:1], parent[:1])) == 0.0  # no edge at all


def test_flow_training_ignores_where_the_vessel_sits(small_v1):
    """Moving every training tree by tens of millimetres (where IntrA's trees sit in the scanner)
    changes neither the normalisation of the parent-relative steps nor the training history."""
    from synva_lite.trees.representation.tree import VesselTree
    from synva_lite.v1 import FlowParams, train_flow

    trees = small_v1[0][:4]
    moved = [VesselTree(parent=t.parent, position=t.position + [40.0, -60.0, 25.0], control=t.control,
                        knots=t.knots) for t in trees]
    p = FlowParams(width=16, layers=2, epochs=2, batch_trees=2, group_size=2, seed=3)
    _, s1, h1 = train_flow(trees, p, progress=False)
    _, s2, h2 = train_flow(moved, p, progress=False)
    np.testing.assert_allclose(s2.scale, s1.scale, rtol=1e-9, atol=1e-9)
    assert max(s1.scale[:3]) < 3.0  # steps of about 1.5: the root's place does not set the scale
    np.testing.assert_allclose(h2["fm"], h1["fm"], rtol=1e-4)


def test_centerline_rings_do_not_see_the_vessels_orientation(small_v1):
    """With ``ring_frame="centerline"`` the ring channels' normalisation is the same for a turned copy
    of the training trees (the node frames turn with the vessel); with the paper's world axes it is not."""
    from scipy.spatial.transform import Rotation

    from synva_lite.trees.representation.tree import VesselTree
    from synva_lite.v1 import FlowParams, train_flow
    from synva_lite.v1.treeflownet import CTRL

    trees = small_v1[0][:4]
    R = Rotation.from_euler("xyz", [40.0, -70.0, 15.0], degrees=True).as_matrix()
    turned = [VesselTree(parent=t.parent, position=t.position @ R.T, control=t.control @ R.T, knots=t.knots)
              for t in trees]
    diff = {}
    for frame in ("centerline", "world"):
        p = FlowParams(width=16, layers=2, epochs=1, batch_trees=2, group_size=2, seed=3, ring_frame=frame)
        _, s1, _ = train_flow(trees, p, progress=False)
        _, s2, _ = train_flow(turned, p, progress=False)
        diff[frame] = np.abs(s2.scale[CTRL] - s1.scale[CTRL]).max() / s1.scale[CTRL].max()
    assert diff["centerline"] < 1e-9
    assert diff["world"] > 1e-3


def test_sampled_rings_lie_square_to_the_centerline(small_v1):
    """The fixture's model (12 P1 trees, 100 epochs, centerline-frame rings) samples rings whose plane
    normal follows the edge into the node: median |cos| above 0.9 (measured 0.97). The same training
    with the paper's world-axis rings gives 0.53, about what a random tilt gives (0.5)."""
    from synva_lite.trees import ring_alignment
    from synva_lite.v1 import sample_geometry

    trees, fp, _, gen = small_v1
    assert fp.ring_frame == "centerline"
    out = sample_geometry(gen.flow_model, gen.stats, [t.parent for t in trees[:8]], fp, seed=1)
    assert np.median(np.concatenate([ring_alignment(t) for t in out])) > 0.9


def test_flow_params_name_the_bad_frame():
    from synva_lite.v1 import FlowParams

    with pytest.raises(SynVAInputError, match="position_frame must be 'parent' or 'world'"):
        FlowParams(position_frame="scanner")
    with pytest.raises(SynVAInputError, match="ring_frame must be"):
        FlowParams(ring_frame="parent")


def test_sampled_chains_are_as_straight_as_the_data(small_v1):
    """Steps learned in their parents' frames (the default ``position_frame="parent"``): the
    fixture's sampled chains are at most 10 % longer than their chords (feature ``tortuosity``:
    measured 1.01 to 1.05 on these 8 draws; the data 1.01 to 1.04). The same training with the
    paper's world-axis steps gave 1.15 to 1.64."""
    from synva_lite.trees import tree_features
    from synva_lite.trees.representation.features import FEATURE_NAMES
    from synva_lite.v1 import sample_geometry

    trees, fp, _, gen = small_v1
    assert fp.position_frame == "parent"
    out = sample_geometry(gen.flow_model, gen.stats, [t.parent for t in trees[:8]], fp, seed=1)
    tort = np.array([tree_features(t)[FEATURE_NAMES.index("tortuosity")] for t in out])
    assert tort.max() < 1.1, tort


def test_ot_pairing_lowers_the_transport_cost():
    from synva_lite.v1.flow import _ot_pair

    g = torch.Generator().manual_seed(0)
    x = torch.randn(4 * 10, 39, generator=g) + 3.0
    idx = torch.arange(4).repeat_interleave(10)
    z = torch.randn(x.shape, generator=g)
    zp = _ot_pair(z, x, idx, 4, 4)
    assert ((zp - x) ** 2).sum() <= ((z - x) ** 2).sum()
    # the noise rows are only regrouped per tree, never changed
    assert sorted(map(tuple, zp.reshape(4, -1).round(decimals=5).tolist())) == sorted(
        map(tuple, z.reshape(4, -1).round(decimals=5).tolist()))


def test_the_two_stages_give_the_trees_of_sample(small_v1):
    """healthy_vessel draws a topology, tests it, and only then integrates its geometry: the two
    stages give the trees of sample() for the same seed, and the branched test is the tree's."""
    from synva_lite.v1.generator import _branched

    *_, gen = small_v1
    for seed in range(4):
        parents, geometry_seed = gen._topologies(2, seed)
        for a, b in zip(gen._geometry(parents, geometry_seed), gen.sample(2, seed)):
            np.testing.assert_array_equal(a.parent, b.parent)
            np.testing.assert_array_equal(a.position, b.position)
            deg = b.child_count + (np.arange(len(b)) > 0)
            assert _branched(a.parent) == bool((deg >= 3).any())
    assert not _branched([-1, 0, 1, 2]) and _branched([-1, 0, 1, 1]) and _branched([-1, 0, 0, 0])


def test_the_generator_pickles_for_worker_processes(small_v1):
    """dataset.generate(workers=2) sends the generator to spawned workers: it comes back with the
    same weights and draws the same trees (TreeFlowNet's local classes cannot be pickled by name)."""
    import pickle

    *_, gen = small_v1
    gen.checkpoint_sha256 = "abc"
    back = pickle.loads(pickle.dumps(gen))
    assert back.checkpoint_sha256 == "abc" and back.meta == gen.meta
    for a, b in zip(gen.sample(2, 5), back.sample(2, 5)):
        np.testing.assert_array_equal(a.parent, b.parent)
        np.testing.assert_array_equal(a.position, b.position)
        np.testing.assert_array_equal(a.radii, b.radii)


def test_v1_samples_mesh_and_the_checkpoint_round_trips(small_v1, tmp_path):
    from synva_lite.trees import to_mesh
    from synva_lite.v1 import V1Generator

    *_, gen = small_v1
    trees = gen.sample(8, rng=1)
    assert all(t.validate() == [] for t in trees)
    ok = 0
    for t in trees:  # at least 3 of the 8 mesh (the loop stops at the third: each costs seconds)
        try:
            m = to_mesh(t)
            ok += m.is_watertight
        except Exception:  # noqa: BLE001 - counted below
            pass
        if ok == 3:
            break
    assert ok >= 3, ok  # a 12-tree, 100-epoch model; V1Generator.vessels redraws the rest
    path = gen.save(tmp_path / "v1.pt")
    again = V1Generator.load(path)
    for a, b in zip(gen.sample(2, rng=3), again.sample(2, rng=3)):
        np.testing.assert_array_equal(a.position, b.position)
    # a checkpoint from before the frame settings learned world-axis steps and rings
    from synva_lite.checkpoint import load_checkpoint, save_checkpoint
    from synva_lite.v1.generator import FORMAT

    d = load_checkpoint(path, format=FORMAT)
    for key in ("ring_frame", "position_frame"):
        del d["flow_params"][key]
    old = V1Generator.load(save_checkpoint(tmp_path / "old.pt", d, format=FORMAT))
    assert (old.flow_params.ring_frame, old.flow_params.position_frame) == ("world", "world")
    import pickle
    with open(tmp_path / "evil.pt", "wb") as fh:
        pickle.dump({"format": "synva-v1-1", "x": object()}, fh)
    with pytest.raises(Exception):
        V1Generator.load(tmp_path / "evil.pt")


def test_a_labeled_sample_on_a_v1_vessel(small_v1):
    *_, gen = small_v1
    s = gen.labeled_sample(rng=0)
    rep = s.validate()
    assert rep["ok"], rep["problems"]
    assert s.meta["generator"] == "SynVA-V1"
    assert set(np.unique(s.labels)) == {0, 1, 2}


def _arc_tree(n=40, bend=1.2, radius=1.0, rise=0.0):
    """An unbranched, bent tube (a circular arc, 40 units long; with ``rise`` per turn along y, a
    helix) as a spline tree."""
    from synva_lite.trees.extraction.build import circle_ring, tree_from_graph

    a = np.linspace(0.0, bend, n)
    R = 40.0 / bend
    pos = np.column_stack([R * np.sin(a), rise * a / (2 * np.pi), R * (1 - np.cos(a))])
    tan = np.column_stack([R * np.cos(a), np.full(n, rise / (2 * np.pi)), R * np.sin(a)])
    rings = [circle_ring(p, d, radius, 16, reference=(0.0, 1.0, 0.0)) for p, d in zip(pos, tan)]
    return tree_from_graph(pos, [(i, i + 1) for i in range(n - 1)], rings)


def test_an_unbranched_v1_vessel_gets_the_curvature_strategy(small_v1, monkeypatch):
    """A third of the IntrA trees (and of the real checkpoint's draws) have no bifurcation: the
    vessel is one branch from end to end and the sample takes P1's curvature strategy; a draw of the
    bifurcation strategy redraws it before meshing."""
    import synva_lite.trees.reconstruction.mesh as tm
    from synva_lite.errors import SynVAGenerationError
    from synva_lite.procedural.assemble import SampleParams
    from synva_lite.procedural.ostium import OstiumParams, select_ostium

    *_, gen = small_v1
    tree = _arc_tree()
    assert not any(len([c for c in range(len(tree)) if tree.parent[c] == i]) + (tree.parent[i] >= 0) >= 3
                   for i in range(len(tree)))
    geometry = []
    monkeypatch.setattr(gen, "_topologies", lambda n, rng=0, **k: ([tree.parent.copy()], 0))
    monkeypatch.setattr(gen, "_geometry", lambda parents, seed, *a: geometry.append(seed) or [tree])
    meshed = []
    real = tm.to_mesh
    monkeypatch.setattr(tm, "to_mesh", lambda t, *a, **k: meshed.append(t) or real(t, *a, **k))
    rep: dict = {}
    with pytest.raises(SynVAGenerationError, match="no usable V1 vessel in 3 draws"):
        gen.healthy_vessel(0, bifurcation=True, max_tries=3, report=rep)
    # redrawn from the topology alone: neither TreeFlowNet's integration nor the meshing ran
    assert rep["drawn"] == rep["unbranched"] == 3 and meshed == [] and geometry == []
    v = gen.healthy_vessel(0)
    assert len(v.centerlines.points) == 1 and len(v.centerlines.points[0]) == len(tree)
    assert len(v.centerlines.open_ends()) == 2
    s = gen.labeled_sample(rng=0, params=SampleParams(ostium=OstiumParams(strategy="curvature")))
    rep = s.validate()
    assert rep["ok"], rep["problems"]
    assert s.meta["strategy"] == "curvature" and s.meta["generator"] == "SynVA-V1"
    assert set(np.unique(s.labels)) == {0, 1, 2}
    assert len(s.meta["ostium_info"]) and s.meta["ostium_info"]["branch"] == 0
    # the rule sits in select_ostium: forcing the bifurcation strategy on one branch is an input error
    with pytest.raises(SynVAInputError, match="needs a bifurcation"):
        select_ostium(v.mesh, v.centerlines, OstiumParams(strategy="bifurcation"))


def test_an_unmeshable_draw_is_redrawn(small_v1, monkeypatch):
    """When a draw fails to mesh, healthy_vessel counts it and draws the next tree instead of giving
    up (the IntrA checkpoint: about one draw in ten does not mesh)."""
    import synva_lite.trees.reconstruction.mesh as tm
    from synva_lite.errors import SynVAGenerationError

    *_, gen = small_v1
    tree = _arc_tree()
    monkeypatch.setattr(gen, "_topologies", lambda n, rng=0, **k: ([tree.parent.copy()], 0))
    monkeypatch.setattr(gen, "_geometry", lambda parents, seed, *a: [tree])
    calls = []
    real = tm.to_mesh

    def to_mesh(t, *a, **k):
        calls.append(t)
        if len(calls) == 1:
            raise SynVAGenerationError("tree reconstruction is not one closed genus-0 surface")
        return real(t, *a, **k)

    monkeypatch.setattr(tm, "to_mesh", to_mesh)
    rep: dict = {}
    v = gen.healthy_vessel(0, report=rep)
    assert len(calls) == 2 and rep["drawn"] == 2 and rep["mesh_failed"] == 1
    assert len(v.centerlines.open_ends()) == 2


def test_vessels_redraw_trees_whose_branches_meet_without_meshing_them(small_v1, monkeypatch):
    """A vessel that winds over itself (a helix over 400 degrees, 0.8 apart where it overlaps,
    radius 1) touches itself: the contact check skips it before the meshing; meshed anyway, it
    fails as a genus-1 surface."""
    import synva_lite.trees.reconstruction.mesh as tm
    from synva_lite.errors import SynVAGenerationError
    from synva_lite.trees import branch_contacts

    *_, gen = small_v1
    loop, arc = _arc_tree(n=140, bend=np.radians(400), rise=0.8), _arc_tree()
    assert len(branch_contacts(loop)) and not len(branch_contacts(arc))
    draws = iter([[loop, arc]])
    monkeypatch.setattr(gen, "sample", lambda n, rng=0: next(draws))
    meshed = []
    real = tm.to_mesh
    monkeypatch.setattr(tm, "to_mesh", lambda t, *a, **k: meshed.append(t) or real(t, *a, **k))
    rep: dict = {}
    with pytest.raises(SynVAGenerationError, match="only 1 of 2"):
        gen.vessels(2, rng=0, max_tries=1, report=rep)
    assert rep == {"drawn": 2, "contacts": 1, "mesh_failed": 0} and meshed == [arc]
    draws = iter([[loop, arc]])
    rep = {}
    with pytest.raises(SynVAGenerationError, match="only 1 of 2"):
        gen.vessels(2, rng=0, max_tries=1, skip_contacts=False, report=rep)
    assert rep == {"drawn": 2, "contacts": 0, "mesh_failed": 1}


def test_the_contact_push_separates_a_vessel_that_winds_over_itself():
    """The guidance step of sample_geometry: repeated pushes take the helix's overlapping turns
    apart until branch_contacts finds nothing, and move only the nodes of touching edges."""
    from synva_lite.trees import VesselTree, branch_contacts
    from synva_lite.v1.flow import _contact_push

    tree = _arc_tree(n=140, bend=np.radians(400), rise=0.8)
    c0 = branch_contacts(tree)
    assert len(c0)
    rel = tree.node_vectors()
    shift = _contact_push([tree], 1.0)
    # absolute displacement of each node: parent-relative shifts accumulated from the root
    t1 = VesselTree.from_node_vectors(tree.parent, np.hstack([rel[:, :3] + shift, rel[:, 3:]]))
    d = np.linalg.norm(t1.position - tree.position, axis=1)
    touched = np.unique(np.concatenate([c0.ravel(), tree.parent[c0.ravel()]]))
    assert np.all(d[np.setdiff1d(np.arange(len(tree)), touched)] < 1e-12) and d[touched].max() > 0.05
    t = tree
    for _ in range(30):
        sh = _contact_push([t], 1.0)
        if sh is None:
            break
        v = t.node_vectors()
        t = VesselTree.from_node_vectors(t.parent, np.hstack([v[:, :3] + sh, v[:, 3:]]))
    assert sh is None and len(branch_contacts(t)) == 0  # separated within 30 pushes
    assert _contact_push([_arc_tree()], 1.0) is None


def test_the_contact_push_in_parent_frames_moves_the_same_nodes():
    """With steps in parent frames the guidance adds the push as changes of the steps
    (_steps_shift): decoding the shifted steps gives the positions the world-axis shifts give."""
    from synva_lite.trees import VesselTree
    from synva_lite.trees.representation.frames import decode_steps, encode_steps
    from synva_lite.v1.flow import _contact_push, _steps_shift

    tree = _arc_tree(n=140, bend=np.radians(400), rise=0.8)
    shift = _contact_push([tree], 1.0)
    rel = tree.node_vectors()
    want = VesselTree.from_node_vectors(tree.parent, np.hstack([rel[:, :3] + shift, rel[:, 3:]])).position
    got = decode_steps(tree.parent, encode_steps(tree) + _steps_shift([tree], shift))
    np.testing.assert_allclose(got, want, atol=1e-9)
    assert np.abs(want - tree.position).max() > 0.05


def test_guided_sampling_repeats_and_is_off_by_default(small_v1):
    from synva_lite.v1 import sample_geometry

    trees, fp, _, gen = small_v1
    parents = [t.parent for t in trees[:6]]
    plain = sample_geometry(gen.flow_model, gen.stats, parents, fp, seed=4)
    off = sample_geometry(gen.flow_model, gen.stats, parents, fp, seed=4, contact_guidance=0.0, guidance_from=0.1)
    a = sample_geometry(gen.flow_model, gen.stats, parents, fp, seed=4, contact_guidance=2.0, guidance_from=0.5)
    b = sample_geometry(gen.flow_model, gen.stats, parents, fp, seed=4, contact_guidance=2.0, guidance_from=0.5)
    for x, y, z, w in zip(plain, off, a, b):
        np.testing.assert_array_equal(x.position, y.position)
        np.testing.assert_array_equal(z.position, w.position)
    with pytest.raises(SynVAInputError, match="contact_guidance"):
        sample_geometry(gen.flow_model, gen.stats, parents, fp, contact_guidance=-1.0)


def test_chain_limits_for_the_grammar():
    from figures.table_v1 import limit_chains, thin
    from synva_lite.trees.extraction.build import circle_ring, tree_from_graph

    # a long straight vessel with one side branch: chains of 150 and 40 nodes
    pos = [np.array([0.0, 0.0, z]) for z in np.arange(151.0)]
    edges = [(i, i + 1) for i in range(150)]
    for k in range(1, 41):
        pos.append(np.array([k * 1.0, 0.0, 75.0]))
        edges.append((75 if k == 1 else len(pos) - 2, len(pos) - 1))
    pos = np.array(pos)
    rings = [circle_ring(p, [0, 0, 1.0], 1.0, 16) for p in pos]
    tree = tree_from_graph(pos, edges, rings)
    with pytest.raises(SynVAInputError, match="exceeds"):
        T.encode(tree.parent)
    t2 = limit_chains(tree)
    assert t2.validate() == []
    tok = T.encode(t2.parent)  # fits now
    ev = T.events_from_child_counts(T.child_counts_from_parent(t2.parent))
    assert int((t2.child_count == 2).sum()) == int((tree.child_count == 2).sum())
    assert max(l for l, _ in ev) <= 63 and len(tok) > 4
    t3 = thin(tree)
    assert t3.validate() == [] and len(t3) < 0.6 * len(tree)
    assert int((t3.child_count == 2).sum()) == int((tree.child_count == 2).sum())
