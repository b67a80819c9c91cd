"""Set-to-set metrics on known distributions, hand-made cases and brute-force references."""

from __future__ import annotations

import numpy as np
import pytest

from synva_lite import SynVAInputError
from synva_lite.metrics import (coverage, feature_metrics, histogram_cosine, kl_degree, laplacian_spectrum, mmd,
                                one_nna, spectrum_distance)


def _draws(seed, n=300, d=13, shift=0.0):
    return np.random.default_rng(seed).normal(size=(n, d)) + shift


def test_same_distribution_is_indistinguishable_and_a_shift_is_not():
    a, b = _draws(0), _draws(1)
    same = feature_metrics(a, b)
    assert abs(same["1-NNA"] - 0.5) < 0.08
    assert abs(same["MMD"]) < 0.01
    assert same["COV"] > 0.45
    far = feature_metrics(_draws(2, shift=3.0), b)
    assert far["1-NNA"] > 0.97 and far["MMD"] > 0.5 and far["COV"] < 0.3
    # memorisation: the reference itself gives 1-NNA near 0 (every nearest neighbour is its twin)
    assert one_nna(b + 1e-9, b) < 0.05


def test_mmd_matches_a_double_loop():
    rng = np.random.default_rng(3)
    x, y = rng.normal(size=(7, 3)), rng.normal(size=(9, 3)) + 0.5
    s = 1.3
    k = lambda p, q: np.exp(-np.sum((p - q) ** 2) / (2 * s * s))  # noqa: E731
    xx = sum(k(x[i], x[j]) for i in range(7) for j in range(7) if i != j) / (7 * 6)
    yy = sum(k(y[i], y[j]) for i in range(9) for j in range(9) if i != j) / (9 * 8)
    xy = sum(k(x[i], y[j]) for i in range(7) for j in range(9)) / 63
    assert mmd(x, y, bandwidth=s) == pytest.approx(xx + yy - 2 * xy, rel=1e-12)


def test_coverage_and_one_nna_by_hand():
    ref = np.array([[0.0], [10.0], [20.0], [30.0]])
    gen = np.array([[0.1], [0.15], [19.0]])
    assert coverage(gen, ref) == pytest.approx(2 / 4)  # covers 0 and 20
    # pooled 1-NN: 0.1 <-> 0.15 (right), 19 -> 20 (wrong), ref 0 -> 0.1, 10 -> 19, 20 -> 19 (wrong),
    # and 30 -> 20 (right): 3 of 7
    assert one_nna(gen, ref) == pytest.approx(3 / 7)


def test_histogram_cosine_and_kl_degree():
    x = np.random.default_rng(4).uniform(0, 1, 1000)
    assert histogram_cosine(x, x) == pytest.approx(1.0)
    assert histogram_cosine(np.zeros(10) + 0.1, np.zeros(10) + 0.9, range=(0, 1)) == 0.0
    assert kl_degree([0, 1, 2, 2], [0, 1, 2, 2]) == pytest.approx(0.0, abs=1e-12)
    # reference half 0 / half 2, generated all 2: KL = 0.5 log(0.5 / eps') + 0.5 log(0.5 / ~1), large
    assert kl_degree([2, 2, 2, 2], [0, 0, 2, 2]) > 5
    p, q = np.array([0.25, 0.75]), np.array([0.5, 0.5])
    assert kl_degree([0, 1], [0, 1, 1, 1], eps=0) == pytest.approx(float(np.sum(p * np.log(p / q))))


def test_laplacian_spectrum_of_a_path_and_a_star():
    n = 6
    path = [(i, i + 1) for i in range(n - 1)]
    expect = np.sort(1 - np.cos(np.pi * np.arange(n) / (n - 1)))  # normalised Laplacian of a path
    np.testing.assert_allclose(laplacian_spectrum(n, path), expect, atol=1e-12)
    star = [(0, i) for i in range(1, 5)]  # K_{1,4}: eigenvalues 0, 1 (x3), 2
    np.testing.assert_allclose(laplacian_spectrum(5, star), [0, 1, 1, 1, 2], atol=1e-12)
    paths = [(n, path)] * 3
    stars = [(5, star)] * 3
    assert spectrum_distance(paths, paths) == 0.0
    assert spectrum_distance(paths, stars) > 0.5


def test_bad_input():
    with pytest.raises(SynVAInputError, match="feature count"):
        mmd(np.zeros((3, 2)), np.zeros((3, 4)))
    with pytest.raises(SynVAInputError, match="non-finite"):
        coverage(np.full((3, 2), np.nan), np.zeros((3, 2)))
    with pytest.raises(SynVAInputError, match="n >= 2"):
        one_nna(np.zeros((1, 2)), np.zeros((3, 2)))
    with pytest.raises(SynVAInputError, match="edges"):
        laplacian_spectrum(3, [(0, 5)])
