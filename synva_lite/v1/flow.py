"""TreeFlowNet: flow matching of the 39-channel node geometry on a fixed tree topology (paper,
Appendix "SynVA-V1", "Architecture", "Training Details", "Experimental Setting").

**Network.** Per node, three structure tokens (child count, depth, child slot) go through three
embedding tables, are concatenated and mapped by a GELU MLP; the noisy geometry by a linear map;
both are concatenated and projected back to the width, a sinusoidal embedding of the (per-node)
time is added, then LayerNorm. ``layers`` typed message-passing blocks follow: every edge is
parent->child, child->parent or sibling<->sibling, each type with its own message MLP on
``[h_src, h_dst]``; messages are summed per node, concatenated with ``h``, passed through an update
MLP, added as a residual and LayerNormed; a feed-forward + LayerNorm residual closes the block;
every ``attention_every``-th block adds global multi-head self-attention over the nodes of each tree.
A linear head gives the 39-channel velocity. The paper uses width 256 and 10 blocks; the CPU
default is width 64 and 6 blocks (:func:`parameter_count` says how many weights).

**Objective.** ``x_t = (1 - t) z + t x1`` with ``z ~ N(0, I)`` and ``x1`` the z-normalised data;
the target velocity is ``x1 - z``; the squared error is block-weighted over the position,
cross-section and knot channels (1, 1, 0.5). Auxiliary terms on the predicted clean sample
``x1_hat = x_t + (1 - t) v``, in physical units: knot monotonicity (0.5, a hinge on decreasing
knots), ring planarity (1.0, the smallest over the largest singular value of the centred free
control points, squared) and radius consistency (3.0, the squared relative change of the ring
radius along continuation edges, where the radius should vary slowly).

**Pairing.** Minibatch optimal transport (POT's exact ``ot.emd``) between noise draws and data
*within groups of the same topology*: each training tree enters a batch as ``group_size`` randomly
rotated copies (the paper's rotation augmentation), so OT pairs their noise draws with them. OT is
only defined between vectors of one size, so trees of different topologies cannot be paired with
each other; ``pairing="independent"`` draws the noise independently (a group of one is the same).
OT is the default because it is the paper's (straighter probability paths, so fewer Euler steps).

**Variants.** ``base``: uniform ``t``. ``depth``: each node's time embedding sees
``t * alpha^depth`` (alpha 0.5). ``align``: ``depth`` plus logit-normal ``t`` (mu 0, s 1), a Gaussian
focal weight ``1 + 4 exp(-|p|^2 / (2 * 0.05^2))`` on the position channel (``p`` the normalised
parent-relative position) and rings rotated to a common start angle before training.

**Sampling**: ``euler_steps`` (100) Euler steps from ``z``, de-normalisation, positions accumulated
from the root, knots sorted per node (a ring needs increasing knots).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import SynVAInputError, check_int, check_range
from ..trees.rings import N_CONTROL, N_FREE, align_start
from ..trees.tree import N_CHANNELS, TreeStats, VesselTree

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
        The Align variant's Gaussian focal weight on positions.
    block_weights : (3,) float
        Loss weights of positions, cross-section and knots.
    knot_weight, planarity_weight, radius_weight : float
        The auxiliary terms.
    pairing : {"ot", "independent"}
        Minibatch optimal-transport pairing of noise and data (POT), or none.
    group_size : int
        Rotated copies per tree and epoch (the OT groups).
    lr, weight_decay : float
    warmup_steps, epochs, batch_trees : int
    euler_steps : int
        Integration steps at sampling.
    seed : int
    """

    width: int = 64
    layers: int = 6
    attention_every: int = 3
    heads: int = 4
    max_depth: int = 511
    variant: str = "base"
    depth_alpha: float = 0.5
    focal_lambda: float = 4.0
    focal_sigma: float = 0.05
    block_weights: tuple = (1.0, 1.0, 0.5)
    knot_weight: float = 0.5
    planarity_weight: float = 1.0
    radius_weight: float = 3.0
    pairing: str = "ot"
    group_size: int = 4
    lr: float = 2e-4
    weight_decay: float = 0.01
    warmup_steps: int = 500
    epochs: int = 400
    batch_trees: int = 4
    euler_steps: int = 100
    seed: int = 42

    def __post_init__(self):
        for name in ("width", "layers", "attention_every", "heads", "max_depth", "group_size", "warmup_steps",
                     "epochs", "batch_trees", "euler_steps"):
            check_int(name, getattr(self, name), 0 if name == "warmup_steps" else 1)
        if self.width % self.heads:
            raise SynVAInputError(f"width ({self.width}) must be a multiple of heads ({self.heads})")
        if self.variant not in VARIANTS:
            raise SynVAInputError(f"variant must be one of {VARIANTS}, got {self.variant!r}")
        if self.pairing not in ("ot", "independent"):
            raise SynVAInputError(f"pairing must be 'ot' or 'independent', got {self.pairing!r}")
        check_range("depth_alpha", self.depth_alpha, 0.0, 1.0, lo_open=True)
        check_range("lr", self.lr, 0.0, lo_open=True)
        check_int("seed", self.seed, 0)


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
                counts = torch.bincount(tree_index, minlength=n_trees)
                L = int(counts.max())
                pos = torch.arange(len(h)) - torch.repeat_interleave(torch.cumsum(counts, 0) - counts, counts)
                pad = torch.zeros(n_trees, L, h.shape[1], dtype=h.dtype)
                pad[tree_index, pos] = h
                mask = torch.arange(L)[None, :] >= counts[:, None]
                out, _ = self.attn(pad, pad, pad, key_padding_mask=mask, need_weights=False)
                h = self.n3(h + out[tree_index, pos])
            return h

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
            self.blocks = nn.ModuleList([Block(w, p.heads, (i + 1) % p.attention_every == 0) for i in range(p.layers)])
            self.head = nn.Linear(w, N_CHANNELS)

        def forward(self, x, t_node, struct, edges, tree_index, n_trees):
            s = self.struct(torch.cat([self.emb_k(struct[:, 0]), self.emb_d(struct[:, 1]), self.emb_s(struct[:, 2])], 1))
            h = self.proj(torch.cat([s, self.geo(x)], dim=1)) + self.time(sinusoidal(t_node, self.width))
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
    import torch

    p = FlowParams() if params is None else params
    with torch.random.fork_rng():
        torch.manual_seed(p.seed)
        return _build_modules()(p)


