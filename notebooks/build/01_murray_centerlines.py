import nbformat as nbf
nb = nbf.v4.new_notebook()
C = []
md = lambda s: C.append(nbf.v4.new_markdown_cell(s))
code = lambda s: C.append(nbf.v4.new_code_cell(s))
md("""# 01 — Murray's law and the bifurcation centerlines

**Goal.** Build the three centerlines of a SynVA-P1 bifurcation exactly as the paper's Appendix
("Generate Centerlines") describes them, and see what each sampling parameter does.

**You will learn**
- why Murray's law fixes the child diameters and the branching angles, and check both numerically;
- how the rotation `R = Rz Ry Rx` orients the children while the parent stays on `-z`;
- how jittered control points and a cubic smoothing spline give a centerline;
- the parameter-space exploration of the paper's Figure *PSEVessel* (one seed, one parameter varied).

**Prerequisites:** NumPy. **Runtime:** about 30 s on 2 cores.""")
code("""import os
os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
import numpy as np
from IPython.display import Image, display

import synva_lite
from synva_lite import override, VesselParams, generate_vessel
from synva_lite.procedural.centerlines import murray_diameters, murray_angles, rotation_matrix, branch_directions
from synva_lite.render import render_meshes

rng = np.random.default_rng(2024)   # the notebook's one seeded generator""")
md("""## Murray's law for the diameters

Murray (1926) minimises the power of pumping blood plus the metabolic cost of the blood volume; the
optimum flow in a segment grows as the cube of its diameter, so flow conservation at a junction gives
`d0^3 = d1^3 + d2^3`. SynVA draws the fraction of flow `a ~ U[0.1, 0.9]` going to child 1:
`d1 = (a d0^3)^(1/3)`, `d2 = (d0^3 - d1^3)^(1/3)`.""")
code("""# NBVAL_CHECK_OUTPUT
d0 = rng.uniform(2, 4); a = rng.uniform(0.1, 0.9)
d1, d2 = murray_diameters(d0, a)
print(f"d0 = {d0:.4f}, a = {a:.4f} -> d1 = {d1:.4f}, d2 = {d2:.4f}")
# the residual is rounding noise (about 1e-15, and CPU-dependent), so check it against a bound
print(f"Murray residual |d0^3 - d1^3 - d2^3| below 1e-12: {abs(d0**3 - d1**3 - d2**3) < 1e-12}")""")
md("""## ... and for the angles

With the same cost functional, force balance at the junction gives the optimal angles between each
child and the parent flow direction:
`cos t1 = (d0^4 + d1^4 - (d0^3 - d1^3)^(4/3)) / (2 d0^2 d1^2)` (and the same with `d2`). For a symmetric
split (`a = 0.5`) both are `arccos(2^(-1/3))`, about 37.5 degrees; a thin child branches off at a
larger angle. The paper clips the cosine to [-1, 1] before `arccos`.""")
code("""# NBVAL_CHECK_OUTPUT
for a_ in (0.1, 0.3, 0.5, 0.7, 0.9):
    e1, e2 = murray_diameters(3.0, a_)
    t1, t2 = murray_angles(3.0, e1, e2)
    print(f"a = {a_:.1f}: d1 = {e1:.3f}, d2 = {e2:.3f}, theta1 = {np.degrees(t1):5.1f} deg, theta2 = {np.degrees(t2):5.1f} deg")
print(f"symmetric optimum: {np.degrees(np.arccos(2 ** (-1 / 3))):.2f} deg")""")
md("""## The rotation

The parent runs along `-z` from the bifurcation at the origin; the children start at
`R [sin t1, 0, cos t1]` and `R [-sin t2, 0, cos t2]` with small tilts about x and y
(`U[-10, 10]` degrees) and a free in-plane rotation about z.""")
code("""# NBVAL_CHECK_OUTPUT
R = rotation_matrix(np.radians(5.0), np.radians(-8.0), 1.2)
dirs = branch_directions(np.radians(37.5), np.radians(37.5), R)
print("R orthonormal:", np.allclose(R @ R.T, np.eye(3)), " det =", round(float(np.linalg.det(R)), 6))
print("parent direction:", dirs[0])
print("angle between children (deg):", round(float(np.degrees(np.arccos(dirs[1] @ dirs[2]))), 2))""")
md("""## Jittered control points and the spline

Each branch advances `l / (n_control - 1)` per step along a direction that is perturbed at every step
(smoothed, jitter ramped from 0.5 to 1 over the first half so the vessel leaves the junction
straight). A cubic smoothing spline (`k = 3`, `s = 0.3`) through the control points is sampled at 120
points.""")
code("""# NBVAL_CHECK_OUTPUT
v = generate_vessel(seed=7)
cl = v.centerlines
for name, p, r in zip(cl.names, cl.points, cl.radii):
    L = np.linalg.norm(np.diff(p, axis=0), axis=1).sum()
    b = cl.draws["branches"][name]
    print(f"{name:7s}: {len(p)} points, radius {r:.3f}, n_control {b['n_control']}, jitter {b['jitter']:.2f}, "
          f"target length {b['length']:.2f}, spline length {L:.2f}")""")
code("""display(Image(render_meshes([v.mesh], "vessel_seed7.png", window_size=(500, 400))))""")
md("""## Parameter-space exploration (paper, Figure PSEVessel)

One seed; one parameter fixed at three values across its range while everything else keeps its drawn
value. Fixing a parameter means giving it an interval `(x, x)`; because every stage and branch draws
from its own random stream, the other draws do not move.""")
code("""sweeps = {"d0": [(2.0, 2.0), (3.0, 3.0), (4.0, 4.0)],
          "a": [(0.1, 0.1), (0.5, 0.5), (0.9, 0.9)],
          "n_control": [(5, 5), (7, 7), (9, 9)],
          "jitter": [(0.7, 0.7), (1.2, 1.2), (1.7, 1.7)],
          "length": [(6.0, 6.0), (10.0, 10.0), (14.0, 14.0)]}
meshes, titles = [], []
for name, values in sweeps.items():
    for val in values:
        p = override(VesselParams(), **{f"centerlines.{name}": val})
        meshes.append(generate_vessel(seed=3, params=p).mesh)
        titles.append(f"{name} = {val[0]}")
display(Image(render_meshes(meshes, "pse_vessel.png", shape=(5, 3), window_size=(900, 1400), titles=titles)))""")
code("""# NBVAL_CHECK_OUTPUT
for t, m in zip(titles, meshes):
    print(f"{t:16s} volume {m.volume:7.1f}  vertices {len(m.vertices):5d}  watertight {m.is_watertight}")""")
md("""## Summary
- Murray's law gives the child diameters (residual at machine precision) and the optimal angles.
- `R = Rz Ry Rx` orients the children; the parent stays on `-z`.
- Per-branch random streams make one-parameter sweeps clean: only the varied parameter changes.

## Exercises
1. Plot `theta1 + theta2` against `a`: where is the total branching angle smallest?
2. Fix `a = 0.5` and vary `tilt_deg`: which rotation moves the children out of the xz-plane?
3. Replace the smoothing factor `spline_smoothing` by 0 and by 3: what happens to the curvature?""")
nb["cells"] = C
nb["metadata"]["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
nbf.write(nb, "01_murray_centerlines.ipynb")
