import nbformat as nbf
nb = nbf.v4.new_notebook()
C = []
md = lambda s: C.append(nbf.v4.new_markdown_cell(s))
code = lambda s: C.append(nbf.v4.new_code_cell(s))
md("""# 03 — Where the aneurysm grows: the ostium strategies

**Goal.** Choose the ostium on a healthy vessel with the paper's two strategies (Appendix "Ostium
Positioning") and reproduce the three cases of its Figure *PSEOstium*.

**You will learn**
- mean curvature on a vessel surface, and why we use a discrete curvature measure rather than APSS;
- the bifurcation strategy: the least curved vertex near the junction, within 45° of the flow;
- the curvature strategy: the most curved centerline point, then the outer (90 %) or inner (10 %)
  wall vertex there;
- what each strategy draws from its random stream.

**Prerequisites:** notebook 02. **Runtime:** about 30 s on 2 cores.""")
code("""import os
os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
import numpy as np
from IPython.display import Image, display

from synva_lite import generate_vessel, override
from synva_lite.procedural.sweeps import ostium_cases
from synva_lite.geometry.curvature import mean_curvature
from synva_lite.procedural.ostium import OstiumParams, select_ostium, vessel_curvature
from synva_lite.render import render_meshes, render_scalars

seed = 0
vessel = generate_vessel(seed=seed)
mesh, cl = vessel.mesh, vessel.centerlines""")
md("""## Mean curvature

The paper uses APSS curvature (pymeshlab). APSS gave slightly different values in different
processes on our machines, which changed the chosen ostium of some samples; so the default is
trimesh's discrete mean-curvature measure (integrated over a ball of 0.4 parent radii, divided by
the ball's area), which is bit-reproducible. APSS stays available (`curvature_method="apss"`).
On a tube of radius r the mean curvature is 1/(2r): the walls of the three branches show it.""")
code("""# NBVAL_CHECK_OUTPUT
H = mean_curvature(mesh, method="measure", radius=0.4 * float(cl.radii[0]))
for name, p, r in zip(("parent", "child 1", "child 2"), cl.points, cl.radii):
    mid = np.asarray(p)[len(p) // 2]
    near = np.linalg.norm(mesh.vertices - mid, axis=1) < 1.5 * r
    print(f"{name:8s} median H near the middle {np.median(H[near]):.3f}  vs 1/(2r) = {1 / (2 * r):.3f}")""")
code("""display(Image(render_scalars(mesh, H, "curvature.png", title="mean curvature", clim=(-0.3, 0.6))))""")
md("""## The bifurcation strategy

Candidates are the vertices within 2.5 parent radii of the junction whose direction from the
junction is within 45° of the parent's flow direction; the one of least (most negative, saddle-like)
curvature is the apex region of the bifurcation, where bifurcation aneurysms sit.""")
code("""# NBVAL_CHECK_OUTPUT
curv = vessel_curvature(mesh, cl)
ob = select_ostium(mesh, cl, override(OstiumParams(), strategy="bifurcation"), rng=seed, curv=curv)
flow = cl.flow_direction()
ang = np.degrees(np.arccos(np.dot(ob.normal, flow)))
print(f"vertex {ob.info['vertex']}, H = {curv[ob.info['vertex']][0]:.3f}, angle to the flow {ang:.1f} deg, "
      f"local radius {ob.vessel_radius:.3f}")""")
md("""## The curvature strategy

The centerline point of largest curvature (times the branch radius), away from the branch ends,
gives a cross-section; among its wall vertices the one of largest mean curvature (the outer wall of
the bend) is taken with probability 0.9, otherwise the smallest (the inner wall).""")
code("""# NBVAL_CHECK_OUTPUT
for p_out in (1.0, 0.0):
    oc = select_ostium(mesh, cl, override(OstiumParams(), strategy="curvature", p_outward=p_out), rng=seed, curv=curv)
    i = oc.info
    print(f"p_outward={p_out}: branch {i['branch']}, centerline point {i['centerline_index']}, outward {i['outward']}, "
          f"vertex {i['vertex']}, H = {curv[i['vertex']][0]:.3f}")
marks = [ob.point, oc.point]
display(Image(render_scalars(mesh, H, "ostia.png", title="mean curvature", clim=(-0.3, 0.6), markers=marks)))""")
md("""## The three cases of Figure PSEOstium

The same vessel with the aneurysm grown at each ostium (`synva_lite.procedural.sweeps.ostium_cases`, also
what `figures/fig_pse_ostium.py` draws).""")
code("""# NBVAL_CHECK_OUTPUT
cases = ostium_cases(seed=seed)
for name, s in cases.items():
    print(f"{name:20s} strategy {s.meta['strategy']:11s} aneurysm vertices {int((s.labels == 1).sum()):4d}  "
          f"ostium ring {len(s.ostium['ring'])}")
views = [np.asarray(s.ostium["normal"]) + np.array([0.3, -0.3, 0.4]) for s in cases.values()]
display(Image(render_meshes([(s.mesh, s.labels) for s in cases.values()], "pse_ostium.png",
                            window_size=(1050, 380), titles=list(cases), views=views)))""")
md("""## Summary
- Curvature is computed lazily, only at the candidate vertices of a strategy.
- Bifurcation ostia sit at the saddle of the junction; curvature ostia on the outer (or inner) wall of the strongest bend.
- Each choice comes from the sample's `ostium` stream, so changing the aneurysm parameters never moves the ostium.

## Exercises
1. Compare `mean_curvature(mesh, method="apss")` with the measure (scatter plot); where do they differ?
2. Change `max_deviation_deg` to 20 and 70: how does the bifurcation ostium move?
3. Count, over 20 seeds, how often the curvature strategy picks each branch.""")
nb["cells"] = C
nb["metadata"]["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
nbf.write(nb, "03_ostium_strategies.ipynb")
