"""Editing at random wall points and at bifurcation apexes: the valid rate, every failure's reason,
sizes against P1's, and per-stage timings.

    python benchmarks/bench_editing.py [--vessels 10] [--real 10]

- P1 vessels (``generate_sample(strategy="bifurcation", keep_parts=True)``, seeds 0..): one edit at
  P1's own apex ostium (truth: the mean child radius) and one at a random wall vertex away from the
  open ends; the apex's local radius and D_max are compared with the truth and with P1's own sac.
- Real IntrA healthy segments (the data root's ``intra/generated/vessel``), read with
  ``read_surface(repair=True)`` (some have non-manifold edges): one edit at a random wall vertex each.

Prints the valid rate, each failure as its error, the local radius over the truth at the apexes,
D_max over the vessel radius for the edited and the P1 sacs, and the mean seconds of
``place_ostium`` and ``add_aneurysm``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from synva_lite import data  # noqa: E402
from synva_lite import editing as E  # noqa: E402
from synva_lite.errors import SynVAError  # noqa: E402
from synva_lite.geometry.topology import boundary_edges  # noqa: E402
from synva_lite.io import read_surface  # noqa: E402
from synva_lite.procedural.assemble import generate_sample  # noqa: E402



def random_wall_vertex(v, f, rng, keep_off: float):
    """A vertex at least ``keep_off`` from every open end."""
    from scipy.spatial import cKDTree

    b = np.unique(boundary_edges(f))
    d = cKDTree(v[b]).query(v)[0] if len(b) else np.full(len(v), np.inf)
    cand = np.flatnonzero(d > keep_off)
    return int(rng.choice(cand))


def edit(mesh, vid, seed, times, centerline="auto"):
    t = time.perf_counter()
    o = E.place_ostium(mesh, vid, centerline=centerline)
    times["place_ostium"].append(time.perf_counter() - t)
    t = time.perf_counter()
    s = E.add_aneurysm(mesh, o, rng=seed)
    times["add_aneurysm"].append(time.perf_counter() - t)
    rep = s.validate()
    if not rep["ok"]:
        raise SynVAError("invalid sample: " + "; ".join(rep["problems"]))
    return o, s


def p1_range(vessel, draws: int):
    """D_max over the ostium radius of P1's own bifurcation sacs on this vessel (``draws`` seeds)."""
    from synva_lite.procedural.assemble import SampleParams, generate_sample_on
    from synva_lite.procedural.ostium import OstiumParams

    pb = SampleParams(ostium=OstiumParams(strategy="bifurcation"))
    out = []
    for k in range(draws):
        try:
            s = generate_sample_on(vessel, pb, seed=1000 + k)
        except SynVAError:
            continue
        d = s.meta["aneurysm_draws"]  # radius = radius_factor x the ostium's (vessel) radius
        out.append(s.morphology["physical"]["D_max"] * d["radius_factor"] / d["radius"])
    return np.array(out)


