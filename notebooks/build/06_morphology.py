import nbformat as nbf
nb = nbf.v4.new_notebook()
C = []
md = lambda s: C.append(nbf.v4.new_markdown_cell(s))
code = lambda s: C.append(nbf.v4.new_code_cell(s))
md("""# 06 — The 18 morphological parameters

**Goal.** Compute the paper's morphological parameters (Appendix "Morphological Parameters"), check
them against closed-form values on analytic sacs, and compute them over a few generated samples.

**You will learn**
- how the ostium ring, its centroid `C_O` and its plane define heights, widths and neck sizes;
- how `V_A` is obtained by closing the ostium, and when the convex-hull fallback applies;
- how close a triangulated sac gets to the analytic values as the mesh is refined.

**Prerequisites:** notebook 05. **Runtime:** about 30 s on 2 cores.""")
code("""import os
os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
import numpy as np
import pandas as pd
from IPython.display import Image, display

import synva_lite
from synva_lite.morphology import PARAMETERS, compute_morphology
from synva_lite.geometry.analytic_sacs import analytic_sac
from synva_lite.render import render_meshes

seed = 0   # the one seed of this notebook""")
md("""## Checked on an analytic sac

A three-quarter ellipsoid (semi-axes 1, 1, 1.3, cut at a quarter of its height) is the classic test
sac of Ma, Harbaugh and Raghavan (2004): every parameter has a closed form (areas by quadrature).
The relative error falls as the mesh is refined (quadratically for areas and volumes).""")
code("""# NBVAL_CHECK_OUTPUT
rows = []
for n in (12, 24, 48):
    v, f, ref = analytic_sac("three_quarter_ellipsoid", n_rings=n)
    m = compute_morphology(v, f).values()
    rows.append({k: abs(m[k] - ref[k]) / abs(ref[k]) if k not in ("EI", "NSI", "UI") else abs(m[k] - ref[k])
                 for k in ref} | {"vertices": len(v)})
err = pd.DataFrame(rows).set_index("vertices")
print((err[["A_A", "V_A", "A_O1", "D_max", "H_max", "W_max", "N_avg", "NSI"]] * 100).round(3).to_string())
print("closed form:", {k: round(float(ref[k]), 4) for k in ("A_A", "V_A", "H_ortho", "N_max", "AR1", "NSI")})""")
md("""## On a generated aneurysm

The aneurysm surface is the side of the ostium ring without vessel vertices; the ring is its boundary.
Heights are measured from `C_O` (`H_max`) and from the ostium plane (`H_ortho`); widths by casting
rays through the height axis.""")
code("""# NBVAL_CHECK_OUTPUT
s = synva_lite.generate_sample(seed=seed)
m = synva_lite.compute_morphology(s)
scale = s.meta["normalization"]["scale"]
phys = m.scaled(scale)
for k, dim in PARAMETERS.items():
    unit = {0: "", 1: "mm", 2: "mm^2", 3: "mm^3"}[dim]
    print(f"{k:8s} {phys[k]:9.3f} {unit}")
print("volume fallback:", m.volume_fallback)""")
code("""v, f, lab, ids = s.submesh("aneurysm")
import trimesh
an = trimesh.Trimesh(v, f, process=False)
display(Image(render_meshes([(an, lab)], "aneurysm_only.png", window_size=(500, 420), show_edges=True,
                            view=-np.asarray(m.ostium_normal) + np.array([0.3, 0.2, 0.0]))))""")
md("""## Over a small dataset""")
code("""# NBVAL_CHECK_OUTPUT
# normalised units (each sample scaled into [-1, 1])
table = pd.DataFrame([synva_lite.compute_morphology(synva_lite.generate_sample(seed=sd, morphology=False)).scaled(1.0)
                      for sd in range(8)])
print(table[["D_max", "H_ortho", "N_avg", "AR1", "EI", "NSI", "UI"]].describe().loc[["mean", "min", "max"]].round(3).to_string())""")
md("""## Summary
- Parameters converge to their closed forms (well under 1 % at a moderate resolution).
- Lengths scale by `s`, areas by `s^2`, volumes by `s^3`; indices do not change (see the tests).

## Exercises
1. Compute the parameters of the `"cap"` sac (larger than a hemisphere): which one tells it from a hemisphere?
2. Scale a sample by 10 and check which parameters change by which power of 10.
3. Remove a few faces near the top of an analytic sac: what happens to `V_A` and `volume_fallback`?""")
nb["cells"] = C
nb["metadata"]["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
nbf.write(nb, "06_morphology.ipynb")
