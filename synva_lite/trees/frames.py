"""Centerline frames of a spline tree: ring control points in coordinates that turn with the vessel.

A :class:`~synva_lite.trees.tree.VesselTree` stores each ring's control points in world axes
(relative to the node). That is the paper's layout, but it hides the one relation every real
cross-section obeys, that the ring lies square to the centerline, behind the orientation of the
whole vessel: under the rotation augmentation SynVA-V1 trains with, a model has to tie the 24 ring
numbers of a node to the 3 numbers of its step for every orientation at once. In the frame of
:func:`node_frames` the same relation is a constant (the tangential coordinate of every control
point is about zero), whatever the vessel's orientation.

The frame of node ``i`` is ``(u_i, v_i, t_i)``, rows of a rotation matrix:

- ``t_i``: the unit edge into the node (for the root: the edge to its first child); a node whose
  edge has no length (binarisation makes such edges) takes its parent's frame;
- ``u_i``: parallel transport of the parent's ``u`` along the centerline, by the smallest rotation
  that takes the parent's ``t`` to ``t_i`` (a rotation-minimising frame, so ``u`` does not spin
  around the vessel); at the root ``u`` points from the root towards the centroid of all nodes,
  projected square to ``t`` (a world axis where the tree is straight);
- ``v_i = t_i x u_i``.

Every choice is made from node positions only, so the frame turns with the tree: for a rotation
``R`` (about the root) the frames of the rotated tree are those of the tree turned by ``R``, and
the ring coordinates in them do not change (:func:`to_frame`, tested). A generated tree's rings go
back to world axes in the frames of its generated positions (:func:`from_frame`).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .tree import VesselTree

_EPS = 1e-9


def _unit(x):
    n = float(np.linalg.norm(x))
    return x / n if n > _EPS else None


def _perp(u, t):
    """``u`` made square to the unit ``t`` and unit length, or None when ``u`` is along ``t``."""
    return _unit(u - (u @ t) * t)


def _transport(u, a, b):
    """``u`` turned by the smallest rotation taking unit ``a`` to unit ``b`` (Rodrigues)."""
    c = float(a @ b)
    if c < -1 + 1e-9:  # a reversal (the root's two children): a half turn about v, the limit of a planar turn
        return -u
    w = np.cross(a, b)
    return u * c + np.cross(w, u) + w * (w @ u) / (1 + c)


def node_frames(tree: VesselTree) -> np.ndarray:
    """The rotation-minimising frame of every node (see the module docstring).

    Parameters
    ----------
    tree : VesselTree

    Returns
    -------
    (n, 3, 3) float
        Rows ``u, v, t`` of each node's frame (orthonormal, right-handed).
    """
    n = len(tree)
    pos = tree.position
    par = tree.parent
    frames = np.zeros((n, 3, 3))
    kids = np.flatnonzero(par == 0)
    t0 = None
    for k in kids:  # the root's first child with a non-zero edge, in pre-order
        t0 = _unit(pos[k] - pos[0])
        if t0 is not None:
            break
    t0 = np.array([0.0, 0.0, 1.0]) if t0 is None else t0
    d = pos.mean(axis=0) - pos[0]
    d = d - (d @ t0) * t0
    scale = float(np.ptp(pos, axis=0).max()) if n > 1 else 0.0
    if np.linalg.norm(d) > 1e-6 * scale:
        u0 = d / np.linalg.norm(d)
    else:  # a straight tree: no centroid offset to point at
        u0 = _perp(np.eye(3)[int(np.argmin(np.abs(t0)))], t0)
    frames[0] = np.stack([u0, np.cross(t0, u0), t0])
    for i in range(1, n):
        fp = frames[par[i]]
        t = _unit(pos[i] - pos[par[i]])
        if t is None:
            frames[i] = fp
            continue
        u = _perp(_transport(fp[0], fp[2], t), t)
        if u is None:
            u = _perp(fp[1], t)
        frames[i] = np.stack([u, np.cross(t, u), t])
    return frames


def to_frame(tree: VesselTree) -> VesselTree:
    """The tree with its ring control points in the node frames (``meta["ring_frame"] = "centerline"``).

    Parameters
    ----------
    tree : VesselTree
        Rings in world axes.

    Returns
    -------
    VesselTree
        Same positions and knots; ``control[i, j] = F_i @ c_ij`` with ``F_i`` the frame of node ``i``
        (coordinates along ``u``, ``v``, ``t``).
    """
    F = node_frames(tree)
    ctrl = np.einsum("nab,nkb->nka", F, tree.control)
    return replace(tree, control=ctrl, meta={**tree.meta, "ring_frame": "centerline"})


def from_frame(tree: VesselTree) -> VesselTree:
    """The inverse of :func:`to_frame`: rings from the node frames of the tree's positions back to world axes.

    Parameters
    ----------
    tree : VesselTree
        Rings in node-frame coordinates.

    Returns
    -------
    VesselTree
    """
    F = node_frames(tree)
    ctrl = np.einsum("nba,nkb->nka", F, tree.control)
    meta = {k: v for k, v in tree.meta.items() if k != "ring_frame"}
    return replace(tree, control=ctrl, meta=meta)


__all__ = ["node_frames", "to_frame", "from_frame"]
