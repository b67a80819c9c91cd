import nbformat as nbf
nb = nbf.v4.new_notebook()
C = []
md = lambda s: C.append(nbf.v4.new_markdown_cell(s))
code = lambda s: C.append(nbf.v4.new_code_cell(s))
md("""# 02 — From centerlines to a surface: SDF, marching cubes, noise, remeshing

**Goal.** Turn the three centerlines of notebook 01 into the healthy vessel surface, stage by stage,
as the paper's Appendix ("Generate Vessel Surface") describes.

**You will learn**
- the signed distance field of a union of capsules (one per centerline segment);
- why evaluating it only in a narrow band around the surface gives the same mesh as the paper's
  dense 200³ grid, shown on a small grid with the timings of both;
- marching cubes and mesh cleaning; OpenSimplex displacement; isotropic remeshing and its
  edge-length histogram.

**Prerequisites:** notebook 01. **Runtime:** about 40 s on 2 cores.""")
code("""import os
os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
import time
from dataclasses import replace

import numpy as np
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
from IPython.display import Image, display

from synva_lite import VesselParams, generate_vessel, override
from synva_lite._rng import stage_rng
from synva_lite.geometry.meshing import clean_mesh, euler_characteristic, marching_cubes
from synva_lite.geometry.noise import apply_noise
from synva_lite.geometry.remesh import RemeshParams, isotropic_remesh
from synva_lite.geometry.sdf import SDFParams, capsule_sdf, dense_sdf, narrow_band_sdf, tight_box
from synva_lite.procedural.centerlines import sample_centerlines
from synva_lite.procedural.vessel import local_radius
from synva_lite.render import render_meshes

seed = 0
cl = sample_centerlines(seed)""")
md("""## The capsule-union SDF

A capsule around segment `ab` with radius `r` has the signed distance `dist(x, ab) - r`; the
vessel is the union of all capsules, so its SDF is the minimum over segments. Negative inside.""")
code("""# NBVAL_CHECK_OUTPUT
pts = np.array([cl.points[0][0], cl.points[0][0] + [0, 0, 10.0], cl.points[1][60]])
print("SDF at the junction, far away, on child 1's centerline:", np.round(capsule_sdf(pts, cl.points, cl.radii), 4))
print("radii:", np.round(cl.radii, 4))""")
md("""## Narrow band versus dense grid

The paper evaluates the SDF at every point of a 200³ lattice over [-20, 20]³, although the vessel
fills about 1 % of it. Marching cubes only reads the sign and, near the surface, the values. So
synva_lite evaluates exactly only within two voxels of each capsule, in a tight window of the same
lattice, and leaves a positive cap elsewhere. On a coarse lattice (60³) both are cheap enough to
compare directly: same signs everywhere, same values in the band, the same mesh.""")
code("""# NBVAL_CHECK_OUTPUT
small = SDFParams(resolution=60)
t = time.perf_counter(); band = narrow_band_sdf(cl.points, cl.radii, small); t_band = time.perf_counter() - t
lo, shape = tight_box(cl.points, cl.radii, small)
t = time.perf_counter(); dense = dense_sdf(cl.points, cl.radii, small, window=(lo, shape)); t_dense = time.perf_counter() - t
same_sign = np.array_equal(band.values < 0, dense.values < 0)
in_band = np.abs(dense.values) < small.band * small.voxel
print("grid", band.values.shape, "| same signs:", same_sign,
      "| max difference in the band below 1e-12:", bool(np.abs(band.values - dense.values)[in_band].max() < 1e-12))
m_band, m_dense = marching_cubes(band), marching_cubes(dense)
print("same mesh:", len(m_band.vertices) == len(m_dense.vertices) and np.allclose(m_band.vertices, m_dense.vertices))""")
code("""print(f"narrow band {1000 * t_band:.1f} ms, dense (tight window only) {1000 * t_dense:.1f} ms")
print("the full paper grid at 200^3: see benchmarks/bench_vessel.py (about 136 s dense against 0.1 s)")""")
md("""## Marching cubes and cleaning

At the paper's resolution (voxel 0.2) marching cubes gives a closed surface; cleaning merges
duplicate vertices and drops degenerate faces. A bifurcation is a sphere topologically: Euler
characteristic 2, watertight.""")
code("""# NBVAL_CHECK_OUTPUT
p = SDFParams()
mc = clean_mesh(marching_cubes(narrow_band_sdf(cl.points, cl.radii, p)), merge_tol=1e-6 * p.voxel)
print("vertices", len(mc.vertices), "| watertight", mc.is_watertight, "| Euler characteristic", euler_characteristic(mc))
cyl = sum(np.pi * r**2 * np.linalg.norm(np.diff(q, axis=0), axis=1).sum() for q, r in zip(cl.points, cl.radii))
print(f"volume {mc.volume:.2f}; the three tubes pi r^2 L: {cyl:.2f} (plus the rounded ends, minus the overlap at the junction)")""")
md("""## Noise

OpenSimplex noise displaces each vertex along its normal; each iteration draws a frequency and an
amplitude relative to the local radius, followed by Taubin smoothing (which does not shrink).""")
code("""meshes, titles = [], []
for it in (0, 2, 4):
    m = mc.copy()
    noise = override(VesselParams(), **{"noise.iterations": it}).noise
    apply_noise(m, stage_rng(seed, "vessel_noise"), noise, reference_radius=float(cl.radii[0]),
                local_radius=local_radius(m.vertices, cl))
    meshes.append(m); titles.append(f"noise iterations = {it}")
display(Image(render_meshes(meshes, "noise.png", window_size=(1050, 380), titles=titles)))""")
code("""# NBVAL_CHECK_OUTPUT
for t_, m in zip(titles, meshes):
    d = np.linalg.norm(m.vertices - mc.vertices, axis=1)
    print(f"{t_}: mean displacement {d.mean():.3f}, max {d.max():.3f}, watertight {m.is_watertight}")""")
