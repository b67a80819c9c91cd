"""SynVA-A2 at CPU scale: a decoder-only OPT over AMT tokens, conditioned on a vessel point cloud.

This module holds the parameters, the network (:class:`A2Model`) and the trained generator
(:class:`A2Generator`); training is in :mod:`synva_lite.a2.train`, decoding in
:mod:`synva_lite.a2.decoding`.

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

Decoding follows the AMT grammar with a hard mask (:func:`~synva_lite.a2.decoding.grammar_mask`): coordinates come in
triples, a separator or EOS only after a complete vertex of a strip with at least three vertices, and
a face's three vertices distinct, no face twice and no edge with more than two faces, the prefix's
counted (every AMT sequence of a sac obeys this).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

import numpy as np

from .._optional import require
from ..errors import SynVAInputError, check_int, check_range
from . import tokenizer as T
from .._rng import as_generator

torch = require("torch")
nn = torch.nn

from .encoder import PointEncoder, groups  # noqa: E402  (the condition encoder; re-exported here)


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
    prefix : {"ostium_faces", "ring_edges"}
        The ostium prefix: every vessel face with an ostium vertex (the paper's), or one face per
        ring edge (shorter; :func:`~synva_lite.a2.data.prefix_mesh`).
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
    steps : int
        When above 0, train for exactly this many optimizer steps instead of ``epochs`` epochs (the
        scaling study compares data sizes at equal compute).
    eval_every : int
        With validation cases, also measure the validation loss every this many steps (0: once per
        epoch only); the curve goes into the history.
    dropout : float
    noise_amplitude, noise_frequency, noise_falloff : float
        Simplex noise on the sac along its normals (frame units); the weight rises smoothly from 0 at
        the ostium to 1 at ``noise_falloff`` from it.
    rotate : bool
        The augmentation's random z-rotation (off only to overfit a test case).
    use_condition : bool
        False: no point-cloud tokens (the paper's ablation).
    role_embedding : bool
        Add a learned embedding of each token's grammatical role (x, y or z coordinate, separator;
        prefix or sac) to its input embedding (:func:`token_roles`).
    min_new_tokens, max_new_tokens : int
        EOS is suppressed for the first ``min_new_tokens`` decoded tokens; decoding stops after
        ``max_new_tokens``.
    snap : float
        Decoding's vertex snapping radius in ostium diameters (0: off;
        :func:`~synva_lite.a2.decoding.decode`).
    eos_needs_ring : bool
        Decoding allows EOS only once every ring edge has its sac face (besides ``min_new_tokens``).
    seed, threads : int
    device : str
        Where the model trains and decodes: ``"cpu"``, ``"cuda"`` or ``"cuda:N"`` (the paper-scale
        configuration, :meth:`paper`, wants a GPU); checkpoints are always written from the CPU.
    """

    resolution: int = 256
    min_faces: int = 80
    max_faces: int = 160
    prefix: str = "ostium_faces"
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
    steps: int = 0
    eval_every: int = 0
    dropout: float = 0.0
    noise_amplitude: float = 0.004
    noise_frequency: float = 8.0
    noise_falloff: float = 0.05
    rotate: bool = True
    use_condition: bool = True
    role_embedding: bool = False
    min_new_tokens: int = 150
    max_new_tokens: int = 1200
    snap: float = 0.0
    eos_needs_ring: bool = False
    seed: int = 0
    threads: int = 2
    device: str = "cpu"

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
        check_int("steps", self.steps, lo=0)
        check_int("eval_every", self.eval_every, lo=0)
        from .data import PREFIXES

        if self.prefix not in PREFIXES:
            raise SynVAInputError(f"prefix must be one of {PREFIXES}, got {self.prefix!r}")
        if not isinstance(self.device, str) or not (self.device == "cpu" or self.device.startswith("cuda")):
            raise SynVAInputError(f"device must be 'cpu', 'cuda' or 'cuda:N', got {self.device!r}")
        check_int("min_new_tokens", self.min_new_tokens, lo=0)
        check_range("snap", self.snap, 0.0, 0.5)
        check_int("max_new_tokens", self.max_new_tokens, lo=1)

    @classmethod
    def paper(cls, **overrides) -> "A2Params":
        """The paper's configuration: OPT-350M's size (24 layers x 1024, 16 heads, feed-forward 4096),
        sacs of up to 1,600 faces, AMT at resolution 256, 20,000 cloud points in 257 condition tokens
        (the ShapeVAE's count), 400 epochs at a peak learning rate of 1e-4.

        It is meant for a GPU (``device="cuda"``); the trainable point encoder stands in for the
        frozen ShapeVAE, and OPT-350M's 512-wide embedding projection is left out (the key-value
        decoder needs embeddings as wide as the model).

        Parameters
        ----------
        **overrides
            Any field (a test shrinks it to run the same code path on a CPU).

        Returns
        -------
        A2Params
        """
        base = dict(hidden=1024, layers=24, heads=16, ffn=4096, max_faces=1600, resolution=256, n_points=20000,
                    cond_groups=256, group_size=64, max_tokens=8192, epochs=400, lr=1e-4, batch_size=8,
                    min_new_tokens=150, max_new_tokens=7000)
        return cls(**{**base, **overrides})

    def torch_device(self):
        """The ``torch.device`` of :attr:`device`, checked against what this machine has.

        Returns
        -------
        torch.device

        Raises
        ------
        SynVAInputError
            For a CUDA device this machine does not have.
        """
        dev = torch.device(self.device)
        if dev.type == "cuda" and not torch.cuda.is_available():
            raise SynVAInputError(f"device={self.device!r}, but torch finds no CUDA GPU here (use device='cpu')")
        return dev

    def to_dict(self) -> dict:
        """The settings as a plain dict (checkpoints store it).

        Returns
        -------
        dict
        """
        return asdict(self)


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
        self.roles = None
        if p.role_embedding:
            self.roles = nn.Embedding(N_ROLES, p.hidden)
            nn.init.normal_(self.roles.weight, std=0.02)

    def embed(self, tokens, cond=None, sac_start=None):
        """Input embeddings: the condition tokens (when the model has them) before the token embeddings
        (plus, with ``role_embedding``, each token's role, :func:`token_roles`).

        Parameters
        ----------
        tokens : (B, L) long tensor
        cond : (cloud, centres, members), optional
        sac_start : (B,) long tensor, optional
            Where each row's sac begins (``n_prefix``); default: no sac token in ``tokens``.

        Returns
        -------
        (B, n_cond + L, hidden) tensor
        """
        e = self.opt.get_input_embeddings()(tokens)
        if self.roles is not None:
            e = e + self.roles(token_roles(tokens, self.params.resolution, sac_start))
        if self.encoder is None:
            return e
        return torch.cat([self.encoder(*cond), e], 1)

    def forward(self, tokens, cond=None, sac_start=None):
        """Logits predicting ``tokens[:, 1:]`` from the condition and ``tokens[:, :-1]``.

        Parameters
        ----------
        tokens : (B, L) long tensor
        cond : (cloud, centres, members), optional
        sac_start : (B,) long tensor, optional
            Each row's ``n_prefix`` (only the role embedding reads it).

        Returns
        -------
        (B, L - 1, V) tensor
        """
        out = self.opt(inputs_embeds=self.embed(tokens[:, :-1], cond, sac_start), use_cache=False)
        return out.logits[:, self.n_cond:]


