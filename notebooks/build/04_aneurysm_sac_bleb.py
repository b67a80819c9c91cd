import nbformat as nbf
nb = nbf.v4.new_notebook()
C = []
md = lambda s: C.append(nbf.v4.new_markdown_cell(s))
code = lambda s: C.append(nbf.v4.new_code_cell(s))
md("""# 04 — The aneurysm sac and its bleb

**Goal.** Build the aneurysm sac for an ostium as the paper's Appendix ("Generate Aneurysm Sac")
describes: an icosphere, stretched along the ostium normal, displaced by noise, with an optional
bleb; and reproduce its Figure *PSEAneurysm*.

**You will learn**
- how the sac radius and stretch are drawn relative to the local vessel radius;
- where the sac centre goes (and why we move it out along the normal, unlike the paper);
- how the bleb is placed (a ray from the sac centroid along the normal, a local search region);
- what each sampling parameter does, one at a time.

**Prerequisites:** notebook 03. **Runtime:** about 40 s on 2 cores.""")
code("""import os
os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
import numpy as np
import trimesh
from IPython.display import Image, display

from synva_lite import generate_vessel, override
from synva_lite._rng import stage_rng
from synva_lite.procedural.sweeps import ANEURYSM_SWEEPS, aneurysm_sweep
from synva_lite.procedural.aneurysm import AneurysmParams, generate_sac, sac_offset, stretched_sphere
from synva_lite.procedural.ostium import OstiumParams, select_ostium
from synva_lite.render import render_meshes

seed = 0
vessel = generate_vessel(seed=seed)
ostium = select_ostium(vessel.mesh, vessel.centerlines, override(OstiumParams(), strategy="curvature"),
                       rng=stage_rng(seed, "ostium"))""")
md("""## A stretched icosphere

An icosphere (subdivision 4: 2562 vertices) of radius `R`, each vertex moved by
`s ((v - c) . n) n`: an ellipsoid of revolution with semi-axes `R (1 + s)` along the normal and `R`
across, of volume `4/3 pi R^3 (1 + s)`.""")
code("""# NBVAL_CHECK_OUTPUT
for s in (0.0, 0.35, 0.7):
    e = stretched_sphere(np.zeros(3), 1.0, [0, 0, 1.0], s)
    print(f"stretch {s}: vertices {len(e.vertices)}, volume {e.volume:.4f} vs {4 / 3 * np.pi * (1 + s):.4f}, "
          f"height {np.ptp(e.vertices[:, 2]) / 2:.4f}")""")
md("""## Placement

The paper centres the sphere on the ostium point (`AneurysmParams.placement="paper"`, the default):
half of the stretched sphere lies inside the vessel and disappears in the union, so the neck is as
wide as the sac. A large stretched sac then reaches across the lumen; when it comes out of the far
wall (or swallows the whole vessel) validation sees a second sac region or a second ostium ring and
the sample is regenerated. The alternative `placement="neck"` moves the centre out until the sac
meets the wall's tangent plane in a circle of radius `0.7 min(R, r)`: it never crosses the lumen,
but gives tall, narrow-necked sacs, unlike the paper's dataset.""")
code("""# NBVAL_CHECK_OUTPUT
r = ostium.vessel_radius
for R, s in ((0.8 * r, 0.0), (2.0 * r, 0.7)):
    for placement in ("paper", "neck"):
        off = sac_offset(R, s, r, 0.7, placement=placement)
        print(f"R = {R:.2f}, stretch {s}, {placement:5s}: centre {off:.2f} out from the ostium; reaches "
              f"{R * (1 + s) - off:.2f} into the lumen (vessel diameter {2 * r:.2f})")""")
md("""## Noise and the bleb

The sac's noise is the vessel's (OpenSimplex along normals, Taubin smoothing) with the sac radius as
reference. With probability 0.3 a bleb is added: a ray from the sac centroid along the normal hits
the sac; the bleb centre is drawn among the sac vertices within 0.35 R of the hit; a smaller
stretched sphere (0.2-0.4 R) there is united with the sac and the union remeshed and smoothed.""")
code("""# NBVAL_CHECK_OUTPUT
plain = generate_sac(ostium, stage_rng(seed, "aneurysm"), override(AneurysmParams(), p_bleb=0.0),
                     bleb_rng=stage_rng(seed, "bleb"))
bleb = generate_sac(ostium, stage_rng(seed, "aneurysm"), override(AneurysmParams(), p_bleb=1.0),
                    bleb_rng=stage_rng(seed, "bleb"))
d = plain.draws
print(f"radius factor {d['radius_factor']:.3f}, stretch {d['stretch']:.3f}, offset {d['offset']:.3f}")
print(f"same sac draws with and without bleb: {plain.draws['radius'] == bleb.draws['radius']}")
reach = lambda m: np.linalg.norm(m.vertices - plain.center, axis=1).max()
print(f"bleb radius {bleb.draws['bleb_radius'] / bleb.radius:.3f} R; farthest point from the sac centre "
      f"{reach(plain.mesh):.2f} -> {reach(bleb.mesh):.2f}; watertight {bleb.mesh.is_watertight}")
display(Image(render_meshes([plain.mesh, bleb.mesh], "sac_bleb.png", window_size=(800, 380),
                            titles=["sac", "sac + bleb"], view=np.cross(ostium.normal, [0, 0, 1.0]) + 0.3 * ostium.normal)))""")
md("""## Figure PSEAneurysm

One vessel, one ostium, one parameter fixed at a time (`synva_lite.procedural.sweeps.aneurysm_sweep`; the
figure script is `figures/fig_pse_aneurysm.py`). The sac draws come from their own stream, the
bleb from another, so fixing the stretch changes nothing else.""")
code("""# NBVAL_CHECK_OUTPUT
items, titles = [], []
for name in ("radius_factor", "stretch"):
    for val, s in aneurysm_sweep(name, ANEURYSM_SWEEPS[name], seed=seed):
        v, f, lab, _ = s.submesh("aneurysm")
        items.append((trimesh.Trimesh(v, f, process=False), lab))
        titles.append(f"{name} = {val}")
        m = s.morphology["physical"]
        print(f"{name:14s} {val:5}: D_max {m['D_max']:5.2f}  H_ortho {m['H_ortho']:5.2f}  AR1 {s.morphology['AR1']:.2f}")
n = np.asarray(s.ostium["normal"])
view = np.cross(n, [0, 0, 1.0]) + 0.4 * n
display(Image(render_meshes(items, "pse_aneurysm.png", shape=(2, 3), window_size=(900, 560), titles=titles, view=view)))""")
md("""## Summary
- The sac is an ellipsoid of revolution along the ostium normal, sized relative to the local radius.
- It is centred at the ostium point as in the paper; sacs that come out of the far wall are redrawn.
- Sac and bleb draw from separate streams: parameter sweeps change one thing at a time.

## Exercises
1. Compare `placement="paper"` and `placement="neck"` on ten seeds: which gives `H_max < W_max`?
2. Sweep `noise.iterations` from 0 to 6 and plot the sac's NSI.
3. Force a bleb on ten seeds and check where it lands relative to the normal.""")
nb["cells"] = C
nb["metadata"]["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
nbf.write(nb, "04_aneurysm_sac_bleb.ipynb")
