"""Training, evaluation and prediction of the vertex-label segmentation (0 vessel, 1 aneurysm, 2 ostium).

The paper's recipe (Appendix "Downstream Task") on a network small enough for 2 CPU cores:
cross entropy plus Lovász-softmax with equal weights and ignore index -1, AdamW with a one-cycle
schedule and cosine annealing, gradients clipped at norm 1.0, coordinates and normals as input,
grid sampling at 0.01 and centring, Pointcept's augmentation in training only, and the model kept
from the epoch with the best validation mIoU (Pointcept's ``model_best``). Fine-tuning is the same
run started from trained weights (``init=``). Seeded end to end: the same seed and thread count
give the same weights bit for bit.
"""

from __future__ import annotations

import copy
import logging
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from .._optional import require
from ..errors import SynVAInputError, check_int, check_range
from .metrics import CLASS_NAMES, confusion, scores
from .transforms import AugmentParams, augment, center, grid_sample
from .._rng import as_generator
from ..torch_state import torch_state

torch = require("torch")

log = logging.getLogger(__name__)
N_CLASSES = len(CLASS_NAMES)
FORMAT = "synva-segnet-2"


@dataclass(frozen=True)
class TrainParams:
    """Settings of :func:`train` (the paper's recipe; sizes for 2 CPU cores).

    Attributes
    ----------
    epochs, batch_size : int
        Passes over the training clouds; clouds per step (the paper: 100 epochs, batch 4).
    steps : int
        When positive, train exactly this many steps instead (``epochs`` is then ignored; the last
        epoch may be partial): the same compute for training sets of different sizes.
    n_points : int
        Points per cloud per step after grid sampling (drawn without replacement, with replacement
        from smaller clouds): the fixed-size stand-in for Pointcept's variable-size batches. 2,048
        holds a whole real IntrA case (1,681 points in the median) after grid sampling.
    lr, weight_decay : float
        AdamW peak learning rate of the one-cycle schedule and weight decay (the paper: 5e-4 for
        PTv3, 0.05; 2e-3 was measured for the EdgeConv SegNet in ``benchmarks/bench_segmentation.py``
        and is kept for PointNet++).
    pct_start, div_factor, final_div_factor : float
        One-cycle schedule (Pointcept's PTv3 values 0.05, 10, 1000), cosine annealing.
    grad_clip : float
        Maximum gradient norm (the paper: 1.0); 0 turns clipping off.
    ce_weight, lovasz_weight : float
        Loss weights (the paper: 1 and 1).
    class_weighting : bool
        Weight the cross entropy by inverse square-root class frequency (not the paper's; off).
    voxel : float
        Grid-sampling voxel in normalised units (the paper: 0.01); 0 turns grid sampling off.
    augment : AugmentParams or None
        Training augmentation (the paper's by default); ``None`` for none.
    backbone : {"pointnet2", "dgcnn", "edgeconv"}
        The network (:func:`~.backbones.build_model`): PointNet++ (the default: measured the best
        on real test cases, see the segmentation guide), DGCNN, or the compact EdgeConv ``SegNet``
        of earlier versions (``backbone="edgeconv", k=16, width=32, n_points=1024``).
    k, width : int
        Neighbours per PointNet++ group or EdgeConv layer, and base channel width.
    seed : int
        Seeds the weights, the order, the point draws and the augmentation.
    threads : int
        torch CPU threads (results depend on it only through floating-point summation order).
    """

    epochs: int = 30
    steps: int = 0
    batch_size: int = 4
    n_points: int = 2048
    lr: float = 2e-3
    weight_decay: float = 0.05
    pct_start: float = 0.05
    div_factor: float = 10.0
    final_div_factor: float = 1000.0
    grad_clip: float = 1.0
    ce_weight: float = 1.0
    lovasz_weight: float = 1.0
    class_weighting: bool = False
    voxel: float = 0.01
    augment: AugmentParams | None = field(default_factory=AugmentParams)
    backbone: str = "pointnet2"
    k: int = 32
    width: int = 64
    seed: int = 0
    threads: int = 2

    def __post_init__(self):
        check_int("epochs", self.epochs, lo=1)
        check_int("steps", self.steps, lo=0)
        check_int("batch_size", self.batch_size, lo=1)
        check_int("n_points", self.n_points, lo=32)
        check_range("lr", self.lr, 0.0, 1.0, lo_open=True)
        check_range("weight_decay", self.weight_decay, 0.0, 1.0)
        check_range("pct_start", self.pct_start, 0.0, 1.0, lo_open=True, hi_open=True)
        check_range("div_factor", self.div_factor, 1.0, 1e6)
        check_range("final_div_factor", self.final_div_factor, 1.0, 1e9)
        check_range("grad_clip", self.grad_clip, 0.0, 1e6)
        check_range("ce_weight", self.ce_weight, 0.0, 1e3)
        check_range("lovasz_weight", self.lovasz_weight, 0.0, 1e3)
        if self.ce_weight == 0 and self.lovasz_weight == 0:
            raise SynVAInputError("ce_weight and lovasz_weight cannot both be 0")
        check_range("voxel", self.voxel, 0.0, 1.0)
        if self.augment is not None and not isinstance(self.augment, AugmentParams):
            raise SynVAInputError(f"augment must be an AugmentParams or None, got {type(self.augment).__name__}")
        from .backbones import BACKBONES

        if self.backbone not in BACKBONES:
            raise SynVAInputError(f"backbone must be one of {sorted(BACKBONES)}, got {self.backbone!r}")
        check_int("k", self.k, lo=2, hi=64)
        check_int("width", self.width, lo=4, hi=512)
        check_int("seed", self.seed, lo=0)
        check_int("threads", self.threads, lo=1)

    def to_dict(self) -> dict:
        """Plain data (JSON and checkpoint safe).

        Returns
        -------
        dict
        """
        d = asdict(self)
        if d["augment"] is not None:
            d["augment"]["scale"] = list(d["augment"]["scale"])
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "TrainParams":
        """Inverse of :meth:`to_dict`."""
        d = dict(d)
        d.setdefault("backbone", "edgeconv")  # checkpoints from before the field held the EdgeConv SegNet
        aug = d.get("augment")
        if isinstance(aug, dict):
            d["augment"] = AugmentParams(**{**aug, "scale": tuple(aug.get("scale", (0.9, 1.1)))})
        return cls(**d)


