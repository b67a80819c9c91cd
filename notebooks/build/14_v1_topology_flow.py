import nbformat as nbf
nb = nbf.v4.new_notebook()
C = []
md = lambda s: C.append(nbf.v4.new_markdown_cell(s))
code = lambda s: C.append(nbf.v4.new_code_cell(s))
md("""# 14 — SynVA-V1: a topology GPT and TreeFlowNet flow matching

**Goal.** Generate healthy vessel trees the way SynVA-V1 does (Appendix "SynVA-V1"): first the
discrete branching structure, as a token sequence from a small GPT under a hard grammar mask; then,
with that topology fixed, the continuous geometry of every node (position, cross-section ring) by
flow matching with a tree message-passing network. Then turn a generated vessel into a labeled
sample with an aneurysm.

**You will learn**
- the paper's 70-token event grammar and why a masked decoder always yields a valid binary tree;
- what TreeFlowNet passes along parent, child and sibling edges, and what flow matching learns;
- how V1, the spline-tree reconstruction and the P1 aneurysm stages fit together.

**Prerequisites:** notebook 13. **Runtime:** about a minute on 2 cores.

Scale: the models here are trained for seconds on 12 trees; the checkpoint `models/v1_real.pt`
(made by `figures/table_v1.py`, see `models/README.md`) was trained on 114 real IntrA trees
for 80 epochs. The paper trains far larger models on thousands of trees.""")
code("""import os
os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
from pathlib import Path

import numpy as np
import torch
import trimesh
from IPython.display import Image, Markdown, display

import synva_lite
from synva_lite import trees
from synva_lite.render import render_meshes, render_trees
from synva_lite.v1 import FlowParams, TopologyParams, V1Generator, sample_geometry, train_flow, train_topology
from synva_lite.v1 import topology as T""")
md("""## 1. A tree as tokens

Walk the tree in pre-order. An *event* is the root or any node whose child count is not 1; between
two events lie `l` single-child nodes. Each event becomes two tokens: the length `l` (ids 0..63) and
the degree `d` (ids 64 + d: 64 leaf, 65 a root with one child, 66 bifurcation), framed by BOS (67)
and EOS (68). The open-slot count starts at 1 and changes by `d - 1` per event; it reaches 0 exactly
at the last event.""")
code("""# NBVAL_CHECK_OUTPUT
v = synva_lite.generate_vessel(seed=0)
tree = trees.from_centerlines(v.centerlines, spacing=2.0)
tok = T.encode(tree.parent)
print("nodes:", len(tree), "| child counts:", "".join(map(str, T.child_counts_from_parent(tree.parent))))
print("events (l, d):", T.events_from_child_counts(T.child_counts_from_parent(tree.parent)))
print("tokens:", tok)
print("decodes back exactly:", np.array_equal(T.decode(tok), tree.parent))""")
md("""The grammar mask sets every forbidden logit to minus infinity before sampling. Here is what it
allows after each prefix of that sequence: a length must follow a degree and vice versa, the first
length is 0, degree 1 only at the root, EOS only when no slot is open.""")
code("""# NBVAL_CHECK_OUTPUT
def show(ids):
    a = T.allowed_mask(torch.tensor([ids]), max_events=32)[0].nonzero().flatten().tolist()
    name = lambda x: {64: "leaf", 65: "single", 66: "bif", 67: "BOS", 68: "EOS", 69: "PAD"}.get(x, str(x))
    return ", ".join(name(x) for x in a) if len(a) < 6 else f"lengths 0..{max(a)}" + (" (no EOS)" if 68 not in a else "")
for k in range(1, len(tok)):
    print(f"after {tok[:k]!s:40s} allowed: {show(tok[:k])}")""")
