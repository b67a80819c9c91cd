"""Segmentation: Pointcept's metrics, the Lovász-softmax loss against its definition, augmentation
that keeps labels with their points, grid sampling, a training run that learns and repeats bit for
bit, fine-tuning from given weights, checkpoints, the stratified real split and the protocol."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from synva_lite import SynVAInputError  # noqa: E402
from synva_lite import dataset as D  # noqa: E402
from synva_lite import segmentation as S  # noqa: E402
from synva_lite.segmentation import protocol as P  # noqa: E402
from synva_lite.segmentation.data import Cloud  # noqa: E402
from synva_lite.segmentation.losses import lovasz_reference  # noqa: E402

FAST = S.TrainParams(epochs=12, batch_size=2, n_points=256, width=16, k=8, lr=5e-3, threads=1, seed=3)
SPLIT_FILE = Path(__file__).resolve().parents[1] / "data_fetch" / "splits" / "intra_annotated.json"


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    r = tmp_path_factory.mktemp("seg") / "ds"
    D.generate(r, 6, seed=5, progress=False)
    D.split(r, test=2, seed=0)
    return r


@pytest.fixture(scope="module")
def clouds(root):
    return S.load_clouds(root, split="train"), S.load_clouds(root, split="test")


@pytest.fixture(scope="module")
def trained(clouds):
    return S.train(clouds[0], FAST, progress=False)


# ---- metrics -----------------------------------------------------------------------------------

def test_confusion_and_pointcept_scores_by_hand():
    target = np.array([0, 0, 0, 1, 1, 2, -1, -1])
    pred = np.array([0, 0, 1, 1, 2, 2, 2, 0])
    c = S.confusion(pred, target)
    assert c.tolist() == [[2, 1, 0], [0, 1, 1], [0, 0, 1]]  # the two ignored points count nowhere
    s = S.scores(c)
    # class 0: I 2, U 3; class 1: I 1, U 3; class 2: I 1, U 2; targets 3, 2, 1
    assert s["iou"] == pytest.approx({"vessel": 2 / 3, "aneurysm": 1 / 3, "ostium": 1 / 2})
    assert s["acc"] == pytest.approx({"vessel": 2 / 3, "aneurysm": 1 / 2, "ostium": 1.0})
    assert s["miou"] == pytest.approx((2 / 3 + 1 / 3 + 1 / 2) / 3)
    assert s["macc"] == pytest.approx((2 / 3 + 1 / 2 + 1) / 3)
    assert s["allacc"] == pytest.approx(4 / 6)
    assert s["union"] == [3, 3, 2] and s["target"] == [3, 2, 1]
    # a class absent from truth and prediction scores 0 in Pointcept's means (NaN in iou_from_confusion)
    s0 = S.scores(S.confusion(np.zeros(4, int), np.zeros(4, int)))
    assert s0["iou"]["aneurysm"] == 0.0 and s0["miou"] == pytest.approx(1 / 3)
    assert np.isnan(S.iou_from_confusion(S.confusion(np.zeros(3, int), np.zeros(3, int)))[1])
    with pytest.raises(SynVAInputError, match="same length"):
        S.confusion([0, 1], [0])
    with pytest.raises(SynVAInputError, match="0..2"):
        S.confusion([0, 3], [0, 1])


# ---- Lovász-softmax ----------------------------------------------------------------------------

@pytest.mark.parametrize("seed", range(6))
def test_lovasz_softmax_equals_its_definition(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(5, 40))
    probs = torch.softmax(torch.tensor(rng.normal(size=(n, 3)) * 2), dim=1)
    labels = torch.tensor(rng.integers(0, 3 if seed % 2 else 2, n))  # odd seeds: a class is absent
    got = float(S.lovasz_softmax(probs, labels))
    assert got == pytest.approx(lovasz_reference(probs.numpy(), labels.numpy()), abs=1e-10)


def test_lovasz_at_hard_predictions_is_the_jaccard_loss_and_ignores():
    labels = torch.tensor([0, 0, 1, 1, 1, 2, -1])
    pred = torch.tensor([0, 1, 1, 1, 2, 2, 0])
    probs = torch.nn.functional.one_hot(pred, 3).double()
    jacc = [1 - 1 / 2, 1 - 2 / 4, 1 - 1 / 2]  # per class 1 - IoU on the 6 kept points
    assert float(S.lovasz_softmax(probs, labels)) == pytest.approx(np.mean(jacc))
    perfect = torch.nn.functional.one_hot(labels.clamp(min=0), 3).double()
    assert float(S.lovasz_softmax(perfect, labels)) == 0.0
    assert float(S.lovasz_softmax(perfect[:1], torch.tensor([-1]))) == 0.0
    # CE + Lovász: differentiable, and a CE-only / Lovász-only loss is its part
    logits = torch.randn(2, 3, 10, dtype=torch.float64, requires_grad=True)
    y = torch.randint(0, 3, (2, 10))
    total = S.SegLoss()(logits, y)
    total.backward()
    assert logits.grad is not None and torch.isfinite(logits.grad).all()
    ce = S.SegLoss(lovasz_weight=0)(logits, y)
    lov = S.SegLoss(ce_weight=0)(logits, y)
    assert float(total.detach()) == pytest.approx(float(ce.detach()) + float(lov.detach()))
    assert float(ce.detach()) == pytest.approx(float(torch.nn.functional.cross_entropy(logits, y).detach()))


# ---- transforms --------------------------------------------------------------------------------

def test_augmentation_keeps_labels_with_their_points():
    rng = np.random.default_rng(0)
    pts = rng.uniform(-1, 1, (500, 3))
    nrm = rng.normal(size=(500, 3))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    idx = np.arange(500)  # "labels" that name each point: where it came from
    r0 = np.linalg.norm(pts, axis=1)
    cos0 = np.sum(pts * nrm, axis=1) / r0
    for seed in range(10):
        a = S.AugmentParams(dropout_p=1.0 if seed % 2 else 0.0, jitter_sigma=0.0)
        p2, n2, l2 = S.augment(pts, nrm, idx, np.random.default_rng(seed), a)
        assert len(p2) == len(n2) == len(l2) == (400 if seed % 2 else 500)  # ratio 0.2 dropped
        # rotations and flips keep lengths and the point-normal angle, the scale multiplies every
        # radius by one factor: so each point carries the label of the point it came from
        ratio = np.linalg.norm(p2, axis=1) / r0[l2]
        assert np.ptp(ratio) < 1e-9 and 0.9 <= ratio[0] <= 1.1
        assert np.allclose(np.sum(p2 * n2, axis=1) / np.linalg.norm(p2, axis=1), cos0[l2], atol=1e-9)
        assert np.allclose(np.linalg.norm(n2, axis=1), 1.0)
    # jitter is clipped
    p3, _, _ = S.augment(pts, nrm, idx, np.random.default_rng(2), S.AugmentParams(
        dropout_p=0, rotate_z_p=0, rotate_xy_p=0, scale=(1, 1), flip_p=0, jitter_sigma=0.05, jitter_clip=0.02))
    d = np.abs(p3 - pts)
    assert d.max() <= 0.02 + 1e-12 and (d > 0.019).any()


def test_augmentation_is_seeded_and_rotations_follow_pointcept():
    pts = np.random.default_rng(0).normal(size=(50, 3))
    nrm = np.tile([0.0, 0.0, 1.0], (50, 1))
    lab = np.zeros(50, np.int64)
    a = S.AugmentParams()
    one = S.augment(pts, nrm, lab, np.random.default_rng(7), a)
    two = S.augment(pts, nrm, lab, np.random.default_rng(7), a)
    assert all(np.array_equal(x, y) for x, y in zip(one, two))
    # z-normals are changed only by the small x/y rotations: at most 1/64 pi each
    tilts = []
    for s in range(40):
        _, n2, _ = S.augment(pts, nrm, lab, np.random.default_rng(s), replace(a, dropout_p=0))
        tilts.append(np.degrees(np.arccos(np.clip(n2[0, 2], -1, 1))))
    assert max(tilts) <= np.degrees(np.hypot(np.pi / 64, np.pi / 64)) + 1e-9 and max(tilts) > 0.5
    with pytest.raises(SynVAInputError, match="scale"):
        S.AugmentParams(scale=(1.1, 0.9))
    with pytest.raises(SynVAInputError, match="points and normals"):
        S.augment(pts[:, :2], nrm, lab, np.random.default_rng(0))


def test_grid_sample_train_and_test_modes_against_brute_force():
    rng = np.random.default_rng(3)
    pts = rng.integers(0, 6, (300, 3)) * 0.01 + rng.uniform(0, 0.004, (300, 3))  # several points per voxel
    voxel = 0.01
    key = [tuple(k) for k in np.floor((pts - pts.min(0)) / voxel).astype(int)]
    voxels = {}
    for i, k in enumerate(key):
        voxels.setdefault(k, []).append(i)
    keep = S.grid_sample(pts, voxel, rng=np.random.default_rng(0), mode="train")
    assert len(keep) == len(voxels) and len({key[i] for i in keep}) == len(voxels)
    frags = S.grid_sample(pts, voxel, mode="test")
    assert len(frags) == max(map(len, voxels.values()))
    assert all(len(f) == len(voxels) and len({key[i] for i in f}) == len(voxels) for f in frags)
    assert set(np.concatenate(frags)) == set(range(len(pts)))  # together they cover every point
    again = S.grid_sample(pts, voxel, rng=np.random.default_rng(0), mode="train")
    assert np.array_equal(keep, again)
    with pytest.raises(SynVAInputError, match="rng"):
        S.grid_sample(pts, voxel, mode="train")
    with pytest.raises(SynVAInputError, match="mode"):
        S.grid_sample(pts, voxel, mode="val")


# ---- training ----------------------------------------------------------------------------------

def test_training_learns_and_repeats_bit_for_bit(clouds, trained):
    model, hist = trained
    assert len(hist["loss"]) == FAST.epochs and hist["best_epoch"] == FAST.epochs - 1  # no val: the last
    assert hist["loss"][-1] < 0.8 * hist["loss"][0]
    assert hist["class_frequency"][2] < hist["class_frequency"][1] < hist["class_frequency"][0]
    m2, again = S.train(clouds[0], FAST, progress=False)
    assert again["loss"] == hist["loss"]  # same seed, same threads: the same run
    assert all(torch.equal(a, b) for a, b in zip(model.state_dict().values(), m2.state_dict().values()))
    _, other = S.train(clouds[0], replace(FAST, seed=4), progress=False)
    assert other["loss"] != hist["loss"]


def test_validation_keeps_the_best_epoch_and_finetuning_starts_from_init(clouds, trained):
    model, _ = trained
    tr, va = clouds
    p = replace(FAST, epochs=3, lr=1e-6)  # a tiny learning rate: fine-tuning stays near its start
    ft, hist = S.train(tr, p, val=va, init=model, progress=False)
    assert len(hist["val_miou"]) == 3 and hist["val_miou"][hist["best_epoch"]] == max(hist["val_miou"])
    start = {k: v for k, v in model.state_dict().items() if v.dtype.is_floating_point and "running" not in k}
    drift = max(float((ft.state_dict()[k] - v).abs().max()) for k, v in start.items())
    scratch, _ = S.train(tr, p, progress=False)
    far = max(float((scratch.state_dict()[k] - v).abs().max()) for k, v in start.items())
    assert drift < 1e-3 < far
    with pytest.raises(SynVAInputError, match="init"):
        S.train(tr, replace(p, width=8), init=model, progress=False)


def test_evaluate_predict_and_checkpoint(root, clouds, trained, tmp_path):
    model, _ = trained
    test = clouds[1]
    rep = S.evaluate(model, test)
    assert rep["samples"] == 2 and 0 <= rep["allacc"] <= 1 and 0 <= rep["miou"] <= 1
    assert sum(map(sum, rep["confusion"])) == sum(len(c.points) for c in test)  # every point, full resolution
    assert S.evaluate(model, root, split="test")["confusion"] == rep["confusion"]  # folder or clouds, same
    c = test[0]
    pred = S.predict(model, c.points, c.normals)
    prob = S.predict(model, c.points, c.normals, proba=True)
    assert pred.shape == (len(c.points),) and np.array_equal(prob.argmax(1), pred)
    assert np.allclose(prob.sum(1), 1.0)
    path = S.save_model(model, tmp_path / "m.pt")
    back = S.load_model(path)
    assert np.array_equal(S.predict(back, c.points, c.normals), pred)
    assert back.synva_params == FAST
    (tmp_path / "bad.pt").write_bytes(b"not a model")
    with pytest.raises(Exception):
        S.load_model(tmp_path / "bad.pt")
    with pytest.raises(SynVAInputError, match="does not exist"):
        S.load_model(tmp_path / "missing.pt")


def test_bad_parameters(clouds):
    with pytest.raises(SynVAInputError, match="epochs"):
        S.TrainParams(epochs=0)
    with pytest.raises(SynVAInputError, match="k must"):
        S.TrainParams(k=1)
    with pytest.raises(SynVAInputError, match="both be 0"):
        S.TrainParams(ce_weight=0, lovasz_weight=0)
    with pytest.raises(SynVAInputError, match="params"):
        S.train(clouds[0], params={"epochs": 1}, progress=False)
    with pytest.raises(SynVAInputError, match="data"):
        S.train([], FAST, progress=False)


# ---- split and protocol ------------------------------------------------------------------------

def _fake_clouds(n, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        lab = (rng.random(100) < rng.uniform(0.05, 0.5)).astype(np.int64)
        out.append(Cloud(f"c{i:02d}", np.zeros((100, 3), np.float32), np.zeros((100, 3), np.float32), lab))
    return out


def test_stratified_split_prefixes_are_stratified():
    cl = _fake_clouds(40)
    sp = S.stratified_split(cl, test=0.25, bins=4, seed=0)
    assert len(sp["test"]) == 10 and len(sp["train"]) == 30 and not set(sp["test"]) & set(sp["train"])
    strata = sp["strata"]
    assert sorted(np.bincount([strata[i] for i in sp["test"]]).tolist()) == [2, 2, 3, 3]  # rounding per stratum
    # every prefix of the training order holds the strata within one of each other
    for k in range(4, 31):
        counts = np.bincount([strata[i] for i in sp["train"][:k]], minlength=4)
        assert counts.max() - counts.min() <= 1
    assert S.stratified_split(cl, seed=0) == sp and S.stratified_split(cl, seed=1) != sp
    assert S.fraction(sp["train"], 0.1) == sp["train"][:3]
    tr, va = S.holdout(S.fraction(sp["train"], 0.5), 0.1)
    assert len(va) == 2 and tr + va == sp["train"][:15]


def test_recorded_intra_split_matches_the_real_cases(realdata, tmp_path):
    from data_fetch import convert

    doc = json.loads(SPLIT_FILE.read_text())
    assert len(doc["train"]) == 60 and len(doc["test"]) == 20 and not set(doc["train"]) & set(doc["test"])
    convert("intra", realdata / "intra", tmp_path, progress=False)
    cl = S.load_clouds(tmp_path)
    again = S.stratified_split(cl, test=doc["test_fraction"], bins=4, seed=doc["seed"])
    assert again["train"] == doc["train"] and again["test"] == doc["test"]


def test_protocol_runs_resumes_and_summarises(root, tmp_path):
    """Two real fractions, one seed, on P1 samples standing in for the real cases: 5 runs."""
    ids = sorted(S.load_clouds(root, split="train")[i].id for i in range(4))
    test_ids = json.loads((root / "split.json").read_text())["test"]
    tiny = replace(FAST, epochs=2)
    pp = P.ProtocolParams(fractions=(0.5, 1.0), seeds=(0,), real=tiny, pretrain=tiny, workers=1)
    split = {"train": ids, "test": test_ids}
    runs = P.run_protocol(root, split, {"p1": root}, tmp_path / "proto", pp, progress=False)
    assert list(runs.name) == ["synthetic_p1_s0", "real_050_s0", "real_100_s0", "finetune_p1_050_s0",
                               "finetune_p1_100_s0"]
    assert runs.n_train.tolist()[1:] == [2 - 1, 4 - 1, 1, 3] and (runs.test_cases == 2).all()
    assert (tmp_path / "proto" / "models" / "synthetic_p1_s0.pt").is_file()
    stamp = (tmp_path / "proto" / "runs" / "real_050_s0.json").stat().st_mtime_ns
    again = P.run_protocol(root, split, {"p1": root}, tmp_path / "proto", pp, progress=False)
    assert again.equals(runs) and (tmp_path / "proto" / "runs" / "real_050_s0.json").stat().st_mtime_ns == stamp
    table = P.summarise(runs)
    assert table.config.tolist() == ["50 % real data", "100 % real data", "Synthetic pretraining + 50 % real data",
                                     "Synthetic pretraining + 100 % real data", "100 % synthetic data"]
    assert np.allclose(table.miou, 100 * runs.set_index("config").loc[table.config, "miou"].to_numpy())
    with pytest.raises(SynVAInputError, match="both train and test"):
        P.run_protocol(root, {"train": ids, "test": ids[:1]}, {"p1": root}, tmp_path / "x", pp, progress=False)
    with pytest.raises(SynVAInputError, match="'p1'"):
        P.run_protocol(root, split, {}, tmp_path / "x", pp, progress=False)


def test_protocol_on_dataset_subsets_runs_only_the_selected_configurations(root, tmp_path):
    """The scaling curve's use: sources that are id subsets of one dataset, no real-only runs."""
    sp = json.loads((root / "split.json").read_text())
    tiny = replace(FAST, epochs=1)
    pp = P.ProtocolParams(fractions=(1.0,), extra_fractions=(1.0,), seeds=(0,), real=tiny,
                          pretrain=replace(FAST, steps=3), workers=1)
    syn = {"p1": {"root": root, "train": sp["train"][:2], "val": sp["test"]},
           "p1_4": {"root": root, "train": sp["train"][:4], "val": sp["test"]}}
    split = {"train": sp["train"], "test": sp["test"]}
    runs = P.run_protocol(root, split, syn, tmp_path / "proto", pp, select=lambda j: j["kind"] == "finetune",
                          progress=False)
    assert list(runs.name) == ["synthetic_p1_s0", "synthetic_p1_4_s0", "finetune_p1_100_s0", "finetune_p1_4_100_s0"]
    assert runs.n_train.tolist()[:2] == [2, 4] and runs.steps.tolist()[:2] == [3, 3]
    assert runs.epochs.tolist()[:2] == [3, 2]  # 1 and 2 steps per epoch
    with pytest.raises(SynVAInputError, match="subset"):
        P.run_protocol(root, split, {"p1": {"root": root, "train": []}}, tmp_path / "x", pp, progress=False)


