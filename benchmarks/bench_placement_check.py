"""The placement check before the union against the assembly alone, side by side on consecutive seeds.

Run: .venv/bin/python benchmarks/bench_placement_check.py [--n 500] [--vessel p1|tree] [--workers 2]

For every seed it generates the sample twice in the same worker, with ``precheck=False`` (the
assembly alone decides, the earlier code path) and ``precheck=True``, and prints:
- whether the two samples are the same (vertices, faces, labels, ostium, morphology, and the meta
  but for the rejected attempts' messages and the timings);
- the attempts each needed, and how the check's verdict on every attempt compares with the
  assembly's: a draw the check rejects must be one the assembly rejects too (else the accepted
  sample would change), and the draws the check lets through that the assembly then rejects for the
  same reason are what it misses;
- the seconds per sample of each, timed on one core per worker.
"""

from __future__ import annotations

import argparse
import os
import time
from multiprocessing import get_context

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from synva_lite import generate_sample  # noqa: E402

THROUGH = ("sac regions", "ostium rings (expected 1)")


def _strip(meta: dict) -> dict:
    m = {k: v for k, v in meta.items() if k != "timings_seconds"}
    att = dict(m["attempts"])
    att["rejected"] = [(r["vessel_attempt"], r["aneurysm_attempt"]) for r in att["rejected"]]
    m["attempts"] = att
    return m


def _same(a, b) -> bool:
    arrays = ("vertices", "faces", "labels")
    if not all(np.array_equal(getattr(a, k), getattr(b, k)) for k in arrays):
        return False
    return (_strip(a.meta) == _strip(b.meta) and a.morphology == b.morphology and a.ostium.keys() == b.ostium.keys()
            and all(np.array_equal(a.ostium[k], b.ostium[k]) for k in a.ostium))


def one(args):
    seed, vessel = args
    t = time.perf_counter()
    old = generate_sample(seed=seed, vessel=vessel, precheck=False)
    t_old = time.perf_counter() - t
    t = time.perf_counter()
    new = generate_sample(seed=seed, vessel=vessel, precheck=True)
    t_new = time.perf_counter() - t
    old_rej = {(r["vessel_attempt"], r["aneurysm_attempt"]): r["problems"] for r in old.meta["attempts"]["rejected"]}
    pre = [(r["vessel_attempt"], r["aneurysm_attempt"]) for r in new.meta["attempts"]["rejected"]
           if any(p.startswith("before the union") for p in r["problems"])]
    missed = sum(any(any(k in p for k in THROUGH) for p in r["problems"])
                 and not any(p.startswith("before the union") for p in r["problems"])
                 for r in new.meta["attempts"]["rejected"])
    through_old = sum(any(any(k in p for k in THROUGH) for p in ps) for ps in old_rej.values())
    return dict(seed=seed, same=_same(old, new), t_old=t_old, t_new=t_new,
                att_old=old.meta["attempts"]["total"], att_new=new.meta["attempts"]["total"],
                pre=len(pre), pre_wrong=sum(k not in old_rej for k in pre), missed=missed,
                pre_other=sum(k in old_rej and not any(any(t in p for t in THROUGH) for p in old_rej[k]) for k in pre),
                through_old=through_old)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=500)
    ap.add_argument("--vessel", choices=("p1", "tree"), default="p1")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    generate_sample(seed=10_000, vessel=args.vessel)
    jobs = [(s, args.vessel) for s in range(args.n)]
    with get_context("spawn").Pool(args.workers) as pool:
        rows = list(pool.imap(one, jobs, chunksize=4))
    same = sum(r["same"] for r in rows)
    t_old = np.array([r["t_old"] for r in rows])
    t_new = np.array([r["t_new"] for r in rows])
    a_old = np.array([r["att_old"] for r in rows])
    a_new = np.array([r["att_new"] for r in rows])
    pre = sum(r["pre"] for r in rows)
    wrong = sum(r["pre_wrong"] for r in rows)
    missed = sum(r["missed"] for r in rows)
    other = sum(r["pre_other"] for r in rows)
    through = sum(r["through_old"] for r in rows)
    print(f"generate_sample(vessel={args.vessel!r}) over seeds 0 to {args.n - 1}, "
          f"precheck=False (assembly alone) against precheck=True, {args.workers} workers, one core each:")
    print(f"  same sample (geometry, labels, morphology, meta but messages and timings): {same}/{len(rows)}")
    print(f"  attempts: {a_old.sum()} and {a_new.sum()} ({a_old.mean():.2f} and {a_new.mean():.2f} per sample)")
    print(f"  rejected as through or around the vessel by the assembly alone: {through}")
    print(f"  rejected by the check before the union: {pre}; of these accepted by the assembly: {wrong}, "
          f"rejected by it for another reason: {other}; missed by the check, rejected after the union: {missed}")
    print(f"  seconds per sample, mean: {t_old.mean():.3f} (assembly alone) and {t_new.mean():.3f} (with the check)"
          f" -> {t_old.mean() / t_new.mean():.2f}x; median {np.median(t_old):.3f} and {np.median(t_new):.3f}")
    if same != len(rows):
        print("  seeds whose sample changed:", [r["seed"] for r in rows if not r["same"]][:20])


if __name__ == "__main__":
    main()
