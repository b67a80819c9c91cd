"""Set-to-set metrics of generative models (the paper's Table "SynVA-V1 vs published methods").

All functions compare a generated set with a reference set:

- :func:`mmd` -- squared maximum mean discrepancy (unbiased) with a Gaussian kernel whose bandwidth
  is the median pairwise distance of the pooled sets; 0 for equal distributions.
- :func:`coverage` (COV) -- the share of reference items that are the nearest reference neighbour of
  at least one generated item; low when the generator collapses onto a few modes.
- :func:`one_nna` (1-NNA) -- leave-one-out accuracy of a 1-nearest-neighbour classifier telling the
  two sets apart: 0.5 when they are indistinguishable, 1 when they are separate (and below 0.5 only
  by chance or when the generator copies the reference).
- :func:`feature_metrics` -- the three above on feature vectors z-normalised with the reference
  set's statistics (so that no feature dominates by its units).
- :func:`histogram_cosine` -- cosine similarity of two histograms on shared bins (the paper's
  ``cos_radius`` on radius samples).
- :func:`kl_degree` -- KL divergence of the node-degree distributions.
- :func:`spectrum_distance` (Spec) -- distance between the mean spectral histograms of the
  normalised graph Laplacians of two sets of graphs.

The distances are Euclidean; the nearest-neighbour queries are exact (SciPy's KD-tree).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.distance import cdist, pdist

from .errors import SynVAInputError


def _as_set(x, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 1:
        a = a[:, None]
    if a.ndim != 2 or len(a) < 2:
        raise SynVAInputError(f"{name} must be an (n >= 2, d) array of feature vectors, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise SynVAInputError(f"{name} holds non-finite values")
    return a


def _pair(generated, reference):
    g, r = _as_set(generated, "generated"), _as_set(reference, "reference")
    if g.shape[1] != r.shape[1]:
        raise SynVAInputError(f"generated and reference must have the same feature count, got {g.shape[1]} and "
                              f"{r.shape[1]}")
    return g, r


def median_bandwidth(generated, reference) -> float:
    """The median pairwise Euclidean distance of the pooled sets (the Gaussian kernel's width).

    Parameters
    ----------
    generated : (n, d) float
    reference : (m, d) float

    Returns
    -------
    float
        1.0 when every distance is 0.
    """
    g, r = _pair(generated, reference)
    d = pdist(np.vstack([g, r]))
    d = d[d > 0]
    return float(np.median(d)) if len(d) else 1.0


def mmd(generated, reference, *, bandwidth: float | None = None) -> float:
    """Unbiased squared MMD with the Gaussian kernel ``exp(-|x - y|^2 / (2 s^2))``.

    Parameters
    ----------
    generated : (n, d) float
    reference : (m, d) float
    bandwidth : float, optional
        ``s``; the median pairwise distance of the pooled sets by default.

    Returns
    -------
    float
        Near 0 (it can be slightly negative) for samples of one distribution.
    """
    g, r = _pair(generated, reference)
    s = median_bandwidth(g, r) if bandwidth is None else float(bandwidth)
    if not s > 0:
        raise SynVAInputError(f"bandwidth must be > 0, got {bandwidth!r}")

    def k(a, b):
        return np.exp(-cdist(a, b, "sqeuclidean") / (2 * s * s))

    kgg, krr, kgr = k(g, g), k(r, r), k(g, r)
    n, m = len(g), len(r)
    return float((kgg.sum() - np.trace(kgg)) / (n * (n - 1)) + (krr.sum() - np.trace(krr)) / (m * (m - 1))
                 - 2 * kgr.mean())


def coverage(generated, reference) -> float:
    """COV: the share of reference items that are some generated item's nearest reference item.

    Parameters
    ----------
    generated : (n, d) float
    reference : (m, d) float

    Returns
    -------
    float in [0, 1]
    """
    g, r = _pair(generated, reference)
    _, nn = cKDTree(r).query(g)
    return float(len(np.unique(nn)) / len(r))


def one_nna(generated, reference) -> float:
    """1-NNA: leave-one-out 1-nearest-neighbour accuracy over the pooled sets (0.5 is ideal).

    Ties in distance are broken towards the lower pooled index (generated items first).

    Parameters
    ----------
    generated : (n, d) float
    reference : (m, d) float

    Returns
    -------
    float in [0, 1]
        Near 0.5 when the two sets are draws of one distribution, near 1 when they are apart.
    """
    g, r = _pair(generated, reference)
    x = np.vstack([g, r])
    lab = np.r_[np.zeros(len(g), bool), np.ones(len(r), bool)]
    _, nn = cKDTree(x).query(x, k=2)
    # the nearest other item: the query returns the item itself first unless a duplicate precedes it
    other = np.where(nn[:, 0] == np.arange(len(x)), nn[:, 1], nn[:, 0])
    return float((lab[other] == lab).mean())


def feature_metrics(generated, reference, *, standardize: bool = True) -> dict:
    """MMD, COV and 1-NNA on feature vectors.

    Parameters
    ----------
    generated : (n, d) float
    reference : (m, d) float
    standardize : bool
        z-normalise both with the reference's mean and standard deviation first.

    Returns
    -------
    dict
        ``{"MMD": ..., "COV": ..., "1-NNA": ...}``.
    """
    g, r = _pair(generated, reference)
    if standardize:
        mu, sd = r.mean(axis=0), r.std(axis=0)
        sd = np.where(sd > 0, sd, 1.0)
        g, r = (g - mu) / sd, (r - mu) / sd
    return {"MMD": mmd(g, r), "COV": coverage(g, r), "1-NNA": one_nna(g, r)}


def histogram_cosine(a, b, *, bins: int = 32, range: tuple | None = None) -> float:
    """Cosine similarity of the histograms of two samples of a scalar on shared bins.

    Parameters
    ----------
    a, b : (n,) float
        For ``cos_radius``: every node radius of each set of trees.
    bins : int
    range : (lo, hi), optional
        Default: the pooled minimum and maximum.

    Returns
    -------
    float in [0, 1]
    """
    x, y = np.ravel(np.asarray(a, float)), np.ravel(np.asarray(b, float))
    if len(x) == 0 or len(y) == 0:
        raise SynVAInputError("a and b must be non-empty")
    if range is None:
        lo, hi = float(min(x.min(), y.min())), float(max(x.max(), y.max()))
        range = (lo, hi if hi > lo else lo + 1.0)
    ha, _ = np.histogram(x, bins=bins, range=range)
    hb, _ = np.histogram(y, bins=bins, range=range)
    den = np.linalg.norm(ha) * np.linalg.norm(hb)
    return float(ha @ hb / den) if den > 0 else 0.0


def kl_degree(generated_degrees, reference_degrees, *, eps: float = 1e-6) -> float:
    """KL(reference || generated) of node-degree distributions over the degrees either set uses.

    ``eps`` is added to every probability before renormalising, so a degree the generator never
    produces costs a large but finite amount.

    Parameters
    ----------
    generated_degrees, reference_degrees : sequence of int
        Node degrees (child counts) pooled over each set of trees.
    eps : float

    Returns
    -------
    float
        0 for equal distributions.
    """
    g = np.ravel(np.asarray(generated_degrees)).astype(np.int64)
    r = np.ravel(np.asarray(reference_degrees)).astype(np.int64)
    if len(g) == 0 or len(r) == 0 or g.min() < 0 or r.min() < 0:
        raise SynVAInputError("degrees must be non-empty arrays of non-negative integers")
    n = int(max(g.max(), r.max())) + 1
    p = np.bincount(r, minlength=n) / len(r) + eps
    q = np.bincount(g, minlength=n) / len(g) + eps
    p, q = p / p.sum(), q / q.sum()
    return float(np.sum(p * np.log(p / q)))


def laplacian_spectrum(n_nodes: int, edges) -> np.ndarray:
    """Eigenvalues (ascending, in [0, 2]) of the normalised Laplacian ``I - D^-1/2 A D^-1/2`` of a graph.

    Parameters
    ----------
    n_nodes : int
    edges : (e, 2) int
        Undirected edges (a tree: child-parent pairs).

    Returns
    -------
    (n_nodes,) float
    """
    e = np.asarray(edges, np.int64).reshape(-1, 2)
    if n_nodes < 1 or (len(e) and (e.min() < 0 or e.max() >= n_nodes)):
        raise SynVAInputError(f"edges must index nodes 0..{n_nodes - 1}")
    A = np.zeros((n_nodes, n_nodes))
    A[e[:, 0], e[:, 1]] = 1.0
    A[e[:, 1], e[:, 0]] = 1.0
    deg = A.sum(axis=1)
    inv = np.where(deg > 0, 1.0 / np.sqrt(np.where(deg > 0, deg, 1.0)), 0.0)
    L = np.eye(n_nodes) - inv[:, None] * A * inv[None, :]
    L[deg == 0, deg == 0] = 0.0
    return np.clip(np.linalg.eigvalsh(L), 0.0, 2.0)


def spectrum_distance(generated_graphs, reference_graphs, *, bins: int = 50) -> float:
    """Spec: L1 distance between the mean normalised histograms of Laplacian eigenvalues on [0, 2].

    Parameters
    ----------
    generated_graphs, reference_graphs : sequence of (n_nodes, edges)
    bins : int
        Histogram bins on [0, 2].

    Returns
    -------
    float in [0, 2]; 0 when the two sets have the same mean spectral density.
    """
    def mean_hist(graphs, name):
        graphs = list(graphs)
        if not graphs:
            raise SynVAInputError(f"{name}: no graphs")
        hs = []
        for n, e in graphs:
            h, _ = np.histogram(laplacian_spectrum(int(n), e), bins=bins, range=(0.0, 2.0))
            hs.append(h / max(h.sum(), 1))
        return np.mean(hs, axis=0)

    return float(np.abs(mean_hist(generated_graphs, "generated_graphs")
                        - mean_hist(reference_graphs, "reference_graphs")).sum())


__all__ = ["mmd", "coverage", "one_nna", "feature_metrics", "median_bandwidth", "histogram_cosine", "kl_degree",
           "laplacian_spectrum", "spectrum_distance"]
