"""Per-stage timings of generate_sample and the ratio to the paper-faithful dense pipeline.

Run: .venv/bin/python benchmarks/bench_sample.py [--n 10] [--vessel p1|tree] [--baseline REV]
``--baseline REV`` first runs the same measurement against the package as committed at ``REV`` and
prints both, with the ratio of the mean seconds per sample (retries included).
The dense pipeline is this pipeline with the dense 200^3 SDF in place of the narrow band (its SDF
time measured on a fraction of the grid, as in bench_vessel.py; P1 only).

Every run also checks the samples' guarantees over its consecutive seeds: each is valid
(``SynVASample.validate``) within its retries, with one opening per vessel end (``--vessel tree``
with ``--n 200``: the issue's 200 consecutive seeds of aneurysms on multi-bifurcation trees).
"""

from __future__ import annotations

import argparse
import os
from collections import Counter

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from synva_lite import generate_sample  # noqa: E402
from synva_lite.geometry.sdf import SDFParams  # noqa: E402
from _timing import baseline_output, dense_sdf_seconds, summary_value, time_stages  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=10)
    ap.add_argument("--vessel", choices=("p1", "tree"), default="p1")
    ap.add_argument("--baseline", metavar="REV", help="also time the package as committed at REV (git)")
    args = ap.parse_args()
    if args.baseline:
        old = baseline_output(args.baseline, __file__, ["--n", str(args.n), "--vessel", args.vessel])
        print(f"--- synva_lite at {args.baseline} ---\n{old}\n--- synva_lite here ---")
    generate_sample(seed=10_000, vessel=args.vessel)
    made = []

    def make(seed):
        made.append(generate_sample(seed=seed, vessel=args.vessel))
        return made[-1]

    s, stages, mean_total = time_stages(make, lambda s: s.meta["timings_seconds"], range(args.n),
                                        f"generate_sample(vessel={args.vessel!r})")
    guarantees(made, args.vessel)
    print(f"summary: mean={mean_total:.4f} s per sample over {args.n} consecutive seeds, retries included")
    if args.baseline:
        before = summary_value(old, "mean")
        print(f"against {args.baseline}: {before:.3f} -> {mean_total:.3f} s per sample ({before / mean_total:.2f}x)")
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
