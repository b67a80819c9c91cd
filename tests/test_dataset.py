"""Datasets: same files whatever the workers or scheduler, resume after a kill, validation, consumers."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from synva_lite import SynVAInputError
from synva_lite import dataset as D
from synva_lite.morphology import PARAMETERS
from synva_lite.sample import load_sample, read_point_cloud

N, SEED, HEALTHY = 12, 1, 0.2


@pytest.fixture(scope="module")
def ref(tmp_path_factory):
    root = tmp_path_factory.mktemp("ref") / "ds"
    D.generate(root, N, seed=SEED, workers=1, healthy_fraction=HEALTHY, progress=False)
    return root


def test_index_card_and_plan(ref):
    df = D.read_index(ref)
    assert list(df["id"]) == [f"sample_{i:06d}" for i in range(N)]
    assert set(PARAMETERS) <= set(df.columns)
    assert df["seed"].nunique() == N  # one stream per index
    assert 0 < int(df["healthy"].sum()) < N  # both kinds present for this seed
    ok = df[df.status == "ok"]
    # the index agrees with the sample folders themselves (another source than the records)
    for _, row in ok.iterrows():
        folder = ref / "samples" / row["id"]
        assert json.loads((folder / "meta.json").read_text())["seed"] == row["seed"]
        assert bool(row["healthy"]) == (not (np.load(folder / "labels.npy") == 1).any())
    an = ok[~ok.healthy]
    assert an[list(PARAMETERS)].notna().all().all()
    assert ok[ok.healthy][list(PARAMETERS)].isna().all().all()
    assert (an.V_A <= an.V_CH * (1 + 1e-9)).all()
    card = json.loads((ref / "dataset.json").read_text())
    assert card["complete"] and card["n"] == N
    assert card["counts"]["ok"] + card["counts"]["failed"] == N
    assert card["counts"]["bifurcation"] + card["counts"]["curvature"] == card["counts"]["aneurysm"]
    assert card["morphology_summary"]["D_max"]["count"] == len(an)
    stored = [json.loads((ref / "samples" / i / "morphology.json").read_text())["physical"]["D_max"] for i in an.id]
    assert card["morphology_summary"]["D_max"]["median"] == pytest.approx(float(np.median(stored)))
    # the index holds physical values, the sample folder both
    s = load_sample(ref / "samples" / an.iloc[0]["id"])
    assert an.iloc[0]["D_max"] == pytest.approx(s.morphology["physical"]["D_max"])


def test_same_files_with_two_workers_and_dask(ref, tmp_path):
    want = D.content_digest(ref)
    assert len(want) == N
    D.generate(tmp_path / "w2", N, seed=SEED, workers=2, healthy_fraction=HEALTHY, progress=False)
    assert D.content_digest(tmp_path / "w2") == want
    pytest.importorskip("distributed")
    D.generate(tmp_path / "dask", N, seed=SEED, workers=2, scheduler="local", healthy_fraction=HEALTHY,
               progress=False)
    assert D.content_digest(tmp_path / "dask") == want


def test_digest_sees_a_changed_sample(ref, tmp_path):
    other = tmp_path / "other"
    D.generate(other, 2, seed=SEED + 1, workers=1, progress=False)
    assert D.content_digest(other)["sample_000000"] != D.content_digest(ref)["sample_000000"]


def test_kill_mid_run_then_resume(ref, tmp_path):
    root = tmp_path / "killed"
    cmd = [sys.executable, "-m", "synva_lite.cli", "generate", "--n", str(N), "--out", str(root), "--seed", str(SEED),
           "--workers", "2", "--healthy-fraction", str(HEALTHY)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    t0 = time.time()
    while time.time() - t0 < 120:
        if len(list((root / "records").glob("sample_*.json"))) >= 3 if (root / "records").is_dir() else False:
            break
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    before = {p.name: p.stat().st_mtime_ns for p in (root / "records").glob("sample_*.json")}
    assert 3 <= len(before) < N, "the run should have been killed part-way"
    assert not D.validate_dataset(root, progress=False)["ok"]
    D.generate(root, N, seed=SEED, workers=2, healthy_fraction=HEALTHY, progress=False)
    assert D.content_digest(root) == D.content_digest(ref)
    after = {p.name: p.stat().st_mtime_ns for p in (root / "records").glob("sample_*.json")}
    assert all(after[k] == t for k, t in before.items()), "a finished sample was generated twice"
    assert not [p for p in (root / "samples").iterdir() if p.name.startswith(".")]
    assert D.validate_dataset(root, progress=False)["ok"]


def test_corruption_found_by_validate_and_redone(ref, tmp_path):
    root = tmp_path / "ds"
    shutil.copytree(ref, root)
    ids = D.read_index(root).query("status == 'ok'")["id"].tolist()
    flipped, truncated, unrecorded = ids[0], ids[1], ids[2]
    p = root / "samples" / flipped / "mesh.ply"
    data = bytearray(p.read_bytes())
    data[-5] ^= 0xFF
    p.write_bytes(bytes(data))
    q = root / "samples" / truncated / "labels.npy"
    q.write_bytes(q.read_bytes()[:-10])
    (root / "records" / f"{unrecorded}.json").unlink()
    (root / "samples" / ".sample_000099.x.tmp").mkdir()
    rep = D.validate_dataset(root, progress=False)
    found = {p["id"] for p in rep["problems"]}
    assert {flipped, truncated, unrecorded, ".sample_000099.x.tmp"} <= found
    assert not rep["ok"]
    # the CLI exits non-zero on problems
    r = subprocess.run([sys.executable, "-m", "synva_lite.cli", "validate", str(root), "--quick"],
                       capture_output=True, text=True)
    assert r.returncode == 1 and flipped in r.stdout
    untouched = ids[3]
    m0 = (root / "records" / f"{untouched}.json").stat().st_mtime_ns
    D.generate(root, N, seed=SEED, healthy_fraction=HEALTHY, progress=False)
    assert D.validate_dataset(root, progress=False)["ok"]
    assert D.content_digest(root) == D.content_digest(ref)
    assert (root / "records" / f"{untouched}.json").stat().st_mtime_ns == m0


def test_failed_generation_is_a_row_not_a_gap(tmp_path, monkeypatch):
    from synva_lite import SynVAGenerationError
    from synva_lite.procedural import assemble

    real = assemble.generate_sample
    bad_seed = D.sample_plan(3, 1, 0.0)["seed"]

    def flaky(seed, **kw):
        if seed == bad_seed:
            raise SynVAGenerationError("no valid sample after the retries (test)")
        return real(seed, **kw)

    monkeypatch.setattr(assemble, "generate_sample", flaky)
    root = tmp_path / "ds"
    card = D.generate(root, 3, seed=3, progress=False)
    df = D.read_index(root)
    assert list(df.status) == ["ok", "failed", "ok"]
    assert "test" in df.error.iloc[1] and not isinstance(df.error.iloc[0], str)
    assert not (root / "samples" / "sample_000001").exists()
    assert card["counts"]["failed"] == 1 and card["failure_rate"] == pytest.approx(1 / 3)
    rep = D.validate_dataset(root, progress=False)
    assert rep["ok"] and rep["failed_generation"] == 1
    m0 = (root / "records" / "sample_000001.json").stat().st_mtime_ns
    D.generate(root, 3, seed=3, progress=False)  # a failed index is final, not retried on resume
    assert (root / "records" / "sample_000001.json").stat().st_mtime_ns == m0


def test_split(ref):
    a = D.split(ref, test=3, seed=0, write=False)
    b = D.split(ref, test=3, seed=0, write=False)
    c = D.split(ref, test=3, seed=1, write=False)
    ok = set(D.read_index(ref).query("status == 'ok'")["id"])
    assert a == b and a != c
    assert len(a["test"]) == 3 and not set(a["test"]) & set(a["train"])
    assert set(a["test"]) | set(a["train"]) == ok
    assert len(D.split(ref, test=0.5, write=False)["test"]) == round(0.5 * len(ok))
    with pytest.raises(SynVAInputError, match="test"):
        D.split(ref, test=len(ok) + 1, write=False)
    with pytest.raises(SynVAInputError, match="test"):
        D.split(ref, test=1.5, write=False)


def test_torch_dataset_with_dataloader(ref, tmp_path):
    torch = pytest.importorskip("torch")
    from torch.utils.data import DataLoader

    root = tmp_path / "ds"
    shutil.copytree(ref, root)
    D.split(root, test=3, seed=0)
    ds = D.SynVADataset(root, split="train", n_points=512, with_morphology=True)
    assert len(ds) == len(D.read_index(root)) - 3
    item = ds[0]
    assert item["points"].shape == (512, 3) and item["points"].dtype == torch.float32
    assert item["labels"].dtype == torch.int64 and set(item["labels"].tolist()) <= {0, 1, 2}
    # the sampled points are vertices of the sample, with their own labels
    pts, _, lab = read_point_cloud(root / "samples" / item["id"])
    d2 = ((item["points"].double().numpy()[:, None] - pts[None]) ** 2).sum(-1)
    nearest = d2.argmin(1)
    assert d2.min(1).max() < 1e-10
    assert np.array_equal(lab[nearest], item["labels"].numpy())
    assert torch.equal(ds[0]["points"], item["points"])  # same draw until the epoch changes
    ds.set_epoch(1)
    assert not torch.equal(ds[0]["points"], item["points"])
    loader = DataLoader(ds, batch_size=4, num_workers=2, collate_fn=D.collate)
    batches = list(loader)
    assert sum(len(b["id"]) for b in batches) == len(ds)
    assert batches[0]["points"].shape == (4, 512, 3)
    assert batches[0]["morphology"].shape == (4, len(PARAMETERS))
    full = D.SynVADataset(root, with_mesh=True)
    it = full[0]
    assert len(it["points"]) == len(it["vertices"]) and it["faces"].shape[1] == 3
    with pytest.raises(SynVAInputError, match="split"):
        D.SynVADataset(root, split="val")
    with pytest.raises(IndexError):
        full[len(full)]


def test_pointcept_export(ref, tmp_path):
    D.split(ref, test=2, seed=0)
    out = tmp_path / "pc"
    s = D.export_pointcept(ref, out, progress=False)
    assert s["train"] + s["test"] == len(D.read_index(ref).query("status == 'ok'"))
    sid = sorted(os.listdir(out / "test"))[0]
    coord = np.load(out / "test" / sid / "coord.npy")
    seg = np.load(out / "test" / sid / "segment.npy")
    assert coord.dtype == np.float32 and seg.dtype == np.int32 and coord.shape == (len(seg), 3)
    assert np.array_equal(seg, np.load(ref / "samples" / sid / "labels.npy"))
    assert np.load(out / "test" / sid / "normal.npy").shape == coord.shape
    assert sum(s["class_counts"]) == s["points"]
    with pytest.raises(SynVAInputError, match="already exists"):
        D.export_pointcept(ref, out, progress=False)
    (ref / "split.json").unlink()


def test_bad_arguments(ref, tmp_path):
    with pytest.raises(SynVAInputError, match="n must"):
        D.generate(tmp_path / "a", 0)
    with pytest.raises(SynVAInputError, match="workers"):
        D.generate(tmp_path / "a", 2, workers=0)
    with pytest.raises(SynVAInputError, match="healthy_fraction"):
        D.generate(tmp_path / "a", 2, healthy_fraction=1.5)
    with pytest.raises(SynVAInputError, match="verify"):
        D.generate(tmp_path / "a", 2, verify="md5")
    with pytest.raises(SynVAInputError, match="different seed"):
        D.generate(ref, N, seed=SEED + 1, healthy_fraction=HEALTHY, progress=False)
    with pytest.raises(SynVAInputError, match="index.parquet"):
        D.read_index(tmp_path)
    with pytest.raises(SynVAInputError, match="dataset.json"):
        D.validate_dataset(tmp_path / "nothing", progress=False)
    r = subprocess.run([sys.executable, "-m", "synva_lite.cli", "generate", "--n", "2", "--out", str(tmp_path / "b"),
                        "--params", str(tmp_path / "missing.json")], capture_output=True, text=True)
    assert r.returncode == 2 and "--params" in r.stderr
    assert not Path(tmp_path / "b").exists()
    # worker processes cannot start from a program read on stdin: a clear error, nothing written
    prog = f"import synva_lite.dataset as D\nD.generate({str(tmp_path / 'c')!r}, 2, workers=2, progress=False)\n"
    r = subprocess.run([sys.executable, "-"], input=prog, capture_output=True, text=True)
    assert r.returncode != 0 and "workers=1" in r.stderr
    assert not Path(tmp_path / "c").exists()
