"""Figure PSEOstium: the bifurcation strategy and the curvature strategy (outward, inward) on one vessel.

Run: python -m figures.fig_pse_ostium [--out DIR] [--scale S]
"""

from __future__ import annotations

from pathlib import Path

from figures._common import parse, size


def make(out, *, scale: float = 1.0, seed: int = 0) -> Path:
    import numpy as np

    from synva_lite.procedural.sweeps import ostium_cases
    from synva_lite.render import render_meshes

    cases = ostium_cases(seed=seed)
    items, titles = [], []
    for name, s in cases.items():
        items.append((s.mesh, s.labels))
        titles.append(name)
    views = [np.asarray(s.ostium["normal"]) + np.array([0.3, -0.3, 0.4]) for s in cases.values()]
    path = Path(out) / ("pse_ostium.png" if scale == 1.0 else f"pse_ostium_x{scale:g}.png")
    return Path(render_meshes(items, path, window_size=size(1200, 420, scale), titles=titles, views=views))


if __name__ == "__main__":
    a = parse(__doc__.splitlines()[0])
    print(make(a.out, scale=a.scale))
