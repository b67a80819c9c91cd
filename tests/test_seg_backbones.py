"""The segmentation backbones: farthest point sampling and k-nearest grouping against brute force
(numpy, scipy), DGCNN's permutation equivariance, PointNet++'s interpolation of a constant, and
each backbone training, saving and loading through the same recipe."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from scipy.spatial import cKDTree  # noqa: E402

from synva_lite import SynVAInputError  # noqa: E402
from synva_lite import segmentation as S  # noqa: E402
from synva_lite.segmentation import backbones as B  # noqa: E402
from synva_lite.segmentation.data import Cloud  # noqa: E402


def _fps_reference(p, m):
    """Farthest point sampling as written in the PointNet++ paper, in float64 numpy."""
    chosen, d = [0], np.full(len(p), np.inf)
    for _ in range(m - 1):
        d = np.minimum(d, ((p - p[chosen[-1]]) ** 2).sum(1))
        chosen.append(int(np.argmax(d)))
    return chosen


def test_farthest_point_sampling_matches_the_definition():
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(2, 300, 3))
    got = B.farthest_point_sample(torch.from_numpy(pts), 40).numpy()
    for b in range(2):
        assert got[b].tolist() == _fps_reference(pts[b], 40)
        assert len(set(got[b].tolist())) == 40  # distinct points
    # on a grid of well-separated clusters, the first picks land in distinct clusters
    centres = np.array([[0, 0, 0], [10, 0, 0], [0, 10, 0], [0, 0, 10]], float)
    cl = np.concatenate([c + 0.01 * rng.normal(size=(25, 3)) for c in centres])
    pick = B.farthest_point_sample(torch.from_numpy(cl[None]), 4).numpy()[0]
    assert sorted(pick // 25) == [0, 1, 2, 3]
    assert B.farthest_point_sample(torch.from_numpy(cl[None]), 500).shape == (1, 100)  # at most N


def test_knn_query_and_gather_match_scipy():
    rng = np.random.default_rng(1)
    ref = rng.random((2, 200, 3))
    q = rng.random((2, 50, 3))
    dist, idx = B.knn_query(torch.from_numpy(q), torch.from_numpy(ref), 7)
    for b in range(2):
        dd, ii = cKDTree(ref[b]).query(q[b], k=7)
        assert np.array_equal(idx[b].numpy(), ii)
        assert np.allclose(dist[b].numpy(), dd ** 2, atol=1e-9)
    g = B.gather(torch.from_numpy(ref), idx).numpy()
    assert g.shape == (2, 50, 7, 3) and np.array_equal(g[1, 3, 2], ref[1, idx[1, 3, 2]])


def test_dgcnn_is_permutation_equivariant():
    torch.manual_seed(0)
    net = B.DGCNN(k=8, width=8).eval()
    x = torch.randn(2, 6, 128, dtype=torch.float64)
    net = net.double()
    perm = torch.randperm(128)
    with torch.no_grad():
        a, b = net(x), net(x[:, :, perm])
    assert a.shape == (2, 3, 128)
    assert torch.allclose(a[:, :, perm], b, atol=1e-9)


def test_pointnet2_propagation_interpolates_and_net_shapes():
    g = torch.Generator().manual_seed(0)
    fine, coarse = torch.rand(1, 30, 3, generator=g, dtype=torch.float64), torch.rand(1, 8, 3, generator=g,
                                                                                       dtype=torch.float64)
    feat = torch.rand(1, 8, 4, generator=g, dtype=torch.float64)
    up = B.FeaturePropagation.interpolate(fine, coarse, feat)
    # a constant coarse feature stays that constant; a fine point on a coarse one takes its feature
    assert torch.allclose(B.FeaturePropagation.interpolate(fine, coarse, torch.full((1, 8, 4), 2.5,
                                                                                   dtype=torch.float64)), 2.5 + 0 * up)
    on = B.FeaturePropagation.interpolate(coarse, coarse, feat)
    assert torch.allclose(on, feat, atol=1e-6)
    # against brute force: inverse squared distances of the three nearest coarse points
    d2 = ((fine[0, :, None] - coarse[0, None]) ** 2).sum(-1).numpy()
    near = np.argsort(d2, 1)[:, :3]
    w = 1.0 / (np.take_along_axis(d2, near, 1) + 1e-8)
    ref = (feat[0].numpy()[near] * (w / w.sum(1, keepdims=True))[..., None]).sum(1)
    assert np.allclose(up[0].numpy(), ref)
    assert B.FeaturePropagation([4, 4])(fine.float(), coarse.float(), None, feat.float()).shape == (1, 30, 4)
    torch.manual_seed(0)
    net = B.PointNet2(k=8, width=8).eval()
    with torch.no_grad():
        out = net(torch.randn(3, 6, 256))
    assert out.shape == (3, 3, 256) and torch.isfinite(out).all()
    with torch.no_grad():  # a small cloud: the coarsest level keeps at least one centre
        assert net(torch.randn(2, 6, 40)).shape == (2, 3, 40)


def _toy_clouds(n=4, seed=0):
    """Tubes with a bump: label 1 on the bump, 2 on its rim; the label is a function of the geometry."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        t = rng.uniform(-1, 1, 600)
        a = rng.uniform(0, 2 * np.pi, 600)
        r = 0.2 + 0.25 * np.exp(-((t - 0.3 * (i % 2)) ** 2 + (a - np.pi) ** 2) / 0.05)
        pts = np.stack([t, r * np.cos(a), r * np.sin(a)], 1)
        nrm = np.stack([np.zeros_like(t), np.cos(a), np.sin(a)], 1)
        lab = np.where(r > 0.3, 1, np.where(r > 0.23, 2, 0))
        out.append(Cloud(f"t{i}", pts.astype(np.float32), nrm.astype(np.float32), lab.astype(np.int64)))
    return out


@pytest.mark.parametrize("backbone", ["dgcnn", "pointnet2"])
def test_backbones_train_repeat_and_round_trip(backbone, tmp_path):
    cl = _toy_clouds()
    p = S.TrainParams(backbone=backbone, epochs=6, batch_size=2, n_points=256, width=8, k=8, lr=5e-3,
                      threads=1, seed=2, voxel=0.0, augment=None)
    model, hist = S.train(cl, p, progress=False)
    assert hist["loss"][-1] < hist["loss"][0]
    m2, again = S.train(cl, p, progress=False)
    assert again["loss"] == hist["loss"]  # seeded end to end
    pred = S.predict(model, cl[0].points, cl[0].normals)
    back = S.load_model(S.save_model(model, tmp_path / "m.pt"))
    assert back.synva_params.backbone == backbone
    assert np.array_equal(S.predict(back, cl[0].points, cl[0].normals), pred)
    with pytest.raises(SynVAInputError, match="init"):  # another backbone cannot start from these weights
        S.train(cl, replace(p, backbone="edgeconv"), init=model, progress=False)
    # groups of one size go through the network together: the same probabilities as one at a time
    pts = np.concatenate([cl[0].points, cl[1].points])
    nrm = np.concatenate([cl[0].normals, cl[1].normals])
    one = S.predict(model, pts, nrm, n_points=200, batch=1, proba=True)
    assert np.allclose(S.predict(model, pts, nrm, n_points=200, proba=True), one, atol=1e-5)


def test_unknown_backbone_is_refused():
    with pytest.raises(SynVAInputError, match="backbone"):
        S.TrainParams(backbone="ptv3")
    with pytest.raises(SynVAInputError, match="backbone"):
        B.build_model("ptv3")
