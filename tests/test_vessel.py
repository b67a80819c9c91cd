import numpy as np
import pytest
import trimesh

import synva_lite
from synva_lite import SynVAInputError, VesselParams, generate_vessel, override
from synva_lite.geometry.meshing import euler_characteristic
from synva_lite.geometry.noise import simplex_noise
from synva_lite.geometry.sdf import capsule_sdf
from synva_lite.params import from_dict, to_dict


@pytest.mark.parametrize("seed", range(50))
def test_vessel_is_closed_genus0_outward(seed):
    v = generate_vessel(seed=seed)
    m = v.mesh
    assert m.is_watertight
    assert m.is_winding_consistent
    assert len(trimesh.graph.connected_components(m.edges, nodes=np.arange(len(m.vertices)))) == 1
    assert euler_characteristic(m) == 2
    assert m.volume > 0
    # outward normals: the vertex normal points away from the nearest centerline point
    cp = np.concatenate(v.centerlines.points)
    from scipy.spatial import cKDTree
    _, j = cKDTree(cp).query(m.vertices)
    out = np.einsum("ij,ij->i", m.vertex_normals, m.vertices - cp[j])
    assert (out > 0).mean() > 0.97


def test_noise_off_vertices_near_capsule_surface():
    p = override(VesselParams(), **{"noise.iterations": 0})
    v = generate_vessel(seed=11, params=p)
    phi = capsule_sdf(v.mesh.vertices, v.centerlines.points, v.centerlines.radii)
    assert np.abs(phi).max() < 0.5 * p.sdf.voxel


def test_same_seed_identical_different_seed_differs():
    a, b, c = generate_vessel(seed=5), generate_vessel(seed=5), generate_vessel(seed=6)
    np.testing.assert_array_equal(a.mesh.vertices, b.mesh.vertices)
    np.testing.assert_array_equal(a.mesh.faces, b.mesh.faces)
    assert a.draws == b.draws
    assert a.mesh.vertices.shape != c.mesh.vertices.shape or not np.allclose(a.mesh.vertices, c.mesh.vertices)


def test_noise_parameters_do_not_change_centerlines():
    a = generate_vessel(seed=9)
    b = generate_vessel(seed=9, params=override(VesselParams(), **{"noise.iterations": 1,
                                                                  "noise.reduction_start": 9.0}))
    for p, q in zip(a.centerlines.points, b.centerlines.points):
        np.testing.assert_array_equal(p, q)
    assert not np.array_equal(a.mesh.vertices.shape, b.mesh.vertices.shape) or not np.allclose(
        a.mesh.vertices, b.mesh.vertices)


def test_noise_is_deterministic_and_bounded():
    pts = np.random.default_rng(0).uniform(-3, 3, (500, 3))
    n1, n2 = simplex_noise(pts, 3), simplex_noise(pts, 3)
    np.testing.assert_array_equal(n1, n2)
    assert np.abs(n1).max() <= 1.0
    assert not np.allclose(n1, simplex_noise(pts, 4))
    import opensimplex
    opensimplex.seed(3)
    ref = np.array([opensimplex.noise3(*p) for p in pts[:20]])
    np.testing.assert_allclose(n1[:20], ref, atol=1e-12)


def test_params_round_trip_and_override():
    p = override(VesselParams(), **{"centerlines.d0": (3.0, 3.0), "remesh.iterations": 2})
    assert from_dict(VesselParams, to_dict(p)) == p
    with pytest.raises(SynVAInputError, match="unknown parameter"):
        override(VesselParams(), **{"centerlines.nope": 1})


@pytest.mark.parametrize("path,value,word", [("centerlines.d0", (-2.0, 3.0), "d0"),
                                             ("centerlines.a", (0.5, 1.5), "a must"),
                                             ("sdf.resolution", 0, "resolution"),
                                             ("noise.iterations", -1, "iterations"),
                                             ("remesh.relative_edge_length", 0.0, "relative_edge_length")])
def test_bad_vessel_parameters(path, value, word):
    with pytest.raises(ValueError, match=word):
        override(VesselParams(), **{path: value})


def test_bad_seed():
    with pytest.raises(SynVAInputError, match="seed"):
        synva_lite.generate_vessel(seed=-3)


def test_unique_rows_is_numpys_unique_by_rows():
    """clean_mesh's lexsort-based row deduplication gives numpy's first occurrences and inverse."""
    from synva_lite.geometry.meshing import unique_rows

    rng = np.random.default_rng(0)
    for _ in range(100):
        a = rng.integers(-3, 3, size=(int(rng.integers(1, 300)), int(rng.integers(1, 4))))
        _, first, inverse = np.unique(a, axis=0, return_index=True, return_inverse=True)
        got_first, got_inverse = unique_rows(a)
        assert np.array_equal(got_first, first) and np.array_equal(got_inverse, inverse.reshape(-1))
    assert [len(x) for x in unique_rows(np.zeros((0, 3), np.int64))] == [0, 0]


def test_taubin_with_a_given_laplacian_is_the_same_smoothing():
    import trimesh

    from synva_lite.geometry.noise import taubin

    m = trimesh.creation.icosphere(3)
    m.vertices = m.vertices * (1 + 0.1 * np.sin(5 * m.vertices[:, :1]))
    a, b = m.copy(), m.copy()
    taubin(a, iterations=4)
    taubin(b, iterations=4, laplacian=trimesh.smoothing.laplacian_calculation(b))
    assert np.array_equal(a.vertices, b.vertices) and not np.array_equal(a.vertices, m.vertices)
