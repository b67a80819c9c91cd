"""The auxiliary terms of TreeFlowNet's objective, on the predicted clean sample in physical units.

The paper's main objective carries three (Appendix "SynVA-V1", "Training Details"): knot
monotonicity (0.5), ring planarity (1.0) and radius consistency (3.0). Its ablation (Table "Full
ablation of all 14 TreeFlowNet-family variants") adds two more groups it names but does not write
down; the formulas here are ours, each dimensionless, at the bifurcation nodes of the batch (a node
with two children ``c1, c2``, its parent ``p``, radii ``r`` the ring's mean control-point distance):

- **The physiological family** (:func:`physiological`, weight ``FlowParams.physio_weight`` each):
  Murray's law ``((r1^3 + r2^3) / rp^3 - 1)^2``; the target bifurcation angle
  ``((theta - theta*) / theta*)^2`` with ``theta`` the angle between the daughters' first steps and
  ``theta* = FlowParams.physio_angle``; the sibling cosine ``(cos theta - cos theta*)^2`` (the same
  target, in cosines, where the angle term is flat near 0 and 180 degrees); symmetry
  ``(1 - min(r1, r2) / max(r1, r2))^2``; depth-radius shrinkage ``relu(r_i / rp - 1)^2`` (a daughter
  no wider than its parent).
- **Anti-curl-back** (:func:`curl_back`, ``FlowParams.curl_weight``): a sibling-separation hinge
  ``relu(1 - d2 / d1)^2``, ``d1`` the distance between the two daughters' first nodes and ``d2``
  between their second nodes, in the bifurcation node's frame: the daughters may not come closer
  together right after they part.

A bifurcation whose daughter has a step of no length in the data (a copy made when a trifurcation
was binarised) is left out of both groups: it has no direction.
"""

from __future__ import annotations

from ..trees.representation.rings import N_CONTROL, N_FREE
from .treeflownet import CTRL, KNOT, POS


def _kids(parent_index):
    """Children grouped by parent: ``(child, parent_of_child, first_child, n_children)``; ``child``
    sorted by parent and then by index (so in pre-order), ``first_child`` -1 for a leaf."""
    import torch

    n = len(parent_index)
    has = parent_index >= 0
    kids = torch.bincount(parent_index[has], minlength=n)
    child = torch.nonzero(has).squeeze(1)
    order = torch.argsort(parent_index[child], stable=True)
    child = child[order]
    par = parent_index[child]
    first = torch.full((n,), -1, dtype=torch.long)
    pos = torch.searchsorted(par, torch.arange(n))
    first[kids > 0] = child[pos[kids > 0]]
    return child, par, first, kids


def ring_radius(phys):
    """The mean distance of each node's free ring control points from their centroid.

    Parameters
    ----------
    phys : (N, 39) tensor
        Node vectors in physical units.

    Returns
    -------
    (N,) tensor
    """
    c = phys[:, CTRL].reshape(-1, N_CONTROL, 3)[:, :N_FREE]
    return (c - c.mean(dim=1, keepdim=True)).norm(dim=2).mean(dim=1)


def shape_terms(phys, parent_index):
    """The paper's three auxiliary terms: ``(knot, planar, radius)`` scalar tensors.

    Parameters
    ----------
    phys : (N, 39) tensor
        Predicted clean node vectors in physical units.
    parent_index : (N,) long tensor
        Each node's parent in the batch graph (-1 for roots).

    Returns
    -------
    knot, planar, radius : torch.Tensor
        The knot-monotonicity hinge, the ring non-planarity and :func:`radius_consistency`.
    """
    import torch

    knots = phys[:, KNOT]
    knot = torch.relu(knots[:, :-1] - knots[:, 1:]).mean()
    c = phys[:, CTRL].reshape(-1, N_CONTROL, 3)[:, :N_FREE]
    c = c - c.mean(dim=1, keepdim=True)
    sv = torch.linalg.svdvals(c)
    planar = ((sv[:, -1] / (sv[:, 0] + 1e-6)) ** 2).mean()
    # the centred points are shared with the planarity term (as before the move: same bytes)
    return knot, planar, radius_consistency(c.norm(dim=2).mean(dim=1), parent_index)


def radius_consistency(r, parent_index):
    """The radius-consistency term (the paper names it and its weight, 3.0, not its edges).

    The mean squared relative change of the ring radius along the edges out of single-child nodes,
    except into a bifurcation node, whose ring in the data is a daughter's (the procedural trees: 10 %
    below the parent's). Holding it to its parent pushed the sampled daughters wide (one seed, Align:
    ``(r_1^3 + r_2^3) / r_p^3`` median 1.39 against 0.95 in the data; 1.14 without those edges).

    Parameters
    ----------
    r : (N,) tensor
        Ring radius per node of the batch graph.
    parent_index : (N,) long tensor
        -1 for roots.

    Returns
    -------
    torch.Tensor
        A scalar, 0 without such edges.
    """
    import torch

    has_parent = parent_index >= 0
    par = parent_index.clamp(min=0)
    kids = torch.bincount(parent_index[has_parent], minlength=len(r))
    m = has_parent & (kids[par] == 1) & (kids != 2)
    rp = r[par]
    return (((r - rp) / (rp.abs() + 1e-3)) ** 2)[m].mean() if m.any() else torch.zeros(())