def test_protocol_lists_the_papers_eleven_configurations():
    pp = P.ProtocolParams(seeds=(0,))
    names = {P.label(j["kind"], j["source"], j["fraction"]) for j in P.jobs(pp)}
    assert len(names) == 11 and "Synthetic pretraining + 10 % real data" in names and "100 % synthetic data" in names
    assert len(P.jobs(P.ProtocolParams(seeds=(0, 1, 2)))) == 33
    extra = P.jobs(pp, ("p1", "tree"))
    assert {j["name"] for j in extra} - {j["name"] for j in P.jobs(pp)} == {"synthetic_tree_s0",
                                                                           "finetune_tree_010_s0"}


def test_synthetic_validation_is_an_evenly_spaced_bounded_subset():
    items = list(range(30))
    sub = P.evenly_spaced(items, 16)
    assert len(sub) == 16 and sub[0] == 0 and sub[-1] == 29 and sub == sorted(set(sub))
    assert max(np.diff(sub)) - min(np.diff(sub)) <= 1  # evenly spaced up to rounding
    assert P.evenly_spaced(items[:5], 16) == items[:5] and P.evenly_spaced(items, None) == items
    assert P.evenly_spaced(items, 1) == [0]
    with pytest.raises(SynVAInputError, match="synthetic_val_max"):
        P.ProtocolParams(synthetic_val_max=0)