#: role ids of :func:`token_roles`: 0 special or separator, 1-3 an x, y or z coordinate; +4 in the sac
N_ROLES = 8


def token_roles(tokens, resolution: int, sac_start=None):
    """Each token's role: special or separator (0), or the x, y or z coordinate of a vertex (1, 2, 3),
    plus 4 from the sac's first token on.

    The role follows from the AMT grammar (coordinates in triples, restarted after every separator),
    so it is known at every decoding step; as an input embedding it spares a small model inferring
    which coordinate comes next from the count since the last separator (PolyGen's vertex model
    embeds the coordinate index the same way).

    Parameters
    ----------
    tokens : (B, L) long tensor
    resolution : int
    sac_start : (B,) long tensor, optional
        The index of each row's first sac token; None: no sac token.

    Returns
    -------
    (B, L) long tensor
    """
    sep = T.separator(resolution)
    coord = (tokens >= T.OFFSET) & (tokens < sep)
    c = torch.cumsum(coord.long(), 1)
    last = torch.cummax(torch.where(coord, torch.zeros_like(c), c), 1).values  # coordinates before the last break
    role = torch.where(coord, 1 + (c - last - 1) % 3, torch.zeros_like(c))
    if sac_start is not None:
        pos = torch.arange(tokens.shape[1], device=tokens.device)[None]
        role = role + 4 * (pos >= sac_start.to(tokens.device)[:, None]).long()
    return role


