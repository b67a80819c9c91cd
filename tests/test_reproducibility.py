"""Results that survive a change of CPU: the grid rounding, exact closest faces, and a run under an
emulated CPU compared with the default one."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from synva_lite.geometry.precision import grid_exponent, snap
from synva_lite.geometry.proximity import closest_faces, point_triangle_sqdist

ROOT = Path(__file__).resolve().parents[1]


# ---- grid rounding ---------------------------------------------------------------------------------

@settings(max_examples=200, deadline=None)
@given(x=st.floats(-1e3, 1e3, allow_nan=False), e=st.integers(-40, 0))
def test_snap_is_exact_rounding_to_the_grid(x, e):
    y = float(snap(np.array([x]), e)[0])
    g = 2.0 ** e
    k = y / g
    assert k == np.round(k)  # a multiple of the grid, exactly
    assert abs(y - x) <= g / 2
    assert float(snap(np.array([y]), e)[0]) == y  # idempotent


def test_snap_merges_rounding_noise_and_exponent_follows_the_reference():
    rng = np.random.default_rng(0)
    x = rng.uniform(-20, 20, 100_000)
    e = grid_exponent(0.375)
    assert 2.0 ** e <= 0.375 / 2 ** 20 < 2.0 ** (e + 1)
    noisy = x + rng.choice([-1, 1], x.size) * 4e-15  # the size of a SIMD rounding difference
    same = snap(x, e) == snap(noisy, e)
    # a coordinate differs only when it lies within the noise of a grid mid-point: about 4e-15 / 2.4e-7
    assert same.mean() > 1 - 1e-4
    with pytest.raises(ValueError, match="reference"):
        grid_exponent(0.0)


# ---- exact closest faces -----------------------------------------------------------------------------

def _brute_force(points, v, f):
    d = np.stack([point_triangle_sqdist(points, np.repeat(v[f[j, 0]][None], len(points), 0),
                                        np.repeat(v[f[j, 1]][None], len(points), 0),
                                        np.repeat(v[f[j, 2]][None], len(points), 0)) for j in range(len(f))], axis=1)
    return np.sqrt(d.min(axis=1)), d


def test_closest_faces_is_exact_with_long_thin_triangles():
    # a fan of slivers: the centroid of the true closest face is far from the query point, so a
    # "k nearest centroids" shortcut misses it
    rng = np.random.default_rng(1)
    n = 60
    ang = np.linspace(0, np.pi / 3, n + 1)
    rim = np.stack([20 * np.cos(ang), 20 * np.sin(ang), 0.3 * rng.standard_normal(n + 1)], axis=1)
    v = np.vstack([[0, 0, 0], rim, rng.uniform(-2, 2, (40, 3)) + [0, 0, 6]])
    f = np.array([[0, i + 1, i + 2] for i in range(n)] + [[n + 2 + i, n + 3 + i, n + 4 + i] for i in range(30)])
    p = np.vstack([rng.uniform(-1, 3, (400, 3)) * [1, 1, 0.5], rim[::7] * 0.9 + [0, 0, 0.2]])
    fi, d = closest_faces(p, v, f)
    ref, dall = _brute_force(p, v, f)
    np.testing.assert_allclose(d, ref, rtol=0, atol=1e-12)
    assert np.allclose(np.sqrt(dall[np.arange(len(p)), fi]), ref, atol=1e-9)  # the chosen face is a closest one


def test_closest_faces_ties_broken_by_rule_not_by_rounding():
    # two faces meeting at a convex crease: a point whose nearest surface point is on the shared edge
    v = np.array([[0, 0, 0], [0, 1, 0], [-1, 0.5, 0], [1, 0.5, -1.0]])
    f = np.array([[0, 1, 2], [1, 0, 3]])  # face 0 flat, face 1 bent down
    mostly_above = np.array([[0.05, 0.5, 0.3]])  # in the wedge, closer to face 0's normal direction
    fi, d = closest_faces(mostly_above, v, f)
    assert d[0] == pytest.approx(np.hypot(0.05, 0.3))
    assert fi[0] == 0
    side = np.array([[0.3, 0.5, 0.05]])  # in the wedge, more in front of face 1
    assert closest_faces(side, v, f)[0][0] == 1
    # the same decision for every rounding of the input
    for eps in (0.0, 1e-15, -1e-15, 3e-16):
        assert closest_faces(mostly_above + eps, v, f)[0][0] == 0


def test_closest_faces_on_a_sphere_against_trimesh():
    m = trimesh.creation.icosphere(3)
    p = np.random.default_rng(2).normal(size=(500, 3)) * 1.3
    fi, d = closest_faces(p, m.vertices, m.faces)
    _, dt, ft = trimesh.proximity.closest_point(m, p)
    np.testing.assert_allclose(d, dt, atol=1e-9)
    agree = (fi == ft) | np.isclose(d, np.sqrt(point_triangle_sqdist(p, *(m.vertices[m.faces[ft, k]] for k in range(3)))))
    assert agree.all()


# ---- another CPU ----------------------------------------------------------------------------------------

def test_same_discrete_content_under_an_emulated_cpu():
    """Default CPU against one without AVX-512 (tools/cross_cpu.py): the first 24 sample seeds of a
    dataset with seed 0, which include the one (index 22) whose labels once differed by a vertex."""
    r = subprocess.run([sys.executable, str(ROOT / "tools" / "cross_cpu.py"), "compare", "--dataset", "0", "--n", "24"],
                       capture_output=True, text=True, timeout=900, cwd=ROOT)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "discrete or tolerance differences 0" in r.stdout


def test_default_arguments_never_draw_fresh_entropy():
    """Every public function that draws, called twice with its default arguments, gives the same result."""
    from synva_lite import editing, generate_sample, generate_vessel
    from synva_lite.procedural.aneurysm import generate_sac
    from synva_lite.procedural.centerlines import sample_centerlines
    from synva_lite.procedural.ostium import select_ostium

    a, b = sample_centerlines(), sample_centerlines()
    assert all(np.array_equal(p, q) for p, q in zip(a.points, b.points))
    v1, v2 = generate_vessel(), generate_vessel()
    assert np.array_equal(v1.mesh.vertices, v2.mesh.vertices)
    o1, o2 = select_ostium(v1.mesh, v1.centerlines), select_ostium(v1.mesh, v1.centerlines)
    assert np.array_equal(o1.point, o2.point) and o1.strategy == o2.strategy
    s1, s2 = generate_sac(o1, 0), generate_sac(o1, 0)
    assert np.array_equal(s1.mesh.vertices, s2.mesh.vertices)
    g1, g2 = generate_sample(morphology=False), generate_sample(morphology=False)
    assert np.array_equal(g1.vertices, g2.vertices) and np.array_equal(g1.labels, g2.labels)
    m = (np.asarray(v1.mesh.vertices), np.asarray(v1.mesh.faces))
    ost = editing.place_ostium(m, len(m[0]) // 3)
    e1, e2 = editing.add_aneurysm(m, ost, morphology=False), editing.add_aneurysm(m, ost, morphology=False)
    assert np.array_equal(e1.vertices, e2.vertices) and np.array_equal(e1.labels, e2.labels)
