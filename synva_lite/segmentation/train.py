"""Training, evaluation and prediction of the vertex-label segmentation (0 vessel, 1 aneurysm, 2 ostium).

The paper's downstream task at small scale: train on SynVA samples (a dataset folder), evaluate
per-class IoU on held-out samples (or converted real ones). Runs on CPU; seeded end to end (the
same seed and thread count give the same weights).
"""

from __future__ import annotations

import logging
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from .._optional import require
from ..errors import SynVAInputError, check_int, check_range

torch = require("torch")

log = logging.getLogger(__name__)
N_CLASSES = 3


@dataclass(frozen=True)
class TrainParams:
    """Settings of :func:`train` (defaults: about a minute for 20 samples on 2 cores).

    Attributes
    ----------
    epochs, batch_size, n_points : int
        Passes over the training split; samples per step; points drawn per sample per epoch.
    lr, weight_decay : float
        Adam settings (the learning rate decays by cosine annealing to 1 % of ``lr``).
    k, width : int
        EdgeConv neighbours and base channel width.
    class_weighting : bool
        Weight the cross entropy by inverse square-root class frequency (the ostium is about 1 % of
        the points).
    augment : bool
        A random rotation about each axis per sample and epoch (up to 180 degrees).
    seed : int
        Seeds the weights, the point draws, the order and the augmentation.
    threads : int
        torch CPU threads (the result depends on it only through floating-point summation order).
    """

    epochs: int = 30
    batch_size: int = 4
    n_points: int = 1024
    lr: float = 2e-3
    weight_decay: float = 1e-4
    k: int = 16
    width: int = 32
    class_weighting: bool = True
    augment: bool = True
    seed: int = 0
    threads: int = 2

    def __post_init__(self):
        check_int("epochs", self.epochs, lo=1)
        check_int("batch_size", self.batch_size, lo=1)
        check_int("n_points", self.n_points, lo=32)
        check_range("lr", self.lr, 0.0, 1.0, lo_open=True)
        check_range("weight_decay", self.weight_decay, 0.0, 1.0)
        check_int("k", self.k, lo=2, hi=64)
        check_int("width", self.width, lo=4, hi=512)
        check_int("seed", self.seed, lo=0)
        check_int("threads", self.threads, lo=1)


def _rotation(rng):
    a, b, c = rng.uniform(-np.pi, np.pi, 3)
    rx = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    ry = np.array([[np.cos(b), 0, np.sin(b)], [0, 1, 0], [-np.sin(b), 0, np.cos(b)]])
    rz = np.array([[np.cos(c), -np.sin(c), 0], [np.sin(c), np.cos(c), 0], [0, 0, 1]])
    return (rz @ ry @ rx).astype(np.float32)


def _features(points, normals):
    """(6, N) float32 tensor from (N, 3) points and normals."""
    return torch.from_numpy(np.concatenate([np.asarray(points, np.float32), np.asarray(normals, np.float32)], 1).T.copy())


def confusion(pred, target, n_classes: int = N_CLASSES) -> np.ndarray:
    """Confusion matrix ``C[true, predicted]``."""
    pred = np.asarray(pred).ravel()
    target = np.asarray(target).ravel()
    return np.bincount(target * n_classes + pred, minlength=n_classes ** 2).reshape(n_classes, n_classes)


def iou_from_confusion(c) -> np.ndarray:
    """Per-class IoU = TP / (TP + FP + FN) (NaN for a class absent from both)."""
    c = np.asarray(c, float)
    tp = np.diag(c)
    denom = c.sum(0) + c.sum(1) - tp
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(denom > 0, tp / denom, np.nan)


