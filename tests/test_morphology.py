import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

import synva_lite
from synva_lite import SynVAInputError
from synva_lite.morphology import PARAMETERS, compute_morphology
from synva_lite.geometry.analytic_sacs import KINDS, analytic_sac

INDICES = ("EI", "NSI", "UI")


def _trimesh_reference(v, f, labels):
    """V_A, A_A, V_CH, A_CH and the three indices by another route: the aneurysm faces (no vessel
    vertex) closed by a fan at the mean of their boundary vertices, measured by trimesh, and the hull
    by trimesh (qhull)."""
    sac = trimesh.Trimesh(v, f[(np.asarray(labels)[f] != 0).all(axis=1)], process=False)
    directed = sac.edges  # every face's edges in its own direction
    once = trimesh.grouping.group_rows(sac.edges_sorted, require_count=1)
    a, b = directed[once].T
    centre = v[np.unique(directed[once])].mean(axis=0)
    cap = np.column_stack([b, a, np.full(len(a), len(v))])  # each boundary edge reversed, to the centre
    closed = trimesh.Trimesh(np.vstack([v, centre]), np.vstack([sac.faces, cap]), process=False)
    assert closed.is_watertight
    hull = trimesh.Trimesh(v[np.unique(sac.faces)], process=False).convex_hull
    c = (18 * np.pi) ** (1 / 3)  # Raghavan et al.'s constant: 0 for an open hemisphere (V = 2/3 pi r^3, A = 2 pi r^2)
    V, A = abs(closed.volume), sac.area
    return {"V_A": V, "A_A": A, "V_CH": hull.volume, "A_CH": hull.area, "NSI": 1 - c * V ** (2 / 3) / A,
            "UI": 1 - V / hull.volume, "EI": 1 - c * hull.volume ** (2 / 3) / hull.area}


def _agrees_with_trimesh(m, v, f, labels):
    ref = _trimesh_reference(v, f, labels)
    for k, want in ref.items():
        assert getattr(m, k) == pytest.approx(want, rel=1e-9, abs=1e-12), k


def _errors(m, ref):
    vals = m.values()
    return {k: (abs(vals[k] - ref[k]) if k in INDICES else abs(vals[k] - ref[k]) / abs(ref[k])) for k in ref}


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_analytic_sacs_converge_within_one_percent(kind):
    errs = []
    for n in (12, 24, 48):
        v, f, ref = analytic_sac(kind, n_rings=n, scale=1.7)
        m = compute_morphology(v, f)
        assert not m.volume_fallback
        errs.append(_errors(m, ref))
    fine = errs[-1]
    for k, e in fine.items():
        assert e < 0.01, (kind, k, e)
    # the error shrinks with refinement (for the quantities that are not exact on every mesh)
    for k in ("A_A", "V_A", "A_O1", "A_O2", "A_CH", "V_CH"):
        assert errs[2][k] < errs[1][k] < errs[0][k], (kind, k, [e[k] for e in errs])
    assert len(PARAMETERS) == 18


