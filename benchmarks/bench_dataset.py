"""Dataset throughput: samples/s with 1 and 2 worker processes, and the cost of resuming.

Run: .venv/bin/python benchmarks/bench_dataset.py [--n 16] [--baseline REV]
``--baseline REV`` first runs the same measurement against the package as committed at ``REV``.
The rates include starting the worker processes (a few seconds), so small ``--n`` understates them.
The naive baseline is the serial loop (1 worker). "resume" is a rerun over a complete dataset:
what every finished sample costs to verify (SHA-256 of its files) before nothing is redone.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

from synva_lite import dataset as D  # noqa: E402
from _timing import baseline_output, summary_value  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=16)
    ap.add_argument("--baseline", metavar="REV", help="also time the package as committed at REV (git)")
    args = ap.parse_args()
    if args.baseline:
        old = baseline_output(args.baseline, __file__, ["--n", str(args.n)])
        print(f"--- synva_lite at {args.baseline} ---\n{old}\n--- synva_lite here ---")
    with tempfile.TemporaryDirectory() as tmp:
        rates = {}
        for w in (1, 2):
            t = time.perf_counter()
            D.generate(Path(tmp) / f"w{w}", args.n, seed=0, workers=w, progress=False)
            dt = time.perf_counter() - t
            rates[w] = args.n / dt
            print(f"workers={w}: {dt:6.2f} s for {args.n} samples -> {rates[w]:5.2f} samples/s")
        t = time.perf_counter()
        D.generate(Path(tmp) / "w1", args.n, seed=0, workers=1, progress=False)
        dt = time.perf_counter() - t
        print(f"resume over a complete dataset: {dt:6.3f} s ({1000 * dt / args.n:.1f} ms per sample verified)")
        t = time.perf_counter()
        D.validate_dataset(Path(tmp) / "w1", progress=False)
        dt = time.perf_counter() - t
        print(f"validate (hashes, format, mesh checks): {1000 * dt / args.n:.1f} ms per sample")
        print(f"speed-up of 2 workers over the serial loop: {rates[2] / rates[1]:.2f}x "
              f"(50,000 samples at this rate: {50_000 / rates[2] / 3600:.1f} h on 2 cores)")
        print(f"summary: rate2={rates[2]:.3f} samples/s with 2 workers, rate1={rates[1]:.3f} with 1")
        if args.baseline:
            b2, b1 = summary_value(old, "rate2"), summary_value(old, "rate1")
            print(f"against {args.baseline}: 2 workers {b2:.2f} -> {rates[2]:.2f} samples/s ({rates[2] / b2:.2f}x), "
                  f"1 worker {b1:.2f} -> {rates[1]:.2f}")


if __name__ == "__main__":
    main()