class A2Generator:
    """A trained SynVA-A2 model, usable as ``editing.add_aneurysm(..., sac=gen)`` (an :class:`~synva_lite.editing.generators.AneurysmGenerator`).

    Editing calls ``gen(ostium, rng, vessel=(vertices, faces, loop))`` with the vessel opened at the
    ostium (``needs_vessel``): the opening is the ostium ring, its faces the prefix, the vessel
    around it the condition. The returned sac (vessel coordinates) is open along the ring.

    Parameters
    ----------
    model : A2Model
        Trained (:func:`~synva_lite.a2.train.train_a2`) or loaded (:meth:`load`).
    """

    needs_vessel = True
    __name__ = "SynVA-A2"
    # the SHA-256 of the checkpoint file it was loaded from (None for a model trained in this process)
    checkpoint_sha256 = None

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
        rng = as_generator(rng)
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

        state = {k: v.detach().cpu() for k, v in self.model.state_dict().items()}
        return save_checkpoint(path, {"state_dict": state, "params": self.params.to_dict()},
                               format="synva-a2-1")

    @classmethod
    def load(cls, path, *, device: str = "cpu") -> "A2Generator":
        """A generator from a checkpoint written by :meth:`save`.

        Parameters
        ----------
        path : str or Path
        device : str
            Where to run it (whatever device it was trained on).

        Returns
        -------
        A2Generator
        """
        from ..checkpoint import load_checkpoint

        from ..io import file_sha256

        ck = load_checkpoint(path, format="synva-a2-1")
        p = A2Params(**{**ck["params"], "device": device})
        m = A2Model(p)
        m.load_state_dict(ck["state_dict"])
        m.to(p.torch_device()).eval()
        gen = cls(m)
        gen.checkpoint_sha256 = file_sha256(path)  # a dataset records which model grew its sacs
        return gen

    def with_params(self, **kw) -> "A2Generator":
        """The same weights with other decoding settings.

        Parameters
        ----------
        **kw
            ``min_new_tokens``, ``max_new_tokens``, ``device``, ``snap``, ``eos_needs_ring``.

        Returns
        -------
        A2Generator
        """
        allowed = {"min_new_tokens", "max_new_tokens", "device", "snap", "eos_needs_ring"}
        if set(kw) - allowed:
            raise SynVAInputError(f"with_params takes only {sorted(allowed)}, got {sorted(set(kw) - allowed)}")
        p = replace(self.params, **kw)
        m = A2Model(p)
        m.load_state_dict({k: v.detach().cpu() for k, v in self.model.state_dict().items()})
        m.to(p.torch_device()).eval()
        return A2Generator(m)


__all__ = ["A2Params", "A2Model", "A2Generator", "PointEncoder", "groups", "token_roles", "N_ROLES"]
