"""Run every benchmark and write its output to ``benchmarks/results/<name>.txt`` (``make bench``).

Each file starts with the command, when it ran, how long it took and on what machine, then holds
the script's own output: per-stage timings and the ratio to the naive baseline. The user guide's
"Benchmarks" page includes these files as they are, so the numbers it shows are the measured ones.

    python benchmarks/run_all.py              # every benchmark
    python benchmarks/run_all.py bench_v1     # some of them
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

HERE = Path(__file__).resolve().parent

#: script -> the arguments its committed output was made with (the defaults unless the figure needs more)
RUNS = {
    "bench_vessel": [],
    "bench_sample": ["--n", "100", "--baseline", "fd2d334"],
    "bench_placement_check": ["--n", "500"],
    "bench_proximity": [],
    "bench_morphology": [],
    "bench_dataset": ["--n", "100", "--baseline", "fd2d334"],
    "bench_growth": ["--pool", "1000", "3000", "--dask", "1000"],
    "bench_cfd": [],
    "bench_trees": [],
    "bench_tubes": ["--p1", "10", "--trees", "5"],
    "bench_v1": ["--draws", "40"],
    "bench_segmentation": [],
    "bench_a2": [],
    "bench_editing": [],
    "bench_sources": ["--intra"],
    "bench_v1_source": [],
}


def machine() -> str:
    """CPU model, core count, Python and torch versions, in one line."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        import torch
        tv = torch.__version__
    except ImportError:
        tv = "absent"
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, torch {tv}"


def run(name: str, args: list, out_dir: Path) -> bool:
    """Run one benchmark; write its output atomically; True when it exited 0."""
    cmd = [sys.executable, str(HERE / f"{name}.py"), *args]
    shown = " ".join(["python", f"benchmarks/{name}.py", *args])
    print(f"{shown} ...", flush=True)
    start, t0 = datetime.now(timezone.utc), time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=HERE.parent)
    secs = time.perf_counter() - t0
    if r.returncode != 0:
        print(f"  failed (exit {r.returncode}) after {secs:.0f} s; {out_dir / (name + '.txt')} kept as it was\n"
              + r.stderr[-2000:], flush=True)
        return False
    text = (f"# {shown}\n# {start:%Y-%m-%d %H:%M} UTC, {secs:.0f} s wall; {machine()}\n\n" + r.stdout)
    tmp = out_dir / f".{name}.txt.tmp"
    tmp.write_text(text)
    tmp.replace(out_dir / f"{name}.txt")
    print(f"  {secs:.0f} s -> {out_dir / (name + '.txt')}", flush=True)
    return True


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*", help=f"benchmarks to run (default: all of {', '.join(RUNS)})")
    ap.add_argument("--out", type=Path, default=HERE / "results", help="folder of the output files")
    a = ap.parse_args(argv)
    unknown = [n for n in a.names if n not in RUNS]
    if unknown:
        ap.error(f"unknown benchmark(s) {unknown}; choose from {list(RUNS)}")
    a.out.mkdir(parents=True, exist_ok=True)
    failed = [n for n in (a.names or RUNS) if not run(n, RUNS[n], a.out)]
    if failed:
        print(f"failed: {failed}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