def main():
    import trimesh

    ap = argparse.ArgumentParser()
    ap.add_argument("--vessels", type=int, default=10, help="P1 vessels (apex + random wall point each)")
    ap.add_argument("--trees", type=int, default=0, help="procedural trees (an apex each)")
    ap.add_argument("--real", type=int, default=10, help="IntrA healthy segments (a random wall point each)")
    ap.add_argument("--p1-draws", type=int, default=0,
                    help="P1's own sacs per vessel for its D_max range at the apex (0: one, the sample's)")
    ap.add_argument("--centerline", choices=("auto", "none"), default="auto",
                    help="local radius from the centerline (auto) or the inscribed ball alone (none)")
    a = ap.parse_args()
    cl = None if a.centerline == "none" else "auto"
    rng = np.random.default_rng(0)
    times = {"place_ostium": [], "add_aneurysm": []}
    results, apex = [], []
    jobs = [("p1", seed) for seed in range(a.vessels)] + [("tree", seed) for seed in range(a.trees)]
    for vkind, seed in jobs:
        s = generate_sample(seed, strategy="bifurcation", keep_parts=True, vessel=vkind)
        ost, m = s.parts["ostium"], s.parts["vessel"].mesh
        v, f = np.asarray(m.vertices), np.asarray(m.faces)
        vid_apex = int(np.argmin(np.linalg.norm(v - ost.point, axis=1)))
        label = "P1" if vkind == "p1" else "tree"
        todo = [(f"{label} apex", vid_apex)]
        if vkind == "p1":
            todo.append((f"{label} wall", random_wall_vertex(v, f, rng, 3 * ost.vessel_radius)))
        for kind, vid in todo:
            try:
                o, e = edit(m, vid, seed, times, cl)
                results.append((kind, seed, None))
                if kind.endswith("apex"):
                    own = s.morphology["physical"]["D_max"] / ost.vessel_radius
                    rng_p1 = p1_range(s.parts["vessel"], a.p1_draws) if a.p1_draws else np.array([own])
                    apex.append((label, o.vessel_radius / ost.vessel_radius, o.contour_radius / ost.vessel_radius,
                                 e.morphology["physical"]["D_max"] / ost.vessel_radius, rng_p1.min(), rng_p1.max(),
                                 o.info["radius"]["method"]))
            except SynVAError as exc:
                results.append((kind, seed, f"{type(exc).__name__}: {exc}"))
    if a.real and not data.available("intra"):
        print(f"IntrA is not in the data root: the IntrA walls are skipped (get it with: {data.fetch_command('intra')})")
    objs = (sorted((data.locate("intra") / "generated" / "vessel" / "obj").glob("*.obj"))[: a.real]
            if a.real and data.available("intra") else [])
    for k, p in enumerate(objs):
        try:
            # as a user reads a patient surface: non-manifold edges repaired (IntrA has some)
            v, f = read_surface(p, repair=True)
            m = trimesh.Trimesh(v, f, process=False)
            vid = random_wall_vertex(v, f, rng, 0.15 * float(np.linalg.norm(m.extents)))
            o, _ = edit(m, vid, k, times, cl)
            results.append(("IntrA wall", p.stem, None))
        except (SynVAError, ValueError) as exc:
            results.append(("IntrA wall", p.stem, f"{type(exc).__name__}: {exc}"))
    for kind in ("P1 apex", "P1 wall", "tree apex", "IntrA wall"):
        rows = [r for r in results if r[0] == kind]
        if rows:
            ok = sum(r[2] is None for r in rows)
            print(f"{kind:10s}: {ok} of {len(rows)} valid")
            for r in rows:
                if r[2] is not None:
                    print(f"    {r[1]}: {r[2][:160]}")
    for label in ("P1", "tree"):
        q = [r for r in apex if r[0] == label]
        if not q:
            continue
        loc, cont, dm, lo, hi = (np.array([r[i] for r in q]) for i in range(1, 6))
        methods = {m_: sum(r[6] == m_ for r in q) for m_ in ("centerline", "ball")}
        inside = int(np.sum((dm >= lo) & (dm <= hi)))
        print(f"{label} apexes ({len(q)}; radius from {methods}):")
        print(f"  local radius / truth: median {np.median(loc):.2f}, range {loc.min():.2f}-{loc.max():.2f}")
        print(f"  contour radius / truth: max {cont.max():.2f} (target <= 1.2)")
        print(f"  D_max / truth: edited {dm.min():.2f}-{dm.max():.2f} (median {np.median(dm):.2f}); "
              f"P1's own range per vessel: {lo.min():.2f}-{hi.max():.2f}; edited inside its vessel's P1 range: "
              f"{inside} of {len(q)}")
    for k, xs in times.items():
        print(f"{k:13s} mean {np.mean(xs):6.2f} s   max {np.max(xs):6.2f} s   ({len(xs)} calls)")


if __name__ == "__main__":
    main()
