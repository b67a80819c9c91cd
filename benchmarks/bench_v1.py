"""SynVA-V1 speed on one core: topology sampling (trees per second, against decoding without the
key-value cache), TreeFlowNet sampling of 100 geometries with 100 Euler steps, training steps.

    python benchmarks/bench_v1.py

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
from synva_lite.v1.flow import _batch_loss, sample_geometry  # noqa: E402
from synva_lite.checkpoint import n_parameters  # noqa: E402
from synva_lite.v1.treeflownet import FlowParams, build_flow_model  # noqa: E402
from synva_lite.trees.tree import TreeStats  # noqa: E402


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
    stats = TreeStats.fit(trees)
    nodes = sum(len(t) for t in trees)
    t = time.perf_counter()
    sample_geometry(flow, stats, [tr.parent for tr in trees], fp, seed=0)
    dt = time.perf_counter() - t
    print(f"  sample 100 geometries ({nodes} nodes, 100 Euler steps): {dt:.2f} s")
    t = time.perf_counter()
    sample_geometry(flow, stats, [tr.parent for tr in trees[:10]], fp, seed=0)
    print(f"  sample 10 geometries: {time.perf_counter() - t:.2f} s (batching 100 is x"
          f"{10 * (time.perf_counter() - t) / dt:.1f} faster per tree than 10 at a time)")
    flow.train()
    opt = torch.optim.AdamW(flow.parameters(), lr=1e-3)
    st = (torch.as_tensor(stats.mean, dtype=torch.float32), torch.as_tensor(stats.scale, dtype=torch.float32))
    g = torch.Generator().manual_seed(0)
    from scipy.spatial.transform import Rotation

    from synva_lite.v1.flow import rotated

    rng = np.random.default_rng(0)
    batch = [rotated(tr, Rotation.random(random_state=rng).as_matrix()) for tr in trees[:4] for _ in range(4)]
    t = time.perf_counter()
    for _ in range(10):
        loss, _ = _batch_loss(flow, fp, stats, st, batch, g)
        opt.zero_grad()
        loss.backward()
        opt.step()
    dt = (time.perf_counter() - t) / 10
    print(f"  training step (4 trees x 4 rotated copies, {sum(len(x) for x in batch)} nodes, OT pairing): {dt:.3f} s")


if __name__ == "__main__":
    main()
