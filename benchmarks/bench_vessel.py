"""Per-stage timings of generate_vessel and the ratio to the paper-faithful dense 200^3 SDF.

Run: .venv/bin/python benchmarks/bench_vessel.py [--n 10]
The dense field is timed on a fixed fraction of the 200^3 grid (whole z-slabs) and scaled up.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from synva_lite import generate_vessel  # noqa: E402
from synva_lite.geometry.sdf import SDFParams, dense_sdf, narrow_band_sdf  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=10)
    ap.add_argument("--dense-fraction", type=float, default=0.02)
    args = ap.parse_args()
    generate_vessel(seed=10_000)  # warm-up: numba compilation, imports
    stages: dict = {}
    totals = []
    for seed in range(args.n):
        t = time.perf_counter()
        v = generate_vessel(seed=seed)
        totals.append(time.perf_counter() - t)
        for k, x in v.timings.items():
            stages.setdefault(k, []).append(x)
    print(f"generate_vessel over {args.n} seeds (one core):")
    for k, xs in stages.items():
        print(f"  {k:15s} mean {np.mean(xs):7.3f} s   max {np.max(xs):7.3f} s")
    mean_total = float(np.mean(totals))
    print(f"  {'wall':15s} mean {mean_total:7.3f} s   max {np.max(totals):7.3f} s")

    p = SDFParams()
    cl = v.centerlines
    nz = max(1, int(round(p.resolution * args.dense_fraction)))
    t = time.perf_counter()
    dense_sdf(cl.points, cl.radii, p, window=((0, 0, p.resolution // 2), (p.resolution, p.resolution, nz)))
    dense_part = time.perf_counter() - t
    dense_full = dense_part * p.resolution / nz
    t = time.perf_counter()
    narrow_band_sdf(cl.points, cl.radii, p)
    nb = time.perf_counter() - t
    rest = mean_total - float(np.mean(stages["sdf"]))
    print(f"dense 200^3 SDF (measured on {nz} of {p.resolution} z-slabs, scaled): {dense_full:8.1f} s")
    print(f"narrow-band SDF, same vessel:                          {nb:8.3f} s  ({dense_full / nb:,.0f}x faster)")
    print(f"paper-faithful dense pipeline estimate:                {dense_full + rest:8.1f} s")
    print(f"ratio dense pipeline / generate_vessel:                {(dense_full + rest) / mean_total:8.0f}x")


if __name__ == "__main__":
    main()