md("""## 2. Training both models on a small set

Twelve P1 vessels as spline trees. The topology GPT (2 layers here, 4 in the paper) learns the
token sequences by next-token cross-entropy. TreeFlowNet learns a velocity field that carries
Gaussian noise to the z-normalised 39-channel node vectors on a fixed topology; each tree is seen as
four randomly rotated copies whose noise draws are paired with them by optimal transport. Each
node's step from its parent is learned in the parent's step frame (`trees.frames.encode_steps`,
not the paper's world axes): there a step along the vessel is about `(0, 0, spacing)` and a
daughter's branching angle is its angle to the third axis, whatever the orientation. Section 2b
trains the same model with the paper's world-axis steps, for comparison.""")
code("""train = [trees.from_centerlines(synva_lite.generate_vessel(seed=s).centerlines, spacing=1.5) for s in range(12)]
tp = TopologyParams(n_layer=2, n_embd=32, n_head=2, epochs=60, batch_size=8, lr=3e-3)
topo, th = train_topology([t.parent for t in train], tp, progress=False)
fp = FlowParams(width=48, layers=4, epochs=100, lr=2e-3, warmup_steps=20, batch_trees=4, group_size=4)
flow, stats, fh = train_flow(train, fp, progress=False)""")
code("""# the losses depend on the last bits of the training (torch picks its kernels per CPU): shown, not checked
print(f"topology loss: {th['loss'][0]:.2f} in the first epoch, {th['loss'][-1]:.2f} in the last")
print(f"flow-matching loss: {fh['fm'][0]:.2f} in the first epoch, {fh['fm'][-1]:.2f} in the last")""")
code("""# NBVAL_CHECK_OUTPUT
print("both losses fell below half of their first epoch's:", th["loss"][-1] < 0.5 * th["loss"][0] and fh["fm"][-1] < 0.5 * fh["fm"][0])
small = V1Generator(topo, tp, flow, fp, stats)
draws = small.sample(6, rng=0)
print(f"sampled trees valid: {sum(t.validate() == [] for t in draws)} of {len(draws)}")""")
md("""### 2b. Why the steps are learned in parent frames

The same training once more, with each step in world axes as the paper's node vector holds it.
Under the rotation augmentation "carry on along the vessel" is then a relation between the 3
numbers of neighbouring nodes that holds only up to the rotation of the whole tree, and the small
model does not learn it: its chains wander. `tortuosity` (one of the 13 tree features) is a chain's
length over its chord; the same 8 topologies are drawn from both models, with the same noise.""")
code("""from dataclasses import replace

from synva_lite.trees.representation.features import FEATURE_NAMES

fp_world = replace(fp, position_frame="world")
flow_w, stats_w, _ = train_flow(train, fp_world, progress=False)
tops = [t.parent for t in train[:8]]
in_parent = sample_geometry(flow, stats, tops, fp, seed=1)
in_world = sample_geometry(flow_w, stats_w, tops, fp_world, seed=1)
tort = lambda ts: np.array([trees.tree_features(t)[FEATURE_NAMES.index("tortuosity")] for t in ts])  # noqa: E731
for name, ts in (("data", train[:8]), ("steps in parent frames", in_parent), ("steps in world axes", in_world)):
    print(f"{name:24s} tortuosity median {np.median(tort(ts)):.3f}, max {tort(ts).max():.3f}")""")
code("""# NBVAL_CHECK_OUTPUT
print("parent-frame chains within 10 % of their chords:", bool(tort(in_parent).max() < 1.1))
print("world-axis chains wander more:", bool(np.median(tort(in_world)) > np.median(tort(in_parent)) + 0.05))
display(Image(render_trees([(t, None) for t in (train[0], in_parent[0], in_world[0])], "v1_step_frames.png",
                           shape=(1, 3), window_size=(900, 320), rings=False,
                           titles=["data (P1 tree)", "steps in parent frames", "steps in world axes (paper)"])))""")
md("""## 3. The trained checkpoint: sampled vessels beside real ones

`models/v1_real.pt` holds both models and the normalisation statistics of the run behind
`figures/tables/v1.md`, loaded with `weights_only=True`. Topologies come from the GPT, geometry
from TreeFlowNet (Align variant), surfaces from the spline-tree reconstruction of notebook 13.
The sampled centerlines follow the real ones in length, radius and branching (the table in
section 5). TreeFlowNet learns the ring control points in frames carried along the centerline
(`synva_lite.trees.representation.frames`), so a sampled ring lies square to its vessel: `trees.ring_alignment`
gives the |cos| between each ring's normal and the edge into its node (1 is square, 0.5 a random
tilt). With the paper's world axes the same training gave 0.51 and surfaces like blades.""")
code("""# NBVAL_CHECK_OUTPUT
ckpt = Path("../models/v1_real.pt")
gen = V1Generator.load(ckpt)
print("trained on", gen.meta["train_trees"], "real trees | TreeFlowNet variant:", gen.flow_params.variant)
pairs = gen.vessels(3, rng=0)
print(f"closed surfaces: {sum(m.is_watertight for _, m in pairs)} of {len(pairs)}")
cos = np.concatenate([trees.ring_alignment(t) for t in gen.sample(20, rng=1)])
print(f"median ring |cos| of 20 sampled trees: {np.median(cos):.2f} (1: square to the vessel, 0.5: random)")""")
code("""from synva_lite import data
REAL = data.locate("intra") / "generated" / "vessel" / "obj" if data.available("intra") else None
real = [trimesh.load(p, process=False) for p in sorted(REAL.glob("*.obj"))[:3]] if REAL is not None else []  # none without IntrA
if REAL is None:
    print("IntrA is not in the data root, so no real vessels beside the samples; get it with:", data.fetch_command("intra"))
panels = [(t, m) for t, m in pairs] + [(trees.from_mesh(m), m) for m in real]
titles = ["V1 sample"] * len(pairs) + ["real (IntrA)"] * len(real)
display(Image(render_trees(panels, "v1_samples.png", shape=(1, len(panels)), window_size=(300 * len(panels), 320),
                           rings=False, titles=titles)))""")
