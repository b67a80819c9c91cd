"""SynVA-V1 topology model: trees as event sequences, a grammar mask, and a small GPT-2 (paper,
Appendix "SynVA-V1", "Architecture" and "Training Details").

**The grammar** (70 tokens). A tree in pre-order is a sequence of *events*: the root, then every
node whose child count is not 1. Event ``e`` is the pair ``(l_e, d_e)``: ``l_e`` in 0..63 is the
number of single-child nodes passed in pre-order since the previous event, ``d_e`` the event's child
count (0 leaf, 2 bifurcation, 1 only for a root that continues with one child). Tokens:
``l`` -> ``l`` (0..63), ``d`` -> ``64 + d``, BOS 67, EOS 68, PAD 69; a tree is
``BOS l0 d0 l1 d1 ... EOS`` with ``l0 = 0``. The open-slot count ``1 + sum_e (d_e - 1)`` reaches 0
exactly at the last event.

**The mask** (:class:`GrammarMask`, a transformers ``LogitsProcessor``): tokens alternate length
and degree; the first length is 0; degree 1 only at the root event; EOS exactly when the slot count
is 0 and never before. So that every draw ends within ``max_events`` events, only leaves are allowed
once the remaining budget equals the open slots. Every decoded sequence expands into a valid
binary tree (tested on 10,000 draws).

**The model**: ``GPT2LMHeadModel`` (transformers) with 4 layers, width 128, 4 heads, dropout 0.15;
AdamW (lr 3e-4, weight decay 0.02), cosine schedule, next-token cross-entropy; nucleus sampling
(temperature 1.0, top-p 0.95).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import SynVAInputError, check_int, check_range
from ..torch_state import torch_state

N_LENGTH = 64
DEG0 = 64  # degree token d -> DEG0 + d
BOS, EOS, PAD = 67, 68, 69
VOCAB = 70


# ---- trees <-> events <-> tokens ------------------------------------------------------------------

def child_counts_from_parent(parent) -> np.ndarray:
    """Child counts of a pre-order parent array.

    Parameters
    ----------
    parent : (n,) int
        -1 for the root.

    Returns
    -------
    (n,) int64
    """
    p = np.asarray(parent, np.int64)
    return np.bincount(p[1:], minlength=len(p)).astype(np.int64) if len(p) else np.zeros(0, np.int64)


def events_from_child_counts(cc) -> list:
    """The events of a pre-order child-count sequence (see the module docstring).

    Parameters
    ----------
    cc : (n,) int
        Child counts, each 0, 1 or 2.

    Returns
    -------
    list of (int, int)
        ``(l, d)``: ``l`` single-child nodes, then a node of degree ``d``.
    """
    cc = np.asarray(cc, np.int64)
    if len(cc) == 0:
        raise SynVAInputError("child counts: an empty tree has no events")
    if np.any((cc < 0) | (cc > 2)):
        raise SynVAInputError("child counts must be 0, 1 or 2 (a binary tree)")
    events = [(0, int(cc[0]))]
    run = 0
    for c in cc[1:]:
        if c == 1:
            run += 1
            continue
        if run >= N_LENGTH:
            raise SynVAInputError(f"a chain of {run} single-child nodes exceeds the grammar's {N_LENGTH - 1}")
        events.append((run, int(c)))
        run = 0
    if run:
        raise SynVAInputError("child counts end inside a chain (not a complete pre-order tree)")
    return events


def child_counts_from_events(events) -> np.ndarray:
    """The pre-order child counts of an event list (inverse of :func:`events_from_child_counts`).

    Parameters
    ----------
    events : sequence of (int, int)

    Returns
    -------
    (n,) int64
    """
    out = []
    for k, (l, d) in enumerate(events):
        if k == 0 and l != 0:
            raise SynVAInputError("the first event's length must be 0")
        out += [1] * int(l) + [int(d)]
    return np.asarray(out, np.int64)


def parent_from_child_counts(cc) -> np.ndarray:
    """The pre-order parent array of a child-count sequence.

    Parameters
    ----------
    cc : (n,) int

    Returns
    -------
    (n,) int64
        -1 for the root.

    Raises
    ------
    SynVAInputError
        When the counts do not describe one tree.
    """
    cc = np.asarray(cc, np.int64)
    parent = np.full(len(cc), -1, np.int64)
    stack: list = []  # (node, children still to attach)
    for i, c in enumerate(cc):
        if i > 0:
            if not stack:
                raise SynVAInputError(f"child counts: node {i} has no open parent slot")
            j, left = stack[-1]
            parent[i] = j
            if left == 1:
                stack.pop()
            else:
                stack[-1] = (j, left - 1)
        if c > 0:
            stack.append((i, int(c)))
    if stack:
        raise SynVAInputError("child counts: open child slots remain at the end")
    return parent


def encode(parent) -> list:
    """The token ids of a pre-order tree.

    Parameters
    ----------
    parent : (n,) int

    Returns
    -------
    list of int
        ``[BOS, l0, d0, ..., EOS]``.
    """
    toks = [BOS]
    for l, d in events_from_child_counts(child_counts_from_parent(parent)):
        toks += [l, DEG0 + d]
    return toks + [EOS]


def decode(tokens) -> np.ndarray:
    """The parent array of a token sequence (BOS optional; stops at EOS; PAD ignored).

    Parameters
    ----------
    tokens : sequence of int

    Returns
    -------
    (n,) int64
    """
    t = [int(x) for x in tokens if int(x) != PAD]
    if t and t[0] == BOS:
        t = t[1:]
    if EOS in t:
        t = t[:t.index(EOS)]
    if len(t) % 2:
        raise SynVAInputError("tokens: a length without its degree")
    ev = []
    for l, d in zip(t[0::2], t[1::2]):
        if not (0 <= l < N_LENGTH) or not (DEG0 <= d <= DEG0 + 2):
            raise SynVAInputError(f"tokens: ({l}, {d}) is not a (length, degree) pair")
        ev.append((l, d - DEG0))
    return parent_from_child_counts(child_counts_from_events(ev))


# ---- the mask -------------------------------------------------------------------------------------

def allowed_mask(input_ids, *, max_events: int):
    """The tokens the grammar allows next for each BOS-prefixed row of ``input_ids``.

    Parameters
    ----------
    input_ids : (B, L) long tensor
    max_events : int
        The event budget: leaves are forced once the remaining events equal the open slots.

    Returns
    -------
    (B, 70) bool tensor
    """
    import torch

    ids = input_ids
    B, L = ids.shape
    gen = ids[:, 1:]
    is_deg = (gen >= DEG0) & (gen <= DEG0 + 2)
    d = torch.where(is_deg, gen - DEG0, torch.ones_like(gen))
    slots = 1 + (d - 1).sum(dim=1)
    n_events = is_deg.sum(dim=1)
    done = (gen == EOS).any(dim=1) if L > 1 else torch.zeros(B, dtype=torch.bool)
    expect_len = (L - 1) % 2 == 0
    m = torch.zeros(B, VOCAB, dtype=torch.bool)
    if expect_len:
        first = n_events == 0
        m[:, :N_LENGTH] = True
        m[first, 1:N_LENGTH] = False
        closed = slots == 0
        m[closed] = False
        m[closed, EOS] = True
    else:
        first = n_events == 0
        m[:, DEG0] = True
        m[:, DEG0 + 2] = True
        m[first, DEG0 + 1] = True
        # budget: with this event counted, leaves only once the remaining events equal the open slots
        remaining = max_events - (n_events + 1)
        tight = remaining < slots + 1
        m[tight & ~first, DEG0 + 2] = False
        m[tight & first, DEG0 + 2] = False
        m[tight & first, DEG0 + 1] = remaining[tight & first] >= slots[tight & first]
    m[done] = False
    m[done, PAD] = True
    return m


class GrammarMask:
    """Logits processor: ``-inf`` on every token the grammar forbids (see the module docstring).

    Usable as a transformers ``LogitsProcessor`` (``__call__(input_ids, scores)``) or on its own.

    Parameters
    ----------
    max_events : int
        The event budget (see :func:`allowed_mask`).
    """

    def __init__(self, max_events: int = 64):
        self.max_events = check_int("max_events", max_events, 1)

    def __call__(self, input_ids, scores):
        m = allowed_mask(input_ids, max_events=self.max_events).to(scores.device)
        return scores.masked_fill(~m, float("-inf"))


# ---- the model ------------------------------------------------------------------------------------

@dataclass(frozen=True)
class TopologyParams:
    """GPT-2 size and training settings (the paper's: 4 layers, 128 wide, 4 heads, dropout 0.15;
    AdamW lr 3e-4, weight decay 0.02, cosine schedule, batch 32).

    Attributes
    ----------
    n_layer, n_embd, n_head : int
    dropout : float
    max_tokens : int
        The positional table's length.
    lr, weight_decay : float
    epochs, batch_size, seed : int
    """

    n_layer: int = 4
    n_embd: int = 128
    n_head: int = 4
    dropout: float = 0.15
    max_tokens: int = 256
    lr: float = 3e-4
    weight_decay: float = 0.02
    epochs: int = 160
    batch_size: int = 32
    seed: int = 0

    def __post_init__(self):
        check_int("n_layer", self.n_layer, 1)
        check_int("n_embd", self.n_embd, 8)
        check_int("n_head", self.n_head, 1)
        if self.n_embd % self.n_head:
            raise SynVAInputError(f"n_embd ({self.n_embd}) must be a multiple of n_head ({self.n_head})")
        check_range("dropout", self.dropout, 0.0, 1.0, hi_open=True)
        check_int("max_tokens", self.max_tokens, 8)
        check_range("lr", self.lr, 0.0, lo_open=True)
        check_range("weight_decay", self.weight_decay, 0.0)
        check_int("epochs", self.epochs, 1)
        check_int("batch_size", self.batch_size, 1)
        check_int("seed", self.seed, 0)


class _quiet_transformers:
    """Silence transformers' advisory log lines (a padding hint that does not apply to our
    BOS-only prompts, a loss-type notice) so that notebooks print the same output every run."""

    def __enter__(self):
        from transformers.utils import logging as tl

        self._level = tl.get_verbosity()
        tl.set_verbosity_error()

    def __exit__(self, *exc):
        from transformers.utils import logging as tl

        tl.set_verbosity(self._level)
        return False


def build_model(params: TopologyParams | None = None):
    """A freshly initialised ``GPT2LMHeadModel`` over the 70-token grammar.

    Parameters
    ----------
    params : TopologyParams, optional

    Returns
    -------
    transformers.GPT2LMHeadModel
    """
    from transformers import GPT2Config, GPT2LMHeadModel

    p = TopologyParams() if params is None else params
    cfg = GPT2Config(vocab_size=VOCAB, n_positions=p.max_tokens, n_embd=p.n_embd, n_layer=p.n_layer,
                     n_head=p.n_head, resid_pdrop=p.dropout, embd_pdrop=p.dropout, attn_pdrop=p.dropout,
                     bos_token_id=BOS, eos_token_id=EOS, pad_token_id=PAD)
    with torch_state(seed=p.seed):
        return GPT2LMHeadModel(cfg)


def _batch(seqs):
    import torch

    L = max(len(s) for s in seqs)
    ids = torch.full((len(seqs), L), PAD, dtype=torch.long)
    att = torch.zeros((len(seqs), L), dtype=torch.long)
    for i, s in enumerate(seqs):
        ids[i, :len(s)] = torch.tensor(s)
        att[i, :len(s)] = 1
    labels = ids.masked_fill(att == 0, -100)
    return ids, att, labels


def train_topology(parents, params: TopologyParams | None = None, *, progress: bool = True):
    """Train the topology GPT on trees given by their parent arrays; returns ``(model, history)``.

    ``history["loss"]`` holds the mean next-token cross-entropy per epoch. Same data and seed,
    same weights (single process).

    Parameters
    ----------
    parents : sequence of (n,) int
    params : TopologyParams, optional
    progress : bool

    Returns
    -------
    model : transformers.GPT2LMHeadModel
    history : dict
    """
    import torch
    from tqdm.auto import tqdm
    from transformers import get_cosine_schedule_with_warmup

    p = TopologyParams() if params is None else params
    seqs = [encode(par) for par in parents]
    if not seqs:
        raise SynVAInputError("parents: no training tree")
    if max(len(s) for s in seqs) > p.max_tokens:
        raise SynVAInputError(f"a tree needs {max(len(s) for s in seqs)} tokens; raise max_tokens ({p.max_tokens})")
    model = build_model(p)
    opt = torch.optim.AdamW(model.parameters(), lr=p.lr, weight_decay=p.weight_decay)
    steps = p.epochs * math.ceil(len(seqs) / p.batch_size)
    sched = get_cosine_schedule_with_warmup(opt, num_warmup_steps=min(100, steps // 10), num_training_steps=steps)
    g = torch.Generator().manual_seed(p.seed)
    hist = {"loss": []}
    with torch_state(seed=p.seed), _quiet_transformers():
        model.train()
        for _ in tqdm(range(p.epochs), desc="topology", unit="epoch", disable=not progress):
            order = torch.randperm(len(seqs), generator=g).tolist()
            tot, cnt = 0.0, 0
            for s in range(0, len(order), p.batch_size):
                ids, att, labels = _batch([seqs[i] for i in order[s:s + p.batch_size]])
                loss = model(input_ids=ids, attention_mask=att, labels=labels).loss
                opt.zero_grad()
                loss.backward()
                opt.step()
                sched.step()
                tot += float(loss.detach()) * len(ids)
                cnt += len(ids)
            hist["loss"].append(tot / cnt)
    model.eval()
    return model, hist


def sample_topologies(model, n: int, *, seed: int = 0, top_p: float = 0.95, temperature: float = 1.0,
                      max_events: int = 64, batch_size: int = 256) -> list:
    """``n`` parent arrays drawn by nucleus sampling under the grammar mask.

    The same ``seed``, ``n`` and ``batch_size`` give the same trees (rows of a batch share one
    random stream, so a different batch size gives different, equally valid, draws).

    Parameters
    ----------
    model : transformers.GPT2LMHeadModel
    n : int
    seed : int
    top_p, temperature : float
    max_events : int
    batch_size : int

    Returns
    -------
    list of (k,) int64
        Parent arrays.
    """
    import torch
    from transformers import LogitsProcessorList

    check_int("n", n, 1)
    if 2 * max_events + 2 > model.config.n_positions:
        raise SynVAInputError(f"max_events={max_events} needs {2 * max_events + 2} positions; the model has "
                              f"{model.config.n_positions}")
    out = []
    proc = LogitsProcessorList([GrammarMask(max_events)])
    with torch_state(seed=int(seed)), torch.no_grad(), _quiet_transformers():
        for s in range(0, n, batch_size):
            b = min(batch_size, n - s)
            ids = torch.full((b, 1), BOS, dtype=torch.long)
            gen = model.generate(ids, attention_mask=torch.ones_like(ids), do_sample=True, top_p=top_p,
                                 temperature=temperature, top_k=0, max_new_tokens=2 * max_events + 1,
                                 logits_processor=proc, pad_token_id=PAD, eos_token_id=EOS, bos_token_id=BOS)
            out += [decode(row.tolist()) for row in gen]
    return out


__all__ = ["encode", "decode", "events_from_child_counts", "child_counts_from_events", "child_counts_from_parent",
           "parent_from_child_counts", "allowed_mask", "GrammarMask", "TopologyParams",
           "build_model", "train_topology", "sample_topologies", "BOS", "EOS", "PAD", "VOCAB", "DEG0", "N_LENGTH"]