def test_hemisphere_values_by_hand():
    v, f, _ = analytic_sac("hemisphere", n_rings=48)
    m = compute_morphology(v, f)
    assert m.A_A == pytest.approx(2 * np.pi, rel=2e-3)
    assert m.V_A == pytest.approx(2 * np.pi / 3, rel=2e-3)
    assert m.H_ortho == pytest.approx(1.0, abs=1e-12)
    assert m.N_max == pytest.approx(2.0, abs=1e-12)
    assert m.AR1 == pytest.approx(0.5, abs=1e-12)
    np.testing.assert_allclose(m.ostium_normal, [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(m.ostium_centroid, 0, atol=1e-12)


@pytest.fixture(scope="module")
def sample():
    return synva_lite.generate_sample(seed=2, morphology=False)


def test_rigid_motion_and_scaling(sample):
    base = compute_morphology(sample)
    R = Rotation.from_euler("xyz", [0.3, -1.1, 2.0]).as_matrix()
    moved = sample.vertices @ R.T + np.array([3.0, -2.0, 0.5])
    m = compute_morphology(moved, sample.faces, sample.labels)
    for k in PARAMETERS:
        assert getattr(m, k) == pytest.approx(getattr(base, k), rel=1e-6, abs=1e-9), k
    s = 2.5
    m = compute_morphology(sample.vertices * s, sample.faces, sample.labels)
    for k, dim in PARAMETERS.items():
        assert getattr(m, k) == pytest.approx(getattr(base, k) * s**dim, rel=1e-6, abs=1e-9), k
    np.testing.assert_allclose(m.ostium_normal, base.ostium_normal, atol=1e-9)


def test_sample_morphology_consistent(sample):
    m = compute_morphology(sample)
    _agrees_with_trimesh(m, sample.vertices, sample.faces, sample.labels)  # NSI can be < 0 on an open sac
    assert m.V_A <= m.V_CH and m.A_O2 <= m.A_O1 + 1e-12
    assert m.H_ortho <= m.H_max + 1e-12 and m.N_avg <= m.N_max + 1e-12 and m.H_max <= m.D_max + 1e-12
    # the sample's stored ostium frame agrees with the morphology's
    np.testing.assert_allclose(m.ostium_normal @ np.asarray(sample.ostium["normal"]), 1.0, atol=0.05)
    row = m.to_series()
    assert set(PARAMETERS) <= set(row.index)
    # the stored physical values agree with a measurement of the mesh in physical units (an independent
    # route: the normalisation's translation and scale applied to the vertices, not to the values)
    phys = compute_morphology(sample.to_physical(sample.vertices), sample.faces, sample.labels)
    scaled = m.to_dict(scale=sample.meta["normalization"]["scale"])["physical"]
    for k in PARAMETERS:
        assert scaled[k] == pytest.approx(getattr(phys, k), rel=1e-6, abs=1e-9), k


def test_generated_sample_carries_morphology():
    """The stored D_max, normalised and physical, against brute force over every pair of aneurysm
    vertices (the code searches hull vertices only)."""
    from scipy.spatial.distance import pdist

    s = synva_lite.generate_sample(seed=1)
    assert set(PARAMETERS) <= set(s.morphology)
    f = s.faces[(s.labels[s.faces] != 0).all(axis=1)]
    pts = s.vertices[np.unique(f)]
    assert s.morphology["D_max"] == pytest.approx(pdist(pts).max(), rel=1e-12)
    assert s.morphology["physical"]["D_max"] == pytest.approx(pdist(s.to_physical(pts)).max(), rel=1e-9)


def test_open_surface_without_closure_uses_convex_hull_flag():
    v, f, _ = analytic_sac("cap", n_rings=16)
    # punch a second hole: no watertight closure of a single ostium ring
    f2 = f[np.linalg.norm(v[f].mean(axis=1) - [0, 0, 1.0], axis=1) > 0.3]
    m = compute_morphology(v, f2)
    assert m.volume_fallback and m.UI == 0.0 and m.V_A == m.V_CH


def test_intra_real_cases(realdata):
    for case in ("AN1", "AN142"):
        mesh = trimesh.load(realdata / "intra/annotated/obj" / f"{case}_full.obj", process=False)
        ad = np.loadtxt(realdata / "intra/annotated/ad" / f"{case}-_norm.ad")
        labels = ad[:, 6].astype(int)
        assert len(labels) == len(mesh.vertices)
        m = compute_morphology(np.asarray(mesh.vertices), np.asarray(mesh.faces), labels)
        vals = m.values()
        assert all(np.isfinite(x) for x in vals.values()), vals
        _agrees_with_trimesh(m, np.asarray(mesh.vertices), np.asarray(mesh.faces), labels)
        assert m.V_A <= m.V_CH + 1e-9
        assert m.A_A > 0 and m.N_max > 0


def test_bad_input():
    v, f, _ = analytic_sac("hemisphere", n_rings=8)
    lab = np.ones(len(v), int)
    with pytest.raises(SynVAInputError, match="ostium"):
        compute_morphology(v, f, lab)
    with pytest.raises(SynVAInputError, match="aneurysm"):
        compute_morphology(v, f, np.zeros(len(v), int))
    with pytest.raises(SynVAInputError, match="one entry per vertex"):
        compute_morphology(v, f, lab[:-1])
    bad = v.copy()
    bad[0, 0] = np.nan
    with pytest.raises(SynVAInputError, match="NaN"):
        compute_morphology(bad, f)
    lab[0] = 5
    with pytest.raises(SynVAInputError, match=r"\{0, 1, 2\}"):
        compute_morphology(v, f, lab)
    closed = trimesh.creation.icosphere(2)
    with pytest.raises(SynVAInputError, match="no boundary"):
        compute_morphology(closed.vertices, closed.faces)
