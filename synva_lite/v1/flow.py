"""TreeFlowNet: flow matching of the 39-channel node geometry on a fixed tree topology (paper,
Appendix "SynVA-V1", "Architecture", "Training Details", "Experimental Setting").

**Network** (:mod:`synva_lite.v1.treeflownet`, with :class:`~synva_lite.v1.treeflownet.FlowParams`
and the batching of trees): typed tree message passing with global attention; see there.

**Data.** Training trees are first moved so that their root sits at the origin (:func:`centred`):
the root's position channel is absolute, and where a vessel sits is no part of its shape. With
``ring_frame="centerline"`` (the default) the ring control points are then written in the
rotation-minimising node frames of :mod:`synva_lite.trees.representation.frames` (:func:`~synva_lite.trees.representation.frames.to_frame`),
and a sampled tree's rings go back to world axes in the frames of its sampled positions. The
paper's world-axis rings (``ring_frame="world"``) come out tilted across the vessel at this scale:
the model does not learn "the ring lies square to the step" under the rotation augmentation,
whereas in the node frame that relation is the same numbers for every orientation.
With ``position_frame="parent"`` (the default) each node's step from its parent is written in
the parent's step frame (:func:`~synva_lite.trees.representation.frames.encode_steps`: rotation-minimising, the
root's the world axes) and sampled positions are rebuilt from the root down
(:func:`~synva_lite.trees.representation.frames.decode_steps`). In the paper's world axes (``"world"``) a smooth
vessel and a daughter's branching angle are relations between the 3 numbers of neighbouring
nodes that hold only up to the rotation of the whole tree; in parent frames they are near-constant
numbers (a continuation step is about ``(0, 0, spacing)``). Measured with the table's small models
(``figures/tables/v1.md``; tortuosity from one seed): on the procedural trees world-axis steps gave
chains 15 % longer than their chords (data: 2 %) and 53 % of the drawn trees with branch contacts,
parent-frame steps 1 % and 3 %; on IntrA, Align MMD 0.186 and 1-NNA 0.87 against 0.025 and 0.72.

**Objective.** ``x_t = (1 - t) z + t x1`` with ``z ~ N(0, I)`` and ``x1`` the z-normalised data;
the target velocity is ``x1 - z``; the squared error is block-weighted over the position,
cross-section and knot channels (1, 1, 0.5). Auxiliary terms on the predicted clean sample
``x1_hat = x_t + (1 - t) v``, in physical units: knot monotonicity (0.5, a hinge on decreasing
knots), ring planarity (1.0, the smallest over the largest singular value of the centred free
control points, squared) and radius consistency (3.0, the squared relative change of the ring
radius along the edges out of single-child nodes, where the radius should vary slowly, except into
a bifurcation node: see :func:`synva_lite.v1.losses.radius_consistency`). The paper's ablation adds
a physiological family and an anti-curl-back hinge (off by default, :mod:`synva_lite.v1.losses`).

**Pairing.** Minibatch optimal transport (POT's exact ``ot.emd``) between noise draws and data
*within groups of the same topology*: each training tree enters a batch as ``group_size`` randomly
rotated copies (the paper's rotation augmentation), so OT pairs their noise draws with them. OT is
only defined between vectors of one size, so trees of different topologies cannot be paired with
each other; ``pairing="independent"`` draws the noise independently (a group of one is the same).
OT is the default because it is the paper's (straighter probability paths, so fewer Euler steps).

**Variants.** ``base``: uniform ``t``. ``depth``: each node's time embedding sees
``t * alpha^depth`` (alpha 0.5). ``align``: ``depth`` plus logit-normal ``t`` (mu 0, s 1), a Gaussian
focal weight ``1 + 4 exp(-|p|^2 / (2 * 0.05^2))`` on the position channel (``p`` the normalised
parent-relative position) and rings rotated to a common start angle before training (the
control point nearest the frame's ``u`` axis first with centerline frames, every ring counterclockwise
about the tangent; nearest the ring's own principal axis with world axes). The common direction is
not in the paper: the extraction's cut-plane bases leave 56 % of the IntrA rings clockwise (4 % of
the procedural ones), so that two equal rings in a row could be two different sets of numbers;
with it (figures/tables/v1.md, two seeds) Align's COV went 0.32 -> 0.45, 1-NNA 0.77 -> 0.72 and
contacts 0.15 -> 0.11 on IntrA at the same MMD, and V1's MMD 0.47 -> 0.43 on the procedural trees.

**Sampling**: ``euler_steps`` (100) Euler steps from ``z``, de-normalisation, positions rebuilt
from the root down (from steps in parent frames, or accumulated world-axis steps), knots sorted per
node (a ring needs increasing knots).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ..errors import SynVAInputError, check_int
from ..trees.representation.frames import RotatedSteps, decode_steps, encode_steps, from_frame, to_frame
from ..trees.representation.rings import N_CONTROL, N_FREE, align_start, counterclockwise
from ..trees.representation.tree import N_CHANNELS, TreeStats, VesselTree
from .treeflownet import CTRL, KNOT, POS, FlowParams, build_flow_model, collate, structure
from ..torch_state import torch_state


# ---- data, loss, training -------------------------------------------------------------------------

def aligned(tree: VesselTree) -> VesselTree:
    """The tree with every ring rotated to a common start angle (the Align variant's data).

    Parameters
    ----------
    tree : VesselTree
        Rings in world axes, or in node frames (``meta["ring_frame"] == "centerline"``, from
        :func:`~synva_lite.trees.representation.frames.to_frame`): there every ring is first made to run
        counterclockwise about the frame's tangent (:func:`~synva_lite.trees.representation.rings.counterclockwise`,
        the same curve), and the start is the control point nearest the frame's ``u`` axis, a
        direction shared along the centerline; in world axes it is the one nearest the ring's own
        principal axis (a ring plane has no signed normal there, so no common direction).

    Returns
    -------
    VesselTree
    """
    if tree.meta.get("ring_frame") == "centerline":  # counterclockwise about the tangent, start nearest u
        u, t = np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])
        ctrl = [align_start(counterclockwise(c, t), k, reference=u) for c, k in zip(tree.control, tree.knots)]
    else:
        ctrl = [align_start(c, k) for c, k in zip(tree.control, tree.knots)]
    return replace(tree, control=np.stack(ctrl))


def node_vectors(tree: VesselTree, params: FlowParams, steps: np.ndarray | None = None) -> np.ndarray:
    """The (n, 39) vectors TreeFlowNet learns: :meth:`VesselTree.node_vectors`, with the position
    channels as steps in the parents' step frames (:func:`~synva_lite.trees.representation.frames.encode_steps`)
    when ``params.position_frame == "parent"``.

    Parameters
    ----------
    tree : VesselTree
    params : FlowParams
    steps : (n, 3) float, optional
        The tree's steps in parent frames when already known (from
        :class:`~synva_lite.trees.representation.frames.RotatedSteps`).

    Returns
    -------
    (n, 39) float
    """
    x = tree.node_vectors()
    if params.position_frame == "parent":
        x[:, POS] = encode_steps(tree) if steps is None else steps
    return x


def centred(tree: VesselTree) -> VesselTree:
    """The tree translated so that its root lies at the origin.

    Where a vessel sits in the scanner is no part of its shape, and the root is the only node whose
    position channel is absolute: left in place (tens of millimetres on the IntrA trees, against
    node steps of about one), it would set the position channels' 99.9th-percentile scale by
    itself and squeeze every parent-relative step to a hundredth of the noise.

    Parameters
    ----------
    tree : VesselTree

    Returns
    -------
    VesselTree
    """
    return replace(tree, position=tree.position - tree.position[0])


def rotated(tree: VesselTree, R: np.ndarray) -> VesselTree:
    """The tree rotated about the origin.

    Parameters
    ----------
    tree : VesselTree
        With rings in node frames (``meta["ring_frame"] == "centerline"``) only the positions
        turn: the frames turn with them, so the ring coordinates in them stay as they are.
    R : (3, 3) float
        A rotation matrix.

    Returns
    -------
    VesselTree
    """
    if tree.meta.get("ring_frame") == "centerline":
        return replace(tree, position=tree.position @ R.T)
    return replace(tree, position=tree.position @ R.T, control=tree.control @ R.T)


def _times(p: FlowParams, n, g):
    import torch

    if p.logit_time:
        return torch.sigmoid(torch.randn(n, generator=g))
    return torch.rand(n, generator=g)


def _node_time(p: FlowParams, t_tree, struct, tree_index):
    import torch

    t = t_tree[tree_index]
    if p.warped:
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
        ``fm``, ``knot``, ``planar``, ``radius`` as floats, and the terms of
        :mod:`synva_lite.v1.losses` that are switched on.
    """
    import torch

    from . import losses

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
    if p.focal > 0:  # on the step over its channel scale (0 for a zero-length edge, in either frame)
        step = x1[:, POS] + stats_t[0][POS] / stats_t[1][POS]
        pos_w = 1 + p.focal * torch.exp(-(step ** 2).sum(1, keepdim=True) / (2 * p.focal_sigma ** 2))
    ring_w = torch.where(struct[:, :1] == 2, p.bifurcation_ring_weight, 1.0)
    fm = (wp * (pos_w * err[:, POS]).mean() + wc * (ring_w * err[:, CTRL]).mean() + ws * err[:, KNOT].mean())
    phys = (xt + (1 - tt) * v) * stats_t[1] + stats_t[0]  # the predicted clean sample, physical units
    knot, planar, radius = losses.shape_terms(phys, parent_index)
    parts = {"fm": fm, "knot": knot, "planar": planar, "radius": radius}
    total = fm + p.knot_weight * knot + p.planarity_weight * planar + p.radius_weight * radius
    if p.physio_weight > 0 or p.curl_weight > 0:
        pairs = losses.bifurcations(parent_index, (x1 * stats_t[1] + stats_t[0])[:, POS])
        if p.physio_weight > 0:
            extra = losses.physiological(phys, parent_index, pairs, p.physio_angle)
            parts.update(extra)
            total = total + p.physio_weight * sum(extra.values())
        if p.curl_weight > 0:
            parts["curl"] = losses.curl_back(phys, parent_index, pairs, p.position_frame)
            total = total + p.curl_weight * parts["curl"]
    return total, {k: float(x.detach()) for k, x in parts.items()}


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
    trees = [centred(t) for t in trees]
    if p.ring_frame == "centerline":
        trees = [to_frame(t) for t in trees]
    if p.variant == "align":
        trees = [aligned(t) for t in trees]
    rng = np.random.default_rng(p.seed)
    steps = [RotatedSteps(t) for t in trees] if p.position_frame == "parent" else [None] * len(trees)

    def copy(k):  # tree k turned at random, with its position channels
        R = Rotation.random(random_state=rng).as_matrix()
        return rotated(trees[k], R), (None if steps[k] is None else steps[k](R))

    # statistics over rotated copies (the augmentation the model trains on)
    stats = TreeStats.from_vectors(np.vstack([node_vectors(t, p, st) for t, st in
                                              (copy(k) for k in range(len(trees)) for _ in range(4))]))
    model = build_flow_model(p)
    opt = torch.optim.AdamW(model.parameters(), lr=p.lr, weight_decay=p.weight_decay)
    steps_per_epoch = math.ceil(len(trees) / p.batch_trees)
    total = p.epochs * steps_per_epoch
    warm = min(p.warmup_steps, max(total // 10, 1))
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda s: min(1.0, (s + 1) / warm))
    stats_t = (torch.as_tensor(stats.mean, dtype=torch.float32), torch.as_tensor(stats.scale, dtype=torch.float32))
    g = torch.Generator().manual_seed(p.seed)
    hist: dict = {"loss": [], "fm": []}
    with torch_state(seed=p.seed):
        model.train()
        for _ in tqdm(range(p.epochs), desc=f"TreeFlowNet {p.variant}", unit="epoch", disable=not progress):
            order = rng.permutation(len(trees))
            tot, fm, cnt = 0.0, 0.0, 0
            for s in range(0, len(order), p.batch_trees):
                batch = [copy(k) for k in order[s:s + p.batch_trees] for _ in range(p.group_size)]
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
    """``batch``: (tree, position channels or None) pairs."""
    import torch

    x1 = torch.as_tensor(np.vstack([stats.normalize(node_vectors(t, p, st)) for t, st in batch]), dtype=torch.float32)
    batch = [t for t, _ in batch]
    struct, edges, idx = collate([t.parent for t in batch], [structure(t, p.max_depth) for t in batch])
    offs = np.r_[0, np.cumsum([len(t) for t in batch])[:-1]]
    parent_index = torch.as_tensor(np.concatenate([np.where(t.parent >= 0, t.parent + o, -1)
                                                   for t, o in zip(batch, offs)]), dtype=torch.long)
    return flow_loss(model, p, stats_t, x1, struct, edges, idx, len(batch), parent_index, g)


#: Contact guidance of :meth:`synva_lite.v1.V1Generator.sample` (see :func:`sample_geometry`), chosen
#: on the IntrA checkpoint with world-axis steps, where the share of drawn trees whose vessel meets
#: itself fell from 0.32 to 0.10 (37 held-out topologies x3). With steps in parent frames
#: (figures/tables/v1.md): 0.162 -> 0.122 at the same MMD; of 40 draws, 36 mesh as genus 0 against 37
#: unguided (benchmarks/bench_v1.py --draws 40): it does not buy meshes.
CONTACT_GUIDANCE = 2.0
GUIDANCE_FROM = 0.8


def sample_geometry(model, stats: TreeStats, parents, params: FlowParams | None = None, *, seed: int = 0,
                    steps: int | None = None, contact_guidance: float = 0.0, guidance_from: float = GUIDANCE_FROM,
                    guidance_every: int = 5) -> list:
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
    contact_guidance : float
        Steer the integration away from trees whose vessel meets itself (not in the paper; 0 switches
        it off). Every ``guidance_every`` steps from time ``guidance_from`` on, the predicted clean
        trees ``x1_hat = x_t + (1 - t) v`` are checked with :func:`synva_lite.trees.branch_contacts`,
        and the two segments of each contact are pushed apart by ``contact_guidance`` times their
        overlap (a gradient step on the squared overlap, shared between the four end nodes by the
        closest-point weights). The later flow steps carry the nudged state back towards the data.
    guidance_from : float
    guidance_every : int

    Returns
    -------
    list of VesselTree
    """
    import torch

    from ..errors import check_range

    p = FlowParams() if params is None else params
    check_range("contact_guidance", contact_guidance, 0.0)
    check_range("guidance_from", guidance_from, 0.0, 1.0)
    check_int("guidance_every", guidance_every, 1)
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
            v = model(x, _node_time(p, t, struct, idx), struct, edges, idx, len(parents))
            x = x + v / n_steps
            tk = (k + 1) / n_steps
            if contact_guidance > 0 and tk >= guidance_from and (k + 1) % guidance_every == 0 and k + 1 < n_steps:
                x1_hat = (x + (1.0 - tk) * v).numpy().astype(np.float64)
                trees = _trees_from(x1_hat, parents, stats, p)
                shift = _contact_push(trees, contact_guidance)
                if shift is not None:
                    if p.position_frame == "parent":  # the same world displacements, as steps in parent frames
                        shift = _steps_shift(trees, shift)
                    x[:, :3] += torch.as_tensor(shift / stats.scale[:3], dtype=x.dtype)
    return _trees_from(x.numpy().astype(np.float64), parents, stats, p)


def _trees_from(x: np.ndarray, parents, stats: TreeStats, p: FlowParams) -> list:
    """Normalised node vectors to spline trees: de-normalise, sort the knots, restore the periodic
    control copies, accumulate positions, rings back to world axes."""
    phys = stats.denormalize(x)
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
        if p.position_frame == "parent":  # steps in parent frames -> world steps
            pos = decode_steps(q, v[:, POS])
            v[1:, POS] = pos[1:] - pos[q[1:]]
        tree = VesselTree.from_node_vectors(q, v, meta={"source": "SynVA-V1 TreeFlowNet", "variant": p.variant})
        out.append(from_frame(tree) if p.ring_frame == "centerline" else tree)
    return out


def _steps_shift(trees: list, shift: np.ndarray) -> np.ndarray:
    """World-axis parent-relative shifts (all trees stacked) as the change of the trees' steps in
    parent frames (the step encoding is not linear: a shifted step turns the frames below it)."""
    out, o = [], 0
    for tree in trees:
        rel = tree.node_vectors()
        rel[:, :3] += shift[o:o + len(tree)]
        o += len(tree)
        moved = VesselTree.from_node_vectors(tree.parent, rel)
        out.append(encode_steps(moved) - encode_steps(tree))
    return np.vstack(out)


def _contact_push(trees: list, strength: float):
    """Parent-relative position shifts (physical units, all trees stacked) that push the two
    segments of every branch contact apart by ``strength`` times their overlap; None without any."""
    from ..trees.representation.features import branch_contacts, segment_pair_distance

    shifts, any_contact = [], False
    for tree in trees:
        d_abs = np.zeros((len(tree), 3))
        c = branch_contacts(tree)
        if len(c):
            any_contact = True
            pos, r, par = tree.position, tree.radii, np.asarray(tree.parent)
            a, b = c[:, 0], c[:, 1]
            dist, s, t = segment_pair_distance(pos[par[a]], pos[a], pos[par[b]], pos[b], params=True)
            qa = pos[par[a]] + s[:, None] * (pos[a] - pos[par[a]])
            qb = pos[par[b]] + t[:, None] * (pos[b] - pos[par[b]])
            ra, rb = np.maximum(r[a], r[par[a]]), np.maximum(r[b], r[par[b]])
            u = (qa - qb) / np.maximum(dist, 1e-12)[:, None]
            push = 0.5 * strength * np.maximum(ra + rb - dist, 0.0)[:, None] * u
            for nodes, w, sign in (((par[a], a), (1 - s, s), 1.0), ((par[b], b), (1 - t, t), -1.0)):
                for nd, wt in zip(nodes, w):
                    np.add.at(d_abs, nd, sign * wt[:, None] * push)
        rel = d_abs.copy()
        rel[1:] -= d_abs[np.asarray(tree.parent)[1:]]
        shifts.append(rel)
    return np.vstack(shifts) if any_contact else None


__all__ = ["train_flow", "sample_geometry", "flow_loss", "node_vectors", "aligned", "centred", "rotated",
           "CONTACT_GUIDANCE", "GUIDANCE_FROM"]
