"""SynVA-V1 as a dataset's vessel source (``dataset.generate(vessel=V1Generator.load(path))``).

    python benchmarks/bench_v1_source.py [--seeds N] [--checkpoint PATH]

One labeled sample per consecutive seed 0 .. N-1 (``V1Generator.labeled_sample``, the per-sample
work of the dataset source) on one core with the committed ``models/v1_real.pt``: the share of
seeds with a valid sample within their attempts, the ostium strategies (P1's split: half
bifurcation), why vessel draws were redrawn, the seconds per sample (median, 95th percentile,
max) and where they went (V1 draws, tree meshing, the sample stages), and the slowest seeds.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from synva_lite import SynVAError  # noqa: E402
from synva_lite.v1 import V1Generator  # noqa: E402

REDRAWS = ("unbranched", "contacts", "implausible", "mesh_failed", "openings_failed")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=200)
    ap.add_argument("--checkpoint", default=str(Path(__file__).resolve().parents[1] / "models" / "v1_real.pt"))
    args = ap.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    gen = V1Generator.load(args.checkpoint)
    draw_s = [0.0]

    def timed(stage):  # the time in the topology GPT and TreeFlowNet
        def run(*a, **k):
            t = time.perf_counter()
            try:
                return stage(*a, **k)
            finally:
                draw_s[0] += time.perf_counter() - t
        return run

    gen._topologies, gen._geometry = timed(gen._topologies), timed(gen._geometry)
    rows = []
    t_all = time.perf_counter()
    for seed in range(args.seeds):
        draw_s[0] = 0.0
        t = time.perf_counter()
        try:
            s = gen.labeled_sample(seed)
            ok, why = s.validate()["ok"], None
            d = s.meta["source"]["draws"]
            strategy, attempts = s.meta["strategy"], s.meta["attempts"]["total"]
        except SynVAError as exc:
            ok, why, d, strategy, attempts = False, str(exc)[:160], {}, None, None
        sec = time.perf_counter() - t
        rows.append(dict(seed=seed, ok=ok, why=why, strategy=strategy, attempts=attempts, seconds=sec,
                         draw=draw_s[0], mesh=d.get("mesh_seconds", np.nan), drawn=d.get("drawn", np.nan),
                         **{k: d.get(k, 0) for k in REDRAWS}))
        r = rows[-1]
        print(f"seed {seed:3d}: {'ok ' if ok else 'FAILED'} {strategy or '':12s} {sec:6.1f} s (draws {r['draw']:.1f}, "
              f"meshing {r['mesh']:.1f}), {r['drawn']} trees drawn" + (f": {why}" if why else ""), flush=True)
    total = time.perf_counter() - t_all
    n = len(rows)
    sec = np.array([r["seconds"] for r in rows])
    okr = [r for r in rows if r["ok"]]
    print(f"\n{args.seeds} consecutive seeds, checkpoint {Path(args.checkpoint).name}, one core "
          f"({os.cpu_count()} on the machine), {total / 60:.1f} min")
    print(f"valid within the attempts: {len(okr)}/{n} ({100 * len(okr) / n:.1f} %)")
    c = Counter(r["strategy"] for r in okr)
    print("strategies: " + ", ".join(f"{k} {v} ({100 * v / max(len(okr), 1):.0f} %)" for k, v in sorted(c.items())))
    print(f"seconds per sample: median {np.median(sec):.1f}, mean {sec.mean():.1f}, 95th percentile "
          f"{np.percentile(sec, 95):.1f}, max {sec.max():.1f}")
    parts = {k: np.nansum([r[k] for r in rows]) for k in ("draw", "mesh")}
    rest = sec.sum() - parts["draw"] - parts["mesh"]
    print(f"where the time went: V1 draws {100 * parts['draw'] / sec.sum():.0f} %, tree meshing "
          f"{100 * parts['mesh'] / sec.sum():.0f} %, sample stages (ostium, sac, union, openings, labels, "
          f"validation) {100 * rest / sec.sum():.0f} %")
    drawn = np.nansum([r["drawn"] for r in rows])
    print(f"trees drawn: {int(drawn)} ({drawn / n:.2f} per sample); redrawn: "
          + ", ".join(f"{k} {int(sum(r[k] for r in rows))}" for k in REDRAWS))
    print("slowest seeds:")
    for r in sorted(rows, key=lambda r: -r["seconds"])[:5]:
        print(f"  seed {r['seed']}: {r['seconds']:.1f} s = draws {r['draw']:.1f} + meshing {r['mesh']:.1f} "
              f"({r['drawn']} trees: " + ", ".join(f"{k} {r[k]}" for k in REDRAWS if r[k]) + f") + sample "
              f"stages {r['seconds'] - r['draw'] - r['mesh']:.1f} ({r['attempts']} attempts, {r['strategy']})")
    for r in rows:
        if not r["ok"]:
            print(f"  failed seed {r['seed']}: {r['why']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
