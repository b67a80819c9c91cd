"""Point-cloud preprocessing and training augmentation, as the paper's Pointcept configuration.

Every function takes and returns ``(points, normals, labels)`` (float (N, 3), float (N, 3),
int (N,)), draws only from the ``numpy.random.Generator`` it is given, and keeps the three arrays
aligned (a dropped point loses its normal and its label). The pipeline of :func:`augment` follows
Pointcept's ``RandomDropout``, ``RandomRotate`` (z, then x, then y), ``RandomScale``,
``RandomFlip`` and ``RandomJitter`` with the paper's settings; :func:`grid_sample` is Pointcept's
``GridSample`` (one random point per voxel in training, fragments that together cover every point
at test time) and :func:`center` its ``CenterShift``. Validation and testing use no stochastic
augmentation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import SynVAInputError, check_range


@dataclass(frozen=True)
class AugmentParams:
    """The paper's training augmentation (Pointcept names in brackets).

    Attributes
    ----------
    dropout_ratio, dropout_p : float
        Drop this fraction of the points with probability ``dropout_p`` (RandomDropout 0.2, 0.2).
    rotate_z, rotate_z_p : float
        Rotation about z by an angle uniform in ``+-rotate_z * pi``, with probability ``rotate_z_p``
        (RandomRotate angle [-1, 1], p 0.5: the full circle).
    rotate_xy, rotate_xy_p : float
        Small rotations about x and then y, each uniform in ``+-rotate_xy * pi`` with probability
        ``rotate_xy_p`` (RandomRotate [-1/64, 1/64], p 0.5; the paper rounds 1/64 to 0.015).
    scale : tuple of float
        Isotropic scale factor range (RandomScale [0.9, 1.1]), always applied.
    flip_p : float
        Mirror x, and independently y, each with this probability (RandomFlip p 0.5).
    jitter_sigma, jitter_clip : float
        Gaussian noise per coordinate, clipped (RandomJitter sigma 0.005, clip 0.02), in the
        normalised units of the samples ([-1, 1]).
    """

    dropout_ratio: float = 0.2
    dropout_p: float = 0.2
    rotate_z: float = 1.0
    rotate_z_p: float = 0.5
    rotate_xy: float = 1.0 / 64.0
    rotate_xy_p: float = 0.5
    scale: tuple = (0.9, 1.1)
    flip_p: float = 0.5
    jitter_sigma: float = 0.005
    jitter_clip: float = 0.02

    def __post_init__(self):
        for k in ("dropout_ratio", "dropout_p", "rotate_z_p", "rotate_xy_p", "flip_p"):
            check_range(k, getattr(self, k), 0.0, 1.0)
        check_range("dropout_ratio", self.dropout_ratio, 0.0, 1.0, hi_open=True)
        check_range("rotate_z", self.rotate_z, 0.0, 1.0)
        check_range("rotate_xy", self.rotate_xy, 0.0, 1.0)
        check_range("jitter_sigma", self.jitter_sigma, 0.0, 1.0)
        check_range("jitter_clip", self.jitter_clip, 0.0, 1.0)
        if len(self.scale) != 2 or not 0 < self.scale[0] <= self.scale[1]:
            raise SynVAInputError(f"scale must be (lo, hi) with 0 < lo <= hi, got {self.scale!r}")


def _check(points, normals, labels):
    p = np.asarray(points, np.float64)
    n = np.asarray(normals, np.float64)
    lab = np.asarray(labels)
    if p.ndim != 2 or p.shape[1] != 3 or n.shape != p.shape or lab.shape != (len(p),):
        raise SynVAInputError(f"points and normals must be (N, 3) and labels (N,), got {p.shape}, {n.shape}, "
                              f"{lab.shape}")
    return p, n, lab


def center(points, normals=None, labels=None):
    """Shift the points so that their bounding-box centre is the origin (CenterShift).

    Pointcept's ``apply_z=True`` puts the lowest z at 0 (the floor of an indoor scan); a vessel has
    no floor, so all three axes are centred.

    Parameters
    ----------
    points : array_like, shape (N, 3)
    normals, labels : optional
        Passed through.

    Returns
    -------
    tuple
        ``(points shifted, normals, labels)``.
    """
    p = np.asarray(points, np.float64)
    return p - 0.5 * (p.min(0) + p.max(0)), normals, labels


def _rotate(p, n, axis: str, angle: float):
    R = Rotation.from_euler(axis, angle).as_matrix()
    return p @ R.T, n @ R.T


def augment(points, normals, labels, rng: np.random.Generator, params: AugmentParams | None = None):
    """One random draw of the training augmentation (the order of Pointcept's configuration).

    Rotations and flips act on the normals as well; scaling and jitter move points only.

    Parameters
    ----------
    points, normals : array_like, shape (N, 3)
    labels : array_like, shape (N,)
    rng : numpy.random.Generator
    params : AugmentParams, optional

    Returns
    -------
    (numpy.ndarray, numpy.ndarray, numpy.ndarray)
        New points (M, 3), normals (M, 3) and labels (M,) of the points kept.
    """
    a = AugmentParams() if params is None else params
    p, n, lab = _check(points, normals, labels)
    if a.dropout_ratio > 0 and rng.random() < a.dropout_p:
        keep = np.sort(rng.choice(len(p), int(len(p) * (1.0 - a.dropout_ratio)), replace=False))
        p, n, lab = p[keep], n[keep], lab[keep]
    if rng.random() < a.rotate_z_p:
        p, n = _rotate(p, n, "z", rng.uniform(-a.rotate_z, a.rotate_z) * np.pi)
    for axis in ("x", "y"):
        if rng.random() < a.rotate_xy_p:
            p, n = _rotate(p, n, axis, rng.uniform(-a.rotate_xy, a.rotate_xy) * np.pi)
    p = p * rng.uniform(a.scale[0], a.scale[1])
    for axis in (0, 1):
        if rng.random() < a.flip_p:
            p[:, axis] *= -1.0
            n[:, axis] *= -1.0
    if a.jitter_sigma > 0:
        p = p + np.clip(a.jitter_sigma * rng.standard_normal(p.shape), -a.jitter_clip, a.jitter_clip)
    return p, n, lab


def grid_sample(points, voxel: float, *, rng: np.random.Generator | None = None, mode: str = "train"):
    """Pointcept's GridSample: voxelise at ``voxel`` (normalised units; the paper: 0.01).

    Parameters
    ----------
    points : array_like, shape (N, 3)
    voxel : float
        Voxel edge length.
    rng : numpy.random.Generator, optional
        ``mode="train"``: picks one random point per occupied voxel (required there).
    mode : {"train", "test"}
        ``"train"`` returns one index array (one point per voxel); ``"test"`` returns a list of
        fragments, fragment ``k`` holding the ``k``-th point (cyclically) of every voxel, so that
        together they cover every point and each is a one-point-per-voxel cloud.

    Returns
    -------
    numpy.ndarray or list of numpy.ndarray
        Point indices (sorted within each array).
    """
    check_range("voxel", voxel, 0.0, np.inf, lo_open=True)
    p = np.asarray(points, np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) == 0:
        raise SynVAInputError(f"points must be a non-empty (N, 3) array, got shape {p.shape}")
    g = np.floor((p - p.min(0)) / voxel).astype(np.int64)
    dims = g.max(0) + 1
    if np.prod(dims.astype(float)) < 2.0 ** 62:  # one int64 key per voxel, in the same (x, y, z) order
        key = (g[:, 0] * dims[1] + g[:, 1]) * dims[2] + g[:, 2]
        _, inv, counts = np.unique(key, return_inverse=True, return_counts=True)
    else:
        _, inv, counts = np.unique(g, axis=0, return_inverse=True, return_counts=True)
    inv = inv.ravel()
    if mode == "train":
        if rng is None:
            raise SynVAInputError("rng: grid_sample(mode='train') needs a numpy Generator")
        order = np.lexsort((rng.random(len(p)), inv))  # by voxel, random within a voxel
        first = np.concatenate([[0], np.cumsum(counts)[:-1]])
        return np.sort(order[first])
    if mode == "test":
        order = np.argsort(inv, kind="stable")
        start = np.concatenate([[0], np.cumsum(counts)[:-1]])
        return [np.sort(order[start + k % counts]) for k in range(int(counts.max()))]
    raise SynVAInputError(f"mode must be 'train' or 'test', got {mode!r}")


__all__ = ["AugmentParams", "augment", "center", "grid_sample"]