def parameter_count(model) -> int:
    """Number of trainable weights.

    Parameters
    ----------
    model : torch.nn.Module

    Returns
    -------
    int
    """
    return int(sum(x.numel() for x in model.parameters() if x.requires_grad))


# ---- data, loss, training -------------------------------------------------------------------------

def aligned(tree: VesselTree) -> VesselTree:
    """The tree with every ring rotated to a common start angle (the Align variant's data).

    Parameters
    ----------
    tree : VesselTree

    Returns
    -------
    VesselTree
    """
    ctrl = np.stack([align_start(c, k) for c, k in zip(tree.control, tree.knots)])
    return VesselTree(parent=tree.parent, position=tree.position, control=ctrl, knots=tree.knots, meta=tree.meta)


def rotated(tree: VesselTree, R: np.ndarray) -> VesselTree:
    """The tree rotated about the origin.

    Parameters
    ----------
    tree : VesselTree
    R : (3, 3) float
        A rotation matrix.

    Returns
    -------
    VesselTree
    """
    return VesselTree(parent=tree.parent, position=tree.position @ R.T, control=tree.control @ R.T,
                      knots=tree.knots, meta=tree.meta)


def _times(p: FlowParams, n, g):
    import torch

    if p.variant == "align":
        return torch.sigmoid(torch.randn(n, generator=g))
    return torch.rand(n, generator=g)


def _node_time(p: FlowParams, t_tree, struct, tree_index):
    import torch

    t = t_tree[tree_index]
    if p.variant in ("depth", "align"):
        t = t * torch.pow(torch.tensor(p.depth_alpha), struct[:, 1].to(t.dtype))
    return t


