"""Rooted binary spline trees: the vessel representation SynVA-V1 learns (paper, Section "SynVA-V1" and
Appendix "Data Pre-processing").

A :class:`VesselTree` holds its nodes in pre-order. Per node: the parent index (-1 for the root),
the child count ``k`` in {0, 1, 2}, the depth, the child slot (1 or 2 under a bifurcating parent, 1
under a single-child parent, 0 for the root), the absolute position (3), and the cross-section ring
as a periodic cubic B-spline (8 control points relative to the node position, 12 knots; see
:mod:`synva_lite.trees.representation.rings` for how many of those numbers are free).

The model's node vector is the paper's 39 channels ``(p, c, s)``: the position relative to the
parent (the root's relative to the origin), the 24 control-point coordinates, the 12 knots
(:meth:`VesselTree.node_vectors`, :meth:`VesselTree.from_node_vectors`). :class:`TreeStats`
z-normalises them with per-channel means and a scale at the 99.9th percentile of the absolute
deviation, clipped to +-3, as the paper does.

A tree is saved as ``.npz`` (plain arrays) whose ``header`` entry is a JSON string: readable with
NumPy alone, no pickles.
"""

from __future__ import annotations

import io
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ...errors import SynVAFormatError, SynVAInputError, check_range
from ...io import write_bytes_atomic
from .rings import N_CONTROL, N_KNOTS, ring_radius

N_CHANNELS = 3 + 3 * N_CONTROL + N_KNOTS  # 39
FORMAT = "synva-tree-1"