# ---- the Pointcept route -----------------------------------------------------------------------

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "pointcept" / "synva_ptv3.py"
_VALID_ASSETS = ("coord", "color", "normal", "strength", "segment", "instance", "pose")


def _read_like_pointcept(scene: Path) -> dict:
    """What Pointcept's DefaultDataset does with one scene folder: load every ``<asset>.npy`` of its
    valid assets, coordinates and normals as float32, the segment flattened to int32."""
    d = {p.stem: np.load(p) for p in scene.glob("*.npy") if p.stem in _VALID_ASSETS}
    return {"coord": d["coord"].astype(np.float32), "normal": d["normal"].astype(np.float32),
            "segment": d["segment"].reshape([-1]).astype(np.int32)}


def test_pointcept_export_of_real_cases_with_the_recorded_split(realdata, tmp_path):
    from data_fetch import convert

    doc = json.loads(SPLIT_FILE.read_text())
    convert("intra", realdata / "intra", tmp_path / "real", progress=False)
    cut = {"train": doc["train"][:4], "val": doc["train"][4:6], "test": doc["test"][:3]}
    s = D.export_pointcept(tmp_path / "real", tmp_path / "pc", split=cut, progress=False)
    assert (s["train"], s["val"], s["test"]) == (4, 2, 3)
    for part, ids in cut.items():
        assert sorted(p.name for p in (tmp_path / "pc" / part).iterdir()) == sorted(ids)
        for i in ids:
            got = _read_like_pointcept(tmp_path / "pc" / part / i)
            c = S.load_clouds(tmp_path / "real", [i])[0]
            assert np.array_equal(got["coord"], c.points) and np.array_equal(got["normal"], c.normals)
            assert np.array_equal(got["segment"], c.labels) and got["coord"].shape == (len(got["segment"]), 3)
    with pytest.raises(SynVAInputError, match="more than one part"):
        D.export_pointcept(tmp_path / "real", tmp_path / "pc2", split={"train": cut["train"], "test": cut["train"]},
                           progress=False)
    assert not (tmp_path / "pc2").exists()