def _features(points, normals):
    """(6, N) float32 tensor: coordinates and normals."""
    return torch.from_numpy(np.concatenate([np.asarray(points, np.float32), np.asarray(normals, np.float32)], 1).T.copy())


def _as_clouds(data, split=None, ids=None, *, all_without_split=False):
    """Clouds from a list of :class:`Cloud` or a folder (``ids``, or its ``split`` part of
    ``split.json``; every sample when it has none and ``all_without_split``)."""
    from .data import Cloud, load_clouds

    if isinstance(data, (str, Path)):
        if ids is not None:
            return load_clouds(data, ids=ids)
        if all_without_split and not (Path(data) / "split.json").is_file():
            split = None
        return load_clouds(data, split=split)
    data = list(data)
    if not all(isinstance(c, Cloud) for c in data):
        raise SynVAInputError("data must be a dataset folder or a list of segmentation.data.Cloud")
    return data


def training_view(cloud, p: TrainParams, rng: np.random.Generator):
    """One training draw of a cloud: centre, augment, grid-sample, ``n_points`` points, centre.

    Parameters
    ----------
    cloud : Cloud
    p : TrainParams
    rng : numpy.random.Generator

    Returns
    -------
    (torch.Tensor, torch.Tensor)
        Features (6, n_points) float32 (coordinates and normals) and labels (n_points,) int64.
    """
    pts, nrm, lab = center(cloud.points, cloud.normals, cloud.labels)
    if p.augment is not None:
        pts, nrm, lab = augment(pts, nrm, lab, rng, p.augment)
    if p.voxel > 0:
        keep = grid_sample(pts, p.voxel, rng=rng, mode="train")
        pts, nrm, lab = pts[keep], nrm[keep], lab[keep]
    sel = rng.choice(len(pts), p.n_points, replace=len(pts) < p.n_points)
    pts, nrm, lab = center(pts[sel], nrm[sel], lab[sel])
    return _features(pts, nrm), torch.from_numpy(np.asarray(lab, np.int64))