def train(root, params: TrainParams | None = None, *, split: str | None = "train", progress: bool = True):
    """Train a :class:`SegNet` on the samples of a dataset folder.

    Returns ``(model, history)``; ``history`` has the mean loss and the point accuracy per epoch,
    the class weights and the seconds per epoch.
    """
    from tqdm.auto import tqdm

    from ..dataset.torch_dataset import SynVADataset
    from .model import SegNet

    p = TrainParams() if params is None else params
    if not isinstance(p, TrainParams):
        raise SynVAInputError(f"params must be a TrainParams, got {type(p).__name__}")
    torch.set_num_threads(p.threads)
    torch.manual_seed(p.seed)
    if split is not None and not (Path(root) / "split.json").is_file():
        split = None  # no split yet: every sample trains
    ds = SynVADataset(root, split=split, n_points=p.n_points, seed=p.seed)
    if len(ds) == 0:
        raise SynVAInputError(f"root: no training samples in {root} (split {split!r})")
    model = SegNet(k=p.k, width=p.width, n_classes=N_CLASSES)
    counts = np.zeros(N_CLASSES)
    for i in range(len(ds)):
        counts += np.bincount(ds[i]["labels"].numpy(), minlength=N_CLASSES)
    freq = counts / counts.sum()
    w = 1.0 / np.sqrt(np.maximum(freq, 1e-6)) if p.class_weighting else np.ones(N_CLASSES)
    w = w / w.sum() * N_CLASSES
    loss_fn = torch.nn.CrossEntropyLoss(weight=torch.tensor(w, dtype=torch.float32))
    opt = torch.optim.Adam(model.parameters(), lr=p.lr, weight_decay=p.weight_decay)
    steps = p.epochs * int(np.ceil(len(ds) / p.batch_size))
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=steps, eta_min=0.01 * p.lr)
    rng = np.random.default_rng(p.seed)
    hist = {"loss": [], "accuracy": [], "seconds": [], "class_weights": w.tolist(), "class_frequency": freq.tolist()}
    bar = tqdm(range(p.epochs), desc="train", unit="epoch", disable=not progress)
    for epoch in bar:
        t0 = time.perf_counter()
        ds.set_epoch(epoch)
        model.train()
        order = rng.permutation(len(ds))
        losses, correct, total = [], 0, 0
        for b in range(0, len(ds), p.batch_size):
            items = [ds[int(i)] for i in order[b:b + p.batch_size]]
            if len(items) == 1 and p.batch_size > 1:
                items = items + [ds[int(order[0])]]  # BatchNorm needs two samples
            xs, ys = [], []
            for it in items:
                pts, nrm = it["points"].numpy(), it["normals"].numpy()
                if p.augment:
                    R = _rotation(rng)
                    pts, nrm = pts @ R.T, nrm @ R.T
                xs.append(_features(pts, nrm))
                ys.append(it["labels"])
            x, y = torch.stack(xs), torch.stack(ys)
            logits = model(x)
            loss = loss_fn(logits, y)
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            losses.append(float(loss.detach()))
            correct += int((logits.argmax(1) == y).sum())
            total += y.numel()
        hist["loss"].append(float(np.mean(losses)))
        hist["accuracy"].append(correct / total)
        hist["seconds"].append(time.perf_counter() - t0)
        bar.set_postfix(loss=f"{hist['loss'][-1]:.3f}", acc=f"{hist['accuracy'][-1]:.3f}", refresh=False)
    model.eval()
    model.synva_params = p
    return model, hist


@torch.no_grad()
def predict(model, points, normals, *, n_points: int | None = None, seed: int = 0) -> np.ndarray:
    """Labels (N,) of every point of one sample, predicted at the training point density.

    EdgeConv neighbourhoods depend on the point density, so the points are split (a seeded random
    partition) into groups of about ``n_points`` (the training value by default), each a uniform
    subsample of the surface, and each group is labeled on its own.
    """
    model.eval()
    pts = np.asarray(points, np.float32)
    nrm = np.asarray(normals, np.float32)
    n = len(pts)
    n_points = getattr(getattr(model, "synva_params", None), "n_points", n) if n_points is None else n_points
    groups = max(1, int(round(n / max(int(n_points), 1))))
    perm = np.random.default_rng(seed).permutation(n)
    out = np.empty(n, np.int8)
    for g in np.array_split(perm, groups):
        if len(g) < 2:
            g = np.concatenate([g, perm[:2]])[:2]
        logits = model(_features(pts[g], nrm[g])[None])
        out[g] = logits.argmax(1)[0].numpy().astype(np.int8)
    return out


def evaluate(model, root, *, split: str | None = "test", ids=None, progress: bool = False) -> dict:
    """Per-class IoU, mean IoU and accuracy over the full-resolution samples of a dataset folder.

    ``root`` is a dataset folder (``split`` picks ids from ``split.json``) or any folder of sample
    folders (with ``ids`` naming them, e.g. converted real cases).
    """
    from tqdm.auto import tqdm

    from ..sample import read_point_cloud

    root = Path(root)
    if ids is None:
        from ..dataset.torch_dataset import SynVADataset

        if split is not None and not (root / "split.json").is_file():
            raise SynVAInputError(f"split: {root} has no split.json")
        ids = SynVADataset(root, split=split).ids
        folders = [root / "samples" / i for i in ids]
    else:
        folders = [root / i for i in ids]
    if not folders:
        raise SynVAInputError("no samples to evaluate")
    c = np.zeros((N_CLASSES, N_CLASSES), np.int64)
    per = []
    for fo in tqdm(folders, desc="evaluate", unit="sample", disable=not progress):
        pts, nrm, lab = read_point_cloud(fo)
        pred = predict(model, pts, nrm)
        ci = confusion(pred, lab)
        c += ci
        per.append(float(np.nanmean(iou_from_confusion(ci))))
    iou = iou_from_confusion(c)
    return {"iou": dict(zip(("vessel", "aneurysm", "ostium"), iou.tolist())), "miou": float(np.nanmean(iou)),
            "accuracy": float(np.trace(c) / c.sum()), "confusion": c.tolist(), "per_sample_miou": per,
            "samples": len(folders)}


def save_model(model, path) -> Path:
    """Weights and settings in one file, written atomically (``torch.load(..., weights_only=True)`` safe)."""
    from ..checkpoint import save_checkpoint

    return save_checkpoint(path, {"state_dict": model.state_dict(), "params": asdict(model.synva_params)},
                           format="synva-segnet-1")


def load_model(path):
    from .model import SegNet

    from ..checkpoint import load_checkpoint

    ck = load_checkpoint(path, format="synva-segnet-1")
    p = TrainParams(**ck["params"])
    m = SegNet(k=p.k, width=p.width, n_classes=N_CLASSES)
    m.load_state_dict(ck["state_dict"])
    m.eval()
    m.synva_params = p
    return m


__all__ = ["TrainParams", "train", "evaluate", "predict", "save_model", "load_model", "confusion",
           "iou_from_confusion"]
