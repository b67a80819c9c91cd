import nbformat as nbf
nb = nbf.v4.new_notebook()
C = []
md = lambda s: C.append(nbf.v4.new_markdown_cell(s))
code = lambda s: C.append(nbf.v4.new_code_cell(s))
md("""# 08 — Aneurysm editing on any vessel mesh

**Goal.** Take a healthy vessel (generated here; a patient surface works the same way), choose an
ostium, open the wall there and stitch an aneurysm on: SynVA's "aneurysm editing".

**You will learn**
- how an ostium is placed from one surface point: outward normal, local radius, contour;
- how the wall is opened along the contour (a level-set cut) and what the opening's loop is;
- how two boundary loops are stitched: resampling, KD-tree + Hungarian matching, snapping, seam smoothing;
- how the P1 sac is cut along its intersection with the vessel, and how any generator of open
  aneurysm surfaces plugs into the same interface;
- the ostium picker (`synva edit MESH`, `--web` for the browser page), driven here with a picked point.

**Prerequisites:** notebooks 04 and 05. **Runtime:** about 1 minute on 2 cores.""")
code("""import os
os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
from pathlib import Path

import numpy as np
import trimesh
from IPython.display import Image, display
from scipy.spatial import cKDTree

import synva_lite
from synva_lite import editing as E
from synva_lite.geometry.topology import boundary_edges, boundary_loops
from synva_lite.render import render_meshes

seed = 0
healthy = synva_lite.generate_sample(seed=seed, aneurysm=False)
v, f = healthy.to_physical(healthy.vertices), healthy.faces      # physical units, three open ends
# a vertex well away from the open ends (the 200th farthest from any boundary vertex)
d_end = cKDTree(v[np.unique(boundary_edges(f))]).query(v)[0]
vid = int(np.argsort(d_end)[-200])""")
md("""## Placing the ostium

The normal is the area-weighted mean of the face normals around the point (oriented outward from
the signed volume of the capped surface). The local vessel radius is the distance from the point
to the vessel's centerline (extracted with `synva_lite.trees.from_mesh`), checked against the
largest ball inside the vessel that touches the wall at the point (the "shrinking ball": the
smallest `|q - p|^2 / (2 (q - p) . n)` over the surface points q in front of the wall); the larger
of the two is taken while the centerline lies within 2.5 ball radii (`synva_lite.editing.vessel_radius`).
The contour radius is 0.7 local radii by default (the P1 neck fraction).""")
code("""# NBVAL_CHECK_OUTPUT
ost = E.place_ostium((v, f), vid)
print("vertex", ost.vertex, "centroid", np.round(ost.centroid, 3))
print("outward normal", np.round(ost.normal, 3))
print(f"local radius {ost.vessel_radius:.3f}, contour radius {ost.contour_radius:.3f}, edge length {ost.edge_length:.3f}")
print("local radius from the", ost.info["radius"]["method"], "| inscribed ball", round(ost.info["radius"]["ball_radius"], 3))""")
md("""## Opening the wall

The contour is the zero level of `radius - distance to the normal axis` on the near wall's patch;
triangles it crosses are split, as vtkSelectPolyData + vtkClipPolyData would. The new boundary
loop is the opening.""")
code("""# NBVAL_CHECK_OUTPUT
ov, of, loop, _ = E.clip_ostium((v, f), ost)
rel = ov[loop] - ost.centroid
perp = np.linalg.norm(rel - np.outer(rel @ ost.normal, ost.normal), axis=1)
print("openings before/after:", len(boundary_loops(f)), len(boundary_loops(of)))
print(f"opening: {len(loop)} vertices, distance to the axis {perp.min():.3f} .. {perp.max():.3f}")""")
md("""## Stitching two loops, step by step

A toy case first: a hemisphere whose rim has a different vertex count, rotated and with the
opposite winding, onto the opening. The rim is brought to the opening's count (splitting the
longest / collapsing the shortest boundary edges); a Hungarian assignment over KD-tree neighbours
gives the correspondence, from which direction and rotation are fixed so that the match stays
cyclic; the rim snaps onto the opening (the displacement fading over a few rings); the duplicate
vertices are merged; the seam is smoothed by N-hop neighbourhood averaging.""")
code("""# NBVAL_CHECK_OUTPUT
s = trimesh.creation.icosphere(3, radius=ost.contour_radius)
sv, sf = np.asarray(s.vertices), np.asarray(s.faces)
dome = trimesh.Trimesh(sv, sf[(sv[sf][:, :, 2] > -1e-9).all(axis=1)], process=True)
z = ost.normal; x = np.cross(z, [1.0, 0, 0]); x /= np.linalg.norm(x)
R = np.column_stack([x, np.cross(z, x), z])
dv = np.asarray(dome.vertices) @ R.T + ost.centroid
dloop = boundary_loops(dome.faces)[0]
print("rim vertices:", len(dloop), "opening vertices:", len(loop))
st = E.stitch(ov, of, loop, dv, np.asarray(dome.faces)[:, ::-1])
# (the share of vertices where the KD-tree and the Hungarian assignment agree moves with the CPU: 0.94 or 1.0)
print("match: reversed", st["match"]["reversed"], "| KD-tree and Hungarian agree on at least 90 % of the vertices:",
      st["match"]["hungarian_agreement"] >= 0.9)
# (one decimal: the snap distances follow that matching: 0.542 / 0.326 with AVX-512, 0.539 / 0.317 without)
print(f"snap distance: max {st['snap']['max']:.1f}, mean {st['snap']['mean']:.1f}; smoothing hops {st['snap']['smooth_hops']}")
print("openings after stitching:", len(boundary_loops(st["faces"])),
      "| self-intersecting faces:", E.self_intersections(st["vertices"], st["faces"]))""")
