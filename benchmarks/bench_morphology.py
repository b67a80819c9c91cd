"""Time the 18 morphological parameters on an aneurysm of about 5,000 vertices, against brute force.

Run: .venv/bin/python benchmarks/bench_morphology.py
Brute force: D_max and N_max over all vertex pairs (numpy pdist) and trimesh's ray casting without
the hull pre-filter.
"""

from __future__ import annotations

import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from scipy.spatial.distance import pdist  # noqa: E402

from synva_lite.geometry.meshing import clean_mesh  # noqa: E402
from synva_lite.geometry.noise import apply_noise  # noqa: E402
from synva_lite.morphology import compute_morphology  # noqa: E402
from synva_lite.procedural.aneurysm import stretched_sphere  # noqa: E402


def noisy_sac(n_sub=5):
    m = stretched_sphere([0, 0, 0], 2.0, [0, 0, 1], 0.4, subdivisions=n_sub)
    apply_noise(m, 0, reference_radius=2.0)
    m = clean_mesh(m)
    keep = (m.vertices[m.faces].mean(axis=1)[:, 2] > 0.35)
    return m.vertices, m.faces[keep]


def main(repeats=20):
    v, f = noisy_sac()
    used = np.unique(f)
    compute_morphology(v, f)  # warm-up (numba)
    t = time.perf_counter()
    for _ in range(repeats):
        m = compute_morphology(v, f)
    ours = (time.perf_counter() - t) / repeats
    t = time.perf_counter()
    brute_d = pdist(v[used]).max()
    brute = time.perf_counter() - t
    assert abs(brute_d - m.D_max) < 1e-9
    print(f"aneurysm with {len(used)} vertices, {len(f)} faces")
    # per stage (the pieces of morphology_of_open_surface that cost something)
    from scipy.spatial import ConvexHull

    from synva_lite.geometry.extent import farthest_pair_distance, max_chord_width
    from synva_lite.geometry.topology import boundary_loops

    av = np.ascontiguousarray(np.asarray(v)[used])
    vv, ff = np.asarray(v, dtype=np.float64), np.ascontiguousarray(f, dtype=np.int64)
    c = av.mean(axis=0)
    hull = ConvexHull(av)
    stages = {"boundary loops": lambda: boundary_loops(f), "convex hull (qhull)": lambda: ConvexHull(av),
              "D_max over hull vertices": lambda: farthest_pair_distance(av, hull.vertices),
              "one width (W_max or W_ortho)": lambda: max_chord_width(vv, ff, av, c, np.array([0.0, 0.0, 1.0]))}
    for name, fn in stages.items():
        t = time.perf_counter()
        for _ in range(repeats):
            fn()
        print(f"  {name:30s} {(time.perf_counter() - t) / repeats * 1000:7.1f} ms")
    print(f"all 18 parameters (ours):        {ours * 1000:8.1f} ms per aneurysm")
    print(f"brute-force D_max alone (pdist): {brute * 1000:8.1f} ms  (ratio to ours: {brute / ours:.1f}x)")


if __name__ == "__main__":
    main()
