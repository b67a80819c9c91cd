"""Figure PSEVessel: one seed, one centerline parameter varied (d0, a, n_control, jitter, length).

Run: python -m figures.fig_pse_vessel [--out DIR] [--scale S]
"""

from __future__ import annotations

from pathlib import Path

from figures._common import parse, size


def make(out, *, scale: float = 1.0, seed: int = 3) -> Path:
    from synva_lite.procedural.sweeps import VESSEL_SWEEPS, vessel_sweep
    from synva_lite.render import render_meshes

    items, titles = [], []
    for name, values in VESSEL_SWEEPS.items():
        for val, v in vessel_sweep(name, values, seed=seed):
            items.append(v.mesh)
            titles.append(f"{name} = {val}")
    path = Path(out) / ("pse_vessel.png" if scale == 1.0 else f"pse_vessel_x{scale:g}.png")
    return Path(render_meshes(items, path, shape=(5, 3), window_size=size(900, 1400, scale), titles=titles))


if __name__ == "__main__":
    a = parse(__doc__.splitlines()[0])
    print(make(a.out, scale=a.scale))