def test_pointcept_config_is_the_papers_and_ours():
    import runpy

    cfg = runpy.run_path(str(CONFIG))
    m, data = cfg["model"], cfg["data"]
    assert m["backbone"]["in_channels"] == 6 and m["num_classes"] == 3 == data["num_classes"]
    assert tuple(data["names"]) == S.CLASS_NAMES
    assert [c["type"] for c in m["criteria"]] == ["CrossEntropyLoss", "LovaszLoss"]
    assert all(c["loss_weight"] == 1.0 and c["ignore_index"] == -1 for c in m["criteria"])
    tp, ap = S.TrainParams(), S.AugmentParams()
    t = {d["type"] + d.get("axis", ""): d for d in data["train"]["transform"]}
    assert t["GridSample"]["grid_size"] == tp.voxel == 0.01
    assert (t["RandomDropout"]["dropout_ratio"], t["RandomDropout"]["dropout_application_ratio"]) == \
        (ap.dropout_ratio, ap.dropout_p)
    assert (t["RandomRotatez"]["angle"], t["RandomRotatez"]["p"]) == ([-ap.rotate_z, ap.rotate_z], ap.rotate_z_p)
    for ax in "xy":
        assert (t["RandomRotate" + ax]["angle"], t["RandomRotate" + ax]["p"]) == ([-ap.rotate_xy, ap.rotate_xy],
                                                                               ap.rotate_xy_p)
    assert tuple(t["RandomScale"]["scale"]) == ap.scale and t["RandomFlip"]["p"] == ap.flip_p
    assert (t["RandomJitter"]["sigma"], t["RandomJitter"]["clip"]) == (ap.jitter_sigma, ap.jitter_clip)
    sch = cfg["scheduler"]
    assert sch["type"] == "OneCycleLR" and sch["anneal_strategy"] == "cos"
    assert (sch["pct_start"], sch["div_factor"], sch["final_div_factor"]) == (tp.pct_start, tp.div_factor,
                                                                             tp.final_div_factor)
    assert cfg["optimizer"]["weight_decay"] == tp.weight_decay and cfg["clip_grad"] == tp.grad_clip
    assert cfg["data"]["train"]["transform"][-1]["feat_keys"] == ("coord", "normal")