md("""### Where a drawn vessel meets itself

A tree cannot hold a loop, but its branches can still cross, or a chain can bend back onto
itself: then the tubes overlap away from any junction, the union has a handle, and the
reconstruction is no genus-0 surface. `trees.branch_contacts` finds these places from the
centerline segments and radii alone, in milliseconds (each vessel end is cut flat, and two
daughters that stay fused after their junction are no contact). `V1Generator.vessels` redraws such
trees before meshing them: of 40 plain draws of this checkpoint 9 had contacts (3 of them
meshed all the same), and all 31 others meshed
(`benchmarks/bench_v1.py --draws 40`, output in `benchmarks/results/bench_v1.txt`; before the steps were learned in parent frames, 6 to 8 of
40 draws had contacts and none of those meshed). The IntrA
segments themselves hold such places: 24 of the 151 surfaces have genus 1 to 3 (vessels that touch
in the scan), and `figures/table_v1.py` leaves the training trees with contacts out.

`V1Generator.sample` also steers the last fifth of the Euler integration away from contacts (not
in the paper). Every five steps it predicts the clean trees, finds their contacts and pushes the
two segments of each apart by twice their overlap; the remaining flow steps carry the nudged state
back towards the data. Below, the same 40 draws with `contact_guidance=0` (the paper's sampler)
and with the default. With world-axis steps it lowered the share of trees that meet themselves in
the V1 table from 0.30 to 0.08; with steps in parent frames it helps less (in the table 0.189
plain against 0.108 guided; of 40 draws in the benchmark, 34 meshed with the plain sampler and 35
with the guided one). How many draws meet themselves varies from seed to seed (the 40 below: see
the next cell).""")
code("""# NBVAL_CHECK_OUTPUT
plain = gen.sample(40, rng=2, contact_guidance=0.0)
guided = gen.sample(40, rng=2)
touching = [t for t in plain if len(trees.branch_contacts(t))]
n_guided = sum(len(trees.branch_contacts(t)) > 0 for t in guided)
print("plain sampler: some of 40 draws meet themselves:", len(touching) > 0,
      "| fewer than a third:", len(touching) < 14)
print("guided: fewer than a third too:", n_guided < 14)""")
code("""print(f"draws with contacts: plain {len(touching)}, guided {n_guided} (of 40)")""")
code("""clean = next(t for t in plain if not len(trees.branch_contacts(t)))
display(Image(render_trees([(touching[0], None), (clean, None)], "v1_contacts.png", shape=(1, 2),
                           window_size=(640, 320), rings=False,
                           titles=[f"contacts at {len(trees.branch_contacts(touching[0]))} edge pairs", "no contact"])))""")
md("""## 4. From a generated vessel to a labeled sample

The sample's seed draws P1's ostium strategy (half bifurcation, half curvature); a bifurcation
draw takes only branched vessels. The V1 vessel is seen from one of its bifurcations, each end's
opening cut is fitted on the healthy surface (a kinked end gets another plane), and the P1 stages
run unchanged: ostium, sac with optional bleb, stitching, one opening per vessel end, labels
0 / 1 / 2.

Here with the small model trained above on P1 trees. The real-data checkpoint gets there too,
in about 5 s per sample, and feeds datasets: `dataset.generate(root, n, vessel=V1Generator.load(path))`
or `synva generate --vessel v1:models/v1_real.pt` (the user guide's SynVA-V1 page has the times).""")
code("""# NBVAL_CHECK_OUTPUT
s = small.labeled_sample(rng=0)
rep = s.validate()
print("valid:", rep["ok"], "| generator:", s.meta["generator"], "| labels:", sorted(set(np.unique(s.labels).tolist())))
display(Image(render_meshes([(trimesh.Trimesh(s.vertices, s.faces, process=False), s.labels)], "v1_sample.png",
                            window_size=(600, 420))))""")
md("""## 5. The table

`python -m figures.table_v1` (part of `make tables`) trains the topology model and the three
TreeFlowNet variants on procedural trees and on the IntrA trees, with two seeds, and compares
generated sets with held-out ones. The training set itself is the memorisation bound (how low
1-NNA can go at this set size); P1's single-bifurcation trees are a model-free baseline.""")
code("""display(Markdown(Path("../figures/tables/v1.md").read_text()))""")
md("""## Take-aways

- The topology model writes a tree as a sequence of events, and the grammar mask makes every
  sampled sequence a valid rooted binary tree: the GPT learns which valid tree, never whether.
- TreeFlowNet turns a topology into node positions and rings by flow matching; here each node's
  step is learned in its parent's frame and the rings in rotation-minimising frames (in the
  paper's world axes the rings tilted and the chains wandered).
- Some generated trees meet themselves (branches that touch) and then do not mesh as one genus-0
  surface; the contact guidance lowers their share, and `V1Generator.vessels` redraws the rest.
- A V1 vessel goes through the P1 stages unchanged and becomes a labeled sample in the standard
  format.
- At this scale the table above is the honest measure: on the IntrA trees the TreeFlowNet variants
  sit within their seed spread of each other; on the procedural trees none reaches the model-free
  P1 trees on MMD, and their radii follow Murray's law less closely than the data.""")
nb["cells"] = C
nb["metadata"]["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
nbf.write(nb, "14_v1_topology_flow.ipynb")
