"""Closest-face queries: the exact bounded search against brute force and trimesh, on a real label transfer.

Run: .venv/bin/python benchmarks/bench_proximity.py
The query is the one every P1 sample makes: the remeshed union's vertices against the union
(label transfer). Stages: the vertex bound (KD-tree), the candidate search (ball query on
centroids), the exact distances, the tie rule. Baselines: brute force over all faces (chunked) and
``trimesh.proximity.closest_point`` (R-tree).
"""

from __future__ import annotations

import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import trimesh  # noqa: E402

from synva_lite import generate_sample  # noqa: E402
from synva_lite.geometry.boolean import union_with_provenance  # noqa: E402
from synva_lite.geometry.proximity import closest_faces, point_triangle_sqdist  # noqa: E402


def brute_force(p, v, f, chunk=64):
    best = np.full(len(p), np.inf)
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    for i in range(0, len(p), chunk):
        q = p[i:i + chunk]
        n = len(q)
        d = point_triangle_sqdist(np.repeat(q, len(f), 0), np.tile(a, (n, 1)), np.tile(b, (n, 1)), np.tile(c, (n, 1)))
        best[i:i + n] = d.reshape(n, len(f)).min(axis=1)
    return np.sqrt(best)


def main():
    s = generate_sample(seed=3, keep_parts=True, morphology=False)
    union, _ = union_with_provenance([s.parts["vessel"].mesh, s.parts["sac"].mesh])
    pts = s.to_physical(s.vertices)
    v, f = np.asarray(union.vertices), np.asarray(union.faces)
    print(f"query: {len(pts)} points against {len(f)} faces")
    t = time.perf_counter()
    for _ in range(5):
        fi, d = closest_faces(pts, v, f)
    t_ours = (time.perf_counter() - t) / 5
    t = time.perf_counter()
    _, dt, _ = trimesh.proximity.closest_point(union, pts)
    t_trimesh = time.perf_counter() - t
    sub = np.random.default_rng(0).choice(len(pts), 300, replace=False)
    t = time.perf_counter()
    db = brute_force(pts[sub], v, f)
    t_brute = (time.perf_counter() - t) * len(pts) / len(sub)
    print(f"closest_faces (exact, bounded):  {t_ours * 1e3:8.1f} ms")
    print(f"trimesh closest_point (R-tree):  {t_trimesh * 1e3:8.1f} ms   ratio {t_trimesh / t_ours:6.1f}x")
    print(f"brute force (all faces, est.):   {t_brute * 1e3:8.1f} ms   ratio {t_brute / t_ours:6.1f}x")
    print(f"max |d - trimesh| {np.abs(d - dt).max():.1e}, max |d - brute| {np.abs(d[sub] - db).max():.1e}")


if __name__ == "__main__":
    main()
