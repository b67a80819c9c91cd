"""geometry.caps.plane_fit and plane_basis: analytic planes, and trimesh's plane fit as a reference."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from synva_lite.geometry.caps import plane_basis, plane_fit


@pytest.mark.parametrize("seed", range(5))
def test_plane_fit_recovers_a_rotated_ellipse_and_agrees_with_trimesh(seed):
    rng = np.random.default_rng(seed)
    t = np.sort(rng.uniform(0, 2 * np.pi, 60))
    local = np.column_stack([3.0 * np.cos(t), 1.0 * np.sin(t), 0.02 * rng.normal(size=t.size)])
    R = Rotation.random(random_state=seed).as_matrix()
    p = local @ R.T + rng.normal(size=3)
    c, axes = plane_fit(p)
    assert np.allclose(axes @ axes.T, np.eye(3), atol=1e-12)
    # rows: the long axis, the short axis, then the normal (each up to sign)
    assert abs(axes[0] @ R[:, 0]) > 0.999 and abs(axes[1] @ R[:, 1]) > 0.999 and abs(axes[2] @ R[:, 2]) > 0.999
    _, n_ref = trimesh.points.plane_fit(p)
    assert abs(axes[2] @ n_ref) == pytest.approx(1.0, abs=1e-9)


def test_plane_fit_of_exactly_planar_points_is_exact():
    p = np.array([[0, 0, 2.0], [1, 0, 2], [0, 1, 2], [1, 1, 2], [0.3, 0.7, 2]])
    c, axes = plane_fit(p)
    assert c[2] == 2.0
    assert abs(axes[2, 2]) == pytest.approx(1.0, abs=1e-15)


@pytest.mark.parametrize("n", [[0, 0, 1.0], [1.0, 0, 0], [0.95, 0.3, 0.1], [-0.2, 0.1, -0.97]])
def test_plane_basis_is_an_orthonormal_completion(n):
    n = np.asarray(n) / np.linalg.norm(n)
    e1, e2 = plane_basis(n)
    F = np.vstack([e1, e2, n])
    assert np.allclose(F @ F.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(F) == pytest.approx(1.0)  # right-handed: e1 x e2 = n
