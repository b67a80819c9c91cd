"""The union-of-tubes fit of bifurcation points (synva_lite.trees.extraction.tubes): its signed distance against
the capsule SDF, its Jacobian against finite differences, and the fitted points of P1 vessels and of a
T junction against their true bifurcations."""

from __future__ import annotations

import numpy as np
import pytest

from synva_lite import generate_vessel
from synva_lite.geometry.sdf import capsule_sdf
from synva_lite.trees import from_mesh
from synva_lite.trees.extraction.extract import ExtractParams
from synva_lite.trees.extraction.tubes import union_sdf


def _branches(rng, bent: bool):
    out = []
    for T in ([1.0, 0.0, 0.0], [-0.6, 0.8, 0.0], [-0.6, -0.8, 0.1]):
        T = np.asarray(T) / np.linalg.norm(T)
        P = 2.0 * T + (rng.normal(0, 0.2, 3) if bent else 0.0)
        out.append(dict(P=P, T=T, h=1.0, tail=np.vstack([P + T, P + 2 * T])))
    return out


def test_straight_tubes_of_constant_radius_are_the_capsule_union():
    """lam = 1 with P = 2 T and h = 1 puts each Bezier's handle at its midpoint: straight axes, so the
    union equals the capsule SDF of the three segments (an independent implementation)."""
    rng = np.random.default_rng(0)
    br = _branches(rng, bent=False)
    radii = np.array([1.0, 0.7, 0.6])
    x = np.r_[0.0, 0.0, 0.0, np.ones(3), radii, radii]
    p = rng.normal(0, 2.0, (500, 3))
    ref = capsule_sdf(p, [np.vstack([np.zeros(3), b["P"], b["tail"]]) for b in br], radii)
    np.testing.assert_allclose(union_sdf(x, p, br), ref, atol=1e-12)


@pytest.mark.parametrize("tapered", [False, True])
def test_the_jacobian_matches_finite_differences(tapered):
    rng = np.random.default_rng(1)
    br = _branches(rng, bent=True)
    r1 = np.array([0.9, 0.7, 0.6])
    r0 = r1 + (np.array([0.1, 0.1, 0.05]) if tapered else 0.0)
    x = np.r_[rng.normal(0, 0.1, 3), [1.0, 0.8, 1.2], r0, r1]
    p = rng.normal(0, 1.5, (400, 3))
    f, jac = union_sdf(x, p, br, jacobian=True)
    np.testing.assert_allclose(f, union_sdf(x, p, br))
    num = np.empty_like(jac)
    for k in range(len(x)):
        dx = np.zeros(len(x))
        dx[k] = 1e-6
        num[:, k] = (union_sdf(x + dx, p, br) - union_sdf(x - dx, p, br)) / 2e-6
    err = np.abs(num - jac).max(axis=1)
    if not tapered:  # exact (the envelope theorem), up to points on a tie between two branches
        assert np.mean(err < 1e-6) > 0.99, np.sort(err)[-5:]
    else:  # the radius slope moving the closest point is left out: small, not zero
        assert np.median(err) < 1e-6 and err.max() < 0.5, err.max()  # measured 0.17


def test_p1_bifurcation_points_lie_on_the_true_junction():
    """P1's three centerlines start at its junction (the origin). Measured on 50 vessels
    (benchmarks/bench_trees.py): the tube fit is 0.10 thinnest radii off (median, 0.19 at the 90th
    percentile), the skeleton's node ("axis") 0.30 (0.61), pulled downstream."""
    off = {"tubes": [], "axis": []}
    for seed in range(3):
        v = generate_vessel(seed=seed)
        r_thin = float(np.min(v.centerlines.radii[1:]))
        for point in off:
            t = from_mesh(v.mesh, ExtractParams(junction_point=point))
            j = np.flatnonzero((t.child_count == 2) & (t.parent >= 0))
            assert len(j) == 1 and t.meta.get("junction_tubes", 0) == (point == "tubes")
            off[point].append(float(np.linalg.norm(t.position[j[0]] - v.centerlines.junction)) / r_thin)
    assert max(off["tubes"]) < 0.25, off
    assert np.mean(off["tubes"]) < np.mean(off["axis"]), off