md("""## A P1 aneurysm on this vessel

`add_aneurysm(..., sac="p1")` draws a P1 sac for the ostium (radius, stretch, noise, bleb as
in notebook 04), then cuts the vessel along its intersection with the sac and the sac along its
intersection with the vessel: the two loops lie on one curve, so the stitch barely moves anything.
The result is a labeled sample in the standard format.""")
code("""# NBVAL_CHECK_OUTPUT
sample = E.add_aneurysm((v, f), ost, sac="p1", rng=seed)
rep = sample.validate()
print("valid:", rep["ok"], "| labels:", rep["label_counts"], "| ostium ring:", rep["ostium_ring_vertices"])
print(f"snap mean / edge length: {sample.meta['edit']['snap']['mean'] / ost.edge_length:.2f}")
print("self-intersecting faces:", E.self_intersections(sample.vertices, sample.faces))
m = sample.morphology["physical"]
print({k: round(m[k], 2) for k in ("D_max", "H_ortho", "N_avg", "AR1", "NSI")})""")
code("""display(Image(render_meshes([(trimesh.Trimesh(st["vertices"], st["faces"], process=False), st["labels"]),
                             (sample.mesh, sample.labels)], "editing.png", window_size=(1000, 450),
                            titles=["a dome stitched on", "a P1 aneurysm"], show_edges=True,
                            view=ost.normal + np.array([0.3, -0.3, 0.4]))))""")
md("""## At a bifurcation apex

Most intracranial aneurysms sit at bifurcation apexes. There, the inward normal runs down the parent
vessel: rays along it measure the parent's length, not the vessel's width (the earlier estimate,
half the median ray distance, gave 2.8 vessel radii at the top of the T below and a sac three times
the real one). The largest inscribed ball touching the wall is bounded by the branch walls around the point
instead, and the distance to the centerline is the branch radius (at P1 apexes the ball gives 0.49
to 0.96 of the true radius, the centerline 0.74 to 1.06: `benchmarks/bench_editing.py`). The sac
is drawn with P1's law relative to that radius and rises as high as P1's sac would, on the chosen
neck (`placement="dome"`). The vmtk4aneurysms example pairs a healthy T-junction with the same vessel carrying a real
aneurysm at the top of the T (about 5 across on a vessel of radius 1.75).""")
code("""from synva_lite import data
REAL = data.locate("vmtk4aneurysms") if data.available("vmtk4aneurysms") else None
if REAL is not None:
    t_healthy = trimesh.load(REAL / "aneurysm_model_healthy_vasculature.stl")
    real = trimesh.load(REAL / "aneurysm_vascular_model.stl")
    real_sac = np.asarray(real.vertices)[cKDTree(t_healthy.vertices).query(real.vertices)[0] > 0.3]
    d_real = float(np.ptp(real_sac, axis=0).max())
    apex = int(cKDTree(t_healthy.vertices).query(real_sac.mean(axis=0))[1])
    o_apex = E.place_ostium(t_healthy, apex)
    # the earlier estimate: half the median distance to the wall along 9 rays in a 10 degree cone
    t = np.radians(10.0)
    e1 = np.cross(o_apex.normal, [1.0, 0, 0]); e1 /= np.linalg.norm(e1); e2 = np.cross(o_apex.normal, e1)
    dirs = np.array([-o_apex.normal] + [-o_apex.normal + np.tan(t) * (np.cos(a) * e1 + np.sin(a) * e2)
                                        for a in np.linspace(0, 2 * np.pi, 8, endpoint=False)])
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    hits, ray_id, _ = t_healthy.ray.intersects_location(o_apex.centroid + 1e-4 * dirs, dirs, multiple_hits=False)
    print(f"rays in the cone that hit a wall: {len(hits)} of 9 (the central one leaves through the parent's open end); "
          f"half their median distance: {0.5 * np.median(np.linalg.norm(hits - o_apex.centroid, axis=1)):.1f}")
    print(f"local radius {o_apex.vessel_radius:.2f} (from the {o_apex.info['radius']['method']}; inscribed ball "
          f"{o_apex.info['radius']['ball_radius']:.2f}), contour radius {o_apex.contour_radius:.2f}")
    apex_sample = E.add_aneurysm(t_healthy, o_apex, rng=0)
    print(f"edited sac D_max {apex_sample.morphology['physical']['D_max']:.1f} | the real aneurysm: {d_real:.1f} across")
else:
    print("vmtk4aneurysms is not in the data root, skipped; get it with:", data.fetch_command("vmtk4aneurysms"))""")