def flow_loss(model, p: FlowParams, stats_t, x1, struct, edges, tree_index, n_trees, parent_index, g):
    """The masked block-weighted flow-matching loss plus the auxiliary terms.

    Parameters
    ----------
    model : torch.nn.Module
    p : FlowParams
    stats_t : (mean, scale) tensors
        The node-vector normalisation.
    x1 : (N, 39) tensor
        Normalised data.
    struct, edges, tree_index
        From :func:`collate`.
    n_trees : int
    parent_index : (N,) long tensor
        Each node's parent in the batch graph (-1 for roots).
    g : torch.Generator

    Returns
    -------
    total : torch.Tensor
        A scalar.
    parts : dict
        ``fm``, ``knot``, ``planar``, ``radius`` as floats.
    """
    import torch

    z = torch.randn(x1.shape, generator=g, dtype=x1.dtype)
    if p.pairing == "ot" and p.group_size > 1:
        z = _ot_pair(z, x1, tree_index, n_trees, p.group_size)
    t = _times(p, n_trees, g)
    tt = t[tree_index][:, None]
    xt = (1 - tt) * z + tt * x1
    v = model(xt, _node_time(p, t, struct, tree_index), struct, edges, tree_index, n_trees)
    err = (v - (x1 - z)) ** 2
    wp, wc, ws = p.block_weights
    pos_w = torch.ones(len(x1), 1)
    if p.variant == "align":
        pos_w = 1 + p.focal_lambda * torch.exp(-(x1[:, POS] ** 2).sum(1, keepdim=True) / (2 * p.focal_sigma ** 2))
    fm = (wp * (pos_w * err[:, POS]).mean() + wc * err[:, CTRL].mean() + ws * err[:, KNOT].mean())
    x1_hat = xt + (1 - tt) * v
    phys = x1_hat * stats_t[1] + stats_t[0]
    knots = phys[:, KNOT]
    knot = torch.relu(knots[:, :-1] - knots[:, 1:]).mean()
    c = phys[:, CTRL].reshape(-1, N_CONTROL, 3)[:, :N_FREE]
    c = c - c.mean(dim=1, keepdim=True)
    sv = torch.linalg.svdvals(c)
    planar = ((sv[:, -1] / (sv[:, 0] + 1e-6)) ** 2).mean()
    r = c.norm(dim=2).mean(dim=1)
    has_parent = parent_index >= 0
    rp = r[parent_index.clamp(min=0)]
    single = torch.bincount(parent_index[has_parent], minlength=len(r))[parent_index.clamp(min=0)] == 1
    m = has_parent & single
    radius = (((r - rp) / (rp.abs() + 1e-3)) ** 2)[m].mean() if m.any() else torch.zeros(())
    total = fm + p.knot_weight * knot + p.planarity_weight * planar + p.radius_weight * radius
    return total, {k: float(x.detach()) for k, x in (("fm", fm), ("knot", knot), ("planar", planar), ("radius", radius))}


def _ot_pair(z, x1, tree_index, n_trees, group):
    """Reorder the noise of each group of ``group`` consecutive trees (rotated copies of one tree, so
    one topology) by exact OT (POT) to their data; a group whose trees differ in size is left as drawn."""
    import ot
    import torch

    z = z.clone()
    counts = torch.bincount(tree_index, minlength=n_trees).tolist()
    starts = np.r_[0, np.cumsum(counts)]
    for g0 in range(0, n_trees, group):
        members = list(range(g0, min(g0 + group, n_trees)))
        if len(members) < 2 or len({counts[k] for k in members}) > 1:
            continue  # OT needs one shape: a group that mixes topologies keeps independent noise
        n = counts[members[0]]
        X = torch.stack([x1[starts[k]:starts[k] + n].reshape(-1) for k in members]).numpy()
        Z = torch.stack([z[starts[k]:starts[k] + n].reshape(-1) for k in members]).numpy()
        M = ot.dist(Z.astype(np.float64), X.astype(np.float64))
        plan = ot.emd(np.full(len(members), 1 / len(members)), np.full(len(members), 1 / len(members)), M)
        perm = plan.argmax(axis=0)  # data j gets noise perm[j]
        Zp = Z[perm]
        for j, k in enumerate(members):
            z[starts[k]:starts[k] + n] = torch.as_tensor(Zp[j].reshape(n, -1), dtype=z.dtype)
    return z


