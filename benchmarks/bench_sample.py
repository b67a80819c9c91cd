"""Per-stage timings of generate_sample and the ratio to the paper-faithful dense pipeline.

Run: .venv/bin/python benchmarks/bench_sample.py [--n 10] [--vessel p1|tree] [--baseline REV]
``--baseline REV`` times the package as committed at ``REV`` on the same seeds, interleaved with this
one (a worker process under the old code; for each seed one sample from each, taking turns at going
first), so that a change of the machine's speed during the run affects both alike; it prints both
tables and the ratio of the mean seconds per sample (retries included).
The dense pipeline is this pipeline with the dense 200^3 SDF in place of the narrow band (its SDF
time measured on a fraction of the grid, as in bench_vessel.py; P1 only).

Every run also checks the samples' guarantees over its consecutive seeds: each is valid
(``SynVASample.validate``) within its retries, with one opening per vessel end (``--vessel tree``
with ``--n 200``: the issue's 200 consecutive seeds of aneurysms on multi-bifurcation trees).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections import Counter

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from synva_lite import generate_sample  # noqa: E402
from synva_lite.geometry.sdf import SDFParams  # noqa: E402
from _timing import baseline_worker, dense_sdf_seconds, print_stages, time_stages  # noqa: E402


def serve(vessel: str) -> None:
    """Worker of ``--baseline``: one seed per line in, its wall time and stage times as JSON out."""
    generate_sample(seed=10_000, vessel=vessel)
    print("ready", flush=True)
    for line in sys.stdin:
        t = time.perf_counter()
        x = generate_sample(seed=int(line), vessel=vessel)
        print(json.dumps({"wall": time.perf_counter() - t, "stages": x.meta["timings_seconds"],
                          "attempts": x.meta["attempts"]["total"]}), flush=True)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=10)
    ap.add_argument("--vessel", choices=("p1", "tree"), default="p1")
    ap.add_argument("--baseline", metavar="REV", help="also time the package as committed at REV (git)")
    ap.add_argument("--serve", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.serve:
        return serve(args.vessel)
    generate_sample(seed=10_000, vessel=args.vessel)
    made, old = [], []
    with baseline_worker(args.baseline, __file__, ["--serve", "--vessel", args.vessel]) as ask:

        def make(seed):
            if ask is not None and seed % 2:
                old.append(ask(seed))
            made.append(generate_sample(seed=seed, vessel=args.vessel))
            if ask is not None and not seed % 2:
                old.append(ask(seed))
            return made[-1]

        s, stages, mean_total = time_stages(make, lambda s: s.meta["timings_seconds"], range(args.n),
                                            f"generate_sample(vessel={args.vessel!r})")
    guarantees(made, args.vessel)
    print(f"summary: mean={mean_total:.4f} s per sample over {args.n} consecutive seeds, retries included")
    if args.baseline:
        before = float(np.mean([r["wall"] for r in old]))
        print_stages({k: [r["stages"][k] for r in old if k in r["stages"]] for k in old[0]["stages"]},
                     [r["wall"] for r in old], f"the same seeds with synva_lite at {args.baseline}, interleaved")
        same = sum(r["attempts"] == x.meta["attempts"]["total"] for r, x in zip(old, made))
        print(f"against {args.baseline}: {before:.3f} -> {mean_total:.3f} s per sample ({before / mean_total:.2f}x); "
              f"same attempts on {same}/{len(made)} seeds")
    if args.vessel != "p1":
        return
    p = SDFParams()
    cl = [np.asarray(c) * s.meta["normalization"]["scale"] + np.asarray(s.meta["normalization"]["center"])
          for c in s.centerlines]
    radii = s.radii * s.meta["normalization"]["scale"]
    nz = 4
    dense_full = dense_sdf_seconds(cl, radii, p, nz)
    sdf_mean = float(np.mean(stages["vessel_sdf"]))
    dense_pipeline = mean_total - sdf_mean + dense_full
    print(f"dense 200^3 SDF (scaled from {nz} slabs): {dense_full:7.1f} s")
    print(f"paper-faithful dense pipeline estimate:   {dense_pipeline:7.1f} s "
          f"-> ratio {dense_pipeline / mean_total:.0f}x")


def guarantees(samples, vessel: str) -> None:
    """Print how many samples are valid, how many vessel ends have one opening each, and the retries."""
    valid = [x.validate() for x in samples]
    ends = [x.meta["vessel_draws"]["n_bifurcations"] + 2 if vessel == "tree" else 3 for x in samples]
    one_each = sum(v["boundary_loops"] == e for v, e in zip(valid, ends))
    tries = Counter(x.meta["attempts"]["total"] for x in samples)
    print(f"guarantees over seeds 0 to {len(samples) - 1}: valid {sum(v['ok'] for v in valid)}/{len(samples)}; "
          f"one opening per vessel end {one_each}/{len(samples)}; attempts per sample "
          + ", ".join(f"{k}: {c}" for k, c in sorted(tries.items())))
    if vessel == "tree":
        n = Counter(x.meta["vessel_draws"]["n_bifurcations"] for x in samples)
        strat = Counter(x.meta["strategy"] for x in samples)
        print("  bifurcations per tree " + ", ".join(f"{k}: {c}" for k, c in sorted(n.items()))
              + "; strategies " + ", ".join(f"{k}: {c}" for k, c in sorted(strat.items())))


if __name__ == "__main__":
    main()
