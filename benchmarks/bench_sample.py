"""Per-stage timings of generate_sample and the ratio to the paper-faithful dense pipeline.

Run: .venv/bin/python benchmarks/bench_sample.py [--n 10]
The dense pipeline is this pipeline with the dense 200^3 SDF in place of the narrow band (its SDF
time measured on a fraction of the grid, as in bench_vessel.py).
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from synva_lite import generate_sample  # noqa: E402
from synva_lite.geometry.sdf import SDFParams  # noqa: E402
from _timing import dense_sdf_seconds, time_stages  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=10)
    args = ap.parse_args()
    generate_sample(seed=10_000)
    s, stages, mean_total = time_stages(lambda seed: generate_sample(seed=seed), lambda s: s.meta["timings_seconds"],
                                        range(args.n), "generate_sample")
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


if __name__ == "__main__":
    main()
