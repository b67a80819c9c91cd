import nbformat as nbf
nb = nbf.v4.new_notebook()
C = []
md = lambda s: C.append(nbf.v4.new_markdown_cell(s))
code = lambda s: C.append(nbf.v4.new_code_cell(s))
md("""# 15 — SynVA-A2: an aneurysm as a sequence of mesh tokens, grown from its ostium

**Goal.** Follow SynVA-A2 (Appendix "SynVA-A2") end to end at a scale that runs on 2 CPU cores: a sac
becomes tokens with MeshAnything V2's Adjacent Mesh Tokenization, the ostium becomes a prefix, a
decoder-only transformer continues the prefix, and the decoded sac is stitched onto the vessel.

**You will learn**
- the A2 frame (ostium at the origin, normal +z, ostium diameter 0.25, shifted by -0.3 along z);
- Adjacent Mesh Tokenization: quantise, sort, encode triangle strips (3 tokens per adjacent face
  instead of 9), and decode it back exactly;
- the ostium prefix and the point-cloud condition; teacher forcing with the loss masked on both;
- key-value-cache decoding under the token grammar, post-processing and stitching;
- how A2 compares with A1 and with P1's own sac law on held-out ostia (the stored table).

**Prerequisites:** notebooks 05, 08 and 12. **Runtime:** about 3 minutes on 2 cores.

Where this differs from the paper: the model is a 1 M-parameter OPT instead of OPT-350M, the point
encoder is small and trained (the paper's frozen ShapeVAE weights cannot be downloaded here), sacs
have at most 80 to 160 faces (the paper: 1600), and training takes an hour on one core, not 400 GPU
epochs. The tiny model trained below memorises one sac: it shows the mechanics, not generalisation;
the committed checkpoint (`models/a2_p1.pt`) and the stored tables at the end show what A2 does on
held-out ostia at this scale.""")
code("""import os
os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
from pathlib import Path

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import torch
from IPython.display import Image, Markdown, display
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

import synva_lite
from synva_lite import a2, editing
from synva_lite.a2 import decoding as DEC
from synva_lite.a2 import model as M
from synva_lite.a2 import train as TR
from synva_lite.checkpoint import n_parameters
from synva_lite.a2 import tokenizer as T
from synva_lite.render import render_meshes

torch.set_num_threads(1)  # small tensors: a second thread adds CPU, not speed
sample = synva_lite.generate_sample(seed=2)
case = a2.case_from_sample(sample, params=a2.A2Params())
ring = case.prefix_vertices[case.ring]
print("sac faces:", len(case.sac_faces), "| prefix faces:", len(case.prefix_faces), "| ring vertices:", len(case.ring),
      "| cloud points:", len(case.cloud))""")
