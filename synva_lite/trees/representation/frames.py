"""Centerline frames of a spline tree: ring control points in coordinates that turn with the vessel.

A :class:`~synva_lite.trees.representation.tree.VesselTree` stores each ring's control points in world axes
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

The same frames also carry the node *steps* (:func:`encode_steps`, :func:`decode_steps`,
:class:`RotatedSteps`): each node's offset from its parent written in its parent's frame, with the
root's frame fixed to the world axes so that the frames follow from the steps above a node alone
and a generated tree can be rebuilt from the root down.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .tree import VesselTree

_EPS = 1e-9


def unit_or_none(x):
    n = float(np.linalg.norm(x))
    return x / n if n > _EPS else None


def _perp(u, t):
    """``u`` made square to the unit ``t`` and unit length, or None when ``u`` is along ``t``."""
    return unit_or_none(u - (u @ t) * t)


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
        t0 = unit_or_none(pos[k] - pos[0])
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
        frames[i] = _step_frame(frames[par[i]], pos[i] - pos[par[i]])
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


def _step_frame(fp, step):
    """The frame after ``fp`` (rows ``u, v, t``) along ``step``: ``t`` turned onto the step by the
    smallest rotation, ``u`` transported with it; ``fp`` itself for a step of no length."""
    t = unit_or_none(step)
    if t is None:
        return fp
    u = _perp(_transport(fp[0], fp[2], t), t)
    if u is None:
        u = _perp(fp[1], t)
    return np.stack([u, np.cross(t, u), t])


def encode_steps(tree: VesselTree) -> np.ndarray:
    """Each node's parent-relative step written in its parent's *step frame*.

    The step frames are :func:`node_frames`' rotation-minimising frames, except that the root's is
    the world axes (rows x, y, z): every frame then follows from the root and the steps above the
    node, so that :func:`decode_steps` can rebuild the positions from the root down. A step
    continuing the vessel is about ``(0, 0, spacing)`` whatever the orientation, and a daughter's
    first step holds its bifurcation angle as the angle to the third axis. Turning the tree by a
    rotation ``R`` about the root turns the root's own steps by ``R`` and rolls every other step
    about its third axis by one angle per branch leaving the root (parallel transport keeps the
    angle between two transported vectors).

    Parameters
    ----------
    tree : VesselTree

    Returns
    -------
    (n, 3) float
        Row 0 is the root's absolute position; row ``i > 0`` is ``F_p @ (x_i - x_p)`` with ``p``
        the parent and ``F_p`` its step frame.
    """
    return RotatedSteps(tree).steps.copy()


def decode_steps(parent, steps) -> np.ndarray:
    """The inverse of :func:`encode_steps`: node positions from steps in the parents' step frames.

    Parameters
    ----------
    parent : (n,) int
        Pre-order parent indices (-1 for the root).
    steps : (n, 3) float

    Returns
    -------
    (n, 3) float
    """
    par = np.asarray(parent, np.int64)
    steps = np.asarray(steps, float)
    pos = steps.copy()
    frames = np.zeros((len(par), 3, 3))
    frames[0] = np.eye(3)
    for i in range(1, len(par)):
        step = frames[par[i]].T @ steps[i]
        pos[i] = pos[par[i]] + step
        frames[i] = _step_frame(frames[par[i]], step)
    return pos


class RotatedSteps:
    """:func:`encode_steps` of a tree turned by any rotation about its root, from one pass over the
    tree (SynVA-V1 trains on randomly rotated copies: re-running the frame recursion for the 16
    copies of a batch took about 60 % of a training step; this takes 0.2 ms per copy, x12 faster,
    ``benchmarks/bench_v1.py``).

    ``steps`` holds the tree's own encoding (what :func:`encode_steps` returns), ``frames`` the
    step frames. A step written in world axes (the root's, and those of zero-length copies of the
    root) turns with the rotation; every other step keeps its coordinates up to one roll about the third axis per
    branch leaving the root (parallel transport commutes with rotations, and keeps the angle between
    two transported vectors), and that roll is read off the branch's first frame.

    Parameters
    ----------
    tree : VesselTree
    """

    def __init__(self, tree: VesselTree):
        pos, par = tree.position, np.asarray(tree.parent)
        n = len(tree)
        self.pos0 = pos[0].copy()
        self.world_step = pos - pos[np.maximum(par, 0)]
        frames = np.zeros((n, 3, 3))
        frames[0] = np.eye(3)
        self.steps = pos.copy()
        world = np.zeros(n, bool)  # nodes whose frame is the world axes
        world[0] = True
        head = -np.ones(n, np.int64)  # the first node of the node's branch off the root
        for i in range(1, n):
            q = par[i]
            self.steps[i] = frames[q] @ self.world_step[i]
            frames[i] = _step_frame(frames[q], self.world_step[i])
            world[i] = world[q] and unit_or_none(self.world_step[i]) is None
            head[i] = -1 if world[i] else (i if world[q] else head[q])
        self.frames = frames
        self.in_world = np.r_[False, world[par[1:]]]  # steps written in world axes
        self.rows = np.flatnonzero(~self.in_world)[1:]  # all but the root (row 0, never in_world)
        self.heads, inv = np.unique(head[par[self.rows]], return_inverse=True)
        self.head_of_row = inv.ravel()

    def __call__(self, R: np.ndarray) -> np.ndarray:
        """``encode_steps(tree turned by R about the origin)``, (n, 3)."""
        out = np.empty_like(self.steps)
        out[0] = R @ self.pos0
        w = np.flatnonzero(self.in_world)
        out[w] = self.world_step[w] @ R.T
        if len(self.rows):
            eye = np.eye(3)
            M = np.stack([_step_frame(eye, R @ self.world_step[c]) @ R @ self.frames[c].T for c in self.heads])
            out[self.rows] = np.einsum("rab,rb->ra", M[self.head_of_row], self.steps[self.rows])
        return out


__all__ = ["node_frames", "to_frame", "from_frame", "encode_steps", "decode_steps", "RotatedSteps"]
