import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from synva_lite import SynVAInputError
from synva_lite.geometry.meshing import clean_mesh, marching_cubes
from synva_lite.geometry.sdf import SDFParams, capsule_sdf, dense_sdf, narrow_band_sdf, segment_distance, tight_box
from synva_lite.procedural.centerlines import sample_centerlines

coords = st.floats(-5, 5, allow_nan=False, allow_infinity=False)
vec = st.tuples(coords, coords, coords)


@settings(max_examples=60, deadline=None)
@given(p=vec, a=vec, b=vec)
def test_segment_distance_matches_brute_force(p, a, b):
    p, a, b = (np.array(x, float) for x in (p, a, b))
    t = np.linspace(0, 1, 20001)
    brute = np.linalg.norm(a + t[:, None] * (b - a) - p, axis=1).min()
    d = segment_distance(p[None], a[None], b[None])[0, 0]
    assert d <= brute + 1e-9
    assert d >= brute - np.linalg.norm(b - a) / 20000 - 1e-9


@settings(max_examples=40, deadline=None)
@given(p=vec, q=vec)
def test_capsule_sdf_is_one_lipschitz(p, q):
    poly = [np.array([[0, 0, 0], [1, 1, 0], [2, 0, 1.0]]), np.array([[0, 0, 0], [-1, 0, 2.0]])]
    phi = capsule_sdf(np.array([p, q]), poly, [0.5, 0.3])
    assert abs(phi[0] - phi[1]) <= np.linalg.norm(np.subtract(p, q)) + 1e-9


def test_capsule_sdf_analytic_single_segment():
    poly = [np.array([[0, 0, -1.0], [0, 0, 1.0]])]
    pts = np.array([[2.0, 0, 0], [0, 0, 3.0], [0, 0, 0], [0.5, 0.5, 0.5]])
    np.testing.assert_allclose(capsule_sdf(pts, poly, [1.0]), [1.0, 1.0, -1.0, np.sqrt(0.5) - 1.0], atol=1e-12)


def _centerlines(seed=4):
    return sample_centerlines(seed)


@pytest.mark.parametrize("resolution", [80, 120])
def test_narrow_band_gives_same_marching_cubes_mesh_as_dense(resolution):
    cl = _centerlines()
    p = SDFParams(resolution=resolution)
    nb = narrow_band_sdf(cl.points, cl.radii, p)
    dn = dense_sdf(cl.points, cl.radii, p, window=tight_box(cl.points, cl.radii, p))
    assert nb.values.shape == dn.values.shape
    band = np.abs(dn.values) <= p.band * p.voxel
    np.testing.assert_allclose(nb.values[band], dn.values[band], atol=1e-12)
    assert np.array_equal(nb.values > 0, dn.values > 0)
    m1, m2 = marching_cubes(nb), marching_cubes(dn)
    np.testing.assert_array_equal(m1.faces, m2.faces)
    np.testing.assert_allclose(m1.vertices, m2.vertices, atol=1e-12)


def test_grid_points_on_paper_lattice():
    cl = _centerlines()
    p = SDFParams()
    g = narrow_band_sdf(cl.points, cl.radii, p)
    idx = (g.origin + p.bound) / p.voxel
    np.testing.assert_allclose(idx, np.round(idx), atol=1e-9)


def test_marching_cubes_vertices_lie_on_analytic_surface():
    cl = _centerlines(7)
    p = SDFParams()
    mesh = clean_mesh(marching_cubes(narrow_band_sdf(cl.points, cl.radii, p)))
    phi = capsule_sdf(mesh.vertices, cl.points, cl.radii)
    assert np.abs(phi).max() < 0.5 * p.voxel
    assert mesh.is_watertight and mesh.volume > 0


def test_bad_grid_parameters():
    with pytest.raises(SynVAInputError, match="resolution"):
        SDFParams(resolution=0)
    with pytest.raises(SynVAInputError, match="bound"):
        SDFParams(bound=-1.0)
    with pytest.raises(SynVAInputError, match="radii"):
        capsule_sdf(np.zeros((1, 3)), [np.zeros((2, 3))], [-1.0])
    with pytest.raises(SynVAInputError, match="polylines"):
        capsule_sdf(np.zeros((1, 3)), [np.zeros((1, 3))], [1.0])