md("""## The A2 frame

Everything is moved into one frame before tokenisation: the ostium centroid goes to the origin, the
ostium normal to +z, the largest ostium diameter N_max becomes 0.25, and the whole case shifts by
-0.3 along z, so that the sac grows upwards inside the generation cube [-0.5, 0.5]^3. The vessel
around the ostium, cropped to [-1, 1]^3, becomes a point cloud with normals: the condition.""")
code("""# NBVAL_CHECK_OUTPUT
from scipy.spatial.distance import pdist
c0 = np.round(ring.mean(axis=0), 3) + 0.0  # + 0.0: no "-0.000"
print("ring centroid: ({:.3f}, {:.3f}, {:.3f})  (target (0, 0, -0.3))".format(*c0))
print(f"N_max: {pdist(ring).max():.3f}  (target 0.25)")
print(f"sac: largest |coordinate| {np.abs(case.sac_vertices).max():.2f}  (the cube's half-width: 0.5)")
print(f"cloud: {len(case.cloud)} points, largest |coordinate| {np.abs(case.cloud).max():.1f}  (cropped to [-1, 1])")""")
code("""fig = plt.figure(figsize=(9, 4.2))
ax = fig.add_subplot(1, 2, 1, projection="3d")
c = case.cloud[::2]
ax.scatter(*c.T, s=1, c="#9aa7b8", alpha=0.5)
ax.add_collection3d(Poly3DCollection(case.sac_vertices[case.sac_faces], facecolor="#d6604d", edgecolor="k",
                                     linewidths=0.1, alpha=0.9))
ax.add_collection3d(Poly3DCollection(case.prefix_vertices[case.prefix_faces], facecolor="#4393c3", edgecolor="k",
                                     linewidths=0.1))
for a_, lim in zip("xyz", ((-1, 1), (-1, 1), (-1, 1))):
    getattr(ax, f"set_{a_}lim")(*lim)
ax.set_title("condition (grey), prefix (blue), sac (red)", fontsize=9)
ax.view_init(15, -60)
ax = fig.add_subplot(1, 2, 2, projection="3d")
ax.add_collection3d(Poly3DCollection(case.sac_vertices[case.sac_faces], facecolor="#d6604d", edgecolor="k",
                                     linewidths=0.2, alpha=0.9))
ax.add_collection3d(Poly3DCollection(case.prefix_vertices[case.prefix_faces], facecolor="#4393c3", edgecolor="k",
                                     linewidths=0.2))
ax.plot(*np.vstack([ring, ring[:1]]).T, color="#fddc5c", lw=2)
for a_ in "xy":
    getattr(ax, f"set_{a_}lim")(-0.3, 0.3)
ax.set_zlim(-0.4, 0.2)
ax.set_title("the ostium ring (yellow) joins prefix and sac", fontsize=9)
ax.view_init(20, -60)
fig.tight_layout(); fig.savefig("a2_frame.png", dpi=100); plt.close(fig)
display(Image("a2_frame.png"))""")
md("""## Adjacent Mesh Tokenization

Quantise every coordinate to 256 levels, merge vertices that fall together, sort the vertices by
(z, y, x) and the faces lexicographically. Then walk strips: a strip starts with the first unvisited
face (its three vertices: 9 tokens); while an unvisited face shares the last two emitted vertices, only
its third vertex is emitted (3 tokens); otherwise a separator starts the next strip. Decoding
rebuilds every face from the two vertices before it.""")
code("""# NBVAL_CHECK_OUTPUT
tk = T.tokenize(case.sac_vertices, case.sac_faces, 256)
seq, strip_of = T.strips(tk.faces, return_strip_of_face=True)
dv, df = T.detokenize(tk.tokens, 256, strict=True)
print(f"tokens per face: {tk.tokens_per_face:.2f}  (naive: 9)")
back, orig = T.face_set(dv, df), T.face_set_levels(tk.levels, tk.faces)
print(f"round trip: {len(back & orig)} of {len(orig)} faces back, {len(back - orig)} new")""")
code("""print("faces:", len(tk.faces), "| strips:", int(strip_of.max()) + 1, "| tokens:", len(tk.tokens),
      f"({tk.tokens_per_face:.2f} per face)")
print("first 12 tokens:", tk.tokens[:12].tolist(), "(x, y, z levels + 3)")""")
code("""v = T.dequantize(tk.levels, 256)
fig = plt.figure(figsize=(5, 4.2))
ax = fig.add_subplot(projection="3d")
cmap = plt.get_cmap("tab20")
ax.add_collection3d(Poly3DCollection(v[tk.faces], facecolor=[cmap(i % 20) for i in strip_of], edgecolor="k",
                                     linewidths=0.2))
for a_ in "xy":
    getattr(ax, f"set_{a_}lim")(-0.3, 0.3)
ax.set_zlim(-0.35, 0.25)
ax.view_init(25, -60)
ax.set_title(f"{int(strip_of.max()) + 1} strips, one colour each", fontsize=9)
fig.tight_layout(); fig.savefig("a2_strips.png", dpi=100); plt.close(fig)
display(Image("a2_strips.png"))""")
md("""## The sequence: BOS, prefix, separator, sac, EOS

The prefix is the vessel faces that hold an ostium vertex, tokenised the same way and force-fed. The
sac's first strip starts at its lowest vertices, which are the ring the prefix ends on, so the model
learns to continue from the boundary. In training the loss counts only the sac tokens and EOS.""")
code("""# NBVAL_CHECK_OUTPUT
p = a2.A2Params(hidden=64, layers=2, heads=2, ffn=128, cond_groups=8, group_size=16, batch_size=1, lr=3e-3,
                warmup_steps=10, noise_amplitude=0.0, rotate=False, min_new_tokens=0, max_new_tokens=900,
                epochs=120, threads=1, seed=0)
tokens, n_prefix = a2.sequence(case)
it = TR.encode_case(case, p)
tok, mask, _ = TR.collate([it], [M.groups(case.cloud, p.cond_groups, p.group_size)])
print(f"sequence: {len(tokens)} tokens, of them {n_prefix} BOS + prefix + separator ({n_prefix / len(tokens):.0%})")
print(f"tokens in the loss: {int(mask.sum())}  (sac + EOS: {len(tokens) - n_prefix})")""")
md("""## Training a tiny model on this one case

A 2-layer, 64-wide OPT with an 8-group point encoder, 120 steps of AdamW with warm-up and cosine decay.
It memorises the sac: enough to see the masked loss fall and the decoder reproduce it. (The
augmentation, one z-rotation of everything and simplex noise on the sac, is off here; it is on by
default.)""")
code("""# NBVAL_CHECK_OUTPUT
gen, hist = a2.train_a2([case], p, progress=False)
print("parameters:", n_parameters(gen.model))
print(f"masked loss: {hist['loss'][0]:.1f} at the first step, {hist['loss'][-1]:.2f} at the last")
fig, ax = plt.subplots(figsize=(5, 2.6))
ax.semilogy(hist["loss"]); ax.set_xlabel("step"); ax.set_ylabel("masked cross entropy"); ax.grid(alpha=0.3)
fig.tight_layout(); fig.savefig("a2_loss.png", dpi=100); plt.close(fig)
display(Image("a2_loss.png"))""")
md("""## Decoding with and without the prefix

The condition, BOS and the prefix prime the key-value cache in one pass; then one token per step
under a hard grammar mask (coordinates in triples; a separator or EOS only after a whole vertex of a
strip with three or more), argmax, EOS suppressed for a set number of steps. Without the prefix the
model has no boundary to continue from.""")
code("""# NBVAL_CHECK_OUTPUT
with_prefix = a2.decode(gen.model, case)
without = a2.decode(gen.model, case, prefix=False, max_new_tokens=len(tokens))
truth = tokens[n_prefix:-1]
same = int((with_prefix["tokens"][:len(truth)] == truth[:len(with_prefix["tokens"])]).sum())
print(f"with the prefix: {len(with_prefix['tokens'])} tokens decoded, {same} of the sac's {len(truth)} in place")
print("grammar kept:", DEC.grammar_mask(with_prefix["tokens"], 256), DEC.grammar_mask(without["tokens"], 256))
try:
    sv, sf, rep = gen.generate(case)
    print(f"post-processed sac: {rep['faces']} faces, {rep['holes_filled']} holes filled")
except synva_lite.SynVAError as exc:
    print("failed:", exc)
print("without the prefix, the sac does not come back:", not np.array_equal(without["tokens"], tokens[n_prefix:-1]))""")
md("""Without its prefix the decoder still writes much of the sac it memorised, but not the sac, and what
it writes depends on the last bits of the training: the model never saw a sequence that does not
start with the prefix, and a rounding difference between two CPUs' matrix kernels (torch picks them
at run time) sends the unprefixed decode down another path. Whether the result passes the
post-processing is chance: two machines of the same kind with the same packages gave both answers
(rejected, and a sac came out), so the cell below prints it and the share of the decoded faces that
are faces of the sac, but nbval does not check them.""")
code("""from synva_lite.a2.generate import postprocess
sac_faces = T.face_set(*T.detokenize(tokens[n_prefix:-1]))
decoded = T.detokenize(without["tokens"])
mine = T.face_set(*decoded)
print(f"without the prefix: {len(mine)} faces decoded, {len(mine & sac_faces)} of them faces of the sac",
      f"({len(sac_faces)})")
try:
    _, _, rep_without = postprocess(*decoded, case, gen.params)
    print("post-processing kept", rep_without["faces"], "faces")
except synva_lite.SynVAError as exc:
    print("rejected by post-processing:", exc)""")
