"""Per-stage timings of generate_sample and the ratio to the paper-faithful dense pipeline.

Run: .venv/bin/python benchmarks/bench_sample.py [--n 10]
The dense pipeline is this pipeline with the dense 200^3 SDF in place of the narrow band (its SDF
time measured on a fraction of the grid, as in bench_vessel.py).
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from synva_lite import generate_sample  # noqa: E402
from synva_lite.geometry.sdf import SDFParams, dense_sdf  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=10)
    args = ap.parse_args()
    generate_sample(seed=10_000)
    stages: dict = {}
    totals = []
    for seed in range(args.n):
        t = time.perf_counter()
        s = generate_sample(seed=seed)
        totals.append(time.perf_counter() - t)
        for k, x in s.meta["timings_seconds"].items():
            stages.setdefault(k, []).append(x)
    print(f"generate_sample over {args.n} seeds (one core):")
    for k, xs in stages.items():
        print(f"  {k:22s} mean {np.mean(xs):7.3f} s   max {np.max(xs):7.3f} s")
    mean_total = float(np.mean(totals))
    print(f"  {'wall':22s} mean {mean_total:7.3f} s   max {np.max(totals):7.3f} s")
    p = SDFParams()
    cl = [np.asarray(c) * s.meta["normalization"]["scale"] + np.asarray(s.meta["normalization"]["center"])
          for c in s.centerlines]
    radii = s.radii * s.meta["normalization"]["scale"]
    nz = 4
    t = time.perf_counter()
    dense_sdf(cl, radii, p, window=((0, 0, p.resolution // 2), (p.resolution, p.resolution, nz)))
    dense_full = (time.perf_counter() - t) * p.resolution / nz
    sdf_mean = float(np.mean(stages["vessel_sdf"]))
    dense_pipeline = mean_total - sdf_mean + dense_full
    print(f"dense 200^3 SDF (scaled from {nz} slabs): {dense_full:7.1f} s")
    print(f"paper-faithful dense pipeline estimate:   {dense_pipeline:7.1f} s "
          f"-> ratio {dense_pipeline / mean_total:.0f}x")


if __name__ == "__main__":
    main()
