import nbformat as nbf
nb = nbf.v4.new_notebook()
C = []
md = lambda s: C.append(nbf.v4.new_markdown_cell(s))
code = lambda s: C.append(nbf.v4.new_code_cell(s))
md("""# 09 — A tetrahedral mesh for CFD

**Goal.** Turn a labeled sample (open vessel ends) into a volume mesh a CFD solver can read, with
the inlet, the outlets, the healthy wall and the aneurysm wall tagged.

**You will learn**
- how the openings are found and oriented, and which one is the inlet;
- what flow extensions and flat caps do to the surface;
- how pytetwild's tets are tagged and checked (volume, orientation, dihedral angles, radius ratio);
- what the `.msh` physical groups and the JSON sidecar hold for boundary conditions.

**Prerequisites:** notebook 05. **Runtime:** about 40 s on 2 cores (coarse settings; the default
edge length takes about 15 s per sample, see `benchmarks/bench_cfd.py`).

From a shell: `synva export-tet SAMPLE_DIR --out case.msh --flow-extensions 2`.""")
code("""import os
os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import meshio
from IPython.display import Image, display

import synva_lite
from synva_lite import cfd

seed = 0
sample = synva_lite.generate_sample(seed=seed)""")
md("""## The openings

Each boundary loop gets a centre, a plane normal (out of the vessel) and a radius. All three
centerlines of a P1 sample start at the bifurcation, so the inlet is the loop nearest the far end
of the parent centerline; the outlets follow by decreasing radius. For a mesh without
centerlines the largest opening is the inlet (or pass `inlet=`).""")
code("""# NBVAL_CHECK_OUTPUT
v = sample.to_physical(sample.vertices)
openings = cfd.find_openings(v, sample.faces, inlet_point=sample.to_physical(sample.centerlines[0][-1]))
for o in openings:
    print(f"{o.name:9s} centre {np.round(o.center, 2)}  radius {o.radius:.3f}  normal {np.round(o.normal, 2)}")
print("Murray radii of the centerlines:", np.round(sample.radii * sample.meta['normalization']['scale'], 3))""")
md("""## Tetrahedralizing

`COARSE` uses an edge length of 0.8 inlet radii (the default is 0.35) and fewer optimisation
passes. Flow extensions of 2 diameters make the inflow develop before the bifurcation.""")
code("""params = replace(cfd.COARSE, flow_extensions=2.0)
tm = cfd.tetrahedralize(sample, params, progress=False)
display(Image(cfd.render_tet(tm, "cfd_tags.png")))""")
md("""pytetwild is not deterministic: the tet count varies by a few per cent between runs, even on
one thread, so the checked output below states tolerances rather than exact counts.""")
code("""# NBVAL_CHECK_OUTPUT
r = tm.report
print("tet volume within 2 % of the capped surface:", abs(r["volume"]["relative_difference"]) < 0.02)
print("non-positive tets:", r["quality"]["nonpositive_tets"])
print("tags:", [n for n in tm.tag_ids if n != "fluid"])
# the coarse tets facet the small aneurysm patch (4.4 units^2): where its border with the wall falls
# varies from run to run (its area by -4 to +3 % in 6 runs, by more than 10 % in one CI run), while
# wall + aneurysm together stay within 1 % and the flat openings within a few per cent
rel = {n: t["area"] / t["area_input_surface"] - 1 for n, t in r["tags"].items() if n != "fluid"}
wa = sum(r["tags"][n]["area"] for n in ("wall", "aneurysm")) / sum(r["tags"][n]["area_input_surface"] for n in ("wall", "aneurysm"))
print("wall + aneurysm area within 2 % of the input surface:", abs(wa - 1) < 0.02)
print("each opening's area within 10 % of its input surface:",
      all(abs(x) < 0.10 for n, x in rel.items() if n not in ("wall", "aneurysm")))
print(f"inlet: radius {r['inlet']['radius']:.2f}, extension {r['inlet']['flow_extension_length']:.2f}")""")
code("""print(f"{r['quality']['tets']} tets; volume {100 * r['volume']['relative_difference']:+.2f} % vs the capped surface")
for name, t in r["tags"].items():
    if name != "fluid":
        print(f"{name:9s} area {t['area']:7.2f}   (input surface {t['area_input_surface']:7.2f})")""")
md("""## Quality

The minimum dihedral angle and the radius ratio `3 r_in / r_circ` (1 for a regular tet) are the
usual figures a solver cares about; slivers have both near 0.""")
code("""q = r["quality"]
print(f"min dihedral {q['min_dihedral_deg']:.1f} deg, radius ratio median {q['radius_ratio']['median']:.2f}")
print("radius-ratio histogram (0..1 in tenths):", q["radius_ratio_histogram"])""")
md("""## Files

`.msh` is written as gmsh 2.2 with one physical group per tag (what OpenFOAM's `gmshToFoam`,
FEniCS and most solvers read); other extensions get the tags as the cell array `tag`.""")
code("""# NBVAL_CHECK_OUTPUT
out = Path("out/09_cfd"); out.mkdir(parents=True, exist_ok=True)
paths = cfd.write_tet(tm, out / "case.msh")
m = meshio.read(paths["mesh"])
print("physical groups:", {k: v.tolist() for k, v in sorted(m.field_data.items())})
side = json.loads(paths["sidecar"].read_text())
print("sidecar keys:", sorted(side))
cfd.write_tet(tm, out / "case.vtu")
print("files:", sorted(p.name for p in out.iterdir()))""")
md("""## Summary
- Openings are boundary loops; the inlet is the parent end; flow extensions and flat caps close the surface.
- pytetwild fills it; every boundary triangle takes the tag of its closest face on the closed surface.
- The tet volume matches the capped surface within a percent; the sidecar gives areas and frames
  for boundary conditions and the quality figures.

## Exercises
1. Export at the default edge length and compare the radius-ratio histograms.
2. Try `remesh_surface=0.5`: how much faster, and how much volume is lost?
3. Export the Aneurisk artery (`synva fetch aneurisk`, then `synva_lite.data.locate("aneurisk") / "artery.vtp"`) with `inlet=` set to each loop in turn.""")
nb["cells"] = C
nb["metadata"]["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
nbf.write(nb, "09_cfd.ipynb")