def test_a_junction_the_fit_cannot_take_keeps_its_nodes_and_is_counted():
    """Two incident branches with reliable nodes (a third without any) and a junction whose ball
    holds no surface: both fall back (the caller keeps "axis"), nothing moves, both are counted."""
    from synva_lite.trees.extraction.tubes import fit_junction_tubes

    positions = np.array([[0.0, 0, 0], [0.5, 0, 0], [1.0, 0, 0], [1.5, 0, 0], [2.0, 0, 0], [2.5, 0, 0]])
    radius = np.full(len(positions), 0.5)
    seq = [0, 1, 2, 3, 4, 5]
    qs = positions[:, 0].copy()
    rel = [3, 4, 5]
    c = np.polynomial.polynomial.polyfit(qs[rel], positions[rel], 1)
    curves = {0: [(seq, qs, rel, c), (seq, qs, rel, c)]}
    before = positions.copy()
    report = {}
    assert fit_junction_tubes(positions, curves, radius, np.full((100, 3), 50.0), report) == ({}, set())
    curves = {0: [(seq, qs, rel, c)] * 3}
    assert fit_junction_tubes(positions, curves, radius, np.full((100, 3), 50.0), report) == ({}, set())
    np.testing.assert_array_equal(positions, before)
    assert report == {"junction_tube_fallbacks": 2}


def test_the_bending_prior_adds_its_residuals_with_an_exact_jacobian():
    """Per branch three residuals, ``weight sqrt(n)`` times J's offset from the tangent line at P
    (zero along T); their Jacobian (J only) against finite differences."""
    from synva_lite.trees.extraction.tubes import _Evaluations

    rng = np.random.default_rng(2)
    br = _branches(rng, bent=True)
    x = np.r_[rng.normal(0, 0.3, 3), [1.0, 0.8, 1.2], [1.0, 0.8, 0.7], [0.9, 0.7, 0.6]]
    p = rng.normal(0, 1.5, (100, 3))
    ev = _Evaluations(p, br, 0.1)
    f, jac = ev.fun(x), ev.jac(x)
    assert f.shape == (100 + 9,) and jac.shape == (100 + 9, len(x))
    np.testing.assert_allclose(f[:100], union_sdf(x, p, br))
    for bi, b in enumerate(br):
        prior = f[100 + 3 * bi:103 + 3 * bi]
        assert abs(prior @ b["T"]) < 1e-12
        d = x[:3] - b["P"]
        np.testing.assert_allclose(np.linalg.norm(prior), 0.1 * 10 * np.linalg.norm(d - (d @ b["T"]) * b["T"]))
    num = np.empty((9, len(x)))
    for k in range(len(x)):
        dx = np.zeros(len(x))
        dx[k] = 1e-6
        num[:, k] = (_Evaluations(p, br, 0.1).fun(x + dx)[100:] - _Evaluations(p, br, 0.1).fun(x - dx)[100:]) / 2e-6
    np.testing.assert_allclose(num, jac[100:], atol=1e-6)


def test_the_bending_prior_keeps_procedural_tree_0_on_its_bifurcations():
    """Procedural tree 0: without the prior (``BEND_WEIGHT = 0``) one fitted bifurcation point lies
    1.37 thinnest daughter radii off the true one (a daughter's Bezier handle at its bound explains
    the crotch's fillet); with the default weight every point is within 0.28 (benchmarks/bench_trees.py)."""
    from synva_lite.procedural.tree import generate_tree

    t = generate_tree(seed=0)
    tree = from_mesh(t.mesh)
    b = tree.position[tree.bifurcating]
    off = [np.min(np.linalg.norm(b - t.view(k).junction, axis=1)) / min(t.view(k).radii[1:3])
           for k in range(t.n_bifurcations)]
    assert max(off) < 0.5, off
