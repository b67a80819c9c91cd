"""The farthest-pair and chord-width kernels of geometry.extent against brute force."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial import ConvexHull
from scipy.spatial.distance import pdist

from synva_lite.geometry.extent import farthest_pair_distance, max_chord_width


@pytest.mark.parametrize("seed", range(5))
def test_farthest_pair_equals_the_all_pairs_maximum(seed):
    rng = np.random.default_rng(seed)
    p = rng.normal(size=(300, 3)) * [3.0, 1.0, 0.5]
    want = pdist(p).max()
    assert farthest_pair_distance(p) == pytest.approx(want, rel=1e-12)
    assert farthest_pair_distance(p, ConvexHull(p).vertices) == pytest.approx(want, rel=1e-12)
    assert farthest_pair_distance(p[:1]) == 0.0


def _brute_chord(mesh, points, origin, axis):
    """Each chord by trimesh ray casting: from the axis point at the point's height, away from it."""
    hp = (points - origin) @ axis
    q = origin + np.outer(hp, axis)
    d = q - points
    dist = np.linalg.norm(d, axis=1)
    ok = dist > 1e-9
    q, d, dist = q[ok], d[ok] / dist[ok, None], dist[ok]
    loc, ray, _ = mesh.ray.intersects_location(q, d, multiple_hits=True)
    t = np.full(len(q), np.inf)
    along = np.einsum("ij,ij->i", loc - q[ray], d[ray])
    keep = along > 1e-9
    np.minimum.at(t, ray[keep], along[keep])
    hit = np.isfinite(t)
    return float((dist[hit] + t[hit]).max())


@pytest.mark.parametrize("seed", range(3))
def test_max_chord_width_equals_ray_casting(seed):
    rng = np.random.default_rng(seed)
    m = trimesh.creation.icosphere(subdivisions=3)
    # a bumpy, stretched closed surface: chords differ by direction and height
    v = m.vertices * (1.0 + 0.15 * rng.uniform(-1, 1, size=(len(m.vertices), 1))) * [1.6, 1.0, 0.8]
    mesh = trimesh.Trimesh(v, m.faces, process=False)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    origin = 0.1 * rng.normal(size=3)
    got = max_chord_width(v, m.faces, v, origin, axis)
    assert got == pytest.approx(_brute_chord(mesh, v, origin, axis), rel=1e-9)
    # on a sphere about its centre every chord is a diameter
    s = trimesh.creation.icosphere(subdivisions=4)
    w = max_chord_width(s.vertices, s.faces, s.vertices, np.zeros(3), np.array([0.0, 0.0, 1.0]))
    assert w == pytest.approx(2.0, abs=2e-3)
