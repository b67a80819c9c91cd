"""Figure PSEAneurysm: one vessel and ostium, one sac parameter varied (radius, stretch, noise, bleb).

Run: python -m figures.fig_pse_aneurysm [--out DIR] [--scale S]
"""

from __future__ import annotations

from pathlib import Path

from figures._common import parse, size


def make(out, *, scale: float = 1.0, seed: int = 0) -> Path:
    import numpy as np

    from synva_lite.procedural.sweeps import ANEURYSM_SWEEPS, aneurysm_sweep
    from synva_lite.render import render_meshes

    import trimesh

    items, titles, views = [], [], []
    for name, values in ANEURYSM_SWEEPS.items():
        row = aneurysm_sweep(name, values, seed=seed)
        for val, s in row:
            v, f, lab, _ = s.submesh("aneurysm")
            items.append((trimesh.Trimesh(v, f, process=False), lab))
            titles.append(f"{name} = {val}" + (" (bleb)" if s.meta["bleb"] else ""))
            n = np.asarray(s.ostium["normal"])
            side = np.cross(n, [0.0, 0.0, 1.0] if abs(n[2]) < 0.9 else [1.0, 0.0, 0.0])
            side /= np.linalg.norm(side)
            bleb = s.meta["aneurysm_draws"].get("bleb_normal")
            if bleb is not None:  # turn the bleb towards the camera's side
                b = np.asarray(bleb) - (np.asarray(bleb) @ n) * n
                side = np.cross(n, b / max(np.linalg.norm(b), 1e-9))
            views.append(side + 0.4 * n)  # from the side, a little above the neck
        if len(row) < 3:  # keep the grid rectangular
            items.append(np.zeros((1, 3)))
            titles.append("")
            views.append(views[-1])
    path = Path(out) / ("pse_aneurysm.png" if scale == 1.0 else f"pse_aneurysm_x{scale:g}.png")
    return Path(render_meshes(items, path, shape=(4, 3), window_size=size(900, 1100, scale), titles=titles, views=views))


if __name__ == "__main__":
    a = parse(__doc__.splitlines()[0])
    print(make(a.out, scale=a.scale))
