"""Segmentation speed on one core: the data path, a training step, an epoch, prediction, and the two
hand-written pieces against their naive baselines.

    python benchmarks/bench_segmentation.py [--real IntrA_FOLDER]   # default: the data root's IntrA

Per stage: loading the clouds, one training view (centre, Pointcept augmentation, grid sampling,
2048 points), a training step (batch 4, forward + backward + AdamW) on 1 and 2 threads, an epoch
over the real training cases (points per second), prediction of a whole real cloud; then each
backbone's step and prediction times (a real test cloud, and a 10,000-point one), and the committed
fine-tuned model's metrics over every point against one subsampled view per cloud. Baselines:
grid sampling with a Python dict of voxels (against ``np.unique``) and the Lovász-softmax from its
definition (an integral over thresholds, O(P^2)) against the sorted form (O(P log P)).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from synva_lite import data  # noqa: E402
from synva_lite.checkpoint import n_parameters  # noqa: E402
from synva_lite import segmentation as S  # noqa: E402
from synva_lite.segmentation.losses import lovasz_reference  # noqa: E402
from synva_lite.segmentation.train import training_view  # noqa: E402


def naive_grid(points, voxel, rng):
    """One random point per voxel with a Python dict (the baseline of ``grid_sample``)."""
    cells = {}
    for i, k in enumerate(map(tuple, np.floor((points - points.min(0)) / voxel).astype(int))):
        cells.setdefault(k, []).append(i)
    return np.sort([v[rng.integers(len(v))] for v in cells.values()])


def clock(f, n=1):
    t = time.perf_counter()
    for _ in range(n):
        r = f()
    return (time.perf_counter() - t) / n, r


def step_seconds(model, p, train, rng, n) -> float:
    """Mean seconds of one training step (batch 4: forward, loss, backward, AdamW) after a warm-up."""
    opt = torch.optim.AdamW(model.parameters(), lr=1e-3)
    loss = S.SegLoss()
    views = [training_view(c, p, rng) for c in train[:4]]
    x, y = torch.stack([v[0] for v in views]), torch.stack([v[1] for v in views])

    def step():
        opt.zero_grad()
        loss(model(x), y).backward()
        opt.step()

    step()
    return clock(step, n)[0]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--real", default=None, help="IntrA folder (default: the data root's, synva fetch intra)")
    a = ap.parse_args()
    if a.real is None and data.available("intra"):
        a.real = str(data.locate("intra"))
    torch.set_num_threads(1)
    work = Path(tempfile.mkdtemp(prefix="bench_seg_"))
    if a.real and Path(a.real).is_dir():
        from data_fetch import convert

        dt, _ = clock(lambda: convert("intra", a.real, work / "real", progress=False))
        print(f"convert the IntrA annotated cases: {dt:.1f} s")
        split = json.loads((ROOT / "data_fetch" / "splits" / "intra_annotated.json").read_text())
        dt, clouds = clock(lambda: S.load_clouds(work / "real"))
        byid = {c.id: c for c in clouds}
        train = [byid[i] for i in split["train"]]
        test = [byid[i] for i in split["test"]]
    else:
        from synva_lite import dataset as D

        D.generate(work / "p1", 24, seed=0, progress=False)
        dt, clouds = clock(lambda: S.load_clouds(work / "p1"))
        train, test = clouds[:18], clouds[18:]
    print(f"load {len(clouds)} clouds: {dt:.2f} s ({np.median([len(c.points) for c in clouds]):.0f} points median)")

    p = S.TrainParams(threads=1)
    rng = np.random.default_rng(0)
    dt, _ = clock(lambda: [training_view(c, p, rng) for c in train], 3)
    print(f"training view (centre, augment, grid sample, {p.n_points} points): {1e3 * dt / len(train):.2f} ms per cloud")
    big = np.concatenate([c.points for c in clouds])
    t_ours, _ = clock(lambda: S.grid_sample(big, 0.01, rng=np.random.default_rng(0)), 3)
    t_naive, _ = clock(lambda: naive_grid(big, 0.01, np.random.default_rng(0)))
    print(f"grid sampling {len(big):,} points: {1e3 * t_ours:.1f} ms (python dict: {1e3 * t_naive:.0f} ms, "
          f"x{t_naive / t_ours:.0f})")

    for n in (1024, 4096):
        g = np.random.default_rng(1)
        pr = torch.softmax(torch.tensor(g.normal(size=(n, 3))), 1)
        lab = torch.tensor(g.integers(0, 3, n))
        t_ours, v = clock(lambda: float(S.lovasz_softmax(pr, lab)), 5)
        t_naive, w = clock(lambda: lovasz_reference(pr.numpy(), lab.numpy()))
        print(f"Lovász-softmax, {n} points: {1e3 * t_ours:.2f} ms (definition: {1e3 * t_naive:.0f} ms, "
              f"x{t_naive / t_ours:.0f}; equal to {abs(v - w):.1e})")

    for threads in (1, 2):
        torch.set_num_threads(threads)
        model = S.build_model(p.backbone, k=p.k, width=p.width)
        dt = step_seconds(model, p, train, rng, 5)
        print(f"training step, batch 4 x {p.n_points}, {threads} thread(s): {dt:.3f} s "
              f"({4 * p.n_points / dt:,.0f} points/s)")
    torch.set_num_threads(1)
    print(f"{p.backbone}: {n_parameters(model):,} parameters")
    t = time.perf_counter()
    model, hist = S.train(train, S.TrainParams(epochs=1, threads=1), progress=False)
    print(f"one epoch over {len(train)} clouds (1 thread): {time.perf_counter() - t:.1f} s, "
          f"{hist['points_per_second']:,.0f} training points/s")
    dt, _ = clock(lambda: [S.predict(model, c.points, c.normals) for c in test])
    n_pts = sum(len(c.points) for c in test)
    print(f"predict {len(test)} whole clouds: {1e3 * dt / len(test):.0f} ms per cloud ({n_pts / dt:,.0f} points/s)")
    backbones(train, test, rng)
    whole_against_subsampled(test)


def whole_against_subsampled(test):
    """The committed fine-tuned model on the real test cases: metrics over every point (what the
    tables report) against one grid-sampled, n_points view per cloud (what a training-time
    validation sees), and the time per cloud."""
    from dataclasses import replace

    ck = ROOT / "models" / "seg_p1_finetuned.pt"
    if not ck.is_file() or len(test) > 40:
        return
    model = S.load_model(ck)
    dt, rep = clock(lambda: S.evaluate(model, test))
    p = replace(model.synva_params, augment=None)
    g = np.random.default_rng(0)
    c = np.zeros((3, 3), np.int64)
    with torch.no_grad():
        for cl in test:
            x, y = training_view(cl, p, g)
            c += S.confusion(model(x[None]).argmax(1)[0].numpy(), y.numpy())
    sub = S.scores(c)
    print(f"\n{ck.name} on {len(test)} real test clouds: every point mIoU {100 * rep['miou']:.1f}, allAcc "
          f"{100 * rep['allacc']:.1f} ({1e3 * dt / len(test):.0f} ms per cloud); one {p.n_points}-point grid-sampled "
          f"view per cloud mIoU {100 * sub['miou']:.1f}, allAcc {100 * sub['allacc']:.1f} (difference "
          f"{100 * (rep['miou'] - sub['miou']):+.1f} mIoU points)")


def dense_cloud(cloud, n=10_000):
    """A cloud of ``n`` points: the real case's points, then jittered copies of them (a 10k-point
    scan's density, for timing only)."""
    g = np.random.default_rng(0)
    reps = int(np.ceil(n / len(cloud.points)))
    pts = np.concatenate([cloud.points] + [cloud.points + 0.002 * g.normal(size=cloud.points.shape)
                                           for _ in range(reps - 1)])[:n].astype(np.float32)
    nrm = np.concatenate([cloud.normals] * reps)[:n].astype(np.float32)
    return pts, nrm


def backbones(train, test, rng):
    """Each backbone at its table recipe: parameters, a training step, prediction per real cloud."""
    print("\nbackbones (1 thread; batch 4; the table's recipe of each):")
    big = max(test, key=lambda c: len(c.points))
    dense = dense_cloud(big)
    from synva_lite.segmentation.backbones import BACKBONES

    for name, n_points in (("edgeconv", 1024), ("dgcnn", 1024), ("pointnet2", 2048)):
        k, width = BACKBONES[name]
        p = S.TrainParams(backbone=name, threads=1, k=k, width=width, n_points=n_points)
        model = S.build_model(name, k=p.k, width=p.width)
        t_step = step_seconds(model, p, train, rng, 3)
        model.eval()
        model.synva_params = p
        t_pred, _ = clock(lambda: [S.predict(model, c.points, c.normals) for c in test])
        t_dense, _ = clock(lambda: S.predict(model, *dense), 3)
        print(f"  {name:10s} {n_parameters(model):>9,} parameters, {p.n_points} points: step {t_step:.3f} s; "
              f"predict {1e3 * t_pred / len(test):.0f} ms per real test cloud, "
              f"{1e3 * t_dense:.0f} ms for {len(dense[0]):,} points")


if __name__ == "__main__":
    main()
