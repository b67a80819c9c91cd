import nbformat as nbf
nb = nbf.v4.new_notebook()
C = []
md = lambda s: C.append(nbf.v4.new_markdown_cell(s))
code = lambda s: C.append(nbf.v4.new_code_cell(s))
md("""# 12 — SynVA-A1: aneurysm shapes as graph-harmonic deformations, and a conditional VAE

**Goal.** Learn a generator of aneurysm sacs from examples, as SynVA-A1 does (Appendix SynVA-A1,
after AneuG), at a scale that trains on 2 CPU cores, and use it to edit a vessel.

**You will learn**
- how sacs are brought into a common ostium frame and averaged into a canonical sac (ray medians);
- graph harmonic deformation: a sac as coefficients of the smoothest Laplacian eigenvectors;
- a conditional GHD-VAE: posterior reconstruction, KL with free bits, prior-path calibration;
- how a learned generator plugs into `editing.add_aneurysm(..., sac=...)`.

**Prerequisites:** notebooks 06 and 08. **Runtime:** about 2 minutes on 2 cores.

Where this differs from the paper: training sacs are P1 samples here (the paper fits 530 real cases),
and this lesson trains the small default model: descriptors and ostium radius as the condition, the
side term as the only interface loss. The paper's other parts, the vessel--ostium condition branch,
the attachment, sac-centre and opening-centre losses and latent size 108, are switched on together by
`a1.A1Params.paper()` (used for the A1-vs-A2 table, notebook 15).""")
code("""import os
os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
import shutil
from pathlib import Path

import numpy as np
import trimesh
from IPython.display import Image, display
from scipy.spatial import cKDTree

import synva_lite
from synva_lite import a1, editing
from synva_lite import dataset as D
from synva_lite.a1.ghd import decode
from synva_lite.geometry.topology import boundary_edges
from synva_lite.render import render_meshes

seed = 0
root = Path("out/12_a1"); shutil.rmtree(root, ignore_errors=True)
D.generate(root, 12, seed=seed, workers=2, progress=False)
sacs = a1.sacs_from_dataset(root)
print(len(sacs), "training sacs")""")
md("""## The ostium frame and the canonical sac

Each sac is moved so that its ostium centroid is the origin, rotated so that its ostium normal is
+z, and scaled so that its mean ring radius is 1. Rays from the origin through a hemisphere mesh
leave every aligned sac at some distance; the per-ray median over the training sacs places the
canonical sac's vertices (its rim is the per-azimuth median of the rings).""")
code("""# NBVAL_CHECK_OUTPUT
params = a1.A1Params(k=96, fit_iterations=150, epochs=300, seed=seed, threads=1)  # small tensors: one thread is faster
data = a1.prepare_cases(sacs, params, progress=False)
cv, cf, rim, B = data["canonical_vertices"], data["canonical_faces"], data["rim"], data["basis"]
print("canonical sac:", len(cv), "vertices,", len(cf), "faces; basis", B.shape)
print(f"canonical height {cv[:, 2].max():.2f}, rim radius {np.linalg.norm(cv[rim, :2], axis=1).mean():.2f} (ring radii)")
print("GHD fits: Chamfer (ring radii) median", round(float(np.median(data["fit_chamfer"])), 2),
      "| rim error median", round(float(np.median(data["fit_rim"])), 2))""")
md("""## Graph harmonics

The eigenvectors of the canonical mesh's graph Laplacian, ordered by eigenvalue, are its
'vibration modes': the first is constant, the next ones vary slowly over the surface. A sac is the
canonical sac plus a combination of the first `k` modes per coordinate (144 in the paper, 96 here), times a scale.""")
code("""modes = [(trimesh.Trimesh(cv + 0.6 * B[:, [j]] / np.abs(B[:, j]).max() * np.array([[0, 0, 1.0]]), cf, process=False),
          None) for j in (1, 4, 12)]
fits = [trimesh.Trimesh(decode(cv, B, data["X"][i, :-1].reshape(-1, 3), np.exp(data["X"][i, -1])), cf, process=False)
        for i in range(3)]
display(Image(render_meshes([m for m, _ in modes] + fits, "ghd_modes.png", shape=(2, 3), window_size=(900, 560),
                            titles=["mode 1 (along z)", "mode 4", "mode 12", "fit 1", "fit 2", "fit 3"],
                            view=(1.0, -1.0, 0.5), show_edges=True)))""")
md("""## The conditional GHD-VAE

The target of each case is its 144 x 3 coefficients and log scale (standardised); the condition
is its nine shape descriptors in ostium-radius units and its log ostium radius. The encoder and
decoder are a linear projection and one residual MLP block each. Besides reconstruction and KL,
every step also decodes a sample from the prior under the same condition and matches its batch
mean and spread to the targets, since that is the path used to generate.""")
code("""gen, hist = a1.train_a1(data, params, progress=False)""")
code("""# NBVAL_CHECK_OUTPUT
print("loss fell below a third of its start:", hist["loss"][-1] < hist["loss"][0] / 3)
print("epochs:", len(hist["loss"]), "| modes:", B.shape[1])""")
md("""## Editing with the learned generator

`A1Generator` has the editing interface: `gen(ostium, rng)` returns an open sac whose rim sits on
the ostium contour; `add_aneurysm` stitches it on.""")
code("""# NBVAL_CHECK_OUTPUT
healthy = synva_lite.generate_sample(seed=seed + 100, aneurysm=False)
v, f = healthy.to_physical(healthy.vertices), healthy.faces
vid = int(np.argsort(cKDTree(v[np.unique(boundary_edges(f))]).query(v)[0])[-200])
ost = editing.place_ostium((v, f), vid)
samples = [editing.add_aneurysm((v, f), ost, sac=gen, rng=k) for k in range(3)]
# the count of self-intersecting face pairs moves with the CPU (draw 0: 4 on one machine, 9 on another):
# the model's weights differ in their last bits, so a guarded cell prints a bound
for k, s in enumerate(samples):
    print(f"draw {k}: valid {s.validate()['ok']}, fewer than 30 self-intersecting face pairs: "
          f"{editing.self_intersections(s.vertices, s.faces) < 30}")""")
code("""for k, s in enumerate(samples):
    print(f"draw {k}: {editing.self_intersections(s.vertices, s.faces)} self-intersecting face pairs")
    m = s.morphology["physical"]
    print(f"draw {k}: D_max {m['D_max']:.2f}, H_ortho {m['H_ortho']:.2f}, AR1 {s.morphology['AR1']:.2f}")
display(Image(render_meshes([(s.mesh, s.labels) for s in samples], "a1_samples.png", window_size=(1050, 380),
                            titles=[f"A1 draw {k}" for k in range(3)], view=ost.normal + np.array([0.3, -0.3, 0.4]))))""")
md("""## Summary
- Sacs in a common ostium frame share one canonical mesh, so each is a fixed-size GHD vector.
- A conditional VAE over those vectors, calibrated on its prior path, samples new sacs for a given ostium.
- Through the editing interface, learned sacs are stitched onto any vessel like procedural ones.

## Exercises
1. Condition on a larger `H_ortho` (pass `morphology=` to the generator) and compare the samples' AR1.
2. Fit with `k=48` modes: how much does the Chamfer distance grow?
3. Train on converted real sacs (notebook 10) instead of P1 sacs.""")
nb["cells"] = C
nb["metadata"]["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
nbf.write(nb, "12_a1_ghd_vae.ipynb")