md("""## Isotropic remeshing

Marching-cubes triangles are irregular (slivers where the surface cuts a voxel corner). pymeshlab's
isotropic explicit remeshing brings the edges to a target length (0.25 parent radii here, the
default of `RemeshParams`).""")
code("""# NBVAL_CHECK_OUTPUT
target = VesselParams().remesh.relative_edge_length * float(cl.radii[0])
rm = isotropic_remesh(meshes[-1], target, RemeshParams(iterations=3))
def edge_lengths(m):
    return np.linalg.norm(m.vertices[m.edges_unique[:, 0]] - m.vertices[m.edges_unique[:, 1]], axis=1)
e0, e1 = edge_lengths(meshes[-1]), edge_lengths(rm)
print(f"target {target:.3f}; marching cubes: mean {e0.mean():.3f}, CV {e0.std() / e0.mean():.2f}; "
      f"remeshed: mean {e1.mean():.3f}, CV {e1.std() / e1.mean():.2f}")
print("remeshed watertight:", rm.is_watertight, "| Euler characteristic", euler_characteristic(rm))""")
code("""fig, ax = plt.subplots(figsize=(6, 3))
ax.hist(e0, bins=60, alpha=0.6, label="marching cubes + noise")
ax.hist(e1, bins=60, alpha=0.6, label="isotropic remeshing")
ax.axvline(target, color="k", ls="--", label="target")
ax.set_xlabel("edge length"); ax.legend(); fig.tight_layout(); fig.savefig("edge_hist.png", dpi=80); plt.close(fig)
display(Image("edge_hist.png"))""")
md("""## All at once

`generate_vessel(seed)` runs these stages (with its own noise stream) and checks the result;
the timings per stage are in `vessel.timings`.""")
code("""# NBVAL_CHECK_OUTPUT
v = generate_vessel(seed=seed)
print("vertices", len(v.mesh.vertices), "| watertight", v.mesh.is_watertight, "| stages", list(v.timings))""")
md("""## Summary
- The SDF of a union of capsules is a minimum of segment distances minus radii.
- Exact values are needed only near the surface: the narrow band gives the same marching-cubes mesh.
- Noise adds realistic wall irregularity; remeshing makes edges uniform for everything downstream.

## Exercises
1. Set `SDFParams(band=1.5)` and check that the mesh is still the dense one; what happens below 1.5?
2. Plot the edge-length histogram after 1 and 10 remeshing iterations.
3. Time `dense_sdf` over the full 60³ box (no window) and compare with the tight window.""")
nb["cells"] = C
nb["metadata"]["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
nbf.write(nb, "02_sdf_meshing.ipynb")