def bifurcations(parent_index, data_steps):
    """The bifurcation nodes the two groups use and their daughters: ``(b, c1, c2)`` long tensors.

    Parameters
    ----------
    parent_index : (N,) long tensor
    data_steps : (N, 3) tensor
        The data's parent-relative steps (physical units): daughters of no length are left out.

    Returns
    -------
    b, c1, c2 : (M,) long tensors
    """
    import torch

    child, par, _, kids = _kids(parent_index)
    b = (kids == 2).nonzero().squeeze(1)
    pos = torch.searchsorted(par, b)
    c1, c2 = child[pos], child[pos + 1]
    length = data_steps.norm(dim=1)
    ok = (length[c1] > 1e-6) & (length[c2] > 1e-6)
    return b[ok], c1[ok], c2[ok]


def _cos(a, b):
    return (a * b).sum(1) / (a.norm(dim=1) * b.norm(dim=1) + 1e-8)


def physiological(phys, parent_index, pairs, angle_deg: float) -> dict:
    """The physiological family (module docstring): a dict of five scalar tensors.

    Parameters
    ----------
    phys : (N, 39) tensor
        Predicted clean node vectors in physical units.
    parent_index : (N,) long tensor
    pairs : (b, c1, c2)
        From :func:`bifurcations`.
    angle_deg : float
        The target angle between the daughters.

    Returns
    -------
    dict
        ``murray``, ``angle``, ``sibling``, ``symmetry``, ``shrink`` (zeros without bifurcations).
    """
    import math

    import torch

    b, c1, c2 = pairs
    if not len(b):
        return {k: torch.zeros(()) for k in ("murray", "angle", "sibling", "symmetry", "shrink")}
    r = ring_radius(phys) + 1e-4
    p = torch.where(parent_index[b] >= 0, parent_index[b], b)
    rp, r1, r2 = r[p], r[c1], r[c2]
    s = phys[:, POS]
    cos = _cos(s[c1], s[c2]).clamp(-1 + 1e-6, 1 - 1e-6)
    target = math.radians(angle_deg)
    return {"murray": (((r1 ** 3 + r2 ** 3) / rp ** 3 - 1) ** 2).mean(),
            "angle": (((torch.acos(cos) - target) / target) ** 2).mean(),
            "sibling": ((cos - math.cos(target)) ** 2).mean(),
            "symmetry": ((1 - torch.minimum(r1, r2) / torch.maximum(r1, r2)) ** 2).mean(),
            "shrink": (torch.relu(torch.stack([r1, r2]) / rp - 1) ** 2).mean()}


def _world_step(step, local):
    """``local`` (written in the step frame after the world axes along ``step``, as
    :func:`synva_lite.trees.representation.frames.decode_steps` builds it) in the world axes; rows are batches."""
    import torch

    t = step / (step.norm(dim=1, keepdim=True) + 1e-8)
    ex = torch.zeros_like(t)
    ex[:, 0] = 1.0
    ez = torch.zeros_like(t)
    ez[:, 2] = 1.0
    c = t[:, 2:3]
    w = torch.cross(ez, t, dim=1)
    u = ex * c + torch.cross(w, ex, dim=1) + w * w[:, :1] / (1 + c).clamp(min=1e-6)
    u = u - (u * t).sum(1, keepdim=True) * t
    u = u / (u.norm(dim=1, keepdim=True) + 1e-8)
    v = torch.cross(t, u, dim=1)
    return local[:, :1] * u + local[:, 1:2] * v + local[:, 2:3] * t


def curl_back(phys, parent_index, pairs, position_frame: str):
    """The anti-curl-back hinge (module docstring), a scalar tensor (0 without bifurcations whose
    daughters both go on).

    Parameters
    ----------
    phys : (N, 39) tensor
    parent_index : (N,) long tensor
    pairs : (b, c1, c2)
        From :func:`bifurcations`.
    position_frame : {"parent", "world"}
        How the position channels are written (:class:`~synva_lite.v1.treeflownet.FlowParams`).

    Returns
    -------
    torch.Tensor
    """
    import torch

    b, c1, c2 = pairs
    first = _kids(parent_index)[2]
    g1, g2 = first[c1], first[c2]
    ok = (g1 >= 0) & (g2 >= 0)
    if not bool(ok.any()):
        return torch.zeros(())
    c1, c2, g1, g2 = c1[ok], c2[ok], g1[ok], g2[ok]
    s = phys[:, POS]
    if position_frame == "parent":  # the daughters' steps are in b's frame, the grandchildren's in theirs
        q1, q2 = s[c1] + _world_step(s[c1], s[g1]), s[c2] + _world_step(s[c2], s[g2])
    else:
        q1, q2 = s[c1] + s[g1], s[c2] + s[g2]
    d1 = (s[c1] - s[c2]).norm(dim=1)
    d2 = (q1 - q2).norm(dim=1)
    return (torch.relu(1 - d2 / (d1 + 1e-6)) ** 2).mean()


__all__ = ["shape_terms", "radius_consistency", "bifurcations", "physiological", "curl_back", "ring_radius"]
