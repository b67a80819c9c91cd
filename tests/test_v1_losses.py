"""TreeFlowNet's ablation knobs: the physiological terms and the anti-curl-back hinge on hand-made
bifurcations with known values, the frame decoding against synva_lite.trees.representation.frames, the flat
Transformer backbone, and the settings' checks."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from synva_lite import SynVAInputError
from synva_lite.trees.representation.rings import N_CONTROL, N_FREE
from synva_lite.trees.representation.tree import N_CHANNELS
from synva_lite.v1 import losses
from synva_lite.v1.treeflownet import CTRL, POS


def _pentagon(r):
    a = 2 * np.pi * np.arange(N_FREE) / N_FREE
    free = np.column_stack([r * np.cos(a), r * np.sin(a), np.zeros(N_FREE)])
    return np.vstack([free, free[:N_CONTROL - N_FREE]])


def _phys(steps, radii):
    x = np.zeros((len(steps), N_CHANNELS))
    x[:, POS] = steps
    x[:, CTRL] = np.stack([_pentagon(r).ravel() for r in radii])
    return torch.tensor(x, dtype=torch.float64)


# root 0 -> 1 -> 2 (bifurcation) -> 3 -> 4 and 2 -> 5 -> 6, pre-order
PARENT = torch.tensor([-1, 0, 1, 2, 3, 2, 5])


def _y(angle_deg, r1, r2, rp=1.0, curl=0.0):
    """Steps in world axes: daughters at +-angle/2 from z in the x-z plane; each grandchild steps on
    along its daughter's direction, turned back towards the other daughter by ``curl`` in x."""
    h = math.radians(angle_deg) / 2
    d1, d2 = np.array([math.sin(h), 0, math.cos(h)]), np.array([-math.sin(h), 0, math.cos(h)])
    steps = [[0, 0, 0], [0, 0, 1], [0, 0, 1], d1, d1 - [curl, 0, 0], d2, d2 + [curl, 0, 0]]
    return _phys(np.array(steps, float), [rp, rp, rp, r1, r1, r2, r2])


def test_physiological_terms_vanish_on_a_murray_bifurcation_at_the_target_angle():
    r = 2 ** (-1 / 3)  # r1^3 + r2^3 = rp^3
    phys = _y(60.0, r, r)
    pairs = losses.bifurcations(PARENT, phys[:, POS])
    assert [int(x[0]) for x in pairs] == [2, 3, 5]
    terms = losses.physiological(phys, PARENT, pairs, 60.0)
    for k, v in terms.items():
        assert float(v) == pytest.approx(0.0, abs=1e-6), k
    # each term by hand: a wide daughter, a right angle against a 60-degree target
    phys = _y(90.0, 1.2, 0.6)
    t = losses.physiological(phys, PARENT, losses.bifurcations(PARENT, phys[:, POS]), 60.0)
    assert float(t["murray"]) == pytest.approx((1.2 ** 3 + 0.6 ** 3 - 1) ** 2, rel=1e-3)
    assert float(t["angle"]) == pytest.approx(((math.pi / 2 - math.pi / 3) / (math.pi / 3)) ** 2, rel=1e-6)
    assert float(t["sibling"]) == pytest.approx((0 - 0.5) ** 2, abs=1e-9)
    assert float(t["symmetry"]) == pytest.approx(0.5 ** 2, rel=1e-3)
    assert float(t["shrink"]) == pytest.approx(0.2 ** 2 / 2, rel=1e-2)


def test_a_daughter_of_no_length_leaves_its_bifurcation_out():
    phys = _y(60.0, 0.8, 0.8)
    data = phys[:, POS].clone()
    data[5] = 0.0  # a copy made by binarisation
    b, _, _ = losses.bifurcations(PARENT, data)
    assert len(b) == 0
    t = losses.physiological(phys, PARENT, (b, b, b), 60.0)
    assert all(float(v) == 0.0 for v in t.values())
    assert float(losses.curl_back(phys, PARENT, (b, b, b), "world")) == 0.0


def _tree_from_world_steps(phys):
    from synva_lite.trees.representation.tree import VesselTree

    steps = phys[:, POS].numpy()
    pos = steps.copy()
    for i in range(1, len(pos)):
        pos[i] = pos[int(PARENT[i])] + steps[i]
    n = len(pos)
    return VesselTree(parent=PARENT.numpy(), position=pos, control=np.stack([_pentagon(0.5)] * n),
                      knots=np.tile(np.arange(12, dtype=float), (n, 1)))


def test_curl_back_is_zero_for_parting_daughters_and_the_same_in_parent_frames():
    """Daughters at a right angle, 2 sin(45) apart at their first nodes: going straight on they part
    (hinge 0); with each second step turned back by 1.2 in x they are 2 (2 sin(45) - 1.2) apart at
    the second nodes, and the hinge is (1 - d2 / d1)^2 = 0.49. The same geometry written in parent
    frames (synva_lite.trees.representation.frames.encode_steps, after a random turn) gives the same value."""
    from scipy.spatial.transform import Rotation

    from synva_lite.trees.representation.frames import encode_steps
    from synva_lite.v1.flow import rotated

    straight = _y(90.0, 0.5, 0.5)
    pairs = losses.bifurcations(PARENT, straight[:, POS])
    assert float(losses.curl_back(straight, PARENT, pairs, "world")) == 0.0
    curled = _y(90.0, 0.5, 0.5, curl=1.2)
    s = math.sin(math.pi / 4)
    d1, d2 = 2 * s, abs(2 * (2 * s - 1.2))
    want = (1 - d2 / d1) ** 2
    assert float(losses.curl_back(curled, PARENT, pairs, "world")) == pytest.approx(want, rel=1e-5)
    tree = _tree_from_world_steps(curled)
    for seed in range(3):
        R = Rotation.random(random_state=seed).as_matrix()
        enc = curled.clone()
        enc[:, POS] = torch.tensor(encode_steps(rotated(tree, R)))
        assert float(losses.curl_back(enc, PARENT, pairs, "parent")) == pytest.approx(want, rel=1e-6)


