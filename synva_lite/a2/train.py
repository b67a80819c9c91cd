"""SynVA-A2 training: augmentation, batches, the masked next-token loss and the training loop.

As the paper (Appendix "SynVA-A2", Training Details): teacher forcing over the sequence BOS, ostium
prefix, separator, sac, EOS with the loss masked on the condition tokens and the prefix; AdamW with a
linear warm-up and a cosine schedule; augmentation by a joint z-rotation of sac, prefix and cloud and
mild simplex noise on the sac only (the ostium vertices fixed).
"""

from __future__ import annotations

import math
import time

import numpy as np

from .._optional import require
from ..errors import SynVAInputError
from . import tokenizer as T
from .model import A2Generator, A2Model, A2Params, groups
from ..torch_state import torch_state

torch = require("torch")
nn = torch.nn

# ---- batches, augmentation, loss ---------------------------------------------------------------

def _rot_z(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def sac_noise(case, rng, params: A2Params) -> np.ndarray:
    """The sac's vertices with simplex noise along the normals, fading to zero at the ostium.

    Parameters
    ----------
    case : A2Case
    rng : numpy.random.Generator
    params : A2Params
        ``noise_amplitude``, ``noise_frequency``, ``noise_falloff``.

    Returns
    -------
    (n, 3) float
        Clipped to the frame's cube.
    """
    import trimesh
    from scipy.spatial import cKDTree

    from ..geometry.noise import simplex_noise

    v = case.sac_vertices
    m = trimesh.Trimesh(v, case.sac_faces, process=False)
    ring = case.prefix_vertices[case.ring]
    d = cKDTree(ring).query(v)[0]
    x = np.clip(d / params.noise_falloff, 0.0, 1.0)
    w = x * x * (3 - 2 * x)  # smoothstep: 0 on the ostium, 1 beyond the falloff
    n = simplex_noise(v * params.noise_frequency, int(rng.integers(2**31 - 1)))
    out = v + (params.noise_amplitude * w * n)[:, None] * np.asarray(m.vertex_normals)
    return np.clip(out, -0.5, 0.5)


def encode_case(case, params: A2Params, rng=None) -> dict:
    """Tokens and condition arrays of one case; with ``rng``, the paper's augmentation first
    (one z-rotation of cloud, prefix and sac together; noise on the sac only).

    Parameters
    ----------
    case : A2Case
    params : A2Params
    rng : numpy.random.Generator, optional

    Returns
    -------
    dict
        ``tokens``, ``n_prefix``, ``cloud`` ((N, 6) float32 points and normals) and ``max_tokens``.
    """
    from .data import A2Case, sequence

    cloud, normals = case.cloud, case.cloud_normals
    if rng is not None:
        R = _rot_z(float(rng.uniform(0.0, 2 * math.pi))) if params.rotate else np.eye(3)
        sv = sac_noise(case, rng, params) if params.noise_amplitude > 0 and len(case.sac_faces) else case.sac_vertices
        case = A2Case(np.clip(sv @ R.T, -0.5, 0.5), case.sac_faces, np.clip(case.prefix_vertices @ R.T, -0.5, 0.5),
                      case.prefix_faces, case.ring, cloud @ R.T, normals @ R.T, case.frame, case.case_id)
        cloud, normals = case.cloud, case.cloud_normals
    tokens, n_prefix = sequence(case, params.resolution)
    return {"tokens": tokens, "n_prefix": n_prefix, "cloud": np.hstack([cloud, normals]).astype(np.float32),
            "max_tokens": params.max_tokens}


def collate(items: list, grouping: list) -> tuple:
    """Right-padded token batch, loss mask (sac tokens and EOS) and the condition tensors.

    Parameters
    ----------
    items : list of dict
        From :func:`encode_case`.
    grouping : list of (centres, members)
        From :func:`~synva_lite.a2.model.groups`, one per item.

    Returns
    -------
    tokens : (B, L) long tensor
    mask : (B, L - 1) bool tensor
    cond : (cloud, centres, members) tensors
    """
    n = max(len(it["tokens"]) for it in items)
    if items and "max_tokens" in items[0] and n > items[0]["max_tokens"]:
        raise SynVAInputError(f"a sequence of {n} tokens exceeds the model's max_tokens ({items[0]['max_tokens']}): "
                              "raise A2Params.max_tokens or lower max_faces")
    tok = np.full((len(items), n), T.PAD, np.int64)
    mask = np.zeros((len(items), n - 1), bool)
    for i, it in enumerate(items):
        t = it["tokens"]
        tok[i, : len(t)] = t
        mask[i, it["n_prefix"] - 1: len(t) - 1] = True  # predicting t[n_prefix:] (sac and EOS)
    cloud = torch.from_numpy(np.stack([it["cloud"] for it in items]))
    cen = torch.from_numpy(np.stack([g[0] for g in grouping]))
    mem = torch.from_numpy(np.stack([g[1] for g in grouping]))
    return torch.from_numpy(tok), torch.from_numpy(mask), (cloud, cen, mem)


def masked_loss(model, tokens, mask, cond) -> "torch.Tensor":
    """Mean next-token cross entropy over the sac tokens and EOS (prefix and condition masked).

    Parameters
    ----------
    model : A2Model
    tokens, mask, cond
        From :func:`collate`.

    Returns
    -------
    torch.Tensor
        A scalar.
    """
    logits = model(tokens, cond, sac_start(mask))
    return nn.functional.cross_entropy(logits[mask], tokens[:, 1:][mask])


def sac_start(mask):
    """Each row's first sac token (``n_prefix``) from the loss mask of :func:`collate`.

    Parameters
    ----------
    mask : (B, L - 1) bool tensor

    Returns
    -------
    (B,) long tensor
    """
    return mask.long().argmax(1) + 1


def _lr_at(step: int, total: int, p: A2Params, lr: float) -> float:
    if step < p.warmup_steps:
        return lr / 100 + (lr - lr / 100) * step / max(1, p.warmup_steps)
    t = (step - p.warmup_steps) / max(1, total - p.warmup_steps)
    lo = lr * p.final_lr_ratio
    return lo + 0.5 * (lr - lo) * (1 + math.cos(math.pi * min(1.0, t)))


def _check_cases(cases, name):
    from .data import A2Case

    if not isinstance(cases, (list, tuple)) or not cases or not all(isinstance(c, A2Case) for c in cases):
        raise SynVAInputError(f"{name} must be a non-empty list of A2Case (from a2.data.case_from_sample)")
    if any(len(c.sac_faces) == 0 for c in cases):
        raise SynVAInputError(f"{name}: every case needs its sac (training cases)")


@torch.no_grad()
def evaluate_loss(model, cases, params: A2Params | None = None) -> float:
    """Masked loss over ``cases`` without augmentation (token-weighted mean).

    Parameters
    ----------
    model : A2Model
    cases : list of A2Case
    params : A2Params, optional
        Default: the model's.

    Returns
    -------
    float
        Nats per sac token.
    """
    p = params or model.params
    model.eval()
    tot, n = 0.0, 0
    for c in cases:
        it = encode_case(c, p)
        tok, mask, cond = collate([it], [groups(c.cloud, p.cond_groups, p.group_size)])
        dev = next(model.parameters()).device
        tok, mask, cond = tok.to(dev), mask.to(dev), tuple(t.to(dev) for t in cond)
        logits = model(tok, cond if model.encoder is not None else None, sac_start(mask))
        tot += float(nn.functional.cross_entropy(logits[mask], tok[:, 1:][mask], reduction="sum"))
        n += int(mask.sum())
    return tot / max(1, n)


def train_a2(cases, params: A2Params | None = None, *, val=None, init=None, progress: bool = True,
             snapshots: list | None = None):
    """Train (or fine-tune from ``init``, an :class:`~synva_lite.a2.model.A2Generator` or :class:`~synva_lite.a2.model.A2Model`) on ``cases``.

    Parameters
    ----------
    cases : list of A2Case
        Training cases, with their sacs.
    params : A2Params, optional
    val : list of A2Case, optional
        Validation cases; the epoch with the lowest validation loss is kept.
    init : A2Generator or A2Model, optional
        Start from these weights (same architecture).
    progress : bool
    snapshots : list, optional
        Receives ``(step, state_dict)`` at every validation measurement (to decode along the curve).

    Returns
    -------
    generator : A2Generator
    history : dict
        Per-epoch ``loss`` and ``val_loss`` (with ``val``), the ``best_epoch`` whose weights are kept
        (the last epoch without ``val``; with ``eval_every``, the epoch of the best measurement),
        ``curve`` (with ``val``: ``step``, ``train_tokens``, ``seconds`` and ``val_loss`` of every
        measurement), ``steps``, ``seconds`` and ``tokens_per_second``.
    """
    from tqdm.auto import tqdm

    p = params or A2Params()
    _check_cases(cases, "cases")
    if val is not None:
        _check_cases(val, "val")
    with torch_state(threads=p.threads, seed=p.seed):
        rng = np.random.default_rng(p.seed)
        if init is not None:
            src = init.model if isinstance(init, A2Generator) else init
            if not isinstance(src, A2Model):
                raise SynVAInputError(f"init must be an A2Generator or A2Model, got {type(init).__name__}")
            arch = ("resolution", "hidden", "layers", "heads", "ffn", "cond_groups", "use_condition", "max_tokens",
                    "role_embedding")
            bad = [k for k in arch if getattr(src.params, k) != getattr(p, k)]
            if bad:
                raise SynVAInputError(f"init differs from params in {bad}: fine-tuning needs the same architecture")
        model = A2Model(p)
        if init is not None:
            model.load_state_dict({k: v.detach().cpu() for k, v in src.state_dict().items()})
        dev = p.torch_device()
        model.to(dev)
        grouping = [groups(c.cloud, p.cond_groups, p.group_size) for c in cases]
        opt = torch.optim.AdamW(model.parameters(), lr=p.lr, weight_decay=p.weight_decay)
        per_epoch = math.ceil(len(cases) / p.batch_size)
        total = p.steps if p.steps > 0 else per_epoch * p.epochs
        epochs = math.ceil(total / per_epoch)
        hist = {"loss": [], "val_loss": [], "best_epoch": None, "steps": 0, "curve": []}
        best, best_state = math.inf, None
        t0, n_tok = time.perf_counter(), 0
        bar = tqdm(range(epochs), desc="A2 epochs", disable=not progress)
        step = 0

        def measure(ep):
            nonlocal best, best_state
            score = hist["loss"][-1] if hist["loss"] else math.inf
            if val is not None and hist["curve"] and hist["curve"][-1]["step"] == step:
                return hist["curve"][-1]["val_loss"]  # measured at this step already (eval_every)
            if val is not None:
                score = evaluate_loss(model, val, p)
                hist["curve"].append({"step": step, "train_tokens": n_tok, "seconds": time.perf_counter() - t0,
                                      "val_loss": score})
                if snapshots is not None:
                    snapshots.append((step, {k: v.detach().clone() for k, v in model.state_dict().items()}))
                model.train()
            if val is None or score < best:
                best, hist["best_epoch"] = score, ep
                best_state = {k: v.detach().clone() for k, v in model.state_dict().items()}
            return score

        for ep in bar:
            model.train()
            order = rng.permutation(len(cases))
            losses = []
            for b in range(per_epoch):
                if step >= total:
                    break
                idx = order[b * p.batch_size:(b + 1) * p.batch_size]
                items = [encode_case(cases[i], p, rng) for i in idx]
                tok, mask, cond = collate(items, [grouping[i] for i in idx])
                tok, mask, cond = tok.to(dev), mask.to(dev), tuple(t.to(dev) for t in cond)
                for g in opt.param_groups:
                    g["lr"] = _lr_at(step, total, p, p.lr)
                loss = masked_loss(model, tok, mask, cond if p.use_condition else None)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                nn.utils.clip_grad_norm_(model.parameters(), p.grad_clip)
                opt.step()
                losses.append(float(loss.detach()))
                n_tok += int(tok.numel())
                step += 1
                if p.eval_every and val is not None and step % p.eval_every == 0 and step < total:
                    measure(ep)
            hist["loss"].append(float(np.mean(losses)))
            score = measure(ep)
            if val is not None:
                hist["val_loss"].append(score)
            bar.set_postfix(loss=f"{hist['loss'][-1]:.3f}", **({"val": f"{score:.3f}"} if val is not None else {}))
        model.load_state_dict(best_state)
        model.eval()
        hist["steps"] = step
        hist["seconds"] = time.perf_counter() - t0
        hist["tokens_per_second"] = n_tok / max(1e-9, hist["seconds"])
        return A2Generator(model), hist


__all__ = ["train_a2", "evaluate_loss", "encode_case", "collate", "masked_loss", "sac_noise", "sac_start"]
