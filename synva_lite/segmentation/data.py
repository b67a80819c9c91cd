"""Labeled point clouds in memory, from a SynVA dataset folder or from converted real cases, and the
stratified real split the downstream protocol uses.

A :class:`Cloud` is one sample's vertices, normals and labels (normalised units, as stored in the
sample's ``pointcloud.ply``). The real split is stratified by the aneurysm's share of the points
(quartiles), so that small and large sacs are in both parts; its training ids are ordered so that
every prefix is stratified as well, and the real-data fractions of the protocol (10 %, 25 %, ...)
are nested prefixes of one list.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import SynVAInputError, check_int, check_range
from ..dataset.folders import sample_folders
from ..sample import read_point_cloud


@dataclass(frozen=True, eq=False)
class Cloud:
    """One labeled point cloud.

    Attributes
    ----------
    id : str
        The sample's folder name.
    points, normals : numpy.ndarray, shape (N, 3), float32
        Vertices (normalised units) and unit normals.
    labels : numpy.ndarray, shape (N,), int64
        0 vessel, 1 aneurysm, 2 ostium (-1 ignored by the loss and the metrics).
    """

    id: str
    points: np.ndarray
    normals: np.ndarray
    labels: np.ndarray

    @property
    def aneurysm_share(self) -> float:
        """Fraction of the points labeled aneurysm or ostium."""
        return float((self.labels >= 1).mean()) if len(self.labels) else 0.0


def load_cloud(folder, cid: str | None = None) -> Cloud:
    """The :class:`Cloud` of one sample folder (only its ``pointcloud.ply`` is read).

    Parameters
    ----------
    folder : path
        A sample folder.
    cid : str, optional
        The cloud's id (the folder name by default).

    Returns
    -------
    Cloud
    """
    pts, nrm, lab = read_point_cloud(folder)
    return Cloud(cid or Path(folder).name, pts.astype(np.float32), nrm.astype(np.float32), lab.astype(np.int64))


def load_clouds(root, ids=None, *, split: str | None = None, progress: bool = False) -> list:
    """The clouds of ``root`` (see :func:`sample_folders`), optionally only ``ids`` or a ``split.json`` part.

    Parameters
    ----------
    root : path
        A dataset folder or a converted real dataset.
    ids : list of str, optional
        Sample ids to load, in this order (an unknown id is an error).
    split : {"train", "test"}, optional
        Take the ids from ``root/split.json`` instead.
    progress : bool

    Returns
    -------
    list of Cloud
    """
    from tqdm.auto import tqdm

    folders = sample_folders(root)
    if split is not None:
        if ids is not None:
            raise SynVAInputError("give ids or split, not both")
        sp = Path(root) / "split.json"
        if not sp.is_file():
            raise SynVAInputError(f"split: {sp} does not exist")
        parts = json.loads(sp.read_text())
        if split not in parts:
            raise SynVAInputError(f"split must be one of {sorted(k for k in parts if k != 'seed')}, got {split!r}")
        ids = parts[split]
    ids = list(folders) if ids is None else list(ids)
    missing = [i for i in ids if i not in folders]
    if missing:
        shown = ", ".join(missing[:20]) + (f" and {len(missing) - 20} more" if len(missing) > 20 else "")
        raise SynVAInputError(f"ids: {len(missing)} not among the ok samples of {root}: {shown} (a split names the "
                              "source's own case ids, e.g. IntrA's AN1 as intra_annotated_AN1: convert those cases)")
    return [load_cloud(folders[i], i) for i in tqdm(ids, desc="load", unit="cloud", disable=not progress)]


def stratified_split(clouds, *, test: float = 0.25, bins: int = 4, seed: int = 0) -> dict:
    """A train/test split stratified by aneurysm share; ``train`` ordered so every prefix is stratified.

    Parameters
    ----------
    clouds : list of Cloud
    test : float in (0, 1)
        Test fraction: ``round(test * n)`` cases, shared among the strata in proportion to their
        sizes (largest remainders).
    bins : int
        Number of strata: quantile bins of :attr:`Cloud.aneurysm_share`.
    seed : int
        Seeds the permutation inside each stratum.

    Returns
    -------
    dict
        ``{"seed", "test_fraction", "strata": {id: bin}, "train": [...], "test": [...]}``; ``test``
        sorted, ``train`` interleaved across strata (round robin over seeded permutations).
    """
    check_range("test", test, 0.0, 1.0, lo_open=True, hi_open=True)
    bins = check_int("bins", bins, lo=1)
    check_int("seed", seed, lo=0)
    if len(clouds) < 2:
        raise SynVAInputError(f"clouds: need at least 2 to split, got {len(clouds)}")
    ids = [c.id for c in clouds]
    if len(set(ids)) != len(ids):
        raise SynVAInputError("clouds: ids must be unique")
    share = np.array([c.aneurysm_share for c in clouds])
    edges = np.quantile(share, np.linspace(0, 1, bins + 1)[1:-1])
    stratum = np.searchsorted(edges, share, side="right")
    rng = np.random.default_rng(np.random.SeedSequence(entropy=seed, spawn_key=(0x5E6,)))
    sizes = np.bincount(stratum, minlength=bins)
    quota = test * sizes
    k_test = np.floor(quota).astype(int)
    extra = int(round(test * len(ids))) - int(k_test.sum())  # largest remainders get the rest
    k_test[np.argsort(-(quota - k_test), kind="stable")[:max(extra, 0)]] += 1
    test_ids, train_lists = [], []
    for b in range(bins):
        members = sorted(np.flatnonzero(stratum == b), key=lambda i: ids[i])
        perm = [members[i] for i in rng.permutation(len(members))]
        k = int(k_test[b])
        test_ids += [ids[i] for i in perm[:k]]
        train_lists.append([ids[i] for i in perm[k:]])
    train = [lst[j] for j in range(max(map(len, train_lists), default=0)) for lst in train_lists if j < len(lst)]
    return {"seed": int(seed), "test_fraction": float(test), "strata": {ids[i]: int(stratum[i]) for i in range(len(ids))},
            "train": train, "test": sorted(test_ids)}


def fraction(train_ids, frac: float) -> list:
    """The first ``round(frac * n)`` (at least 2) ids of a stratified training order.

    Parameters
    ----------
    train_ids : list of str
        The ordered training ids of :func:`stratified_split`.
    frac : float in (0, 1]
        The real-data fraction.

    Returns
    -------
    list of str
    """
    check_range("frac", frac, 0.0, 1.0, lo_open=True)
    n = max(2, int(round(frac * len(train_ids))))
    if n > len(train_ids):
        raise SynVAInputError(f"frac: {frac} of {len(train_ids)} training ids leaves fewer than 2")
    return list(train_ids[:n])


def holdout(ids, val_fraction: float = 0.1) -> tuple:
    """The paper's validation part of a training subset: its last ``max(1, round(f * n))`` ids.

    Parameters
    ----------
    ids : list of str
        A training subset (e.g. from :func:`fraction`).
    val_fraction : float in [0, 1)
        The part held out (the paper: 0.1); 0 holds out nothing.

    Returns
    -------
    (list of str, list of str)
        ``(train, val)``.
    """
    check_range("val_fraction", val_fraction, 0.0, 1.0, hi_open=True)
    ids = list(ids)
    if val_fraction == 0:
        return ids, []
    k = max(1, int(round(val_fraction * len(ids))))
    if k >= len(ids):
        raise SynVAInputError(f"ids: {len(ids)} are too few to hold out {k} for validation")
    return ids[:-k], ids[-k:]


__all__ = ["Cloud", "load_cloud", "load_clouds", "sample_folders", "stratified_split", "fraction", "holdout"]
