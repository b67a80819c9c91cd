"""TreeFlowNet, the network of SynVA-V1's geometry model, its settings and the batching of trees.

**Network.** Per node, three structure tokens (child count, depth, child slot) go through three
embedding tables, are concatenated and mapped by a GELU MLP; the noisy geometry by a linear map;
both are concatenated and projected back to the width, a sinusoidal embedding of the (per-node)
time is added, then LayerNorm. ``layers`` typed message-passing blocks follow: every edge is
parent->child, child->parent or sibling<->sibling, each type with its own message MLP on
``[h_src, h_dst]``; messages are summed per node, concatenated with ``h``, passed through an update
MLP, added as a residual and LayerNormed; a feed-forward + LayerNorm residual closes the block;
every ``attention_every``-th block adds global multi-head self-attention over the nodes of each tree.
A linear head gives the 39-channel velocity. The paper uses width 256 and 10 blocks; the CPU
default is width 64 and 6 blocks (:func:`synva_lite.checkpoint.n_parameters` counts the weights).

The objective, training and sampling are in :mod:`synva_lite.v1.flow`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import SynVAInputError, check_int, check_range
from ..trees.representation.rings import N_CONTROL
from ..trees.representation.tree import N_CHANNELS, VesselTree
from ..torch_state import torch_state

POS, CTRL, KNOT = slice(0, 3), slice(3, 3 + 3 * N_CONTROL), slice(3 + 3 * N_CONTROL, N_CHANNELS)
VARIANTS = ("base", "depth", "align")


@dataclass(frozen=True)
class FlowParams:
    """TreeFlowNet size, objective and training settings (paper values where it gives them).

    Attributes
    ----------
    width, layers, attention_every, heads : int
        Node width, message-passing blocks, global self-attention every this many blocks, heads.
    max_depth : int
        Depth embedding table size (deeper nodes share the last entry).
    variant : {"base", "depth", "align"}
        The paper's three variants (uniform t; depth-warped time; logit-normal t with the focal
        position weight and aligned rings).
    depth_alpha : float
        Depth warp ``t * alpha^depth``.
    focal_lambda, focal_sigma : float
        The Gaussian focal weight on positions; ``focal_lambda`` None: 4 with ``align``, none
        otherwise (the paper's ablation sets it on ``depth``).
    time_sampling : {None, "uniform", "logit-normal"}
        None: the variant's (logit-normal with ``align``).
    depth_warp : bool or None
        None: the variant's (on with ``depth`` and ``align``).
    bifurcation_ring_weight : float
        Factor on the cross-section channels' loss at bifurcation nodes (the ablation's "cp-bif": 3).
    physio_weight, physio_angle : float
        Weight of each term of the physiological family and its target angle between the daughters
        (degrees), and ``curl_weight`` the anti-curl-back hinge (:mod:`synva_lite.v1.losses`; 0: off).
    backbone : {"gnn", "transformer"}
        TreeFlowNet's typed message passing, or the ablation's flat self-attention Transformer (the
        same embeddings plus a sinusoidal pre-order index, ``layers`` blocks of self-attention and
        feed-forward over the nodes of each tree, no message passing).
    block_weights : (3,) float
        Loss weights of positions, cross-section and knots.
    knot_weight, planarity_weight, radius_weight : float
        The paper's auxiliary terms.
    pairing : {"ot", "independent"}
        Minibatch optimal-transport pairing of noise and data (POT), or none.
    group_size : int
        Rotated copies per tree and epoch (the OT groups).
    lr, weight_decay : float
    warmup_steps, epochs, batch_trees : int
    euler_steps : int
        Integration steps at sampling.
    ring_frame : {"centerline", "world"}
        The axes the ring control points are learned in: ``"centerline"`` (default), the
        rotation-minimising node frames of :mod:`synva_lite.trees.representation.frames`, which turn with the
        vessel, so that "the ring lies square to the centerline" is the same numbers for every
        orientation of the rotation augmentation; ``"world"``, the scanner axes of the paper's
        layout (measured: its sampled rings lie tilted, median ``|cos|`` 0.5 against 0.99 in the
        data, see ``figures/tables/v1.md``).
    position_frame : {"parent", "world"}
        The axes of the position channels (each node's step from its parent): ``"parent"``
        (default), the parent's step frame of :func:`synva_lite.trees.representation.frames.encode_steps`, in
        which a step along the vessel is about ``(0, 0, spacing)`` and a daughter's bifurcation
        angle is its angle to the third axis, whatever the orientation; ``"world"``, the scanner
        axes of the paper's layout (measured with the table's models, ``figures/tables/v1.md``: on
        the procedural trees chains 15 % longer than their chords against 2 % in the data, and 53 %
        of the drawn trees meeting themselves against 3 % in parent frames; on IntrA, Align MMD
        0.186 against 0.025).
    seed : int
    """

    width: int = 64
    layers: int = 6
    attention_every: int = 3
    heads: int = 4
    max_depth: int = 511
    variant: str = "base"
    depth_alpha: float = 0.5
    focal_lambda: float | None = None
    focal_sigma: float = 0.05
    time_sampling: str | None = None
    depth_warp: bool | None = None
    block_weights: tuple = (1.0, 1.0, 0.5)
    knot_weight: float = 0.5
    planarity_weight: float = 1.0
    radius_weight: float = 3.0
    bifurcation_ring_weight: float = 1.0
    physio_weight: float = 0.0
    physio_angle: float = 50.0
    curl_weight: float = 0.0
    backbone: str = "gnn"
    pairing: str = "ot"
    group_size: int = 4
    lr: float = 2e-4
    weight_decay: float = 0.01
    warmup_steps: int = 500
    epochs: int = 400
    batch_trees: int = 4
    euler_steps: int = 100
    ring_frame: str = "centerline"
    position_frame: str = "parent"
    seed: int = 42

    def __post_init__(self):
        for name in ("width", "layers", "attention_every", "heads", "max_depth", "group_size", "warmup_steps",
                     "epochs", "batch_trees", "euler_steps"):
            check_int(name, getattr(self, name), 0 if name == "warmup_steps" else 1)
        if self.width % self.heads:
            raise SynVAInputError(f"width ({self.width}) must be a multiple of heads ({self.heads})")
        if self.variant not in VARIANTS:
            raise SynVAInputError(f"variant must be one of {VARIANTS}, got {self.variant!r}")
        if self.ring_frame not in ("centerline", "world"):
            raise SynVAInputError(f"ring_frame must be 'centerline' or 'world', got {self.ring_frame!r}")
        if self.position_frame not in ("parent", "world"):
            raise SynVAInputError(f"position_frame must be 'parent' or 'world', got {self.position_frame!r}")
        if self.pairing not in ("ot", "independent"):
            raise SynVAInputError(f"pairing must be 'ot' or 'independent', got {self.pairing!r}")
        if self.time_sampling not in (None, "uniform", "logit-normal"):
            raise SynVAInputError("time_sampling must be None, 'uniform' or 'logit-normal', "
                                  f"got {self.time_sampling!r}")
        if self.backbone not in ("gnn", "transformer"):
            raise SynVAInputError(f"backbone must be 'gnn' or 'transformer', got {self.backbone!r}")
        for name in ("bifurcation_ring_weight", "physio_weight", "curl_weight"):
            check_range(name, getattr(self, name), 0.0)
        check_range("physio_angle", self.physio_angle, 0.0, 180.0, lo_open=True, hi_open=True)
        if self.focal_lambda is not None:
            check_range("focal_lambda", self.focal_lambda, 0.0)
        check_range("depth_alpha", self.depth_alpha, 0.0, 1.0, lo_open=True)
        check_range("lr", self.lr, 0.0, lo_open=True)
        check_int("seed", self.seed, 0)


    @property
    def logit_time(self) -> bool:
        """Whether ``t`` is drawn logit-normal (``time_sampling``, else the variant)."""
        return self.variant == "align" if self.time_sampling is None else self.time_sampling == "logit-normal"

    @property
    def warped(self) -> bool:
        """Whether the time embedding is depth-warped (``depth_warp``, else the variant)."""
        return self.variant in ("depth", "align") if self.depth_warp is None else bool(self.depth_warp)

    @property
    def focal(self) -> float:
        """The focal weight's strength in effect (0: none)."""
        return (4.0 if self.variant == "align" else 0.0) if self.focal_lambda is None else float(self.focal_lambda)


