"""Shared helpers of the benchmark scripts: time a generator over seeds and print per-stage tables."""

from __future__ import annotations

import time

import numpy as np


def time_stages(make, timings_of, seeds, title: str):
    """Run ``make(seed)`` for each seed, print mean/max seconds per stage and of the wall time.

    Returns ``(last_result, stages, mean_wall)`` where ``stages`` maps stage -> list of seconds.
    """
    stages: dict = {}
    totals = []
    out = None
    for seed in seeds:
        t = time.perf_counter()
        out = make(seed)
        totals.append(time.perf_counter() - t)
        for k, x in timings_of(out).items():
            stages.setdefault(k, []).append(x)
    width = max(len(k) for k in [*stages, "wall"]) + 2
    print(f"{title} over {len(totals)} seeds (one core):")
    for k, xs in stages.items():
        print(f"  {k:{width}s} mean {np.mean(xs):7.3f} s   max {np.max(xs):7.3f} s")
    mean_wall = float(np.mean(totals))
    print(f"  {'wall':{width}s} mean {mean_wall:7.3f} s   max {np.max(totals):7.3f} s")
    return out, stages, mean_wall


def dense_sdf_seconds(polylines, radii, params, n_slabs: int) -> float:
    """Seconds of the paper's dense SDF over the whole grid, timed on ``n_slabs`` z-slabs and scaled."""
    from synva_lite.geometry.sdf import dense_sdf

    r = params.resolution
    t = time.perf_counter()
    dense_sdf(polylines, radii, params, window=((0, 0, r // 2), (r, r, n_slabs)))
    return (time.perf_counter() - t) * r / n_slabs