code("""# NBVAL_CHECK_OUTPUT
if REAL is not None:
    r_vessel = 0.5 * float(np.ptp(t_healthy.vertices[:, 1]))
    print("local radius within 20 % of the vessel radius:", abs(o_apex.vessel_radius / r_vessel - 1) < 0.2)
    print("D_max within half to twice the real aneurysm's:",
          0.5 < apex_sample.morphology["physical"]["D_max"] / d_real < 2.0, "| valid:", apex_sample.validate()["ok"])
    display(Image(render_meshes([real, (apex_sample.mesh, apex_sample.labels)], "editing_apex.png",
                                window_size=(900, 380), titles=["the real aneurysm", "edited at the apex (P1 sac)"],
                                view=np.array([0.2, -1.0, 0.35]))))
else:
    print("skipped")""")
md("""## Your own generator

Anything that returns an open aneurysm surface bounded by the contour plugs in: a learned model
(A1's GHD-VAE, A2's autoregressive generator) or, here, the dome above.""")
code("""# NBVAL_CHECK_OUTPUT
def dome_generator(ostium, rng):
    return dv, np.asarray(dome.faces)

s2 = E.add_aneurysm((v, f), ost, sac=dome_generator, rng=0)
print("valid:", s2.validate()["ok"], "| generator:", s2.meta["generator"])""")
md("""## The ostium picker

`synva edit vessel.ply` opens a window: press `P` (or right-click) over the surface to place the
ostium, drag the slider to change the contour radius, `g` generates, `e` exports. In JupyterLab,
`OstiumEditor(mesh).widget()` gives the same controls around a static picture (the vertex is typed,
since a static picture cannot be clicked). Below, the click callback is called with a point, as a
click would.""")
code("""# NBVAL_CHECK_OUTPUT
from synva_lite.editing.gui import OstiumEditor

ed = OstiumEditor((v, f), seed=seed)
ed.on_pick(v[vid])            # what a click on this vertex calls
ed.set_radius_factor(0.5)     # what the slider calls
ed.generate()                 # key "g"
print(ed.status())
display(Image(ed.render("editor.png", window_size=(600, 420))))""")
md("""## The picker in a browser and in a JupyterLab cell

`synva edit vessel.ply --web --out edited` serves the same editor as a web page on 127.0.0.1 (trame,
pyvista's web framework). The scene is rendered on the server. A click on the surface is picked
there, at the clicked pixel, and places the ostium. The slider sets the contour radius; the buttons
generate the aneurysm and export the sample folder. In JupyterLab the page sits under a cell, with
the same click-picking:

```python
app = OstiumEditor(mesh).web(export_dir="edited")
await app.ready      # starts the trame server inside the kernel's event loop
app.ui               # the page, in the cell
```

This notebook runs under nbval without a browser, so the cell below builds the page, drives it as a
click would (`pick_display`: a pixel of the server's view) and shows a screenshot of the page in
headless Chromium, written by `python tools/web_picker_screenshot.py`. `tests/test_web.py` does the
same in a real browser.""")
code("""# NBVAL_CHECK_OUTPUT
app = OstiumEditor((v, f), seed=seed).web(export_dir="out/web_edited")
w, h = app.plotter.window_size
hit = app.pick_display(w / 2, h / 2)   # what a click at the view centre does
print("picked the vessel:", hit is not None, "| ostium placed:", app.server.state.ostium is not None)
display(Image("images/web_picker.png", width=640))""")
md("""## Summary
- An ostium is one surface point plus what the local geometry says: normal, local radius, contour.
- Stitching is loop resampling, KD-tree + Hungarian matching made cyclic, snapping and seam smoothing.
- Sizes are relative to the local radius and edge length: the same calls work at any scale (the
  tests run them on a 10x scaled vessel and on an IntrA segment).

## Exercises
1. Move the ostium to the bifurcation's outer wall (look for the vertex of largest curvature) and compare.
2. Stitch the dome with `smooth_hops=0` and look at the seam.
3. In JupyterLab, open `app = OstiumEditor(sample).web()`, `await app.ready`, `app.ui`; click an apex
   and export a sample.""")
nb["cells"] = C
nb["metadata"]["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
nbf.write(nb, "08_editing.ipynb")