def train(data, params: TrainParams | None = None, *, val=None, init=None, split: str | None = "train",
          progress: bool = True):
    """Train (or fine-tune) a :class:`SegNet`.

    Parameters
    ----------
    data : path or list of Cloud
        Training clouds, or a dataset folder (its ``split`` part of ``split.json``, or all samples
        when it has no split).
    params : TrainParams, optional
    val : list of Cloud, optional
        Validation clouds: evaluated after every epoch, the weights of the best validation mIoU
        are returned (the last epoch's without ``val``).
    init : SegNet, optional
        Start from these weights (fine-tuning); ``k`` and ``width`` must match ``params``.
    split : str or None
        The part of a dataset folder's ``split.json`` to train on.
    progress : bool

    Returns
    -------
    (SegNet, dict)
        The model (eval mode, ``model.synva_params`` set) and the history: ``loss``, ``accuracy``,
        ``val_miou`` per epoch, ``best_epoch``, ``seconds`` per epoch, ``points_per_second``.
    """
    from tqdm.auto import tqdm

    from .backbones import build_model

    p = TrainParams() if params is None else params
    if not isinstance(p, TrainParams):
        raise SynVAInputError(f"params must be a TrainParams, got {type(p).__name__}")
    clouds = _as_clouds(data, split, all_without_split=True)
    if not clouds:
        raise SynVAInputError("data: no training clouds")
    with torch_state(threads=p.threads, seed=p.seed):
        model = build_model(p.backbone, k=p.k, width=p.width, n_classes=N_CLASSES)
        if init is not None:
            ip = getattr(init, "synva_params", None)
            if ip is not None and (ip.backbone, ip.k, ip.width) != (p.backbone, p.k, p.width):
                raise SynVAInputError(f"init: a {ip.backbone} k={ip.k}, width={ip.width} model cannot start a "
                                      f"{p.backbone} k={p.k}, width={p.width} run")
            model.load_state_dict(init.state_dict())
        counts = np.zeros(N_CLASSES)
        for c in clouds:
            counts += np.bincount(c.labels[c.labels >= 0], minlength=N_CLASSES)[:N_CLASSES]
        freq = counts / counts.sum()
        w = 1.0 / np.sqrt(np.maximum(freq, 1e-6)) if p.class_weighting else np.ones(N_CLASSES)
        w = w / w.sum() * N_CLASSES
        from .losses import SegLoss

        loss_fn = SegLoss(ce_weight=p.ce_weight, lovasz_weight=p.lovasz_weight,
                          class_weights=w if p.class_weighting else None)
        opt = torch.optim.AdamW(model.parameters(), lr=p.lr, weight_decay=p.weight_decay)
        per_epoch = int(np.ceil(len(clouds) / p.batch_size))
        total_steps = p.steps if p.steps > 0 else p.epochs * per_epoch
        n_epochs = int(np.ceil(total_steps / per_epoch))
        sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=p.lr, total_steps=total_steps,
                                                    pct_start=p.pct_start, anneal_strategy="cos",
                                                    div_factor=p.div_factor, final_div_factor=p.final_div_factor)
        hist = {"loss": [], "accuracy": [], "val_miou": [], "seconds": [], "class_weights": w.tolist(),
                "class_frequency": freq.tolist(), "best_epoch": None, "steps": total_steps}
        best, best_state = -1.0, None
        n_seen, t_train = 0, 0.0
        n_steps = 0
        bar = tqdm(range(n_epochs), desc="train", unit="epoch", disable=not progress)
        for epoch in bar:
            t0 = time.perf_counter()
            rng = np.random.default_rng(np.random.SeedSequence(entropy=p.seed, spawn_key=(0x5E9, epoch)))
            model.train()
            order = rng.permutation(len(clouds))
            losses, correct, total = [], 0, 0
            for b in range(0, len(clouds), p.batch_size):
                if n_steps == total_steps:
                    break
                n_steps += 1
                idx = [int(i) for i in order[b:b + p.batch_size]]
                if len(idx) == 1 and p.batch_size > 1:
                    idx = idx + [int(order[0])]  # BatchNorm needs two clouds
                views = [training_view(clouds[i], p, rng) for i in idx]
                x = torch.stack([v[0] for v in views])
                y = torch.stack([v[1] for v in views])
                logits = model(x)
                loss = loss_fn(logits, y)
                opt.zero_grad()
                loss.backward()
                if p.grad_clip > 0:
                    torch.nn.utils.clip_grad_norm_(model.parameters(), p.grad_clip)
                opt.step()
                sched.step()
                losses.append(float(loss.detach()))
                correct += int((logits.argmax(1) == y).sum())
                total += y.numel()
            t_train += time.perf_counter() - t0
            n_seen += total
            hist["loss"].append(float(np.mean(losses)))
            hist["accuracy"].append(correct / total)
            if val:
                model.synva_params = p
                m = evaluate(model, val)["miou"]
                hist["val_miou"].append(m)
                if m > best:
                    best, best_state, hist["best_epoch"] = m, copy.deepcopy(model.state_dict()), epoch
            hist["seconds"].append(time.perf_counter() - t0)
            bar.set_postfix(loss=f"{hist['loss'][-1]:.3f}", refresh=False)
        if best_state is not None:
            model.load_state_dict(best_state)
        else:
            hist["best_epoch"] = n_epochs - 1
        hist["points_per_second"] = n_seen / max(t_train, 1e-9)
        model.eval()
        model.synva_params = p
        return model, hist


