"""SynVA-V1 speed on one core: topology sampling (trees per second, against decoding without the
key-value cache), TreeFlowNet sampling of 100 geometries with 100 Euler steps, training steps
(the paper's objective, with the ablation's extra terms, with the flat Transformer backbone).

    python benchmarks/bench_v1.py
    python benchmarks/bench_v1.py --draws 40   # also: the contact check against meshing, on
                                               # trees drawn from models/v1_real.pt


The models are freshly initialised at the sizes the table uses (topology GPT 4 x 128; TreeFlowNet
width 48, 4 blocks): speed does not depend on the weights, only the tree sizes do, so the sampled
topologies are capped at 24 events (the training trees have 2 to 24).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from synva_lite import generate_vessel  # noqa: E402
from synva_lite.trees import from_centerlines  # noqa: E402
from synva_lite.v1 import topology as T  # noqa: E402
from synva_lite.v1.flow import _batch_loss, node_vectors, sample_geometry  # noqa: E402
from synva_lite.checkpoint import n_parameters  # noqa: E402
from synva_lite.v1.treeflownet import FlowParams, build_flow_model  # noqa: E402
from synva_lite.trees.representation.tree import TreeStats  # noqa: E402


def naive_sampling(model, n, max_events, seed=0):
    """The baseline: re-run the whole prefix every step (no key-value cache), same mask."""
    torch.manual_seed(seed)
    ids = torch.full((n, 1), T.BOS, dtype=torch.long)
    mask = T.GrammarMask(max_events)
    with torch.no_grad():
        for _ in range(2 * max_events + 1):
            logits = model(ids).logits[:, -1]
            logits = mask(ids, logits)
            nxt = torch.multinomial(torch.softmax(logits, -1), 1)
            ids = torch.cat([ids, nxt], dim=1)
            if ((ids == T.EOS) | (ids == T.PAD)).any(dim=1).all():
                break
    return ids


def _train_steps(fp, four, fast, stats, rng, steps: int = 10):
    """Mean seconds per training step of a fresh model, and the nodes in a batch."""
    from scipy.spatial.transform import Rotation

    from synva_lite.v1.flow import rotated

    flow = build_flow_model(fp)
    flow.train()
    opt = torch.optim.AdamW(flow.parameters(), lr=1e-3)
    st = (torch.as_tensor(stats.mean, dtype=torch.float32), torch.as_tensor(stats.scale, dtype=torch.float32))
    g = torch.Generator().manual_seed(0)
    t = time.perf_counter()
    for k in range(steps + 1):
        if k == 1:  # the first step (allocations, first calls) is not timed
            t = time.perf_counter()
        batch = [(rotated(tr, R), f(R)) for tr, f in zip(four, fast)
                 for R in (Rotation.random(random_state=rng).as_matrix() for _ in range(4))]
        loss, _ = _batch_loss(flow, fp, stats, st, batch, g)
        opt.zero_grad()
        loss.backward()
        opt.step()
    return (time.perf_counter() - t) / steps, sum(len(x) for x, _ in batch)


def main():
    torch.set_num_threads(1)
    topo = T.build_model(T.TopologyParams())
    topo.eval()
    print(f"topology GPT: {n_parameters(topo):,} parameters")
    for n, ev in ((256, 24), (512, 24), (256, 48)):
        t = time.perf_counter()
        draws = T.sample_topologies(topo, n, seed=0, max_events=ev, batch_size=n)
        dt = time.perf_counter() - t
        print(f"  sample {n} topologies (<= {ev} events, key-value cache): {dt:.2f} s -> {n / dt:.0f} trees/s; "
              f"median {int(np.median([len(p) for p in draws]))} nodes")
    t = time.perf_counter()
    naive_sampling(topo, 256, 24)
    dt_naive = time.perf_counter() - t
    t = time.perf_counter()
    T.sample_topologies(topo, 256, seed=0, max_events=24, batch_size=256)
    dt = time.perf_counter() - t
    print(f"  naive decoding (no cache), 256 trees: {dt_naive:.2f} s (x{dt_naive / dt:.1f} the cached time)")

    fp = FlowParams(width=48, layers=4)
    flow = build_flow_model(fp)
    flow.eval()
    print(f"TreeFlowNet (width 48, 4 blocks): {n_parameters(flow):,} parameters")
    trees = [from_centerlines(generate_vessel(seed=s).centerlines, spacing=1.0) for s in range(100)]
    stats = TreeStats.from_vectors(np.vstack([node_vectors(tr, fp) for tr in trees]))
    nodes = sum(len(t) for t in trees)
    t = time.perf_counter()
    sample_geometry(flow, stats, [tr.parent for tr in trees], fp, seed=0)
    dt = time.perf_counter() - t
    print(f"  sample 100 geometries ({nodes} nodes, 100 Euler steps): {dt:.2f} s")
    t = time.perf_counter()
    sample_geometry(flow, stats, [tr.parent for tr in trees[:10]], fp, seed=0)
    print(f"  sample 10 geometries: {time.perf_counter() - t:.2f} s (batching 100 is x"
          f"{10 * (time.perf_counter() - t) / dt:.1f} faster per tree than 10 at a time)")
    from scipy.spatial.transform import Rotation

    from synva_lite.trees.representation.frames import RotatedSteps, encode_steps
    from synva_lite.v1.flow import centred, rotated

    rng = np.random.default_rng(0)
    four = [centred(tr) for tr in trees[:4]]
    fast = [RotatedSteps(tr) for tr in four]
    dt_plain = None
    for name, knobs in (("the paper's objective", {}),
                        ("+ physiological family and anti-curl-back (ablation)",
                         {"physio_weight": 1.0, "curl_weight": 1.0}),
                        ("flat Transformer backbone (ablation)", {"backbone": "transformer"})):
        dt, n = _train_steps(FlowParams(width=48, layers=4, **knobs), four, fast, stats, rng)
        dt_plain = dt_plain or dt
        print(f"  training step, {name} (4 trees x 4 rotated copies, {n} nodes, OT pairing, steps in parent "
              f"frames): {dt:.3f} s (x{dt / dt_plain:.2f})")
    Rs = [Rotation.random(random_state=rng).as_matrix() for _ in range(50)]
    t = time.perf_counter()
    for R in Rs:
        for f in fast:
            f(R)
    t_fast = time.perf_counter() - t
    t = time.perf_counter()
    for R in Rs:
        for tr in four:
            encode_steps(rotated(tr, R))
    t_naive = time.perf_counter() - t
    print(f"  steps of a rotated copy in parent frames: {1e3 * t_fast / 200:.2f} ms (RotatedSteps), "
          f"{1e3 * t_naive / 200:.2f} ms re-running the frame recursion (x{t_naive / t_fast:.0f})")


def contacts_against_meshing(draws: int, checkpoint: Path):
    """How well :func:`branch_contacts` predicts a failed meshing, the time skipping saves, and the
    contact guidance of :meth:`V1Generator.sample` against the paper's plain sampler."""
    from synva_lite import SynVAError
    from synva_lite.trees import branch_contacts, to_mesh
    from synva_lite.v1 import V1Generator
    from synva_lite.v1.flow import CONTACT_GUIDANCE

    gen = V1Generator.load(checkpoint)
    for label, lam in (("plain sampler", 0.0), (f"contact guidance {CONTACT_GUIDANCE}", CONTACT_GUIDANCE)):
        t = time.perf_counter()
        trees = gen.sample(draws, rng=0, contact_guidance=lam)
        t_sample = time.perf_counter() - t
        table = {}
        t_check = t_mesh = t_mesh_bad = 0.0
        for tr in trees:
            t = time.perf_counter()
            touch = len(branch_contacts(tr)) > 0
            t_check += time.perf_counter() - t
            t = time.perf_counter()
            try:
                to_mesh(tr)
                ok = True
            except (SynVAError, ValueError):
                ok = False
            dt = time.perf_counter() - t
            t_mesh += dt
            t_mesh_bad += dt if touch else 0.0
            table[(touch, ok)] = table.get((touch, ok), 0) + 1
        meshed = sum(v for (c, ok), v in table.items() if ok)
        kept = sum(v for (c, _), v in table.items() if not c)
        print(f"{checkpoint.name}, {label}: {draws} trees in {t_sample:.1f} s, median "
              f"{int(np.median([len(t) for t in trees]))} nodes; {meshed} mesh as genus 0")
        for c in (False, True):
            print(f"  {'contacts' if c else 'no contacts'}: meshed {table.get((c, True), 0)}, "
                  f"failed {table.get((c, False), 0)}")
        print(f"  contact check: {t_check / draws * 1e3:.1f} ms per tree; meshing {t_mesh / draws:.2f} s per tree")
        print(f"  time per meshed vessel: {t_mesh / max(meshed, 1):.2f} s meshing every draw (naive), "
              f"{(t_check + t_mesh - t_mesh_bad) / max(table.get((False, True), 0), 1):.2f} s skipping the "
              f"{draws - kept} trees with contacts")


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--draws", type=int, default=0, help="trees drawn for the contact check (0: skip it)")
    ap.add_argument("--checkpoint", type=Path, default=Path(__file__).resolve().parents[1] / "models" / "v1_real.pt")
    a = ap.parse_args()
    main()
    if a.draws:
        contacts_against_meshing(a.draws, a.checkpoint)
