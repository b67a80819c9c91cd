import nbformat as nbf
nb = nbf.v4.new_notebook()
C = []
md = lambda s: C.append(nbf.v4.new_markdown_cell(s))
code = lambda s: C.append(nbf.v4.new_code_cell(s))
md("""# 13 — Vessel trees: from a surface to a spline tree and back, procedural trees, the tree metrics

**Goal.** SynVA-V1 learns vessels as rooted binary trees whose nodes carry a position and a
cross-section ring (a periodic cubic B-spline). Before any model can learn, we need that
representation, the conversions mesh -> tree and tree -> mesh, data, and the metrics the paper
reports (Appendix "SynVA-V1", "Data Pre-processing" and the mesh reconstruction paragraph).

**You will learn**
- how a centerline network is extracted without VMTK: a voxel skeleton, the paper's pruning rule,
  cross-sections cut orthogonal to the centerline and fitted with splines;
- how the tree is turned back into a surface (rings, a convex-hull sweep, union, local smoothing,
  screened Poisson);
- how to grow multi-bifurcation procedural trees (beyond the paper's single bifurcation) and put an
  aneurysm on them;
- MMD, COV and 1-NNA on per-tree features.

**Prerequisites:** notebooks 01 and 02. **Runtime:** about 2 minutes on 2 cores.

Where this differs from the paper: the paper extracts centerlines with VMTK (which failed on 40 of
its 100 test vessels); here a voxel skeleton replaces it. Per-segment surfaces are convex-hull sweeps
through the rings rather than per-segment Poisson fits (see `synva_lite.trees.reconstruction.mesh`).""")
code("""import os
os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import trimesh
from IPython.display import Image, display
from scipy.spatial import cKDTree

import synva_lite
from synva_lite import metrics, trees
from synva_lite.geometry.proximity import closest_faces
from synva_lite.geometry.sdf import segment_distance
from synva_lite.geometry.skeleton import inside_voxels, skeleton_graph
from synva_lite.procedural.tree import generate_tree
from synva_lite.render import render_meshes, render_trees

from synva_lite import data
REAL = data.locate("intra") / "generated" / "vessel" / "obj" if data.available("intra") else None""")
md("""## 1. A P1 vessel: voxels, skeleton, tree

The surface (open ends capped) is rasterised by column parity at a quarter of its smallest radius;
scikit-image thins the inside voxels to a one-voxel skeleton and the distance transform gives a
radius at each skeleton voxel. The skeleton becomes a graph; spurs whose *reach* beyond the parent
wall is below one local radius are pruned (the paper's length filter), each branch is smoothed and
resampled (denser near bifurcations), and at every node the surface is cut orthogonally to the
centerline. The node moves to the cut's area centroid and the cut is repeated, which puts the
centerline well inside one voxel of the truth.""")
code("""# NBVAL_CHECK_OUTPUT
v = synva_lite.generate_vessel(seed=3)
tree = trees.from_mesh(v.mesh)
grid = inside_voxels(trimesh.Trimesh(v.mesh.vertices, v.mesh.faces), tree.meta["pitch"])
skel = skeleton_graph(grid)
print("grid", grid.inside.shape, "|", int(grid.inside.sum()), "voxels inside |", len(skel.points), "skeleton voxels")
print(len(tree), "tree nodes |", tree.meta["bifurcations"], "bifurcation | problems:", tree.validate())""")
code("""display(Image(render_meshes([(skel.points, np.zeros(len(skel.points), int)), v.mesh], "trees_skeleton.png",
                            titles=["voxel skeleton", "surface"], window_size=(900, 420), point_size=5)))
display(Image(render_trees([(tree, v.mesh)], "trees_p1.png", window_size=(700, 480),
                           titles=["spline tree: centerline (red), bifurcation (blue), rings (green)"])))""")
