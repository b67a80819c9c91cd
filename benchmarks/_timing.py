"""Shared helpers of the benchmark scripts: time a generator over seeds and print per-stage tables."""

from __future__ import annotations

import contextlib
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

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
    # make() may also have done other work (a baseline's turn): the stage "total" is the sample's own
    if "total" in stages:
        totals = list(stages["total"])
    return out, stages, print_stages(stages, totals, title)


def print_stages(stages: dict, totals, title: str) -> float:
    """Print mean/max seconds per stage and of ``totals``; return the mean of ``totals``."""
    width = max(len(k) for k in [*stages, "wall"]) + 2
    print(f"{title} over {len(totals)} seeds (one core):")
    for k, xs in stages.items():
        print(f"  {k:{width}s} mean {np.mean(xs):7.3f} s   max {np.max(xs):7.3f} s")
    mean_wall = float(np.mean(totals))
    print(f"  {'wall':{width}s} mean {mean_wall:7.3f} s   max {np.max(totals):7.3f} s")
    return mean_wall


def dense_sdf_seconds(polylines, radii, params, n_slabs: int) -> float:
    """Seconds of the paper's dense SDF over the whole grid, timed on ``n_slabs`` z-slabs and scaled."""
    from synva_lite.geometry.sdf import dense_sdf

    r = params.resolution
    t = time.perf_counter()
    dense_sdf(polylines, radii, params, window=((0, 0, r // 2), (r, r, n_slabs)))
    return (time.perf_counter() - t) * r / n_slabs


ROOT = Path(__file__).resolve().parent.parent


@contextlib.contextmanager
def _package_at(rev: str):
    """An environment whose ``PYTHONPATH`` puts ``synva_lite/`` as committed at ``rev`` first.

    The package is unpacked (``git archive``) into a temporary folder, ahead of the editable install;
    the benchmark script itself stays today's, so both runs measure the same thing on the same
    machine.
    """
    with tempfile.TemporaryDirectory(prefix="synva-baseline-") as tmp:
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "synva_lite"], capture_output=True)
        if archive.returncode != 0:
            raise SystemExit(f"--baseline: git archive {rev} failed: {archive.stderr.decode().strip()}")
        subprocess.run(["tar", "-x", "-C", tmp], input=archive.stdout, check=True)
        yield dict(os.environ, PYTHONPATH=os.pathsep.join([tmp, os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep))


def baseline_output(rev: str, script: str, argv: list) -> str:
    """Run ``script`` with ``argv`` against the package as committed at ``rev`` (after this one's
    run or before it, not interleaved) and return its output."""
    with _package_at(rev) as env:
        r = subprocess.run([sys.executable, script, *argv], capture_output=True, text=True, env=env, cwd=ROOT)
    if r.returncode != 0:
        raise SystemExit(f"--baseline: the run at {rev} failed:\n{r.stderr[-2000:]}")
    return r.stdout


class _Worker:
    def __init__(self, proc):
        self.proc = proc

    def __call__(self, seed: int) -> dict:
        self.proc.stdin.write(f"{int(seed)}\n")
        self.proc.stdin.flush()
        line = self.proc.stdout.readline()
        if not line:
            raise SystemExit(f"--baseline: the worker stopped:\n{self.proc.stderr.read()[-2000:]}")
        return json.loads(line)


@contextlib.contextmanager
def baseline_worker(rev, script: str, argv: list):
    """A worker process running ``script argv`` against the package at ``rev``: called with a seed,
    it returns the script's JSON reply; ``None`` without ``rev``."""
    if not rev:
        yield None
        return
    with _package_at(rev) as env:
        proc = subprocess.Popen([sys.executable, script, *argv], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True, env=env, cwd=ROOT)
        try:
            if proc.stdout.readline().strip() != "ready":
                raise SystemExit(f"--baseline: the worker at {rev} did not start:\n{proc.stderr.read()[-2000:]}")
            yield _Worker(proc)
        finally:
            proc.stdin.close()
            proc.wait(timeout=60)


def summary_value(text: str, key: str) -> float:
    """The number after ``key=`` on the output's ``summary:`` line."""

    for line in text.splitlines():
        if line.startswith("summary:"):
            m = re.search(rf"{re.escape(key)}=([0-9.eE+-]+)", line)
            if m:
                return float(m.group(1))
    raise ValueError(f"no summary {key}= in the output")