@dataclass
class VesselTree:
    """A rooted binary tree of centerline nodes with cross-section rings.

    Attributes
    ----------
    parent : (n,) int
        Parent index in pre-order (-1 for the root, node 0).
    position : (n, 3) float
        Absolute node positions.
    control : (n, 8, 3) float
        Ring control points relative to the node position (rows 5-7 repeat rows 0-2).
    knots : (n, 12) float
        Ring knots (strictly increasing per node).
    meta : dict
        Provenance (source file, units, extraction settings ...).
    """

    parent: np.ndarray
    position: np.ndarray
    control: np.ndarray
    knots: np.ndarray
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        self.parent = np.asarray(self.parent, np.int64)
        self.position = np.asarray(self.position, float)
        self.control = np.asarray(self.control, float)
        self.knots = np.asarray(self.knots, float)
        n = len(self.parent)
        for name, arr, shape in (("position", self.position, (n, 3)), ("control", self.control, (n, N_CONTROL, 3)),
                                 ("knots", self.knots, (n, N_KNOTS))):
            if arr.shape != shape:
                raise SynVAInputError(f"{name} must have shape {shape} for {n} nodes, got {arr.shape}")

    def __repr__(self) -> str:  # a summary: the arrays hold thousands of numbers
        deg = self.child_count + (np.arange(len(self)) > 0)  # undirected degree (the root may sit mid-vessel)
        src = self.meta.get("source")
        return (f"VesselTree({len(self)} nodes, {int((deg >= 3).sum())} bifurcations, {int((deg == 1).sum())} ends"
                + (f", source={src!r}" if src else "") + ")")

    def scaled(self, factor: float, *, length_keys=("pitch", "r_min_estimate"), meta=None) -> "VesselTree":
        """A copy with every length multiplied by ``factor`` (positions, ring control points, and the
        ``meta`` entries in ``length_keys``); knots are parameters and do not change.

        Parameters
        ----------
        factor : float
            > 0. A power of two scales exactly.
        length_keys : tuple of str
            ``meta`` entries that are lengths.
        meta : dict, optional
            Entries added to the copy's ``meta``.

        Returns
        -------
        VesselTree
        """
        factor = float(check_range("factor", factor, 0.0, lo_open=True))
        new = dict(self.meta)
        for k in length_keys:
            if isinstance(new.get(k), (int, float)):
                new[k] = float(new[k]) * factor
        new.update(meta or {})
        return VesselTree(self.parent.copy(), self.position * factor, self.control * factor, self.knots.copy(), new)

    # ---- structure -----------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.parent)

    @property
    def child_count(self) -> np.ndarray:
        """(n,) int: 0 leaf, 1 continuation, 2 bifurcation."""
        return np.bincount(self.parent[1:], minlength=len(self)).astype(np.int64) if len(self) else np.zeros(0, int)

    @property
    def depth(self) -> np.ndarray:
        """(n,) int: edges from the root (pre-order: a parent precedes its children)."""
        d = np.zeros(len(self), np.int64)
        for i in range(1, len(self)):
            d[i] = d[self.parent[i]] + 1
        return d

    @property
    def child_slot(self) -> np.ndarray:
        """(n,) int: 0 for the root, else 1 for a parent's first child and 2 for its second."""
        slot = np.zeros(len(self), np.int64)
        seen = np.zeros(len(self), np.int64)
        for i in range(1, len(self)):
            seen[self.parent[i]] += 1
            slot[i] = seen[self.parent[i]]
        return slot

    @property
    def edges(self) -> np.ndarray:
        """(n - 1, 2) int: (parent, child) pairs."""
        return np.column_stack([self.parent[1:], np.arange(1, len(self))])

    @property
    def radii(self) -> np.ndarray:
        """(n,) float: each ring's mean radius."""
        return np.array([ring_radius(c, t) for c, t in zip(self.control, self.knots)])

    def _junction_groups(self):
        """Each node's group (nodes joined by zero-length edges share their first node) and the
        groups with three or more incident branches, with the nodes next to them."""
        n = len(self)
        p = self.position
        group = np.arange(n)
        for c in range(1, n):  # pre-order: a parent's group is settled before its children
            if np.linalg.norm(p[c] - p[self.parent[c]]) <= 1e-12:
                group[c] = group[self.parent[c]]
        nbrs: dict[int, list[int]] = {}
        for c in range(1, n):
            a, b = int(group[self.parent[c]]), int(group[c])
            if a != b:
                nbrs.setdefault(a, []).append(c)
                nbrs.setdefault(b, []).append(int(self.parent[c]))
        return group, [(g, sorted(set(v))) for g, v in sorted(nbrs.items()) if len(set(v)) >= 3]

    def junctions(self) -> list[tuple[int, list[int]]]:
        """Where the vessel branches: groups of nodes joined by zero-length edges (a binarised node
        and its copies) with three or more incident branches. The root in the middle of a vessel
        (two children, no parent) is a continuation, not a junction.

        Returns
        -------
        list of (int, list of int)
            Per junction, in node order: its first node and the nodes next to the group.
        """
        return self._junction_groups()[1]

    def counts(self) -> dict:
        """The tree's structure in numbers a reader checks against a picture of it.

        Returns
        -------
        dict
            ``nodes``; ``bifurcations``: the :meth:`junctions` (a trifurcation, binarised into two
            nodes, counts once); ``ends``: the vessel ends, where one branch stops (leaves, and the root
            when it has one child).
        """
        group = self._junction_groups()[0]
        nbrs: dict[int, set] = {}
        for c in range(1, len(self)):
            a, b = int(group[self.parent[c]]), int(group[c])
            if a != b:
                nbrs.setdefault(a, set()).add(b)
                nbrs.setdefault(b, set()).add(a)
        return {"nodes": int(len(self)), "bifurcations": int(sum(len(s) >= 3 for s in nbrs.values())),
                "ends": int(sum(len(s) == 1 for s in nbrs.values()))}

    @property
    def bifurcating(self) -> np.ndarray:
        """(n,) bool: the nodes of :meth:`junctions` and their zero-length copies."""
        group, junctions = self._junction_groups()
        return np.isin(group, [g for g, _ in junctions])

    def validate(self) -> list[str]:
        """Check the tree's invariants.

        Returns
        -------
        list of str
            Problems, empty when the tree is binary, connected, in pre-order, finite and every
            node's knots increase.
        """
        problems = []
        n = len(self)
        if n == 0:
            return ["no nodes"]
        if self.parent[0] != -1:
            problems.append("node 0 is not the root (parent must be -1)")
        if n > 1 and (np.any(self.parent[1:] < 0) or np.any(self.parent[1:] >= np.arange(1, n))):
            problems.append("not connected in pre-order: every non-root node's parent must precede it")
            return problems
        if np.any(self.child_count > 2):
            problems.append(f"{int((self.child_count > 2).sum())} nodes have more than two children (not binary)")
        # pre-order: a subtree is a contiguous block right after its root
        size = np.ones(n, np.int64)
        for i in range(n - 1, 0, -1):
            size[self.parent[i]] += size[i]
        nxt = np.zeros(n, np.int64)
        for i in range(1, n):
            p = self.parent[i]
            expected = p + 1 + nxt[p]
            if i != expected:
                problems.append(f"node {i} breaks the pre-order (expected at {expected})")
                break
            nxt[p] += size[i]
        for name, arr in (("position", self.position), ("control", self.control), ("knots", self.knots)):
            if not np.all(np.isfinite(arr)):
                problems.append(f"non-finite {name}")
        if np.any(np.diff(self.knots, axis=1) <= 0):
            problems.append("knots not strictly increasing")
        return problems

    # ---- the 39-channel node vectors -------------------------------------------------------------
    def node_vectors(self) -> np.ndarray:
        """The paper's per-node vectors.

        Returns
        -------
        (n, 39) float
            Parent-relative position (3; the root's is absolute), the 24 ring control coordinates
            and the 12 knots.
        """
        rel = self.position.copy()
        rel[1:] -= self.position[self.parent[1:]]
        return np.hstack([rel, self.control.reshape(len(self), -1), self.knots])

    @classmethod
    def from_node_vectors(cls, parent, vectors, *, meta=None) -> "VesselTree":
        """Rebuild a tree from its topology and (n, 39) node vectors (positions accumulated from the root)."""
        x = np.asarray(vectors, float)
        parent = np.asarray(parent, np.int64)
        if x.shape != (len(parent), N_CHANNELS):
            raise SynVAInputError(f"vectors must have shape ({len(parent)}, {N_CHANNELS}), got {x.shape}")
        pos = x[:, :3].copy()
        for i in range(1, len(parent)):
            pos[i] += pos[parent[i]]
        return cls(parent=parent, position=pos, control=x[:, 3:3 + 3 * N_CONTROL].reshape(-1, N_CONTROL, 3),
                   knots=x[:, 3 + 3 * N_CONTROL:], meta=dict(meta or {}))

    # ---- files ---------------------------------------------------------------------------------
    def save(self, path) -> Path:
        """Write ``path`` (.npz) atomically: the arrays plus a JSON ``header``, readable with NumPy alone.

        Parameters
        ----------
        path : str or Path

        Returns
        -------
        Path

        Raises
        ------
        SynVAInputError
            For a tree that does not pass :meth:`validate`.
        """
        path = Path(path)
        problems = self.validate()
        if problems:
            raise SynVAInputError("refusing to save an invalid tree: " + "; ".join(problems))
        header = json.dumps({"format": FORMAT, "nodes": len(self), "channels": N_CHANNELS, "meta": self.meta},
                            sort_keys=True)
        buf = io.BytesIO()
        np.savez(buf, header=np.array(header), parent=self.parent, position=self.position, control=self.control,
                 knots=self.knots)
        write_bytes_atomic(path, buf.getvalue())
        return path