md("""How close is the extracted centerline to the true one (P1 keeps its centerlines and radii)? The
error is the distance to the nearest true centerline in units of that branch's radius; nodes within
one radius of a closed end are left out (the skeleton stops one radius short of a rounded tip).""")
code("""# NBVAL_CHECK_OUTPUT
cl = v.centerlines
best, r = np.full(len(tree), np.inf), np.zeros(len(tree))
for p, rr in zip(cl.points, cl.radii):
    d = segment_distance(tree.position, p[:-1], p[1:]).min(axis=1)
    b = d < best
    best[b], r[b] = d[b], rr
far = np.min([np.linalg.norm(tree.position - p[-1], axis=1) / rr for p, rr in zip(cl.points, cl.radii)], axis=0) > 1
err = best / r
print(f"centerline error: mean {err[far].mean():.3f}, max {err[far].max():.2f} local radii (target: mean below 0.1)")
print(f"radius error: median {100 * np.median(np.abs(tree.radii - r)[far] / r[far]):.0f} % (target: below 10 %)")""")
md("""## 2. Cross-sections and their splines

A ring is a closed periodic cubic B-spline: 8 control points and 12 knots in the paper's 39-channel
node vector, of which 5 control points and 4 knots are free (the rest repeat by periodicity). Below,
the cut contour at a few nodes (points) and the fitted spline (line), in each ring's own plane.""")
code("""from synva_lite.trees.representation.rings import ring_points
from synva_lite.trees.extraction.sections import FaceIndex, cross_section, plane_basis_along
from synva_lite.trees.extraction.extract import ExtractParams
fi = FaceIndex(v.mesh)
fig, axes = plt.subplots(1, 4, figsize=(11, 3))
chain = [i for i in range(len(tree)) if tree.child_count[i] == 1][3::7][:4]
for ax, i in zip(axes, chain):
    t = tree.position[i] - tree.position[tree.parent[i]]
    t /= np.linalg.norm(t)
    e1, e2 = plane_basis_along(t)
    c = cross_section(v.mesh, fi, tree.position[i], t, tree.radii[i], ExtractParams())
    s = ring_points(tree.control[i], tree.knots[i], 100)
    if c is not None:
        ax.plot((c - tree.position[i]) @ e1, (c - tree.position[i]) @ e2, ".", ms=3, label="cut")
    ax.plot(np.r_[s @ e1, s[:1] @ e1], np.r_[s @ e2, s[:1] @ e2], "-", label="spline")
    ax.set_aspect("equal"); ax.set_title(f"node {i}"); ax.axis("off")
axes[0].legend(fontsize=7)
plt.tight_layout(); plt.savefig("trees_rings.png", dpi=80); plt.show()""")
md("""## 3. A real vessel and its reconstruction

IntrA's healthy segments are cut out of whole models: ragged open ends, a few non-manifold edges
(repaired by removing the fewest faces), loops touching at a vertex. The extraction caps the ends,
joins each end node to its opening's centre and keeps the opening's contour as the end ring.
The reconstruction interpolates 64-point rings, sweeps convex hulls between consecutive rings
(manifold3d unions them), smooths around bifurcations, runs a screened Poisson pass and remeshes;
`cut_ends=True` cuts the open ends flat, as P1 does. (This cell runs when IntrA is in the data root,
present.)""")
code("""if REAL is not None:
    f = REAL / "ArteryObjAN144-12.obj"
    vv, ff = synva_lite.io.read_surface(f, single_piece=False, repair=True)
    real = trimesh.Trimesh(vv, ff, process=False)
    rt = trees.from_mesh(f)
    rec = trees.to_mesh(rt, cut_ends=True)
    print(f.name, "->", len(rt), "nodes,", rt.meta["bifurcations"], "bifurcations,",
          rt.meta["openings_joined"], "openings joined")
    display(Image(render_trees([(rt, real), (None, rec)], "trees_real.png", window_size=(1000, 450),
                               titles=["real segment and its tree", "reconstructed from the tree"])))
else:
    print("IntrA is not in the data root, skipped; get it with:", data.fetch_command("intra"))""")
