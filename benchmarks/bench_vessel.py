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
from synva_lite.geometry.sdf import SDFParams, narrow_band_sdf  # noqa: E402
from _timing import dense_sdf_seconds, time_stages  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=10)
    ap.add_argument("--dense-fraction", type=float, default=0.02)
    args = ap.parse_args()
    generate_vessel(seed=10_000)  # warm-up: numba compilation, imports
    v, stages, mean_total = time_stages(lambda seed: generate_vessel(seed=seed), lambda v: v.timings,
                                        range(args.n), "generate_vessel")

    p = SDFParams()
    cl = v.centerlines
    nz = max(1, int(round(p.resolution * args.dense_fraction)))
    dense_full = dense_sdf_seconds(cl.points, cl.radii, p, nz)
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
