import nbformat as nbf
nb = nbf.v4.new_notebook()
C = []
md = lambda s: C.append(nbf.v4.new_markdown_cell(s))
code = lambda s: C.append(nbf.v4.new_code_cell(s))
md("""# 05 — Stitching, labeling, openings and the sample on disk

**Goal.** Follow a healthy vessel and a sac through the paper's "Stitching and Post-processing"
(Appendix SynVA-P1): boolean union, labels, openings, the ostium ring, validation with retries, and
the sample folder.

**You will learn**
- how the union's per-triangle provenance gives exact vessel/aneurysm labels;
- why ray casting from the sac centroid alone mislabels (shown on the same sample);
- how local plane cuts open the inlet and the two outlets;
- what a valid sample is, and what is written to disk.

**Prerequisites:** notebooks 01-04 (or the README tour). **Runtime:** about 40 s on 2 cores.""")
code("""import os, json, tempfile
os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
from pathlib import Path
import numpy as np
from IPython.display import Image, display

import synva_lite
from synva_lite.geometry.boolean import union_with_provenance
from synva_lite.geometry.topology import boundary_loops
from synva_lite.procedural.labeling import raycast_labels, transfer_face_labels
from synva_lite.render import render_meshes

seed = 0                             # the one seed of this notebook: every draw derives from it
print("seed", seed)""")
md("""## The parts

`generate_sample(..., keep_parts=True)` keeps the healthy vessel, the chosen ostium and the closed
sac (physical units) next to the finished sample.""")
code("""# NBVAL_CHECK_OUTPUT
s = synva_lite.generate_sample(seed=seed, keep_parts=True)
vessel, ostium, sac = s.parts["vessel"], s.parts["ostium"], s.parts["sac"]
print(f"strategy {ostium.strategy}, local radius {ostium.vessel_radius:.3f}, sac radius {sac.radius:.3f}, bleb {sac.draws['bleb']}")
print(f"vessel: {len(vessel.mesh.vertices)} vertices, sac: {len(sac.mesh.vertices)} vertices")""")
md("""## Union with provenance

manifold3d's boolean union, with each input wrapped by `.as_original()`, reports for every output
triangle which input it came from. That *is* the vessel/aneurysm labeling of the union, exactly.""")
code("""# NBVAL_CHECK_OUTPUT
union, source = union_with_provenance([vessel.mesh, sac.mesh])
print(f"union: {len(union.faces)} faces, {np.bincount(source).tolist()} from [vessel, sac], watertight {union.is_watertight}")
face_lab = source.astype(int)
vert_lab = np.zeros(len(union.vertices), int)
vert_lab[union.faces[face_lab == 1].ravel()] = 1
display(Image(render_meshes([(union, vert_lab)], "union.png", window_size=(600, 450))))""")
md("""## Why ray casting from the centroid alone mislabels

The paper casts, for each vertex, a ray from the sac centroid towards it and calls the vertex
aneurysm when the first hit on the surface lies at the vertex's own distance, i.e. when the vertex
is visible from the centroid. From inside the sac, the vessel wall across the neck is visible too. Compare on the final (remeshed) surface, in physical units:""")
code("""# NBVAL_CHECK_OUTPUT
phys = s.to_physical(s.vertices)
truth = transfer_face_labels(phys, union.vertices, union.faces, source)
ray = raycast_labels(phys, s.faces, sac.mesh, tolerance=0.05 * sac.radius)
print(f"provenance: {int(truth.sum())} aneurysm vertices; ray casting: {int(ray.sum())}")
print(f"ray casting disagrees on {int((ray != truth).sum())} of {len(truth)} vertices")
display(Image(render_meshes([(s.mesh, np.minimum(truth, 1)), (s.mesh, ray)], "labels_compare.png",
                            window_size=(1000, 420), titles=["provenance", "centroid ray casting"])))""")
md("""## Openings, labels and the ostium ring

At each centerline end a plane along the end tangent cuts only the faces within `2 r` of the end:
one inlet and two outlets. Labels are then made consistent (largest aneurysm and vessel regions;
ostium = aneurysm vertices with a vessel neighbour), and the aneurysm side must be bounded by exactly
one closed ring of ostium vertices.""")
code("""# NBVAL_CHECK_OUTPUT
loops = boundary_loops(s.faces)
print("boundary loops:", len(loops), "sizes", sorted(len(l) for l in loops))
print("label counts [vessel, aneurysm, ostium]:", np.bincount(s.labels, minlength=3).tolist())
print("ostium ring vertices:", len(s.ostium["ring"]))
print("ostium normal:", np.round(s.ostium["normal"], 3))
rep = s.validate()
print("valid:", rep["ok"], "| attempts:", s.meta["attempts"]["total"])
display(Image(render_meshes([(s.mesh, s.labels)], "sample.png", window_size=(600, 450), show_edges=True)))""")
md("""## Validation and retries

A sample is valid only with one coherent ostium ring of at least 12 vertices and exactly three
openings; otherwise the aneurysm is regenerated (new ostium and sac draws) and, after three failures,
the vessel is resampled. Every rejected attempt is recorded in `meta.json`.""")
code("""# NBVAL_CHECK_OUTPUT
attempts = []
for sd in range(20):
    m = synva_lite.generate_sample(seed=sd, morphology=False)
    attempts.append(m.meta["attempts"]["total"])
print("attempts per sample over seeds 0-19:", attempts)
print("first-try rate:", np.mean(np.array(attempts) == 1))""")
md("""## The sample on disk""")
code("""# NBVAL_CHECK_OUTPUT
folder = Path(tempfile.mkdtemp()) / "sample"
s.save(folder)
for p in sorted(folder.iterdir()):
    print(f"{p.name:22s}")
t = synva_lite.load_sample(folder)
print("round trip identical:", np.array_equal(t.vertices, s.vertices) and np.array_equal(t.labels, s.labels))
print("coordinates within [-1, 1]:", bool(np.abs(t.vertices).max() <= 1))
print("normalisation scale:", round(t.meta["normalization"]["scale"], 4))""")
md("""## Summary
- Provenance from the boolean union gives exact labels; centroid ray casting needs constraints.
- Local cuts create exactly three openings; the ostium ring is one closed loop of label-2 vertices.
- Invalid samples are retried; the folder format is plain PLY, NumPy and JSON.

## Exercises
1. Set `assemble.labeling="raycast"` with `synva_lite.override` and count how many seeds out of 20 still validate.
2. Increase `assemble.min_ostium_vertices` to 40: how does the number of attempts change?
3. Open `mesh.ply` and `labels.npy` with trimesh and NumPy only and re-draw the labels.""")
nb["cells"] = C
nb["metadata"]["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
nbf.write(nb, "05_stitching_labeling.ipynb")