md("""Not every real segment comes back: 143 of the 151 re-mesh as one closed genus-0 surface
(`python benchmarks/bench_trees.py --p1 0 --trees 0 --intra --intra-mesh`). In 7 of the 8 others
two vessels touch in the scan, as in AN34-17 below, whose own surface has a handle there. A tree
cannot hold that loop, but the tubes of the two branches overlap where they met:
`trees.branch_contacts` finds the place, and `to_mesh` refuses the surface (its union has the
handle) and says why. A generator such as V1 can redraw such a tree before the costly meshing.""")
code("""# NBVAL_CHECK_OUTPUT
if REAL is not None:
    f = REAL / "ArteryObjAN34-17.obj"
    vv, ff = synva_lite.io.read_surface(f, single_piece=False, repair=True)
    loop = trees.from_mesh(f)
    contacts = trees.branch_contacts(loop)
    print("branch contacts found:", len(contacts) > 0)
    try:
        trees.to_mesh(loop)
        print("re-meshed")
    except synva_lite.SynVAGenerationError as e:
        print("refused, naming the contacts:", "branch contacts" in str(e))
    c = np.unique(np.asarray(contacts).ravel())  # edge i runs from parent[i] to node i
    near = np.unique(np.r_[c, loop.parent[c]])
    d, k = cKDTree(loop.position[near]).query(vv)
    at = (d < 1.5 * loop.radii[near][k]).astype(int)  # the scan's vertices around the overlapping edges
    nodes = np.isin(np.arange(len(loop)), near).astype(int)
    display(Image(render_meshes([(trimesh.Trimesh(vv, ff, process=False), at), (loop.position, nodes)],
                                "trees_contact.png", window_size=(900, 420), point_size=6,
                                titles=["AN34-17 around the contact", "its tree's nodes (contact edges coloured)"])))
else:
    print("IntrA is not in the data root, skipped; get it with:", data.fetch_command("intra"))""")
md("""A **whole vessel model** is several surfaces in one file: the segmentation leaves arteries that
do not meet in the scan apart. `from_mesh` converts one connected piece (the largest, or the one
`piece=k` names, by decreasing face count) and records what it left out (`meta["pieces"]`,
`meta["piece_share"]`); `trees.vessel_pieces` lists the pieces with at least 5 % of the largest
one's faces, and `synva trees extract MODEL --out DIR --pieces all` writes one tree per piece. Below,
IntrA AN211, one of the six complete models (each piece's tree drawn over the whole model). These
models still carry their aneurysms, so their trees are not healthy training data as they stand.""")
code("""# NBVAL_CHECK_OUTPUT
WHOLE = data.locate("intra") / "complete" if data.available("intra") else None
if WHOLE is not None and WHOLE.is_dir():
    f = WHOLE / "ArteryObjAN211.obj"
    sizes = trees.vessel_pieces(f)
    forest = [trees.from_mesh(f, piece=k) for k in range(len(sizes))]
    print(forest[0].meta["pieces"], "connected pieces,", len(sizes), "vessel pieces")
    for k, t in enumerate(forest):
        print(f"piece {k}: {t.meta['piece_share']:.0%} of the faces, {t.meta['bifurcations']} bifurcations")
    whole = trimesh.Trimesh(*synva_lite.io.read_surface(f, single_piece=False, repair=True), process=False)
    display(Image(render_trees([(t, whole) for t in forest], "trees_whole.png", window_size=(1200, 400),
                               rings=False, titles=[f"AN211 piece {k}" for k in range(len(forest))])))
else:
    print("IntrA is not in the data root, skipped; get it with:", data.fetch_command("intra"))""")
md("""The same round trip on the P1 vessel, where the truth is known: the surface distance between the
original and the reconstruction, in local radii (leaving out 1.5 radii at the rounded ends).""")
code("""# NBVAL_CHECK_OUTPUT
rep = {}
back = trees.to_mesh(tree, report=rep)
a = trimesh.sample.sample_surface(v.mesh, 8000, seed=0)[0]
b = trimesh.sample.sample_surface(back, 8000, seed=0)[0]
P = np.concatenate(cl.points); R = np.concatenate([np.full(len(p), rr) for p, rr in zip(cl.points, cl.radii)])
def rel(x, y):  # exact point-to-surface distance over the local radius
    d = closest_faces(x, y.vertices, y.faces)[1] / R[cKDTree(P).query(x)[1]]
    keep = np.min([np.linalg.norm(x - p[-1], axis=1) / rr for p, rr in zip(cl.points, cl.radii)], axis=0) > 1.5
    return d[keep]
e = np.r_[rel(a, back), rel(b, v.mesh)]
print("closed:", back.is_watertight, "| Poisson pass used:", rep["poisson"])
print(f"distance to the original: mean {e.mean():.2f}, Hausdorff {e.max():.1f} local radii (targets: 0.05 and 0.6)")""")
code("""display(Image(render_meshes([v.mesh, back], "trees_roundtrip.png", titles=["P1 vessel", "mesh -> tree -> mesh"],
                            window_size=(900, 420))))""")
