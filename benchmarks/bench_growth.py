"""Dataset cost as the work grows: one folder extended step by step, on the process pool and on Dask.

Run: .venv/bin/python benchmarks/bench_growth.py [--pool 1000 5000] [--dask 1000] [--workers 2]

For each scheduler a dataset folder (seed 0, the paper's parameters) is generated to the first size,
then extended to the next (``generate`` with a larger ``n`` resumes: it verifies the samples already
there, SHA-256 of every file, and makes only the new ones). Each step prints the samples made, the
seconds and samples/s of the step, the seconds its resume check took, the seconds to rebuild the
index and the card over all n samples (the serial part, timed again by itself), and the peak
resident memory of the largest worker process. The last lines extrapolate to 50,000 samples on a
16-worker Dask cluster from the measured per-worker rate, with the serial parts at their measured
growth.
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

from synva_lite import dataset as D  # noqa: E402
from synva_lite.dataset.writer import record_is_complete, sample_id  # noqa: E402
from synva_lite.dataset.index import read_record  # noqa: E402


def _peak_child_mb() -> float:
    return resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0


def _resume_seconds(root: Path, n: int) -> float:
    """What a rerun spends verifying n finished samples before it makes anything."""
    t = time.perf_counter()
    for i in range(n):
        record_is_complete(root, read_record(root / "records" / f"{sample_id(i)}.json"), verify="hash")
    return time.perf_counter() - t


def grow(root: Path, sizes, workers: int, scheduler) -> list[dict]:
    rows, prev = [], 0
    for n in sizes:
        resume = _resume_seconds(root, prev) if prev else 0.0
        t = time.perf_counter()
        card = D.generate(root, n, seed=0, workers=workers, scheduler=scheduler, progress=False)
        dt = time.perf_counter() - t
        t = time.perf_counter()
        D.write_index(root, config=card["config"], n=n, seconds=card["timings_seconds"]["last_run"])
        t_index = time.perf_counter() - t
        made = n - prev
        rows.append(dict(n=n, made=made, seconds=dt, rate=made / max(dt - resume, 1e-9), resume=resume,
                         index=t_index, peak_mb=_peak_child_mb(), failed=card["counts"]["failed"]))
        prev = n
    return rows


def one(name: str, sizes, workers: int) -> list[dict]:
    """One scheduler's growth, in a process of its own (so the peak memory is its workers')."""
    tmp = Path(tempfile.mkdtemp(prefix="synva-growth-"))
    try:
        return grow(tmp / name, sorted(sizes), workers, None if name == "pool" else "local")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def main():
    import json
    import subprocess
    import sys

    ap = argparse.ArgumentParser()
    ap.add_argument("--pool", type=int, nargs="*", default=[1000, 5000])
    ap.add_argument("--dask", type=int, nargs="*", default=[1000])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--one", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one:
        print(json.dumps(one(args.one, args.pool if args.one == "pool" else args.dask, args.workers)))
        return
    results = {}
    for name, sizes in (("pool", args.pool), ("dask", args.dask)):
        if not sizes:
            continue
        argv = [sys.executable, __file__, "--one", name, "--workers", str(args.workers),
                f"--{name}", *map(str, sizes)]
        r = subprocess.run(argv, capture_output=True, text=True)
        if r.returncode != 0:
            raise SystemExit(f"{name} failed:\n{r.stderr[-2000:]}")
        rows = results[name] = json.loads(r.stdout.strip().splitlines()[-1])
        print(f"{name} ({args.workers} workers, {'a Dask LocalCluster' if name == 'dask' else 'local processes'}):")
        print("      n    new  step s  samples/s  resume check s  index+card s  peak MB (largest worker)  failed")
        for r in rows:
            print(f"  {r['n']:5d}  {r['made']:5d}  {r['seconds']:6.0f}  {r['rate']:9.2f}  {r['resume']:14.1f}"
                  f"  {r['index']:12.2f}  {r['peak_mb']:7.0f}  {r['failed']:22d}")
    best = results.get("dask") or results.get("pool")
    if best:
        last = best[-1]
        per_worker = last["rate"] / args.workers
        index_per_sample = last["index"] / last["n"]
        hours = 50_000 / (per_worker * 16) / 3600
        print(f"50,000 samples on 16 Dask workers at the measured {per_worker:.2f} samples/s per worker: "
              f"{hours:.1f} h of generation, then about {index_per_sample * 50_000:.0f} s of index and card "
              f"(serial, {1000 * index_per_sample:.1f} ms per sample at n = {last['n']})")


if __name__ == "__main__":
    main()
