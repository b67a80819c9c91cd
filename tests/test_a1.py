"""SynVA-A1 at small scale: alignment, canonical sac, Laplacian basis, GHD fits, the CVAE, the generator."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

pytest.importorskip("torch")

from synva_lite import SynVAInputError, generate_sample  # noqa: E402
from synva_lite import a1  # noqa: E402
from synva_lite import editing as E  # noqa: E402
from synva_lite.a1.ghd import align_sac, decode, rotation_to_z  # noqa: E402
from synva_lite.geometry.topology import boundary_loops  # noqa: E402

FAST = a1.A1Params(k=48, n_lat=6, n_lon=20, fit_iterations=80, epochs=150, kl_warmup=50, seed=1)


def _cap(stretch=1.0, n=3):
    s = trimesh.creation.icosphere(n)
    v, f = np.asarray(s.vertices), np.asarray(s.faces)
    keep = (v[f][:, :, 2] > -1e-9).all(axis=1)
    m = trimesh.Trimesh(v * [1, 1, stretch], f[keep], process=True)
    return np.asarray(m.vertices), np.asarray(m.faces)


@pytest.fixture(scope="module")
def sacs():
    out = []
    for seed in range(5):
        s = generate_sample(seed=seed)
        v, f, _, _ = s.submesh("aneurysm")
        out.append((s.to_physical(v), f, s.morphology["physical"]))
    return out


@pytest.fixture(scope="module")
def prepared(sacs):
    return a1.prepare_cases(sacs, FAST, progress=False)


@pytest.fixture(scope="module")
def trained(prepared):
    return a1.train_a1(prepared, FAST, progress=False)


def test_rotation_and_alignment():
    rng = np.random.default_rng(0)
    for n in list(rng.standard_normal((5, 3))) + [np.array([0, 0, -1.0]), np.array([0, 0, 1.0])]:
        R = rotation_to_z(n)
        assert np.allclose(R @ (n / np.linalg.norm(n)), [0, 0, 1]) and np.allclose(R @ R.T, np.eye(3))
    v, f = _cap()
    R = rotation_to_z([1.0, 2.0, 0.5]).T
    world = (2.5 * v) @ R.T + [3.0, -1.0, 2.0]
    a = align_sac(world, f)
    assert np.allclose(a.vertices[a.ring].mean(0), 0, atol=1e-9)
    assert np.allclose(np.linalg.norm(a.vertices[a.ring, :2], axis=1).mean(), 1.0)
    # the ring plane (a least-squares fit: this ring is jagged) is z = 0, the sac above it
    assert abs(a.vertices[a.ring, 2].mean()) < 1e-9 and abs(a.vertices[a.ring, 2]).max() < 0.1
    assert a.vertices[:, 2].max() > 0.9
    assert np.allclose(a.to_world(a.vertices), world)
    with pytest.raises(SynVAInputError, match="boundary loop"):
        align_sac(*[np.asarray(x) for x in (trimesh.creation.icosphere(1).vertices, trimesh.creation.icosphere(1).faces)])


def test_hemisphere_canonical_and_basis():
    d, f, rim = a1.hemisphere(12, 40)
    m = trimesh.Trimesh(d, f, process=False)
    assert len(boundary_loops(f)) == 1 and set(boundary_loops(f)[0]) == set(rim)
    assert m.area == pytest.approx(2 * np.pi, rel=0.02) and m.is_winding_consistent
    # the canonical sac of identical unit caps is the unit cap
    v, fc = _cap(n=4)
    al = [align_sac(v, fc) for _ in range(3)]
    cv, cf, crim = a1.canonical_sac(al, n_lat=8, n_lon=24)
    assert np.allclose(np.linalg.norm(cv, axis=1), 1.0, atol=0.02)
    B = a1.laplacian_basis(cv, cf, 30)
    assert np.allclose(B.T @ B, np.eye(30), atol=1e-8)
    assert np.allclose(np.abs(B[:, 0]), 1 / np.sqrt(len(cv)))  # the constant mode first


def test_ghd_fit_recovers_a_stretched_cap():
    cv, cf, rim = a1.hemisphere(8, 24)
    B = a1.laplacian_basis(cv, cf, 40)
    target = align_sac(*_cap(stretch=1.6, n=4))
    fit = a1.fit_ghd(cv, B, rim, target, iterations=300)
    start = a1.fit_ghd(cv, B, rim, target, iterations=1)
    # vertex-to-vertex Chamfer: about 0.05 is the floor of a 24-vertex rim (edges of 0.26)
    assert fit["chamfer"] < 0.5 * start["chamfer"] and fit["chamfer"] < 0.08
    top = decode(cv, B, fit["coeffs"], fit["scale"])[:, 2].max()
    want = target.vertices[:, 2].max()
    assert top == pytest.approx(want, rel=0.1)  # the unit hemisphere started 0.6 below it


def test_cvae_trains_repeats_and_generates(prepared, trained, tmp_path):
    gen, hist = trained
    assert prepared["X"].shape == (5, 3 * 48 + 1) and np.all(prepared["fit_chamfer"] < 0.3)
    assert hist["loss"][-1] < 0.5 * hist["loss"][0]
    _, again = a1.train_a1(prepared, FAST, progress=False)
    assert again["loss"] == hist["loss"]
    h = generate_sample(seed=0, aneurysm=False)
    v, f = h.to_physical(h.vertices), h.faces
    from scipy.spatial import cKDTree

    from synva_lite.geometry.topology import boundary_edges

    vid = int(np.argsort(cKDTree(v[np.unique(boundary_edges(f))]).query(v)[0])[-200])
    o = E.place_ostium((v, f), vid)
    av, af = gen(o, 0)
    assert len(boundary_loops(af)) == 1
    rim = av[boundary_loops(af)[0]]
    rel = rim - o.centroid
    perp = np.linalg.norm(rel - np.outer(rel @ o.normal, o.normal), axis=1)
    assert perp.mean() == pytest.approx(o.contour_radius * np.linalg.norm(prepared["canonical_vertices"][prepared["rim"], :2],
                                                                    axis=1).mean(), rel=0.3)
    assert ((av - o.centroid) @ o.normal).mean() > 0  # grows outwards
    s = E.add_aneurysm((v, f), o, sac=gen, rng=0)
    rep = s.validate()
    assert rep["ok"], rep["problems"]
    assert E.self_intersections(s.vertices, s.faces) == 0
    path = gen.save(tmp_path / "a1.pt")
    back = a1.A1Generator.load(path)
    assert np.allclose(back(o, 3)[0], gen(o, 3)[0])
    assert not np.allclose(gen(o, 3)[0], gen(o, 4)[0])
    with pytest.raises(SynVAInputError, match="at least 2"):
        a1.prepare_cases([], FAST, progress=False)


class _Payload:
    """Stands for any object a malicious checkpoint could carry (unpickling it could run code)."""

    def __reduce__(self):
        return (print, ("this ran during loading",))


def test_checkpoints_refuse_pickled_objects(tmp_path):
    import torch

    from synva_lite.checkpoint import load_checkpoint, save_checkpoint
    from synva_lite.segmentation.train import FORMAT, load_model

    bad = tmp_path / "bad.pt"
    torch.save({"format": "synva-a1-1", "params": {}, "extra": _Payload()}, bad)
    with pytest.raises(SynVAInputError, match="pickled objects"):
        a1.A1Generator.load(bad)
    torch.save({"format": FORMAT, "extra": _Payload()}, bad)
    with pytest.raises(SynVAInputError, match="pickled objects"):
        load_model(bad)
    # plain data round-trips, numpy arrays included, and the file loads with weights_only=True
    good = save_checkpoint(tmp_path / "good.pt", {"a": np.arange(3.0), "b": {"c": [1, "x"]}}, format="t")
    assert torch.load(good, weights_only=True)["b"] == {"c": [1, "x"]}
    assert load_checkpoint(good, format="t")["a"].tolist() == [0.0, 1.0, 2.0]
    with pytest.raises(SynVAInputError, match="'other'"):
        load_checkpoint(good, format="other")


def test_paper_parts_vessel_branch_and_interface_losses(sacs, tmp_path):
    """A1Params.paper(): the vessel--ostium branch conditions on the vessel (editing passes it), the
    interface losses fall, and a sac from a changed vessel patch differs."""
    from synva_lite.a1.model import _ordered_ring

    full = []
    for seed in range(5):
        s = generate_sample(seed=seed)
        v, f, _, _ = s.submesh("aneurysm")
        full.append((s.to_physical(v), f, s.morphology["physical"], s.to_physical(s.submesh("vessel")[0])))
    P = a1.A1Params.paper(k=48, n_lat=6, n_lon=20, fit_iterations=80, epochs=150, kl_warmup=50, seed=1,
                          latent=16, patch_points=64)
    assert a1.A1Params.paper().latent == 108
    data = a1.prepare_cases(full, P, progress=False)
    assert data["patch"].shape == (5, 64, 3) and data["ring"].shape == (5, 20, 3)
    # the patch lies around the ostium (frame units: ring radius 1)
    assert np.linalg.norm(data["patch"], axis=2).max() <= P.patch_radius + 1e-9
    gen, hist = a1.train_a1(data, P, progress=False)
    assert hist["geo"][-1] < 0.5 * hist["geo"][0]
    assert gen.needs_vessel and not a1.train_a1(a1.prepare_cases(sacs, FAST, progress=False), FAST,
                                                progress=False)[0].needs_vessel
    with pytest.raises(SynVAInputError, match="vessel_points"):
        a1.prepare_cases(sacs, P, progress=False)
    h = generate_sample(seed=0, aneurysm=False)
    v, f = h.to_physical(h.vertices), h.faces
    from scipy.spatial import cKDTree

    from synva_lite.geometry.topology import boundary_edges

    vid = int(np.argsort(cKDTree(v[np.unique(boundary_edges(f))]).query(v)[0])[-200])
    o = E.place_ostium((v, f), vid)
    s = E.add_aneurysm((v, f), o, sac=gen, rng=0)
    assert s.validate()["ok"]
    with pytest.raises(SynVAInputError, match="vessel"):
        gen(o, 0)
    back = a1.A1Generator.load(gen.save(tmp_path / "a1p.pt"))
    ov, of, loop, _ = E.clip_ostium((v, f), o)
    assert np.allclose(back(o, 3, vessel=(ov, of, loop))[0], gen(o, 3, vessel=(ov, of, loop))[0])
    moved = ov + 0.5 * o.contour_radius * np.sin(ov)  # a different vessel around the same opening
    assert not np.allclose(gen(o, 3, vessel=(moved, of, loop))[0], gen(o, 3, vessel=(ov, of, loop))[0])
    # the canonical ring order: counter-clockwise from +x, whatever the input's start and direction
    t = np.linspace(0, 2 * np.pi, 30, endpoint=False)
    ring = np.column_stack([np.cos(t), np.sin(t), 0 * t])
    a, b = _ordered_ring(np.roll(ring, 7, axis=0), 20), _ordered_ring(ring[::-1], 20)
    assert np.allclose(a, b, atol=1e-9) and np.allclose(a[0], [1, 0, 0])


def test_fine_tuning_starts_from_the_pretrained_model(sacs, trained, prepared):
    gen, hist = trained
    again = a1.prepare_cases(sacs[:3], FAST, progress=False, reference=gen)
    assert np.array_equal(again["basis"], prepared["basis"])
    ft_params = a1.A1Params(**{**FAST.__dict__, "epochs": 20, "lr": 1e-4})
    _, ft = a1.train_a1(again, ft_params, progress=False, init=gen)
    _, scratch = a1.train_a1(again, ft_params, progress=False)
    assert ft["loss"][0] < 0.5 * scratch["loss"][0]  # it begins where pretraining ended
    with pytest.raises(SynVAInputError, match="reference=init"):
        a1.train_a1(a1.prepare_cases(sacs[:3], a1.A1Params(**{**FAST.__dict__, "k": 40}), progress=False),
                    ft_params, progress=False, init=gen)