def load_tree(path) -> VesselTree:
    """Read a tree written by :meth:`VesselTree.save`.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    VesselTree

    Raises
    ------
    SynVAFormatError
        For a file that is not such a tree, of another format version, or invalid.
    """
    import zipfile

    path = Path(path)
    expected = "expected a .npz tree written by VesselTree.save or `synva trees extract`"
    if not path.is_file():
        raise SynVAFormatError(f"{path}: no such file ({expected})")
    try:
        with np.load(path, allow_pickle=False) as z:
            header = json.loads(str(z["header"]))
            arrays = {k: z[k] for k in ("parent", "position", "control", "knots")}
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, json.JSONDecodeError) as exc:
        # numpy's own message for a text file suggests unpickling it, which is not the remedy here
        why = "not a .npz archive" if not zipfile.is_zipfile(path) else f"{type(exc).__name__}: {exc}"
        raise SynVAFormatError(f"{path}: not a synva_lite tree ({why}; {expected})") from None
    fmt = header.get("format") if isinstance(header, dict) else None
    if fmt != FORMAT:
        raise SynVAFormatError(f"{path}: format {fmt!r}, expected {FORMAT!r}")
    tree = VesselTree(**arrays, meta=header.get("meta", {}))
    problems = tree.validate()
    if problems:
        raise SynVAFormatError(f"{path}: invalid tree: " + "; ".join(problems))
    return tree