def test_cli_protocol_and_eval(root, tmp_path, capsys):
    """`synva segment protocol` runs the eleven configurations (one seed, one epoch) and `eval` reads a split file."""
    import pandas as pd

    from synva_lite.cli import main

    sp = json.loads((root / "split.json").read_text())
    f = tmp_path / "split.json"
    f.write_text(json.dumps({"train": sp["train"], "test": sp["test"]}))
    out = tmp_path / "proto"
    assert main(["segment", "protocol", str(root), "--synthetic", str(root), "--split", str(f), "--out", str(out),
                 "--seeds", "1", "--real-epochs", "1", "--pretrain-epochs", "1", "--workers", "1"]) == 0
    table = pd.read_csv(out / "summary.csv")
    assert len(table) == 11 and (table.seeds == 1).all() and table.miou.between(0, 100).all()
    assert "| 100 % synthetic data |" in capsys.readouterr().out
    assert main(["segment", "eval", str(out / "models" / "synthetic_p1_s0.pt"), str(root), "--split-file", str(f)]) == 0
    printed = capsys.readouterr().out
    rep = json.loads(printed[printed.index("{"):])
    assert rep["samples"] == 2 and set(rep["iou"]) == set(S.CLASS_NAMES)
    assert main(["segment", "protocol", str(root), "--synthetic", str(tmp_path / "none"), "--out", str(out)]) == 2


