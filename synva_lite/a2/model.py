"""SynVA-A2 at CPU scale: a decoder-only OPT over AMT tokens, conditioned on a vessel point cloud.

As the paper (Appendix "SynVA-A2"): the conditioning tokens are the transformer's first input
embeddings; the sequence BOS, ostium prefix, separator, sac, EOS is teacher-forced and the loss is
masked on the condition and the prefix; at inference the condition and the prefix prime the key-value
cache, EOS is suppressed for ``min_new_tokens`` steps and the tokens are chosen by argmax (sampling as
an option). What the scale changes:

- **Condition encoder**: the paper's frozen Michelangelo ShapeVAE (257 tokens of width 768) cannot be
  downloaded here; a small trainable point encoder (:class:`PointEncoder`: farthest-point centres,
  k-nearest-neighbour groups, a shared MLP with max pooling, one global token) gives ``1 +
  cond_groups`` tokens.
- **Backbone**: OPT (transformers ``OPTConfig``) with ``layers`` x ``hidden`` (default 3 x 128, 4 heads,
  feed-forward 512: 0.97 M parameters with the encoder) instead of OPT-350M.
- **Sizes**: at most 160 sac faces (the paper: 1600; a sequence of prefix and sac is then about 1,100
  tokens), 1024 cloud points (20,000), a learning rate for a small model (1e-3 peak, cosine to 0.6 of
  it after a linear warm-up, the paper's ratio; fine-tuning at a tenth, as the paper's).

Decoding follows the AMT grammar with a hard mask (:func:`grammar_mask`): coordinates come in
triples, a separator or EOS only after a complete vertex of a strip with at least three vertices.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, replace

import numpy as np

from .._optional import require
from ..errors import SynVAGenerationError, SynVAInputError, check_int, check_range
from . import tokenizer as T

torch = require("torch")
nn = torch.nn


@dataclass(frozen=True)
class A2Params:
    """Settings of pre-processing, the model, training and decoding.

    Attributes
    ----------
    resolution : int
        AMT quantisation levels (the paper's 256).
    min_faces, max_faces : int
        Sacs with fewer faces are dropped (the paper's 80); larger ones are simplified to
        ``max_faces`` (the paper: 1600; 160 here so that a sequence stays near 1,100 tokens).
    n_points : int
        Conditioning cloud size (the paper: 20,000).
    n_max, z_shift : float
        The frame: ostium diameter 0.25, shift -0.3 along z.
    hidden, layers, heads, ffn : int
        OPT size.
    cond_groups, group_size : int
        Point-encoder tokens (plus one global) and neighbours per group.
    max_tokens : int
        Longest sequence (condition excluded) the positional table holds.
    epochs, batch_size, lr, final_lr_ratio, warmup_steps, weight_decay, grad_clip :
        AdamW with a linear warm-up from ``lr / 100`` and a cosine decay to ``lr * final_lr_ratio``.
    dropout : float
    noise_amplitude, noise_frequency, noise_falloff : float
        Simplex noise on the sac along its normals (frame units); the weight rises smoothly from 0 at
        the ostium to 1 at ``noise_falloff`` from it.
    rotate : bool
        The augmentation's random z-rotation (off only to overfit a test case).
    use_condition : bool
        False: no point-cloud tokens (the paper's ablation).
    min_new_tokens, max_new_tokens : int
        EOS is suppressed for the first ``min_new_tokens`` decoded tokens; decoding stops after
        ``max_new_tokens``.
    seed, threads : int
    """

    resolution: int = 256
    min_faces: int = 80
    max_faces: int = 160
    n_points: int = 1024
    n_max: float = 0.25
    z_shift: float = -0.3
    hidden: int = 128
    layers: int = 3
    heads: int = 4
    ffn: int = 512
    cond_groups: int = 32
    group_size: int = 32
    max_tokens: int = 2048
    epochs: int = 30
    batch_size: int = 4
    lr: float = 1e-3
    final_lr_ratio: float = 0.6
    warmup_steps: int = 50
    weight_decay: float = 0.1
    grad_clip: float = 1.0
    dropout: float = 0.0
    noise_amplitude: float = 0.004
    noise_frequency: float = 8.0
    noise_falloff: float = 0.05
    rotate: bool = True
    use_condition: bool = True
    min_new_tokens: int = 150
    max_new_tokens: int = 1200
    seed: int = 0
    threads: int = 2

    def __post_init__(self):
        check_int("resolution", self.resolution, lo=8, hi=4096)
        check_int("min_faces", self.min_faces, lo=1)
        check_int("max_faces", self.max_faces, lo=self.min_faces)
        check_int("n_points", self.n_points, lo=self.group_size)
        for k in ("hidden", "layers", "heads", "ffn", "cond_groups", "group_size", "max_tokens", "epochs",
                  "batch_size", "threads"):
            check_int(k, getattr(self, k), lo=1)
        if self.hidden % self.heads:
            raise SynVAInputError(f"hidden ({self.hidden}) must be a multiple of heads ({self.heads})")
        check_range("lr", self.lr, 0.0, lo_open=True)
        check_range("final_lr_ratio", self.final_lr_ratio, 0.0, 1.0)
        check_range("dropout", self.dropout, 0.0, 1.0, hi_open=True)
        check_int("min_new_tokens", self.min_new_tokens, lo=0)
        check_int("max_new_tokens", self.max_new_tokens, lo=1)

    def to_dict(self) -> dict:
        """The settings as a plain dict (checkpoints store it).

        Returns
        -------
        dict
        """
        return asdict(self)


# ---- condition encoder -------------------------------------------------------------------------

def groups(points, m: int, k: int) -> tuple:
    """Centres (farthest-point sampling) and the ``k`` nearest points of each.

    Distances do not change under the augmentation's z-rotation, so a case's groups are computed once.

    Parameters
    ----------
    points : (n, 3) float
    m, k : int
        Groups and members per group.

    Returns
    -------
    centres : (m,) int64
    members : (m, k) int64
        Indices into ``points``.
    """
    from scipy.spatial import cKDTree

    from ..geometry.sampling import farthest_points

    c = farthest_points(points, m)
    _, nn_ = cKDTree(points).query(np.asarray(points)[c], k=min(k, len(points)))
    return c, np.asarray(nn_, np.int64).reshape(len(c), -1)


class PointEncoder(nn.Module):
    """Point cloud with normals -> ``1 + m`` condition tokens (one global, one per group).

    Parameters
    ----------
    hidden : int
        The decoder's width (the tokens' size).
    width : int
        The per-group feature width.
    """

    def __init__(self, hidden: int, width: int = 128):
        super().__init__()
        self.local = nn.Sequential(nn.Linear(6, 64), nn.GELU(), nn.Linear(64, width), nn.GELU(), nn.Linear(width, width))
        self.token = nn.Sequential(nn.Linear(width + 3, hidden), nn.GELU(), nn.Linear(hidden, hidden))
        self.glob = nn.Linear(width, hidden)

    def forward(self, cloud, centres, members):
        """The condition tokens of a batch of clouds.

        Parameters
        ----------
        cloud : (B, N, 6) tensor
            Points and normals.
        centres : (B, m) long tensor
        members : (B, m, k) long tensor
            From :func:`groups`.

        Returns
        -------
        (B, 1 + m, hidden) tensor
        """
        b = torch.arange(cloud.shape[0])[:, None, None]
        g = cloud[b, members]  # B, m, k, 6
        c = cloud[torch.arange(cloud.shape[0])[:, None], centres]  # B, m, 6
        rel = torch.cat([(g[..., :3] - c[:, :, None, :3]) * 8.0, g[..., 3:]], -1)
        f = self.local(rel).amax(dim=2)  # B, m, width
        tok = self.token(torch.cat([f, c[..., :3]], -1))
        return torch.cat([self.glob(f.amax(dim=1))[:, None], tok], 1)


class A2Model(nn.Module):
    """Point encoder + OPT causal decoder over AMT tokens.

    Parameters
    ----------
    params : A2Params
        Its sizes, vocabulary (from ``resolution``) and ``use_condition``.
    """

    def __init__(self, params: A2Params):
        super().__init__()
        from transformers import OPTConfig, OPTForCausalLM

        p = params
        self.params = p
        self.n_cond = 1 + p.cond_groups if p.use_condition else 0
        cfg = OPTConfig(vocab_size=T.vocab_size(p.resolution), hidden_size=p.hidden, num_hidden_layers=p.layers,
                        ffn_dim=p.ffn, num_attention_heads=p.heads, max_position_embeddings=p.max_tokens + self.n_cond,
                        word_embed_proj_dim=p.hidden, do_layer_norm_before=True, dropout=p.dropout,
                        attention_dropout=p.dropout, activation_dropout=0.0, layerdrop=0.0,
                        bos_token_id=T.BOS, eos_token_id=T.EOS, pad_token_id=T.PAD)
        self.opt = OPTForCausalLM(cfg)
        self.encoder = PointEncoder(p.hidden) if p.use_condition else None

    def embed(self, tokens, cond=None):
        """Input embeddings: the condition tokens (when the model has them) before the token embeddings.

        Parameters
        ----------
        tokens : (B, L) long tensor
        cond : (cloud, centres, members), optional

        Returns
        -------
        (B, n_cond + L, hidden) tensor
        """
        e = self.opt.get_input_embeddings()(tokens)
        if self.encoder is None:
            return e
        return torch.cat([self.encoder(*cond), e], 1)

    def forward(self, tokens, cond=None):
        """Logits predicting ``tokens[:, 1:]`` from the condition and ``tokens[:, :-1]``.

        Parameters
        ----------
        tokens : (B, L) long tensor
        cond : (cloud, centres, members), optional

        Returns
        -------
        (B, L - 1, V) tensor
        """
        out = self.opt(inputs_embeds=self.embed(tokens[:, :-1], cond), use_cache=False)
        return out.logits[:, self.n_cond:]


def n_parameters(model) -> int:
    """The number of trainable numbers of a torch module.

    Parameters
    ----------
    model : torch.nn.Module

    Returns
    -------
    int
    """
    return sum(x.numel() for x in model.parameters())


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
        ``tokens``, ``n_prefix`` and ``cloud`` ((N, 6) float32 points and normals).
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
    return {"tokens": tokens, "n_prefix": n_prefix, "cloud": np.hstack([cloud, normals]).astype(np.float32)}


def collate(items: list, grouping: list) -> tuple:
    """Right-padded token batch, loss mask (sac tokens and EOS) and the condition tensors.

    Parameters
    ----------
    items : list of dict
        From :func:`encode_case`.
    grouping : list of (centres, members)
        From :func:`groups`, one per item.

    Returns
    -------
    tokens : (B, L) long tensor
    mask : (B, L - 1) bool tensor
    cond : (cloud, centres, members) tensors
    """
    n = max(len(it["tokens"]) for it in items)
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
    logits = model(tokens, cond)
    return nn.functional.cross_entropy(logits[mask], tokens[:, 1:][mask])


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
        logits = model(tok, cond if model.encoder is not None else None)
        tot += float(nn.functional.cross_entropy(logits[mask], tok[:, 1:][mask], reduction="sum"))
        n += int(mask.sum())
    return tot / max(1, n)


def train_a2(cases, params: A2Params | None = None, *, val=None, init=None, progress: bool = True):
    """Train (or fine-tune from ``init``, an :class:`A2Generator` or :class:`A2Model`) on ``cases``.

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

    Returns
    -------
    generator : A2Generator
    history : dict
        Per-epoch ``loss`` and ``val_loss`` (with ``val``), the ``best_epoch`` whose weights are kept
        (the last epoch without ``val``), ``steps``, ``seconds`` and ``tokens_per_second``.
    """
    from tqdm.auto import tqdm

    p = params or A2Params()
    _check_cases(cases, "cases")
    if val is not None:
        _check_cases(val, "val")
    torch.set_num_threads(p.threads)
    torch.manual_seed(p.seed)
    rng = np.random.default_rng(p.seed)
    if init is not None:
        src = init.model if isinstance(init, A2Generator) else init
        if not isinstance(src, A2Model):
            raise SynVAInputError(f"init must be an A2Generator or A2Model, got {type(init).__name__}")
        arch = ("resolution", "hidden", "layers", "heads", "ffn", "cond_groups", "use_condition", "max_tokens")
        bad = [k for k in arch if getattr(src.params, k) != getattr(p, k)]
        if bad:
            raise SynVAInputError(f"init differs from params in {bad}: fine-tuning needs the same architecture")
    model = A2Model(p)
    if init is not None:
        model.load_state_dict(src.state_dict())
    grouping = [groups(c.cloud, p.cond_groups, p.group_size) for c in cases]
    opt = torch.optim.AdamW(model.parameters(), lr=p.lr, weight_decay=p.weight_decay)
    per_epoch = math.ceil(len(cases) / p.batch_size)
    total = per_epoch * p.epochs
    hist = {"loss": [], "val_loss": [], "best_epoch": None, "steps": 0}
    best, best_state = math.inf, None
    t0, n_tok = time.perf_counter(), 0
    bar = tqdm(range(p.epochs), desc="A2 epochs", disable=not progress)
    step = 0
    for ep in bar:
        model.train()
        order = rng.permutation(len(cases))
        losses = []
        for b in range(per_epoch):
            idx = order[b * p.batch_size:(b + 1) * p.batch_size]
            items = [encode_case(cases[i], p, rng) for i in idx]
            tok, mask, cond = collate(items, [grouping[i] for i in idx])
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
        hist["loss"].append(float(np.mean(losses)))
        score = hist["loss"][-1]
        if val is not None:
            score = evaluate_loss(model, val, p)
            hist["val_loss"].append(score)
        if val is None or score < best:
            best, hist["best_epoch"] = score, ep
            best_state = {k: v.detach().clone() for k, v in model.state_dict().items()}
        bar.set_postfix(loss=f"{hist['loss'][-1]:.3f}", **({"val": f"{score:.3f}"} if val is not None else {}))
    model.load_state_dict(best_state)
    model.eval()
    hist["steps"] = step
    hist["seconds"] = time.perf_counter() - t0
    hist["tokens_per_second"] = n_tok / max(1e-9, hist["seconds"])
    return A2Generator(model), hist


# ---- decoding ----------------------------------------------------------------------------------

class GrammarState:
    """The AMT grammar of the continuation (after the prefix's separator), step by step.

    Parameters
    ----------
    resolution : int
    """

    def __init__(self, resolution: int):
        self.sep = T.separator(resolution)
        self.coords = 0  # coordinates of the current vertex emitted so far
        self.strip = 0   # complete vertices in the current strip

    def allowed(self, vocab: int, eos_ok: bool) -> np.ndarray:
        """The tokens the grammar allows next.

        Parameters
        ----------
        vocab : int
        eos_ok : bool
            Whether EOS may be chosen now (it is suppressed for ``min_new_tokens``).

        Returns
        -------
        (vocab,) bool
        """
        ok = np.zeros(vocab, bool)
        ok[T.OFFSET:self.sep] = True
        if self.coords == 0 and self.strip >= 3:
            ok[self.sep] = True
            ok[T.EOS] = eos_ok
        return ok

    def push(self, tok: int):
        """Advance the state by one emitted token.

        Parameters
        ----------
        tok : int
        """
        if tok == self.sep:
            self.strip = 0
        elif tok >= T.OFFSET:
            self.coords += 1
            if self.coords == 3:
                self.coords, self.strip = 0, self.strip + 1


def grammar_mask(tokens, resolution: int) -> bool:
    """Whether a continuation obeys the grammar.

    Parameters
    ----------
    tokens : sequence of int
        The tokens after the prefix separator, EOS included or not.
    resolution : int

    Returns
    -------
    bool
    """
    st = GrammarState(resolution)
    V = T.vocab_size(resolution)
    for t in np.asarray(tokens).tolist():
        if not st.allowed(V, True)[t]:
            return False
        if t == T.EOS:
            return True
        st.push(t)
    return True


class KVDecoder:
    """OPT inference with a preallocated key-value cache, one token per step.

    Hand-written because transformers' generic cache and mask machinery costs about 5 ms per token
    for this small model (about 200 tokens per second on one core); the same arithmetic on
    preallocated tensors runs at several thousand. Tested against transformers' own forward pass
    (the logits agree to 1e-4, ``tests/test_a2.py``).

    Parameters
    ----------
    model : A2Model
    capacity : int
        Positions the cache holds (condition, prefix and continuation).
    """

    def __init__(self, model: "A2Model", capacity: int):
        dec = model.opt.model.decoder
        if dec.project_in is not None or dec.project_out is not None or not model.opt.config.do_layer_norm_before:
            raise SynVAInputError("KVDecoder needs word_embed_proj_dim == hidden and pre-layer-norm OPT")
        self.dec, self.head = dec, model.opt.lm_head
        self.act = dec.layers[0].activation_fn
        cfg = model.opt.config
        self.h, self.d = cfg.num_attention_heads, cfg.hidden_size // cfg.num_attention_heads
        self.layers = []
        for layer in dec.layers:  # fused, pre-transposed weights: one GEMM for q, k and v
            a = layer.self_attn
            w = torch.cat([a.q_proj.weight * a.scaling, a.k_proj.weight, a.v_proj.weight]).t().contiguous()
            b = torch.cat([a.q_proj.bias * a.scaling, a.k_proj.bias, a.v_proj.bias])
            self.layers.append((layer.self_attn_layer_norm, w, b, a.out_proj.weight.t().contiguous(), a.out_proj.bias,
                                layer.final_layer_norm, layer.fc1.weight.t().contiguous(), layer.fc1.bias,
                                layer.fc2.weight.t().contiguous(), layer.fc2.bias))
        self.lm = self.head.weight.t().contiguous()
        L = len(dec.layers)
        self.k = torch.zeros(L, self.h, capacity, self.d)
        self.v = torch.zeros(L, self.h, capacity, self.d)
        self.n = 0

    def _run(self, x):
        """Hidden states (t, hidden) of the next ``t`` positions -> logits of the last one."""
        t, n, h, d = x.shape[0], self.n, self.h, self.d
        x = x + self.dec.embed_positions.weight[n + self.dec.embed_positions.offset: n + t + self.dec.embed_positions.offset]
        for i, (ln1, wqkv, bqkv, wo, bo, ln2, w1, b1, w2, b2) in enumerate(self.layers):
            qkv = torch.addmm(bqkv, ln1(x), wqkv).view(t, 3, h, d).permute(1, 2, 0, 3)  # 3, h, t, d
            self.k[i, :, n:n + t] = qkv[1]
            self.v[i, :, n:n + t] = qkv[2]
            K, V = self.k[i, :, : n + t], self.v[i, :, : n + t]
            if t == 1:
                att = torch.softmax(torch.bmm(qkv[0], K.transpose(1, 2)), -1).bmm(V)
            else:
                mask = torch.ones(t, n + t, dtype=torch.bool).tril(n)
                att = nn.functional.scaled_dot_product_attention(qkv[0], K, V, attn_mask=mask, scale=1.0)
            x = x + torch.addmm(bo, att.transpose(0, 1).reshape(t, h * d), wo)
            x = x + torch.addmm(b2, self.act(torch.addmm(b1, ln2(x), w1)), w2)
        self.n += t
        return self.dec.final_layer_norm(x[-1:]).mm(self.lm)[0]

    def prime(self, embeds):
        """Feed input embeddings into the cache.

        Parameters
        ----------
        embeds : (t, hidden) tensor

        Returns
        -------
        (V,) tensor
            The logits after the last one.
        """
        return self._run(embeds)

    def step(self, token: int):
        """Feed one token.

        Parameters
        ----------
        token : int

        Returns
        -------
        (V,) tensor
            The next logits.
        """
        return self._run(self.dec.embed_tokens.weight[token][None])


@torch.no_grad()
def decode(model, case, *, sample: bool = False, rng=0, temperature: float = 1.0, top_p: float = 0.95,
           min_new_tokens: int | None = None, max_new_tokens: int | None = None, prefix: bool = True) -> dict:
    """Generate a sac's tokens for a pre-processed case (its sac, if any, is ignored).

    The condition tokens, BOS, the prefix and its separator prime the key-value cache in one forward
    pass; then one token per step under the grammar mask, EOS suppressed for ``min_new_tokens``.
    ``prefix=False`` primes with BOS alone (to show what the ostium prefix contributes).

    Parameters
    ----------
    model : A2Model
    case : A2Case
    sample : bool
        Nucleus sampling (``temperature``, ``top_p``) instead of argmax.
    rng : int or numpy.random.Generator
    temperature, top_p : float
    min_new_tokens, max_new_tokens : int, optional
        Default: the model's parameters.
    prefix : bool

    Returns
    -------
    dict
        ``tokens`` (the continuation, EOS excluded), ``eos`` (whether EOS was chosen), ``seconds``
        and ``tokens_per_second``.
    """
    p = model.params
    lo = p.min_new_tokens if min_new_tokens is None else min_new_tokens
    hi = p.max_new_tokens if max_new_tokens is None else max_new_tokens
    model.eval()
    from .data import A2Case, sequence

    head, n_prefix = sequence(A2Case(np.zeros((0, 3)), np.zeros((0, 3), np.int64), case.prefix_vertices,
                                     case.prefix_faces, case.ring, case.cloud, case.cloud_normals, case.frame),
                              p.resolution)
    head = torch.from_numpy(head[:n_prefix] if prefix else head[:1])[None]
    cond = None
    if model.encoder is not None:
        c, m = groups(case.cloud, p.cond_groups, p.group_size)
        cond = (torch.from_numpy(np.hstack([case.cloud, case.cloud_normals]).astype(np.float32))[None],
                torch.from_numpy(c)[None], torch.from_numpy(m)[None])
    room = p.max_tokens - head.shape[1]
    hi = min(hi, room)
    if hi <= 0:
        raise SynVAGenerationError(f"the prefix ({head.shape[1]} tokens) fills the model's {p.max_tokens} positions")
    gen = torch.Generator().manual_seed(int(np.random.default_rng(rng).integers(2**63 - 1)))
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # one token at a time: more threads only add synchronisation
    try:
        return _decode_loop(model, head, cond, lo, hi, sample, gen, temperature, top_p)
    finally:
        torch.set_num_threads(threads)


def _decode_loop(model, head, cond, lo, hi, sample, gen, temperature, top_p) -> dict:
    p = model.params
    t0 = time.perf_counter()
    primer = model.embed(head, cond)[0]
    kv = KVDecoder(model, primer.shape[0] + hi)
    logits = kv.prime(primer)
    st = GrammarState(p.resolution)
    V = logits.shape[-1]
    toks, eos = [], False
    for i in range(hi):
        ok = torch.from_numpy(st.allowed(V, i >= lo))
        lg = logits.masked_fill(~ok, -math.inf)
        if sample:
            pr = torch.softmax(lg / temperature, -1)
            sp, si = torch.sort(pr, descending=True)
            keep = torch.cumsum(sp, 0) - sp < top_p
            sp = sp * keep
            t = int(si[torch.multinomial(sp / sp.sum(), 1, generator=gen)])
        else:
            t = int(torch.argmax(lg))
        if t == T.EOS:
            eos = True
            break
        toks.append(t)
        st.push(t)
        logits = kv.step(t)
    dt = time.perf_counter() - t0
    return {"tokens": np.asarray(toks, np.int64), "eos": eos, "seconds": dt, "tokens_per_second": len(toks) / max(dt, 1e-9)}


class A2Generator:
    """A trained SynVA-A2 model, usable as ``editing.add_aneurysm(..., generator=gen)``.

    Editing calls ``gen(ostium, rng, vessel=(vertices, faces, loop))`` with the vessel opened at the
    ostium (``needs_vessel``): the opening is the ostium ring, its faces the prefix, the vessel
    around it the condition. The returned sac (vessel coordinates) is open along the ring.

    Parameters
    ----------
    model : A2Model
        Trained (:func:`train_a2`) or loaded (:meth:`load`).
    """

    needs_vessel = True
    __name__ = "SynVA-A2"

    def __init__(self, model: A2Model):
        self.model = model
        self.params = model.params

    def generate(self, case, *, rng=0, sample: bool = False):
        """A sac for a pre-processed case (:func:`synva_lite.a2.generate.generate_case`).

        Parameters
        ----------
        case : A2Case
        rng : int or numpy.random.Generator
        sample : bool

        Returns
        -------
        vertices, faces
            In the A2 frame.
        report : dict
        """
        from .generate import generate_case

        return generate_case(self, case, rng=rng, sample=sample)

    def __call__(self, ostium, rng, vessel=None, *, sample: bool = False):
        from .data import case_from_parts

        if vessel is None:
            raise SynVAInputError("SynVA-A2 needs the opened vessel: call it through editing.add_aneurysm")
        v, f, loop = vessel
        rng = np.random.default_rng(rng)
        case = case_from_parts(v, f, loop, ostium.normal, params=self.params, rng=rng)
        sv, sf, rep = self.generate(case, rng=rng, sample=sample)
        self.last_report = rep
        return case.frame.from_frame(sv), sf

    def save(self, path):
        """Write atomically as plain tensors and numbers (``torch.load(weights_only=True)`` reads it).

        Parameters
        ----------
        path : str or Path

        Returns
        -------
        Path
        """
        from ..checkpoint import save_checkpoint

        return save_checkpoint(path, {"state_dict": self.model.state_dict(), "params": self.params.to_dict()},
                               format="synva-a2-1")

    @classmethod
    def load(cls, path) -> "A2Generator":
        from ..checkpoint import load_checkpoint

        ck = load_checkpoint(path, format="synva-a2-1")
        m = A2Model(A2Params(**ck["params"]))
        m.load_state_dict(ck["state_dict"])
        m.eval()
        return cls(m)

    def with_params(self, **kw) -> "A2Generator":
        """The same weights with other decoding settings.

        Parameters
        ----------
        **kw
            ``min_new_tokens``, ``max_new_tokens``.

        Returns
        -------
        A2Generator
        """
        allowed = {"min_new_tokens", "max_new_tokens"}
        if set(kw) - allowed:
            raise SynVAInputError(f"with_params takes only {sorted(allowed)}, got {sorted(set(kw) - allowed)}")
        m = A2Model(replace(self.params, **kw))
        m.load_state_dict(self.model.state_dict())
        m.eval()
        return A2Generator(m)


__all__ = ["A2Params", "A2Model", "A2Generator", "PointEncoder", "train_a2", "decode", "evaluate_loss",
           "encode_case", "collate", "KVDecoder", "masked_loss", "grammar_mask", "GrammarState", "groups",
           "n_parameters", "sac_noise"]