@torch.no_grad()
def predict(model, points, normals, *, n_points: int | None = None, seed: int = 0, proba: bool = False,
            batch: int = 16):
    """Labels (N,) of every point of one cloud (or class probabilities (N, 3) with ``proba``).

    As at training: centred, grid-sampled at the training voxel (Pointcept's test-mode fragments,
    which together cover every point), each fragment split into seeded random groups of about
    ``n_points`` (the training value by default; EdgeConv neighbourhoods depend on density), and
    the softmax of each point summed over the fragments it is in.

    Parameters
    ----------
    model : SegNet
    points, normals : array_like, shape (N, 3)
    n_points : int, optional
        Group size (the training ``n_points`` by default).
    seed : int
        Seeds the grouping.
    proba : bool
        Return the probabilities instead of the labels.
    batch : int
        Groups of the same size go through the network up to this many at a time (the network
        treats each group on its own in eval mode; batching only saves per-call overhead, such as
        PointNet++'s farthest point sampling loop).

    Returns
    -------
    numpy.ndarray
        (N,) int8 labels, or (N, 3) float probabilities.
    """
    model.eval()
    p = getattr(model, "synva_params", None)
    pts = center(np.asarray(points, np.float64))[0].astype(np.float32)
    nrm = np.asarray(normals, np.float32)
    if pts.ndim != 2 or pts.shape[1] != 3 or nrm.shape != pts.shape:
        raise SynVAInputError(f"points and normals must be (N, 3), got {pts.shape} and {nrm.shape}")
    n = len(pts)
    n_points = (p.n_points if p is not None else n) if n_points is None else check_int("n_points", n_points, lo=2)
    batch = check_int("batch", batch, lo=1)
    voxel = p.voxel if p is not None else 0.0
    frags = grid_sample(pts, voxel, mode="test") if voxel > 0 else [np.arange(n)]
    rng = as_generator(seed, name="seed")
    acc = np.zeros((n, N_CLASSES), np.float64)
    groups = []
    for frag in frags:
        k = max(1, int(round(len(frag) / n_points)))
        for g in np.array_split(frag[rng.permutation(len(frag))], k):
            groups.append(g if len(g) >= 2 else np.concatenate([g, frag[:2]])[:2])
    by_size: dict = {}
    for g in groups:  # groups of one size go through the network together
        by_size.setdefault(len(g), []).append(g)
    for same in by_size.values():
        for b in range(0, len(same), batch):
            part = same[b:b + batch]
            x = torch.stack([_features(center(pts[g])[0], nrm[g]) for g in part])
            prob = model(x).softmax(1).transpose(1, 2).numpy()
            for g, pg in zip(part, prob):
                acc[g] += pg
    acc /= acc.sum(1, keepdims=True)
    return acc if proba else acc.argmax(1).astype(np.int8)