md("""## Back to the vessel: inverse frame and stitching

The sac leaves the A2 frame and is stitched onto the vessel's ostium with the same KD-tree +
Hungarian matching as every other generator (notebook 05).""")
code("""# NBVAL_CHECK_OUTPUT
from synva_lite.evaluation import sacs
held = sacs.HeldOutCase.from_sample(sample, "seed 2")
stitched = sacs.stitched_sample(held, case.frame.from_frame(sv), sf, "SynVA-A2")
rep = stitched.validate()
print("valid sample:", rep["ok"], f"| ostium ring: {rep['ostium_ring_vertices']} vertices (the held-out ring: {len(held.ring)})")
from synva_lite.render import render_meshes
render_meshes([(stitched.mesh, stitched.labels), (sample.mesh, sample.labels)], "a2_stitched.png",
              titles=["A2 sac stitched on", "ground truth"], window_size=(900, 420))
display(Image("a2_stitched.png"))""")
md("""## A2 in editing

`A2Generator` plugs into `editing.add_aneurysm(..., sac=gen)`: editing opens the vessel at the
chosen ostium and hands the generator the opened vessel, whose opening becomes the prefix and whose
surroundings become the condition. The memorised sac, placed in the new ostium's frame, stitches.
A model that memorised one sequence reproduces its sac only for an opening close to the prefix it
was trained with: at another vertex of this vessel, a contour 0.6 % wider already changed the
prefix tokens enough for the decode to fail the post-processing. Here the contour comes from the
inscribed-ball radius alone (`centerline=None`); the default centerline radius gives one 12 %
wider at this vertex, and the memorised sac then misses the ring. A model trained on many sacs
(the table below) is what has to cope with new openings.""")
code("""# NBVAL_CHECK_OUTPUT
from scipy.spatial import cKDTree
from synva_lite.geometry.topology import boundary_edges
h = synva_lite.generate_sample(seed=0, aneurysm=False)
v, f = h.to_physical(h.vertices), h.faces
b = np.unique(boundary_edges(f))
o = editing.place_ostium((v, f), int(np.argsort(cKDTree(v[b]).query(v)[0])[-200]), centerline=None)
try:
    edited = editing.add_aneurysm((v, f), o, sac=gen, rng=0, morphology=False)
    print("edited sample valid:", edited.validate()["ok"], "| generator:", edited.meta["edit"]["sac"]["generator"])
except synva_lite.SynVAError as exc:
    print("editing failed:", exc)""")
