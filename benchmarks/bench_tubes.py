"""The union-of-tubes bifurcation fit (synva_lite.trees.extraction.tubes): seconds per bifurcation with its
analytic Jacobian against scipy's finite differences (the naive baseline), the two fits' agreement,
and the bifurcation points' error against the truth next to the skeleton-based "axis" point.

    python benchmarks/bench_tubes.py [--p1 10] [--trees 5]

Errors are in the thinnest daughter's radius (benchmarks/bench_trees.py's ``junction_errors``).
"""

from __future__ import annotations

import argparse
import sys
import time
from functools import partial
from pathlib import Path

import numpy as np
import scipy.optimize

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_trees import junction_errors  # noqa: E402
from synva_lite import generate_vessel  # noqa: E402
from synva_lite.procedural.tree import generate_tree  # noqa: E402
from synva_lite.trees import ExtractParams, from_mesh  # noqa: E402
from synva_lite.trees.extraction.tubes import union_sdf  # noqa: E402

_least_squares = scipy.optimize.least_squares
FITS: list = []  # (seconds, function evaluations) per bifurcation of the current run


def _timed_least_squares(fun, *args, finite_differences=False, **kwargs):
    if finite_differences:  # scipy's default 2-point finite differences of the distances alone
        kwargs.pop("jac", None)
        model = fun.__self__  # tubes._Evaluations
        fun = partial(union_sdf, points=model.points, branches=model.branches)
    t = time.perf_counter()
    sol = _least_squares(fun, *args, **kwargs)
    FITS.append((time.perf_counter() - t, sol.nfev))
    return sol


def run(objs, mode: str):
    """Extract every object with the tube fit (``mode`` "analytic" or "fd") or with "axis"."""
    FITS.clear()
    fd = mode == "fd"
    scipy.optimize.least_squares = lambda *a, **k: _timed_least_squares(*a, finite_differences=fd, **k)
    params = ExtractParams(junction_point="axis" if mode == "axis" else "tubes")
    points, errs = [], []
    t0 = time.perf_counter()
    for o in objs:
        t = from_mesh(o.mesh, params)
        j = np.flatnonzero(t.bifurcating)
        points.append(t.position[j])
        errs += [e[0] for e in junction_errors(t, o)]
    scipy.optimize.least_squares = _least_squares
    return dict(points=points, errs=np.asarray(errs), fits=list(FITS), wall=time.perf_counter() - t0)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--p1", type=int, default=10)
    ap.add_argument("--trees", type=int, default=5)
    a = ap.parse_args()
    for name, objs in (("P1 vessels", [generate_vessel(seed=s) for s in range(a.p1)]),
                       ("procedural trees", [generate_tree(seed=s) for s in range(a.trees)])):
        if not objs:
            continue
        res = {m: run(objs, m) for m in ("analytic", "fd", "axis")}
        print(f"\n== {name}: {len(objs)} surfaces ==")
        for m in ("analytic", "fd"):
            f = np.asarray(res[m]["fits"])
            print(f"tube fit, {m} Jacobian: {len(f)} bifurcations, {f[:, 0].mean():.3f} s each (max "
                  f"{f[:, 0].max():.3f}), {f[:, 1].mean():.0f} evaluations; extraction wall {res[m]['wall']:.1f} s")
        fa, ff = (np.asarray(res[m]["fits"])[:, 0].sum() for m in ("analytic", "fd"))
        pairs = list(zip(res["analytic"]["points"], res["fd"]["points"]))
        # each point to the nearest of the other fit's (the two trees can differ in their bifurcating
        # nodes: a point that lands within the binarisation's tolerance of another adds a copy)
        moved = max((float(np.linalg.norm(p[:, None] - q[None], axis=2).min(axis=1).max())
                     for p, q in pairs if len(p) and len(q)), default=0.0)
        other = sum(len(p) != len(q) for p, q in pairs)
        print(f"  finite differences / analytic: x{ff / fa:.1f} in fit time; bifurcation points differ by at most "
              f"{moved:.2g} (model units); {other} of {len(pairs)} cases with another number of bifurcating nodes")
        for m in ("analytic", "axis"):
            e = res[m]["errs"]
            print(f"bifurcation points ({'tubes' if m == 'analytic' else m}): median {np.median(e):.3f}, "
                  f"90th percentile {np.percentile(e, 90):.3f} thinnest radii off the truth")


if __name__ == "__main__":
    main()