def predict_surface(model, vertices, faces, *, seed: int = 0, proba: bool = False):
    """Labels of every vertex of a triangle surface in any units (a scan in millimetres, a sample).

    The surface is normalised as the samples are (bounding-box centre at 0, largest half-extent 1,
    :func:`~synva_lite.labeled.normalize`), its area-weighted vertex normals are oriented outward
    (by the sign of the signed volume about the bounding-box centre, which on a vessel with open
    ends still tells an outward winding from an inward one; tested with both windings), and
    :func:`predict` labels the vertices.

    Parameters
    ----------
    model : torch.nn.Module
        A model from :func:`train` or :func:`load_model`.
    vertices : (n, 3) float
    faces : (m, 3) int
    seed : int
    proba : bool

    Returns
    -------
    numpy.ndarray
        (n,) int8 labels (0 vessel, 1 aneurysm, 2 ostium), or (n, 3) probabilities.
    """
    import trimesh

    from ..labeled import normalize

    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    if v.ndim != 2 or v.shape[1] != 3 or len(v) < 3:
        raise SynVAInputError(f"vertices must be (n, 3) with n >= 3, got shape {v.shape}")
    if f.ndim != 2 or f.shape[1] != 3 or len(f) == 0 or f.min() < 0 or f.max() >= len(v):
        raise SynVAInputError(f"faces must be (m, 3) indices into the {len(v)} vertices")
    vn, _, _ = normalize(v)
    mesh = trimesh.Trimesh(vn, f, process=False)
    nrm = np.asarray(mesh.vertex_normals, np.float64)
    tri = vn[f]
    if np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() < 0:
        nrm = -nrm  # inward winding: the normals point outward as in the training samples
    return predict(model, vn, nrm, seed=seed, proba=proba)


def evaluate(model, data, *, split: str | None = "test", ids=None, progress: bool = False) -> dict:
    """Pointcept's metrics (:func:`scores`) over every point of the clouds, plus per-cloud mIoU.

    Parameters
    ----------
    model : SegNet
    data : list of Cloud or path
        Clouds, a dataset folder (its ``split`` part) or converted real cases (with ``ids``).
    split : str, optional
    ids : list of str, optional
    progress : bool

    Returns
    -------
    dict
        :func:`~synva_lite.segmentation.metrics.scores` plus ``confusion``, ``per_cloud_miou`` and
        ``samples``.
    """
    from tqdm.auto import tqdm

    clouds = _as_clouds(data, split, ids)
    if not clouds:
        raise SynVAInputError("data: no clouds to evaluate")
    c = np.zeros((N_CLASSES, N_CLASSES), np.int64)
    per = []
    for cl in tqdm(clouds, desc="evaluate", unit="cloud", disable=not progress):
        ci = confusion(predict(model, cl.points, cl.normals), cl.labels)
        c += ci
        per.append(scores(ci)["miou"])
    out = scores(c)
    out.update(confusion=c.tolist(), per_cloud_miou=per, samples=len(clouds))
    return out


def save_model(model, path) -> Path:
    """Weights and settings in one file, written atomically (``torch.load(..., weights_only=True)`` safe).

    Parameters
    ----------
    model : SegNet
        A model from :func:`train` (with ``synva_params``).
    path : path

    Returns
    -------
    pathlib.Path
    """
    from ..checkpoint import save_checkpoint

    return save_checkpoint(path, {"state_dict": model.state_dict(), "params": model.synva_params.to_dict()},
                           format=FORMAT)


def load_model(path):
    """The :class:`SegNet` saved by :func:`save_model` (eval mode, ``synva_params`` set).

    Parameters
    ----------
    path : path

    Returns
    -------
    SegNet
    """
    from ..checkpoint import load_checkpoint
    from .backbones import build_model

    ck = load_checkpoint(path, format=FORMAT)
    p = TrainParams.from_dict(ck["params"])
    m = build_model(p.backbone, k=p.k, width=p.width, n_classes=N_CLASSES)
    m.load_state_dict(ck["state_dict"])
    m.eval()
    m.synva_params = p
    return m


__all__ = ["TrainParams", "train", "evaluate", "predict", "predict_surface", "save_model", "load_model",
           "training_view", "FORMAT"]