def test_world_step_is_the_step_frame_of_decode_steps():
    from synva_lite.trees.representation.frames import _step_frame

    rng = np.random.default_rng(0)
    steps = rng.normal(size=(50, 3))
    steps[0] = [0, 0, 1]
    steps[1] = [1e-3, 0, -1]  # nearly reversed
    local = rng.normal(size=(50, 3))
    got = losses._world_step(torch.tensor(steps), torch.tensor(local)).numpy()
    want = np.array([_step_frame(np.eye(3), s).T @ v for s, v in zip(steps, local)])
    np.testing.assert_allclose(got, want, atol=1e-6)


def _tiny_batch():
    from synva_lite.procedural.tree import generate_tree
    from synva_lite.v1.treeflownet import collate, structure

    trees = [generate_tree(seed=s).to_tree(spacing=2.0) for s in range(3)]
    struct, edges, idx = collate([t.parent for t in trees], [structure(t, 511) for t in trees])
    return trees, struct, edges, idx


def test_the_flat_transformer_does_not_pass_messages_along_edges():
    from synva_lite.v1 import FlowParams
    from synva_lite.v1.treeflownet import build_flow_model

    trees, struct, edges, idx = _tiny_batch()
    x = torch.randn(len(struct), N_CHANNELS, generator=torch.Generator().manual_seed(0))
    t = torch.full((len(struct),), 0.5)
    no_edges = {k: e[:0] for k, e in edges.items()}
    with torch.no_grad():
        for backbone, moved in (("transformer", False), ("gnn", True)):
            m = build_flow_model(FlowParams(width=16, layers=3, heads=2, backbone=backbone)).eval()
            a, b = m(x, t, struct, edges, idx, len(trees)), m(x, t, struct, no_edges, idx, len(trees))
            assert (not torch.allclose(a, b)) == moved, backbone


def test_ablation_knobs_train_repeatably_and_report_their_terms():
    from synva_lite.v1 import FlowParams, train_flow

    trees = _tiny_batch()[0]
    p = FlowParams(width=16, layers=3, heads=2, epochs=2, batch_trees=3, group_size=2, warmup_steps=1,
                   variant="depth", focal_lambda=2.0, bifurcation_ring_weight=3.0, physio_weight=1.0,
                   curl_weight=1.0, backbone="transformer")
    _, _, h1 = train_flow(trees, p, progress=False)
    _, _, h2 = train_flow(trees, p, progress=False)
    assert h1 == h2 and all(np.isfinite(h1["loss"]))
    assert h1["loss"][0] > h1["fm"][0]  # the extra terms add to the flow-matching loss


def test_effective_knobs_and_their_checks():
    from synva_lite.v1 import FlowParams

    assert (FlowParams(variant="align").focal, FlowParams(variant="align").logit_time) == (4.0, True)
    assert (FlowParams(variant="base").focal, FlowParams(variant="base").warped) == (0.0, False)
    d = FlowParams(variant="depth", focal_lambda=2.0, time_sampling="logit-normal")
    assert (d.focal, d.logit_time, d.warped) == (2.0, True, True)
    assert not FlowParams(variant="align", depth_warp=False).warped
    with pytest.raises(SynVAInputError, match="backbone must be 'gnn' or 'transformer'"):
        FlowParams(backbone="mlp")
    with pytest.raises(SynVAInputError, match="time_sampling"):
        FlowParams(time_sampling="cosine")
    with pytest.raises(SynVAInputError, match="physio_angle"):
        FlowParams(physio_angle=180.0)
    with pytest.raises(SynVAInputError, match="curl_weight"):
        FlowParams(curl_weight=-1.0)


def test_the_ablation_table_moves_a_turned_tree_back_onto_its_original():
    """Chamfer column: Kabsch on corresponding nodes undoes a rotation and a shift exactly (rings in
    world axes turn with the tree)."""
    from dataclasses import replace

    from scipy.spatial.transform import Rotation

    from figures.table_v1_ablation import moved_onto
    from synva_lite.procedural.tree import generate_tree
    from synva_lite.v1.flow import rotated

    tree = generate_tree(seed=2).to_tree(spacing=2.0)
    R = Rotation.random(random_state=5).as_matrix()
    moved = rotated(tree, R)
    moved = replace(moved, position=moved.position + [30.0, -4.0, 7.0])
    back = moved_onto(moved, tree)
    np.testing.assert_allclose(back.position, tree.position, atol=1e-9)
    np.testing.assert_allclose(back.control, tree.control, atol=1e-9)


def test_the_ablation_table_averages_the_seeds_it_finds(tmp_path):
    import json

    from figures.table_v1_ablation import COLS, write

    for seed, mmd in ((0, 0.4), (1, 0.6)):
        rows = {"Align": {c: 1.0 for c in COLS} | {"MMD": mmd, "Chamfer": float("nan")}}
        meta = {"command": f"cmd {seed}", "seed": seed, "source": "procedural", "minutes": 1.0, "data": "d"}
        (tmp_path / f"v1_ablation_procedural_seed{seed}.json").write_text(json.dumps({"meta": meta, "rows": rows}))
    md = write(tmp_path).read_text()
    assert "| Align | 2 | 0.500 ± 0.100 | 1.000 ± 0.000 |" in md
    assert md.count("`cmd ") == 2
    csv = (tmp_path / "v1_ablation.csv").read_text().splitlines()
    assert csv[1].startswith("procedural,Align,2,0.50000,0.10000")