@dataclass
class TreeStats:
    """Per-channel z-normalisation of node vectors: ``clip((x - mean) / scale, -3, 3)``.

    ``scale`` is the 99.9th percentile of ``|x - mean|`` over the training nodes (the paper's choice,
    robust to outliers); channels that never vary get scale 1.

    Attributes
    ----------
    mean, scale : (39,) float
    clip : float
        The normalised values are clipped to ``[-clip, clip]`` (3).
    """

    mean: np.ndarray
    scale: np.ndarray
    clip: float = 3.0

    @classmethod
    def fit(cls, trees, *, percentile: float = 99.9) -> "TreeStats":
        """The statistics of a training set of trees.

        Parameters
        ----------
        trees : sequence of VesselTree
        percentile : float
            Of ``|x - mean|`` per channel, for the scale.

        Returns
        -------
        TreeStats
        """
        return cls.from_vectors(np.vstack([t.node_vectors() for t in trees]), percentile=percentile)

    @classmethod
    def from_vectors(cls, x, *, percentile: float = 99.9) -> "TreeStats":
        """The statistics of stacked (N, 39) node vectors (for an encoding other than
        :meth:`VesselTree.node_vectors`, such as SynVA-V1's steps in parent frames).

        Parameters
        ----------
        x : (N, 39) float
        percentile : float

        Returns
        -------
        TreeStats
        """
        x = np.asarray(x, float)
        if x.ndim != 2 or x.shape[1] != N_CHANNELS or len(x) == 0:
            raise SynVAInputError(f"x must have shape (N, {N_CHANNELS}) with N > 0, got {x.shape}")
        mean = x.mean(axis=0)
        scale = np.percentile(np.abs(x - mean), percentile, axis=0)
        return cls(mean=mean, scale=np.where(scale > 0, scale, 1.0))

    def normalize(self, vectors) -> np.ndarray:
        """Node vectors to normalised, clipped values.

        Parameters
        ----------
        vectors : (..., 39) float

        Returns
        -------
        (..., 39) float
        """
        return np.clip((np.asarray(vectors, float) - self.mean) / self.scale, -self.clip, self.clip)

    def denormalize(self, z) -> np.ndarray:
        """Normalised values back to node vectors (the inverse of :meth:`normalize` inside the clip).

        Parameters
        ----------
        z : (..., 39) float

        Returns
        -------
        (..., 39) float
        """
        return np.asarray(z, float) * self.scale + self.mean

    def to_dict(self) -> dict:
        """JSON-ready lists.

        Returns
        -------
        dict
            ``mean``, ``scale``, ``clip``.
        """
        return {"mean": self.mean.tolist(), "scale": self.scale.tolist(), "clip": self.clip}

    @classmethod
    def from_dict(cls, d) -> "TreeStats":
        """The inverse of :meth:`to_dict`.

        Parameters
        ----------
        d : dict

        Returns
        -------
        TreeStats
        """
        return cls(mean=np.asarray(d["mean"], float), scale=np.asarray(d["scale"], float), clip=float(d["clip"]))


__all__ = ["VesselTree", "TreeStats", "load_tree", "N_CHANNELS"]