# ---- batches of trees -----------------------------------------------------------------------------

def structure(tree: VesselTree, max_depth: int) -> np.ndarray:
    """The three structure tokens of every node.

    Parameters
    ----------
    tree : VesselTree
    max_depth : int

    Returns
    -------
    (n, 3) int
        Child count, depth (clipped to ``max_depth``), child slot.
    """
    return np.column_stack([tree.child_count, np.minimum(tree.depth, max_depth), tree.child_slot])


def _edges(parent, offset):
    """Directed edges (src, dst) of the three types for one tree, node ids shifted by ``offset``."""
    c = np.arange(1, len(parent))
    p = parent[1:]
    pc = np.column_stack([p, c]) + offset
    sib = []
    kids: dict = {}
    for i, q in zip(c, p):
        kids.setdefault(int(q), []).append(int(i))
    for ks in kids.values():
        if len(ks) == 2:
            sib += [(ks[0], ks[1]), (ks[1], ks[0])]
    sib = np.asarray(sib, np.int64).reshape(-1, 2) + offset
    return pc, pc[:, ::-1].copy(), sib


def collate(parents, structures):
    """Concatenate trees into one graph.

    Parameters
    ----------
    parents : sequence of (n_i,) int
    structures : sequence of (n_i, 3) int
        From :func:`structure`.

    Returns
    -------
    struct : (N, 3) long tensor
    edges : dict of (e, 2) long tensors
        ``pc`` parent to child, ``cp`` child to parent, ``ss`` sibling to sibling.
    tree_index : (N,) long tensor
    """
    import torch

    offs, S, E, idx = 0, [], {"pc": [], "cp": [], "ss": []}, []
    for k, (par, st) in enumerate(zip(parents, structures)):
        pc, cp, ss = _edges(np.asarray(par), offs)
        E["pc"].append(pc)
        E["cp"].append(cp)
        E["ss"].append(ss)
        S.append(st)
        idx.append(np.full(len(par), k))
        offs += len(par)
    edges = {k: torch.as_tensor(np.concatenate(v), dtype=torch.long) for k, v in E.items()}
    return (torch.as_tensor(np.concatenate(S), dtype=torch.long), edges,
            torch.as_tensor(np.concatenate(idx), dtype=torch.long))


