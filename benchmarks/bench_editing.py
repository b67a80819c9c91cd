"""Editing at random wall points and at bifurcation apexes: the valid rate, every failure's reason,
sizes against P1's, and per-stage timings.

    python benchmarks/bench_editing.py [--vessels 10] [--real 10]

- P1 vessels (``generate_sample(strategy="bifurcation", keep_parts=True)``, seeds 0..): one edit at
  P1's own apex ostium (truth: the mean child radius) and one at a random wall vertex away from the
  open ends; the apex's local radius and D_max are compared with the truth and with P1's own sac.
- Real IntrA healthy segments (``../shared/realdata/intra/generated/vessel``), read with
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

from synva_lite import editing as E  # noqa: E402
from synva_lite.errors import SynVAError  # noqa: E402
from synva_lite.geometry.topology import boundary_edges  # noqa: E402
from synva_lite.io import read_surface  # noqa: E402
from synva_lite.procedural.assemble import generate_sample  # noqa: E402

REAL = ROOT.parent / "shared" / "realdata" / "intra" / "generated" / "vessel" / "obj"


def random_wall_vertex(v, f, rng, keep_off: float):
    """A vertex at least ``keep_off`` from every open end."""
    from scipy.spatial import cKDTree

    b = np.unique(boundary_edges(f))
    d = cKDTree(v[b]).query(v)[0] if len(b) else np.full(len(v), np.inf)
    cand = np.flatnonzero(d > keep_off)
    return int(rng.choice(cand))


def edit(mesh, vid, seed, times):
    t = time.perf_counter()
    o = E.place_ostium(mesh, vid)
    times["place_ostium"].append(time.perf_counter() - t)
    t = time.perf_counter()
    s = E.add_aneurysm(mesh, o, rng=seed)
    times["add_aneurysm"].append(time.perf_counter() - t)
    rep = s.validate()
    if not rep["ok"]:
        raise SynVAError("invalid sample: " + "; ".join(rep["problems"]))
    return o, s


def main():
    import trimesh

    ap = argparse.ArgumentParser()
    ap.add_argument("--vessels", type=int, default=10)
    ap.add_argument("--real", type=int, default=10)
    a = ap.parse_args()
    rng = np.random.default_rng(0)
    times = {"place_ostium": [], "add_aneurysm": []}
    results, apex = [], []
    for seed in range(a.vessels):
        s = generate_sample(seed, strategy="bifurcation", keep_parts=True)
        ost, m = s.parts["ostium"], s.parts["vessel"].mesh
        v, f = np.asarray(m.vertices), np.asarray(m.faces)
        vid_apex = int(np.argmin(np.linalg.norm(v - ost.point, axis=1)))
        for kind, vid in (("P1 apex", vid_apex), ("P1 wall", random_wall_vertex(v, f, rng, 3 * ost.radius))):
            try:
                o, e = edit(m, vid, seed, times)
                results.append((kind, seed, None))
                if kind == "P1 apex":
                    apex.append((o.local_radius / ost.radius, e.morphology["physical"]["D_max"] / ost.radius,
                                 s.morphology["physical"]["D_max"] / ost.radius))
            except SynVAError as exc:
                results.append((kind, seed, f"{type(exc).__name__}: {exc}"))
    objs = sorted(REAL.glob("*.obj"))[: a.real] if REAL.is_dir() else []
    for k, p in enumerate(objs):
        try:
            # as a user reads a patient surface: non-manifold edges repaired (IntrA has some)
            v, f = read_surface(p, repair=True)
            m = trimesh.Trimesh(v, f, process=False)
            vid = random_wall_vertex(v, f, rng, 0.15 * float(np.linalg.norm(m.extents)))
            edit(m, vid, k, times)
            results.append(("IntrA wall", p.stem, None))
        except (SynVAError, ValueError) as exc:
            results.append(("IntrA wall", p.stem, f"{type(exc).__name__}: {exc}"))
    for kind in ("P1 apex", "P1 wall", "IntrA wall"):
        rows = [r for r in results if r[0] == kind]
        if rows:
            ok = sum(r[2] is None for r in rows)
            print(f"{kind:10s}: {ok} of {len(rows)} valid")
            for r in rows:
                if r[2] is not None:
                    print(f"    {r[1]}: {r[2][:160]}")
    if apex:
        q = np.array(apex)
        print(f"apex local radius / truth: median {np.median(q[:, 0]):.2f}, range {q[:, 0].min():.2f}-{q[:, 0].max():.2f}")
        print(f"D_max / vessel radius: edited {q[:, 1].min():.2f}-{q[:, 1].max():.2f} (median {np.median(q[:, 1]):.2f}); "
              f"P1's own sacs {q[:, 2].min():.2f}-{q[:, 2].max():.2f} (median {np.median(q[:, 2]):.2f})")
    for k, xs in times.items():
        print(f"{k:13s} mean {np.mean(xs):6.2f} s   max {np.max(xs):6.2f} s   ({len(xs)} calls)")


if __name__ == "__main__":
    main()