def test_predict_surface_is_the_samples_prediction_in_any_units_and_winding(root, trained):
    """A sample's mesh scaled to millimetres and moved, or with its winding reversed, gets the labels
    that ``predict`` gives its stored (normalised) point cloud."""
    import trimesh

    from synva_lite.sample import load_sample

    model, _ = trained
    from synva_lite.dataset.folders import sample_folders

    s = load_sample(sorted(sample_folders(root).values())[0])
    v, f = np.asarray(s.mesh.vertices), np.asarray(s.mesh.faces)
    nrm = np.asarray(trimesh.Trimesh(v, f, process=False).vertex_normals)
    ref = S.predict(model, v, nrm)
    mm = 7.5 * v + np.array([120.0, -40.0, 3.0])
    got = S.predict_surface(model, mm, f)
    assert got.shape == (len(v),) and (got == ref).mean() > 0.995
    assert np.array_equal(S.predict_surface(model, mm, f[:, ::-1]), got)  # normals oriented outward either way
    with pytest.raises(SynVAInputError, match="faces"):
        S.predict_surface(model, mm, f + len(v))


def test_cli_segment_predict_writes_labels_and_a_coloured_ply(root, trained, tmp_path, capsys):
    from synva_lite.cli import main
    from synva_lite.io import read_ply
    from synva_lite.palette import label_rgb

    model, _ = trained
    ck = S.save_model(model, tmp_path / "m.pt")
    from synva_lite.dataset.folders import sample_folders

    mesh = Path(sorted(sample_folders(root).values())[0]) / "mesh.ply"
    out = tmp_path / "pred.ply"
    assert main(["segment", "predict", str(mesh), "--model", str(ck), "--out", str(out)]) == 0
    assert "vertices labeled" in capsys.readouterr().out
    lab = np.load(tmp_path / "pred_labels.npy")
    rec = read_ply(out)
    assert lab.dtype == np.int8 and len(lab) == len(rec["vertex"]["x"])
    assert np.array_equal(rec["vertex"]["label"], lab)
    rgb = np.stack([rec["vertex"][c] for c in ("red", "green", "blue")], 1)
    assert np.array_equal(rgb, label_rgb(lab))
    before = out.read_bytes()
    assert main(["segment", "predict", str(mesh), "--model", str(ck), "--out", str(out)]) == 2  # no overwrite
    assert out.read_bytes() == before
    assert main(["segment", "predict", str(mesh), "--model", str(ck), "--out", str(tmp_path / "x.obj")]) == 2


def test_training_by_steps(clouds, trained):
    """``steps`` trains exactly that many steps; the whole epochs' count gives the epochs' run."""
    model, hist = trained
    per_epoch = int(np.ceil(len(clouds[0]) / FAST.batch_size))
    same, h = S.train(clouds[0], replace(FAST, epochs=1, steps=FAST.epochs * per_epoch), progress=False)
    assert h["steps"] == hist["steps"] and h["loss"] == hist["loss"]
    assert all(torch.equal(a, b) for a, b in zip(model.state_dict().values(), same.state_dict().values()))
    part, h = S.train(clouds[0], replace(FAST, steps=per_epoch + 1), progress=False)
    assert h["steps"] == per_epoch + 1 and len(h["loss"]) == 2 and h["best_epoch"] == 1
    with pytest.raises(SynVAInputError, match="steps"):
        S.TrainParams(steps=-1)
