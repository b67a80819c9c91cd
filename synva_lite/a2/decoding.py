"""SynVA-A2 decoding: the AMT grammar as a hard mask and key-value-cache decoding.

At inference (Appendix "SynVA-A2") the condition tokens and the ostium prefix prime the key-value
cache, EOS is suppressed for ``min_new_tokens`` steps and each token is chosen by argmax (nucleus
sampling as an option) among those the grammar allows (:class:`~synva_lite.a2.grammar.GrammarState`): coordinates come in
triples, a separator or EOS only after a complete vertex of a strip with at least three vertices, and
a face's three vertices distinct, no face twice, no edge with more than two faces counting the
prefix's (every AMT sequence of a sac obeys this, and an undertrained model's
commonest slips are to repeat a vertex or a face, or to stack faces on one edge).
"""

from __future__ import annotations

import math
import time

import numpy as np

from .._optional import require
from ..errors import SynVAGenerationError, SynVAInputError
from . import tokenizer as T
from .model import A2Model, groups
from .._rng import as_generator
from ..torch_state import torch_state
from .grammar import GrammarState, Snapper, grammar_mask, prefix_tokens  # noqa: F401  (re-exported)

torch = require("torch")
nn = torch.nn

# ---- decoding ----------------------------------------------------------------------------------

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
        self.roles = model.roles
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
        dev = self.lm.device
        self.k = torch.zeros(L, self.h, capacity, self.d, device=dev)
        self.v = torch.zeros(L, self.h, capacity, self.d, device=dev)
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
                mask = torch.ones(t, n + t, dtype=torch.bool, device=x.device).tril(n)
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

    def rewind(self, k: int):
        """Forget the last ``k`` fed positions (the next ones overwrite them in the cache).

        Parameters
        ----------
        k : int
        """
        if not 0 <= k <= self.n:
            raise SynVAInputError(f"k must lie in [0, {self.n}], got {k}")
        self.n -= k

    def step(self, token: int, role: int = 0):
        """Feed one token.

        Parameters
        ----------
        token : int
        role : int
            Its role (:func:`~synva_lite.a2.model.token_roles`), for a model with the role embedding.

        Returns
        -------
        (V,) tensor
            The next logits.
        """
        e = self.dec.embed_tokens.weight[token]
        if self.roles is not None:
            e = e + self.roles.weight[role]
        return self._run(e[None])


@torch.no_grad()
def decode(model, case, *, sample: bool = False, rng=0, temperature: float = 1.0, top_p: float = 0.95,
           min_new_tokens: int | None = None, max_new_tokens: int | None = None, prefix: bool = True,
           snap: float | None = None) -> dict:
    """Generate a sac's tokens for a pre-processed case (its sac, if any, is ignored).

    The condition tokens, BOS, the prefix and its separator prime the key-value cache in one forward
    pass; then one token per step under the grammar mask, EOS suppressed for ``min_new_tokens``.
    ``prefix=False`` primes with BOS alone (to show what the ostium prefix contributes).

    With ``snap`` above 0, a geometric constraint: every completed vertex that lies within ``snap``
    ostium diameters of a ring vertex or of a vertex decoded before becomes that vertex (the
    nearest; the ring first), and the model is fed the snapped coordinates (its cache rewound by
    three positions). A sac closes on the ring exactly and reuses its own vertices exactly, which
    a small model learns only approximately.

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
    snap : float, optional
        Default: the model's ``snap`` parameter.

    Returns
    -------
    dict
        ``tokens`` (the continuation, EOS excluded), ``eos`` (whether EOS was chosen), ``seconds``,
        ``tokens_per_second`` and ``snapped`` (vertices moved onto the ring, onto earlier vertices).
    """
    p = model.params
    lo = p.min_new_tokens if min_new_tokens is None else min_new_tokens
    hi = p.max_new_tokens if max_new_tokens is None else max_new_tokens
    model.eval()
    from .data import A2Case, sequence

    head, n_prefix = sequence(A2Case(np.zeros((0, 3)), np.zeros((0, 3), np.int64), case.prefix_vertices,
                                     case.prefix_faces, case.ring, case.cloud, case.cloud_normals, case.frame),
                              p.resolution)
    dev = next(model.parameters()).device
    head = torch.from_numpy(head[:n_prefix] if prefix else head[:1])[None].to(dev)
    cond = None
    if model.encoder is not None:
        c, m = groups(case.cloud, p.cond_groups, p.group_size)
        cond = (torch.from_numpy(np.hstack([case.cloud, case.cloud_normals]).astype(np.float32))[None].to(dev),
                torch.from_numpy(c)[None].to(dev), torch.from_numpy(m)[None].to(dev))
    room = p.max_tokens - head.shape[1]
    hi = min(hi, room)
    if hi <= 0:
        raise SynVAGenerationError(f"the prefix ({head.shape[1]} tokens) fills the model's {p.max_tokens} positions")
    gen = torch.Generator().manual_seed(int(as_generator(rng).integers(2**63 - 1)))
    snap = p.snap if snap is None else snap
    snapper = None
    if snap > 0:
        ring = T.quantize(np.clip(case.prefix_vertices[case.ring], -0.5, 0.5), p.resolution)
        snapper = Snapper(ring, snap * p.n_max * p.resolution)
    with torch_state(threads=1):  # one token at a time: more threads only add synchronisation
        return _decode_loop(model, head, cond, lo, hi, sample, gen, temperature, top_p, snapper,
                            prefix_tokens(case, p.resolution) if prefix else None)


def _decode_loop(model, head, cond, lo, hi, sample, gen, temperature, top_p, snapper=None, prefix=None) -> dict:
    p = model.params
    t0 = time.perf_counter()
    primer = model.embed(head, cond)[0]
    kv = KVDecoder(model, primer.shape[0] + hi)
    logits = kv.prime(primer)
    st = GrammarState(p.resolution)
    if prefix is not None:
        st.add_prefix(*prefix, eos_needs_ring=p.eos_needs_ring)
    V = logits.shape[-1]
    toks, eos = [], False
    for i in range(hi):
        ok = torch.from_numpy(st.allowed(V, i >= lo)).to(logits.device)
        lg = logits.masked_fill(~ok, -math.inf)
        if sample:
            pr = torch.softmax(lg / temperature, -1).cpu()  # sampled on the CPU with its seeded generator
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
        role = 4 + (1 + st.coords if t != st.sep else 0)  # a sac token: x, y, z or separator
        st.push(t)
        logits = kv.step(t, role)
        if snapper is not None and t != st.sep and st.coords == 0:  # a vertex is complete
            v = np.asarray(toks[-3:]) - T.OFFSET
            w = snapper(v)
            if (w != v).any() and st.snap_ok(w + T.OFFSET):  # never into a degenerate, repeated or fourth face
                kv.rewind(3)
                toks[-3:] = (w + T.OFFSET).tolist()
                st.replace_vertex(toks[-3:])
                for j, x in enumerate(toks[-3:]):
                    logits = kv.step(int(x), 5 + j)
    dt = time.perf_counter() - t0
    return {"tokens": np.asarray(toks, np.int64), "eos": eos, "seconds": dt,
            "tokens_per_second": len(toks) / max(dt, 1e-9),
            "snapped": tuple(snapper.counts) if snapper is not None else (0, 0)}


__all__ = ["decode", "KVDecoder"]
