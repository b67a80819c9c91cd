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