md("""## 4. Multi-bifurcation procedural trees

The paper's P1 has one bifurcation. `generate_tree` keeps P1's first bifurcation and grows up to four
generations: each later bifurcation splits a child's end diameter by Murray's law with a new flow
fraction, at the paper's angles from the child's end tangent, in a randomly turned plane; branches
taper; non-adjacent branches must keep clear of each other; the mesh is P1's SDF, noise and
remeshing. The true centerlines are kept, so extraction can be checked on them too.""")
code("""# NBVAL_CHECK_OUTPUT
ptrees = [generate_tree(seed=s) for s in range(4)]
ext = [trees.from_mesh(t.mesh) for t in ptrees]
print("bifurcations (true):     ", [t.n_bifurcations for t in ptrees])
print("bifurcations (extracted):", [e.meta["bifurcations"] for e in ext])""")
code("""display(Image(render_trees(list(zip(ext, [t.mesh for t in ptrees])), "trees_procedural.png", shape=(1, 4),
                           window_size=(1200, 360), rings=False, titles=[f"seed {s}" for s in range(4)])))""")
md("""An aneurysm on a tree: `generate_sample(..., vessel="tree")` runs the ostium strategies (the
bifurcation strategy at one of the tree's bifurcations, drawn per vessel), the sac, stitching,
labeling and one opening per tree end, into the standard sample format.""")
code("""# NBVAL_CHECK_OUTPUT
s = synva_lite.generate_sample(seed=0, vessel="tree", morphology=False)
rep = s.validate()
print("valid:", rep["ok"], "| openings:", rep["boundary_loops"], "| strategy:", s.meta["strategy"],
      "| at bifurcation", s.meta["vessel_draws"]["bifurcation"], "of", s.meta["vessel_draws"]["n_bifurcations"])
display(Image(render_meshes([(trimesh.Trimesh(s.vertices, s.faces, process=False), s.labels)], "trees_sample.png",
                            window_size=(600, 420))))""")
md("""## 5. Tree metrics

Each tree becomes 13 geometry features (lengths, radius statistics, bifurcation angle, Murray
deviation, tapering, symmetry, span, compactness, tortuosity; `synva_lite.trees.representation.features`). MMD,
COV and 1-NNA compare two sets of such vectors. Two halves of one distribution should give 1-NNA
near 0.5; P1 vessels against multi-bifurcation trees should be told apart (1-NNA near 1). The
sets are small (ground-truth trees of 12 + 12 vessels), so the numbers are noisy.""")
code("""# NBVAL_CHECK_OUTPUT
p1 = [trees.from_centerlines(synva_lite.generate_vessel(seed=s).centerlines) for s in range(10, 34)]
pt = [generate_tree(seed=s).to_tree() for s in range(10, 22)]
F1 = np.array([trees.tree_features(t) for t in p1]); F2 = np.array([trees.tree_features(t) for t in pt])
same = metrics.feature_metrics(F1[:12], F1[12:])
diff = metrics.feature_metrics(F2, F1[12:])
# (1-NNA on 12 + 12 trees moves by a tenth with the last bits of a CPU: print what is robust)
print("P1 half vs P1 half: 1-NNA below 0.75:", same["1-NNA"] < 0.75)
print("trees vs P1:        1-NNA above 0.9: ", diff["1-NNA"] > 0.9, "| COV below P1's own:", diff["COV"] < same["COV"])
print("MMD larger for trees vs P1:", diff["MMD"] > same["MMD"])""")
md("""**Take-aways.** The skeleton-based extraction converts every P1 vessel and procedural tree with
the exact number of bifurcations, and all 151 healthy IntrA segments (the paper's VMTK pipeline:
60 %); `benchmarks/bench_trees.py` measures accuracy and speed on 50 P1 vessels, 20 trees and the real
segments. The weakest place is the bifurcation itself, where the skeleton (the medial axis of the
union of the branches) leaves the branches' centerlines: a union of tubes fitted to the surface
there (`synva_lite.trees.extraction.tubes`) puts the extracted bifurcation points about 0.1 thinnest-daughter
radii from the construction's (median; the skeleton's node: 0.3 to 0.5, downstream). The extracted
centerline stays within 0.3 local radii of the true one, and the round trip within 0.3 radii of the
surface, on all 50 P1 vessels and all 20 trees. A whole vessel model converts piece by piece: the 14
vessel pieces of IntrA's six complete models all do (`bench_trees.py --whole`).
Notebook 14 trains SynVA-V1 on such trees.""")
nb["cells"] = C
nb["metadata"]["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
nbf.write(nb, "13_vessel_trees.ipynb")