# ---- the network ----------------------------------------------------------------------------------

def _build_modules():
    import torch
    from torch import nn

    def mlp(i, o, h=None):
        h = h or o
        return nn.Sequential(nn.Linear(i, h), nn.GELU(), nn.Linear(h, o))

    def sinusoidal(t, dim):
        half = dim // 2
        f = torch.exp(-math.log(10000.0) * torch.arange(half, dtype=t.dtype) / max(half - 1, 1))
        a = 1000.0 * t[:, None] * f[None]
        return torch.cat([torch.sin(a), torch.cos(a)], dim=1)

    class Block(nn.Module):
        def __init__(self, w, heads, attention):
            super().__init__()
            self.msg = nn.ModuleDict({k: mlp(2 * w, w) for k in ("pc", "cp", "ss")})
            self.update = mlp(4 * w, w)
            self.n1, self.n2 = nn.LayerNorm(w), nn.LayerNorm(w)
            self.ff = mlp(w, w, 2 * w)
            self.attn = nn.MultiheadAttention(w, heads, batch_first=True) if attention else None
            self.n3 = nn.LayerNorm(w) if attention else None

        def forward(self, h, edges, tree_index, n_trees):
            agg = []
            for k in ("pc", "cp", "ss"):
                e = edges[k]
                a = torch.zeros_like(h)
                if len(e):
                    m = self.msg[k](torch.cat([h[e[:, 0]], h[e[:, 1]]], dim=1))
                    a = a.index_add(0, e[:, 1], m)
                agg.append(a)
            h = self.n1(h + self.update(torch.cat([h, *agg], dim=1)))
            h = self.n2(h + self.ff(h))
            if self.attn is not None:
                pad, mask, rows, cols = padded(h, tree_index, n_trees)
                out, _ = self.attn(pad, pad, pad, key_padding_mask=mask, need_weights=False)
                h = self.n3(h + out[rows, cols])
            return h

    def padded(h, tree_index, n_trees):
        """Nodes of each tree as one padded row: ``(pad, key_padding_mask, rows, cols)``."""
        counts = torch.bincount(tree_index, minlength=n_trees)
        L = int(counts.max())
        pos = torch.arange(len(h)) - torch.repeat_interleave(torch.cumsum(counts, 0) - counts, counts)
        pad = torch.zeros(n_trees, L, h.shape[1], dtype=h.dtype)
        pad[tree_index, pos] = h
        return pad, torch.arange(L)[None, :] >= counts[:, None], tree_index, pos

    class TreeFlowNet(nn.Module):
        def __init__(self, p: FlowParams):
            super().__init__()
            w, q = p.width, max(p.width // 4, 4)
            self.width = w
            self.emb_k, self.emb_d, self.emb_s = nn.Embedding(3, q), nn.Embedding(p.max_depth + 1, q), nn.Embedding(3, q)
            self.struct = mlp(3 * q, w)
            self.geo = nn.Linear(N_CHANNELS, w)
            self.proj = nn.Linear(2 * w, w)
            self.time = mlp(w, w)
            self.norm = nn.LayerNorm(w)
            self.flat = p.backbone == "transformer"
            if self.flat:  # the ablation's baseline: pre-order index embedding, plain self-attention
                self.index = mlp(w, w)
                self.blocks = nn.ModuleList([nn.TransformerEncoderLayer(w, p.heads, 2 * w, dropout=0.0,
                                                                        activation="gelu", batch_first=True)
                                             for _ in range(p.layers)])
            else:
                self.blocks = nn.ModuleList([Block(w, p.heads, (i + 1) % p.attention_every == 0)
                                             for i in range(p.layers)])
            self.head = nn.Linear(w, N_CHANNELS)

        def forward(self, x, t_node, struct, edges, tree_index, n_trees):
            s = self.struct(torch.cat([self.emb_k(struct[:, 0]), self.emb_d(struct[:, 1]), self.emb_s(struct[:, 2])], 1))
            h = self.proj(torch.cat([s, self.geo(x)], dim=1)) + self.time(sinusoidal(t_node, self.width))
            if self.flat:
                pad, mask, rows, cols = padded(h, tree_index, n_trees)
                pad = self.norm(pad + self.index(sinusoidal(torch.arange(pad.shape[1], dtype=h.dtype) / 1000.0,
                                                            self.width))[None])
                for b in self.blocks:
                    pad = b(pad, src_key_padding_mask=mask)
                return self.head(pad[rows, cols])
            h = self.norm(h)
            for b in self.blocks:
                h = b(h, edges, tree_index, n_trees)
            return self.head(h)

    return TreeFlowNet


def build_flow_model(params: FlowParams | None = None):
    """A freshly initialised TreeFlowNet (seeded by ``params.seed``).

    Parameters
    ----------
    params : FlowParams, optional

    Returns
    -------
    torch.nn.Module
    """
    p = FlowParams() if params is None else params
    with torch_state(seed=p.seed):
        return _build_modules()(p)


__all__ = ["FlowParams", "VARIANTS", "build_flow_model", "collate", "structure"]