def train_flow(trees, params: FlowParams | None = None, *, progress: bool = True):
    """Train TreeFlowNet on spline trees; returns ``(model, stats, history)``.

    Each epoch visits every tree once, as ``group_size`` randomly rotated copies (seeded).

    Parameters
    ----------
    trees : sequence of VesselTree
    params : FlowParams, optional
    progress : bool

    Returns
    -------
    model : torch.nn.Module
    stats : TreeStats
    history : dict
    """
    import torch
    from scipy.spatial.transform import Rotation
    from tqdm.auto import tqdm

    p = FlowParams() if params is None else params
    trees = list(trees)
    if not trees:
        raise SynVAInputError("trees: no training tree")
    if p.variant == "align":
        trees = [aligned(t) for t in trees]
    rng = np.random.default_rng(p.seed)
    # statistics over rotated copies (the augmentation the model trains on)
    stats = TreeStats.fit([rotated(t, Rotation.random(random_state=rng).as_matrix()) for t in trees for _ in range(4)])
    model = build_flow_model(p)
    opt = torch.optim.AdamW(model.parameters(), lr=p.lr, weight_decay=p.weight_decay)
    steps_per_epoch = math.ceil(len(trees) / p.batch_trees)
    total = p.epochs * steps_per_epoch
    warm = min(p.warmup_steps, max(total // 10, 1))
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda s: min(1.0, (s + 1) / warm))
    stats_t = (torch.as_tensor(stats.mean, dtype=torch.float32), torch.as_tensor(stats.scale, dtype=torch.float32))
    g = torch.Generator().manual_seed(p.seed)
    hist: dict = {"loss": [], "fm": []}
    with torch.random.fork_rng():
        torch.manual_seed(p.seed)
        model.train()
        for _ in tqdm(range(p.epochs), desc=f"TreeFlowNet {p.variant}", unit="epoch", disable=not progress):
            order = rng.permutation(len(trees))
            tot, fm, cnt = 0.0, 0.0, 0
            for s in range(0, len(order), p.batch_trees):
                batch = []
                for k in order[s:s + p.batch_trees]:
                    batch += [rotated(trees[k], Rotation.random(random_state=rng).as_matrix())
                              for _ in range(p.group_size)]
                loss, parts = _batch_loss(model, p, stats, stats_t, batch, g)
                opt.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
                opt.step()
                sched.step()
                tot += float(loss.detach())
                fm += parts["fm"]
                cnt += 1
            hist["loss"].append(tot / cnt)
            hist["fm"].append(fm / cnt)
    model.eval()
    return model, stats, hist


def _batch_loss(model, p, stats, stats_t, batch, g):
    import torch

    x1 = torch.as_tensor(np.vstack([stats.normalize(t.node_vectors()) for t in batch]), dtype=torch.float32)
    struct, edges, idx = collate([t.parent for t in batch], [structure(t, p.max_depth) for t in batch])
    offs = np.r_[0, np.cumsum([len(t) for t in batch])[:-1]]
    parent_index = torch.as_tensor(np.concatenate([np.where(t.parent >= 0, t.parent + o, -1)
                                                   for t, o in zip(batch, offs)]), dtype=torch.long)
    return flow_loss(model, p, stats_t, x1, struct, edges, idx, len(batch), parent_index, g)


def sample_geometry(model, stats: TreeStats, parents, params: FlowParams | None = None, *, seed: int = 0,
                    steps: int | None = None) -> list:
    """Spline trees for the given topologies: Euler integration from Gaussian noise (seeded).

    Parameters
    ----------
    model : torch.nn.Module
    stats : TreeStats
    parents : sequence of (n_i,) int
    params : FlowParams, optional
    seed : int
    steps : int, optional
        Default ``params.euler_steps``.

    Returns
    -------
    list of VesselTree
    """
    import torch

    p = FlowParams() if params is None else params
    parents = [np.asarray(q, np.int64) for q in parents]
    n_steps = p.euler_steps if steps is None else check_int("steps", steps, 1)
    shells = [VesselTree(parent=q, position=np.zeros((len(q), 3)), control=np.zeros((len(q), N_CONTROL, 3)),
                         knots=np.tile(np.arange(12, dtype=float), (len(q), 1))) for q in parents]
    struct, edges, idx = collate(parents, [structure(t, p.max_depth) for t in shells])
    g = torch.Generator().manual_seed(int(seed))
    x = torch.randn((len(struct), N_CHANNELS), generator=g)
    with torch.no_grad():
        for k in range(n_steps):
            t = torch.full((len(parents),), k / n_steps)
            x = x + model(x, _node_time(p, t, struct, idx), struct, edges, idx, len(parents)) / n_steps
    phys = stats.denormalize(x.numpy().astype(np.float64))
    out, o = [], 0
    for q in parents:
        v = phys[o:o + len(q)].copy()
        o += len(q)
        kn = np.sort(v[:, KNOT], axis=1)
        kn += 1e-6 * np.arange(kn.shape[1])  # strictly increasing
        v[:, KNOT] = kn
        c = v[:, CTRL].reshape(-1, N_CONTROL, 3)
        c[:, N_FREE:] = c[:, :N_CONTROL - N_FREE]  # the periodic copies
        v[:, CTRL] = c.reshape(len(q), -1)
        out.append(VesselTree.from_node_vectors(q, v, meta={"source": "SynVA-V1 TreeFlowNet", "variant": p.variant}))
    return out


__all__ = ["FlowParams", "build_flow_model", "parameter_count", "train_flow", "sample_geometry", "flow_loss",
           "collate", "structure", "aligned", "rotated", "VARIANTS"]