md("""## The committed model on held-out real ostia

`models/a2_p1.pt` is SynVA-A2 trained on about 3,000 SynVA-P1 sacs (`python -m figures.train_a2`;
`models/README.md` gives its command, minutes and digest, and `figures/tables/a2_scaling.md` why this
configuration: sacs of 80 faces, AMT at resolution 128, one prefix face per ring edge, and a learned
embedding of each token's role, x, y or z coordinate or separator). It grows a sac on each of the
first real IntrA test ostia, ostia it never saw, with the true vessel and ostium: one argmax decode,
and where that fails up to 8 nucleus-sampled ones, each judged by the table's success test (the sac
stitches into a sample that passes `validate()`, its rim within a quarter ostium diameter of the
ring, without self-intersection). Which ostia succeed can change with the processor (an argmax flips
on a rounding difference), so the cell prints the counts without nbval checking them.""")
code("""import json
from data_fetch.convert import intra_cases, to_sample
from synva_lite import data
from synva_lite.evaluation import sacs
gen_p1 = a2.A2Generator.load("../models/a2_p1.pt")
q = gen_p1.params
print(f"OPT {q.layers} x {q.hidden}, resolution {q.resolution}, sacs of {q.max_faces} faces, prefix {q.prefix!r},",
      f"role embedding {q.role_embedding}; {n_parameters(gen_p1.model):,} parameters")
shown = None
if data.available("intra"):
    test_ids = json.loads(Path("../data_fetch/splits/intra_annotated.json").read_text())["test"][:N_TRY]
    by_id = {f"intra_{c.case_id}": c for c in intra_cases(data.locate("intra"))}
    argmax_ok, sampled_ok = 0, 0
    for cid in test_ids:
        s_real = to_sample(*by_id[cid].load()[:3], dataset="intra", case_id=cid)
        held_real = sacs.HeldOutCase.from_sample(s_real, cid)
        got = {}

        def method(case, rng, sample=False, got=got):
            v, f = sacs.a2_method(gen_p1, sample=sample)(case, rng)
            got["sac"] = (v, f)
            return v, f

        row = sacs.evaluate_case(held_real, method, name="SynVA-A2", rng=0)
        how = "argmax" if row["success"] else None
        argmax_ok += row["success"]
        for j in range(8 if not row["success"] else 0):  # the first valid of 8 nucleus-sampled decodes
            r = sacs.evaluate_case(held_real, lambda c, rng: method(c, rng, sample=True), name="SynVA-A2", rng=j)
            if r["success"]:
                how = f"sampled decode {j + 1}"
                break
        sampled_ok += how is not None
        print(f"  {cid}: " + (how if how else "no valid sac: " + (r if not row["success"] else row)["error"][:80]))
        if how and shown is None:
            shown = (cid, s_real, held_real, got["sac"], how)
    print(f"valid A2 sacs on the first {len(test_ids)} real test ostia: {argmax_ok} by one argmax decode,",
          f"{sampled_ok} by the first valid of 8 sampled ones")
else:
    print("IntrA is not in the data root; get it with:", data.fetch_command("intra"))""".replace("N_TRY", "6"))
