import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from synva_lite import SynVAInputError
from synva_lite.procedural.centerlines import (CenterlineParams, branch_directions, curvature, murray_angles,
                                               murray_diameters, rotation_matrix, sample_centerlines)


def _cl(seed, params=CenterlineParams()):
    return sample_centerlines(seed, params)


@pytest.mark.parametrize("seed", range(20))
def test_murray_law_holds(seed):
    cl = _cl(seed)
    d0, d1, d2 = 2 * cl.radii
    assert abs(d0**3 - d1**3 - d2**3) < 1e-9
    assert 2.0 <= d0 <= 4.0
    a = cl.draws["a"]
    assert 0.1 <= a <= 0.9
    assert d1 == pytest.approx((a * d0**3) ** (1 / 3), rel=1e-12)


def test_angles_match_formula_and_symmetric_case():
    d0 = 3.0
    d1, d2 = murray_diameters(d0, 0.5)
    assert d1 == pytest.approx(d2, rel=1e-12)
    t1, t2 = murray_angles(d0, d1, d2)
    # symmetric Murray bifurcation: cos(theta) = 2^(-1/3)  (37.47 degrees)
    assert math.cos(t1) == pytest.approx(2 ** (-1 / 3), abs=1e-12)
    assert t1 == pytest.approx(t2, abs=1e-12)
    d1, d2 = murray_diameters(d0, 0.2)
    t1, t2 = murray_angles(d0, d1, d2)
    c1 = (d0**4 + d1**4 - (d0**3 - d1**3) ** (4 / 3)) / (2 * d0**2 * d1**2)
    assert math.cos(t1) == pytest.approx(c1, abs=1e-12)
    assert t1 > t2  # the thinner child branches off at the larger angle


def test_rotation_is_rz_ry_rx():
    rng = np.random.default_rng(1)
    for _ in range(10):
        tx, ty, rz = rng.uniform(-1, 1, 3)
        R = rotation_matrix(tx, ty, rz)
        ref = Rotation.from_euler("ZYX", [rz, ty, tx]).as_matrix()
        np.testing.assert_allclose(R, ref, atol=1e-12)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)


def test_parent_along_minus_z_and_children_unrotated():
    dirs = branch_directions(0.4, 0.7, np.eye(3))
    np.testing.assert_allclose(dirs[0], [0, 0, -1])
    np.testing.assert_allclose(dirs[1], [math.sin(0.4), 0, math.cos(0.4)])
    np.testing.assert_allclose(dirs[2], [-math.sin(0.7), 0, math.cos(0.7)])


def test_branches_start_at_junction_and_follow_directions():
    cl = _cl(3)
    for p in cl.points:
        assert p.shape == (120, 3)
        np.testing.assert_allclose(p[0], 0.0, atol=1e-12)
    # the parent initially runs along -z (tilt never rotates the parent)
    first = cl.points[0][5] - cl.points[0][0]
    assert first[2] / np.linalg.norm(first) < -0.9
    fd = cl.flow_direction()
    assert fd[2] > 0.9
    for name, p in zip(cl.names, cl.points):
        L = np.linalg.norm(np.diff(p, axis=0), axis=1).sum()
        assert 0.8 * cl.draws["branches"][name]["length"] < L < 1.2 * cl.draws["branches"][name]["length"]


def test_fixed_interval_fixes_value():
    cl = _cl(0, CenterlineParams(d0=(3.0, 3.0), a=(0.5, 0.5)))
    np.testing.assert_allclose(cl.radii[0], 1.5)
    np.testing.assert_allclose(cl.radii[1], cl.radii[2])


def test_curvature_of_circle():
    t = np.linspace(0, np.pi, 400)
    R = 2.5
    pts = np.stack([R * np.cos(t), R * np.sin(t), 0 * t], axis=1)
    k = curvature(pts)[5:-5]
    np.testing.assert_allclose(k, 1 / R, rtol=1e-3)


@pytest.mark.parametrize("kw", [dict(d0=(-1.0, 2.0)), dict(a=(0.0, 0.5)), dict(a=(0.5, 1.2)),
                                dict(n_control=(2, 9)), dict(length=(0.0, 5.0)), dict(d0=(4.0, 2.0)),
                                dict(n_points=2)])
def test_bad_parameters_raise(kw):
    with pytest.raises(SynVAInputError) as e:
        CenterlineParams(**kw)
    assert list(kw)[0] in str(e.value)


def test_bad_murray_inputs():
    with pytest.raises(ValueError, match="d0"):
        murray_diameters(-1.0, 0.5)
    with pytest.raises(ValueError, match="a must lie"):
        murray_diameters(2.0, 1.0)
