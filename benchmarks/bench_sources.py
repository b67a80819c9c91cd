"""A folder of real healthy vessels as a dataset source (``dataset.generate(vessel="dir:...")``).

    python benchmarks/bench_sources.py [--intra] [--limit N]

For every IntrA healthy segment of the data root (151): its tree, the P1 ostium strategies on its
centerlines and P1's sac grown there (``dataset.sources.folder_sample`` without the draw of the
surface: one surface at a time, the sample seed is the segment's index). Prints the share of
segments that give a valid sample on the first ostium and within the attempts, the strategies, the
reasons of the failures and the seconds per segment (tree extraction included); then a dataset of
``--draws`` samples from the whole folder (``dataset.generate(vessel="dir:...")``, 2 workers), where a
draw whose surface fails picks another, and its comparison with the P1 dataset of the same size
(``synva compare``: morphology quartiles, strategy and bleb shares).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from synva_lite import SampleParams, SynVAError, data  # noqa: E402
from synva_lite.dataset.sources import folder_sample, surface_files  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--intra", action="store_true", help="the IntrA healthy segments of the data root (default)")
    ap.add_argument("--limit", type=int, default=None, help="only the first N segments")
    ap.add_argument("--draws", type=int, default=100, help="then a dataset of this many draws from the folder (0: none)")
    args = ap.parse_args(argv)
    src = data.locate("intra") / "generated" / "vessel" / "obj"
    files = surface_files(src)[: args.limit]
    params = SampleParams()
    rows = []
    t_all = time.perf_counter()
    import tempfile
    import os

    with tempfile.TemporaryDirectory() as tmp:
        for i, f in enumerate(files):
            one = Path(tmp) / f"s{i}"
            one.mkdir()
            os.symlink(f, one / f.name)  # a folder of one surface: the draw always picks it
            t = time.perf_counter()
            try:
                s = folder_sample(i, params, one)
                rows.append(dict(name=f.name, ok=True, strategy=s.meta["strategy"],
                                 attempts=s.meta["attempts"]["total"], seconds=time.perf_counter() - t, why=None))
            except SynVAError as exc:
                why = str(exc).split("last problems: ", 1)[-1].strip("[]'\"")
                why = why.split(": ", 2)[-1] if why.startswith(f.name) else why  # "<file>: vessel <file>: ..."
                rows.append(dict(name=f.name, ok=False, strategy=None, attempts=None,
                                 seconds=time.perf_counter() - t, why=why[:110]))
            r = rows[-1]
            print(f"{f.name:28s} {'ok' if r['ok'] else 'FAILED'} {r['strategy'] or ''} attempts {r['attempts']} "
                  f"{r['seconds']:.1f} s" + (f"  {r['why']}" if r["why"] else ""), flush=True)
    n = len(rows)
    ok = [r for r in rows if r["ok"]]
    first = [r for r in ok if r["attempts"] == 1]
    sec = np.array([r["seconds"] for r in rows])
    print(f"\n{n} IntrA healthy segments as a vessel source (P1 ostium strategies and sac), one core:")
    print(f"  valid sample within the attempts: {len(ok)}/{n} ({100 * len(ok) / n:.1f} %); "
          f"on the first ostium: {len(first)}/{n} ({100 * len(first) / n:.1f} %)")
    print(f"  strategies of the valid samples: {dict(Counter(r['strategy'] for r in ok))}")
    print(f"  attempts of the valid samples: {dict(sorted(Counter(r['attempts'] for r in ok).items()))}")
    print(f"  seconds per segment (tree extraction included): median {np.median(sec):.2f}, "
          f"95th percentile {np.percentile(sec, 95):.2f}, max {sec.max():.2f}")
    bad = Counter(_reason(r["why"]) for r in rows if not r["ok"])
    for why, k in bad.most_common(8):
        print(f"  failed {k}x: {why}")
    if args.draws:
        from synva_lite import dataset as D

        with tempfile.TemporaryDirectory() as tmp:
            t = time.perf_counter()
            card = D.generate(Path(tmp) / "ds", args.draws, seed=0, vessel=f"dir:{src}", workers=2, progress=False)
            c = card["counts"]
            print(f"\na dataset of {args.draws} draws from the folder of {n} segments (seed 0, 2 workers; a draw whose "
                  f"surface fails picks another, up to {params.vessel_attempts}): {c['ok']} valid, {c['failed']} failed, "
                  f"{args.draws / (time.perf_counter() - t):.2f} samples/s")
            from synva_lite.dataset.compare import compare, reference_p1

            res = compare(Path(tmp) / "ds", reference_p1(Path(tmp) / "ds", workers=2), picture=False)
            print("\n" + res["paths"]["markdown"].read_text().split("\n", 2)[2])
    print(f"summary: valid={len(ok)}/{n} wall={time.perf_counter() - t_all:.0f} s")


def _reason(why: str) -> str:
    """A failure's kind, without the numbers that differ between cases."""
    import re

    return re.sub(r"\d+(\.\d+)?", "N", why.split(";")[0])[:90]
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