code("""if shown is not None:
    cid, s_real, held_real, (sv_r, sf_r), how = shown
    grown = sacs.stitched_sample(held_real, sv_r, sf_r, "SynVA-A2")
    render_meshes([(grown.mesh, grown.labels), (s_real.mesh, s_real.labels)], "a2_real.png",
                  titles=[f"A2 sac grown on {cid} ({how})", "the real aneurysm"], window_size=(900, 420))
    display(Image("a2_real.png"))
    mine, truth = sacs.sac_parameters(sv_r, sf_r), sacs.sac_parameters(held_real.sac_vertices, held_real.sac_faces)
    print("parameter   A2 sac   real sac   (normalised units)")
    for k in sacs.SAC_PARAMETERS:
        print(f"{k:<10} {mine[k]:8.4f} {truth[k]:9.4f}")
elif data.available("intra"):
    print("no valid sac among these ostia")""")
md("""## A1 against A2 on held-out ostia (the stored table)

`make tables` runs `figures/table_aneurysm.py`: the committed A2 checkpoint as it is and fine-tuned
on the 60 real IntrA training cases, A1 trained on P1 sacs and fine-tuned on the real ones, and P1's
own sac law, every method conditioned on the true ostium and vessel of 20 held-out P1 and 20
held-out real cases. Its command, time and settings are in the table's header.""")
code("""table = Path("../figures/tables/aneurysm.md")
if table.is_file():
    display(Markdown(table.read_text()))
else:
    print("figures/tables/aneurysm.md is not there yet: run `make tables`")""")
md("""## Take-aways

- A2 writes a sac as mesh tokens (AMT strips: 4.2 tokens per face for the sac above, against 9 for
  plain triangles, with an exact round trip) and grows it from the ostium: the vessel faces around
  the ring are a prefix the model continues.
- The one-sac model above memorises its sac and, given the prefix, decodes it exactly; without the
  prefix it does not come back. Tokenisation, training, decoding and stitching work end to end.
- **At CPU scale A2 does not yet grow a valid sac for an unseen ostium.** The committed checkpoint
  (8,000 steps on about 3,000 P1 sacs, 85 minutes on one core) reaches 2.09 nats per sac token on
  held-out P1 sacs (uniform: 4.9), against about 4.4 for the 30-epoch model before, and learned the
  local geometry: its vertices lie near the ring and the grammar now keeps every decode a manifold
  strip set. But its decodes still break into pieces or close on only part of the ring: 0 of 20 P1
  and 0 of 20 real held-out ostia, by argmax or by the first valid of 8 sampled decodes. What it has
  not learned is to copy the ring's vertices exactly (they cost 2.1 nats per token where a copy costs
  almost nothing); the scaling study (`figures/tables/a2_scaling.md`) shows the loss still falling.
  The paper trains OPT-350M for 400 epochs on GPUs and reports 66 %. SynVA-A1 (notebook 12) is the
  learned sac generator that works at this scale.""")
md("""## Exercises

1. Tokenise the same sac at resolution 128 and 512: how do the tokens per face and the number of
   merged vertices change?
2. Train the tiny model with `rotate=True` (the paper's augmentation): does it still memorise the sac
   in 120 steps? Why is this harder?
3. Decode with `sample=True` and several seeds: which post-processing check rejects most sacs?""")
nb["cells"] = C
nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
nbf.write(nb, "15_a2_mesh_tokens.ipynb")
