"""SynVA-A2 speed on one core: tokenisation, pre-processing, a training step, decoding.

    python benchmarks/bench_a2.py [--real IntrA_FOLDER] [--cases 20]   # default: the data root's IntrA

Per stage, on real IntrA sacs: the AMT encoding against MeshAnything V2's literal search (networkx-free
but the same linear scan of unvisited faces, ``tests/test_a2.py::brute_force_strips``), the case
pre-processing (frame, quadric simplification, prefix, cropped cloud), one training step (forward +
backward + AdamW, batch 4, with the augmentation's re-tokenisation) and decoding with the hand-written
key-value decoder against transformers' own cached forward pass and against recomputing the whole
sequence each step (no cache). The issue's budget: at least 1,000 tokens per second for the default
model.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from synva_lite import data  # noqa: E402
from synva_lite.a2 import data as D  # noqa: E402
from synva_lite.a2 import decoding as DEC  # noqa: E402
from synva_lite.a2 import model as M  # noqa: E402
from synva_lite.a2 import train as TR  # noqa: E402
from synva_lite.a2 import tokenizer as T  # noqa: E402
from synva_lite.checkpoint import n_parameters  # noqa: E402


def hf_decode(model, case, n, *, cache=True):
    """Greedy decoding through transformers' forward pass (with its cache, or recomputing all)."""
    p = model.params
    head, n_prefix = D.sequence(case, p.resolution)
    tok = torch.from_numpy(head[:n_prefix])[None]
    c, m = M.groups(case.cloud, p.cond_groups, p.group_size)
    cond = (torch.from_numpy(np.hstack([case.cloud, case.cloud_normals]).astype(np.float32))[None],
            torch.from_numpy(c)[None], torch.from_numpy(m)[None])
    with torch.no_grad():
        emb = model.embed(tok, cond)
        out = model.opt(inputs_embeds=emb, use_cache=cache)
        kv, logits = (out.cache if cache else None), out.logits[0, -1]
        seq = emb
        for _ in range(n):
            t = int(torch.argmax(logits[3:])) + 3
            e = model.opt.get_input_embeddings()(torch.tensor([[t]]))
            if cache:
                out = model.opt(inputs_embeds=e, cache=kv, use_cache=True)
                kv = out.cache
            else:
                seq = torch.cat([seq, e], 1)
                out = model.opt(inputs_embeds=seq, use_cache=False)
            logits = out.logits[0, -1]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--real", default=None, help="IntrA folder (default: the data root's, synva fetch intra)")
    ap.add_argument("--cases", type=int, default=20)
    a = ap.parse_args()
    if a.real is None:
        if not data.available("intra"):
            raise SystemExit(f"bench_a2 needs the IntrA cases: get them with {data.fetch_command('intra')}, or pass --real")
        a.real = str(data.locate("intra"))
    torch.set_num_threads(1)
    from data_fetch.convert import intra_cases
    from test_a2 import brute_force_strips

    raw = [c.load()[:3] for c in list(intra_cases(a.real))[: a.cases]]
    p = M.A2Params(threads=1)

    t = time.perf_counter()
    cases = [D.case_from_labeled(v, f, lab, params=p) for v, f, lab in raw]
    dt = time.perf_counter() - t
    print(f"pre-process {len(cases)} real cases (frame, simplify to <= {p.max_faces} faces, prefix, "
          f"{p.n_points}-point cloud): {1e3 * dt / len(cases):.0f} ms per case")

    from synva_lite.labeled import extract_submesh, submeshes

    sacs = []
    for v, f, lab in raw:
        sv, sf, _ = extract_submesh(v, f, submeshes(f, lab)[1])
        sacs.append(T.normalize_unit_cube(sv)[0:1] + (sf,))
    nf = sum(len(s[1]) for s in sacs)
    t = time.perf_counter()
    toks = [T.tokenize(v, f, 256) for v, f in sacs]
    t_ours = time.perf_counter() - t
    t = time.perf_counter()
    for tk in toks:
        T.strips(tk.faces)
    t_strips = time.perf_counter() - t
    t = time.perf_counter()
    for tk in toks:
        brute_force_strips(tk.faces)
    t_naive = time.perf_counter() - t
    ratio = np.mean([tk.ratio_to_naive for tk in toks])
    print(f"AMT tokenize {len(toks)} raw sacs ({nf:,} faces): {1e3 * t_ours:.0f} ms "
          f"({1e6 * t_ours / nf:.1f} us per face; the strip walk {1e3 * t_strips:.0f} ms of it); the literal "
          f"strip search (a linear scan of the unvisited faces per step): {1e3 * t_naive:.0f} ms, "
          f"x{t_naive / t_strips:.0f} the strip walk; tokens per face {9 * ratio:.2f} ({100 * ratio:.0f} % of the naive 9)")
    lens = [len(D.sequence(c, p.resolution)[0]) for c in cases]
    print(f"sequence (BOS, prefix, separator, sac, EOS): median {np.median(lens):.0f} tokens, max {max(lens)}")

    model = M.A2Model(p)
    print(f"default model: {n_parameters(model):,} parameters ({p.layers} x {p.hidden}, {p.heads} heads)")
    opt = torch.optim.AdamW(model.parameters(), lr=p.lr)
    rng = np.random.default_rng(0)
    grouping = [M.groups(c.cloud, p.cond_groups, p.group_size) for c in cases[:4]]
    for threads in (1, 2):
        torch.set_num_threads(threads)
        times = []
        for _ in range(3):
            t = time.perf_counter()
            items = [TR.encode_case(c, p, rng) for c in cases[:4]]
            t_enc = time.perf_counter() - t
            tok, mask, cond = TR.collate(items, grouping)
            loss = TR.masked_loss(model, tok, mask, cond)
            opt.zero_grad()
            loss.backward()
            opt.step()
            times.append(time.perf_counter() - t)
        print(f"training step, batch 4 ({tok.shape[1]} tokens padded), {threads} thread(s): {min(times):.2f} s "
              f"(augmentation + tokenisation {t_enc:.2f} s of it; {tok.numel() / min(times):,.0f} tokens/s)")
    torch.set_num_threads(1)
    model.eval()
    n = 400
    r = DEC.decode(model, cases[0], min_new_tokens=n, max_new_tokens=n)
    t = time.perf_counter()
    hf_decode(model, cases[0], n, cache=True)
    t_hf = time.perf_counter() - t
    t = time.perf_counter()
    hf_decode(model, cases[0], 100, cache=False)
    t_nocache = (time.perf_counter() - t) * n / 100
    print(f"decode {n} tokens after the condition and a {D.sequence(cases[0])[1]}-token prefix: "
          f"{r['tokens_per_second']:,.0f} tokens/s with the KV decoder ({r['seconds']:.2f} s); transformers' cached "
          f"forward {n / t_hf:,.0f} tokens/s (x{t_hf / r['seconds']:.1f} slower); no cache (first 100, scaled) "
          f"{n / t_nocache:,.0f} tokens/s (x{t_nocache / r['seconds']:.0f} slower)")
    print(f"budget: >= 1,000 tokens/s -> {'met' if r['tokens_per_second'] >= 1000 else 'NOT met'}")


if __name__ == "__main__":
    main()
