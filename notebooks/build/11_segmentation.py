import nbformat as nbf
nb = nbf.v4.new_notebook()
C = []
md = lambda s: C.append(nbf.v4.new_markdown_cell(s))
code = lambda s: C.append(nbf.v4.new_code_cell(s))
md("""# 11 — The downstream task: does synthetic data help on real vessels?

**Goal.** The paper's point for SynVA-P1 (Appendix "Downstream Task"): a network that labels every
point of a real vessel 0 vessel / 1 aneurysm / 2 ostium does better when it is first pretrained on
synthetic P1 samples and then fine-tuned on a few real cases than when it sees only those real cases.
Here we ask that question on real IntrA cases, at a scale that runs on 2 CPU cores.

**You will learn**
- the paper's recipe: cross entropy plus Lovász-softmax, Pointcept's augmentation and grid sampling,
  AdamW with a one-cycle schedule, the best validation epoch kept;
- how mIoU, mAcc and allAcc are computed (Pointcept's way: counts summed over the test set);
- the fixed, stratified real split and its nested 10 / 25 / 50 / 75 / 100 % training subsets;
- pretraining on P1, fine-tuning on 5 real cases, and predictions on a real vessel beside its annotation;
- labeling your own surface file (`synva segment predict`);
- the eleven-configuration table (`make tables`), the synthetic-data scaling curve, and how to run
  them on your own data.

**Prerequisites:** notebooks 07 and 10. **Runtime:** about 2 minutes on 2 cores.""")
code("""import os
os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
import json
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
from IPython.display import Image, Markdown, display

from synva_lite import segmentation as S
from synva_lite.sample import load_sample
from synva_lite.render import render_meshes

from synva_lite import data
REAL = data.locate("intra") if data.available("intra") else None
SPLIT = Path("../data_fetch/splits/intra_annotated.json")
work = Path("out/11_segmentation"); shutil.rmtree(work, ignore_errors=True)
HAVE_REAL = REAL is not None
print("real IntrA cases present:", HAVE_REAL)""")
md("""## The recipe, piece by piece

**Metrics.** Pointcept sums, over all points of the test set, the confusion counts: per class the
intersection I (right predictions), the target T (true points) and the union U = T + predicted − I.
Then IoU_c = I_c / U_c, acc_c = I_c / T_c, mIoU and mAcc their means over the three classes, and
allAcc = ΣI / ΣT. Points labeled −1 count nowhere. By hand on eight points:""")
code("""# NBVAL_CHECK_OUTPUT
target = np.array([0, 0, 0, 1, 1, 2, -1, -1])
pred = np.array([0, 0, 1, 1, 2, 2, 2, 0])
s = S.scores(S.confusion(pred, target))
print("IoU", {k: round(v, 3) for k, v in s["iou"].items()})
print("mIoU", round(s["miou"], 3), "| mAcc", round(s["macc"], 3), "| allAcc", round(s["allacc"], 3))""")
md("""**Loss.** Cross entropy plus Lovász-softmax, equal weights. Lovász-softmax is the convex extension
of the Jaccard loss 1 − IoU to probabilities: at hard (0/1) predictions it *is* 1 − IoU, averaged over
the classes present, so it optimises the metric directly; that matters for the small aneurysm and
ostium classes. (The tests check it against its definition as an integral over thresholds.)""")
code("""# NBVAL_CHECK_OUTPUT
labels = torch.tensor([0, 0, 1, 1, 1, 2])
hard = torch.nn.functional.one_hot(torch.tensor([0, 1, 1, 1, 2, 2]), 3).double()
iou = S.scores(S.confusion(np.array([0, 1, 1, 1, 2, 2]), labels.numpy()))["iou"]
print("Lovász at hard predictions:", round(float(S.lovasz_softmax(hard, labels)), 4),
      "= mean(1 - IoU):", round(float(np.mean([1 - v for v in iou.values()])), 4))""")
md("""**Input and augmentation.** Each cloud (normalised to [−1, 1]) is centred, grid-sampled at 0.01
(one point per voxel) and, in training only, augmented as the paper's Pointcept configuration: point
dropout (20 % of the points, with probability 0.2), rotation about z over the full circle (p 0.5),
small rotations about x and y (±π/64, p 0.5 each), scaling in [0.9, 1.1], mirror flips of x and y
(p 0.5 each) and Gaussian jitter (σ 0.005, clipped at 0.02). Every point keeps its normal and its label.""")
code("""rng = np.random.default_rng(0)
from synva_lite.segmentation.transforms import augment, center
t = np.linspace(0, 2 * np.pi, 60)
demo_p = np.stack([np.cos(t), np.sin(t), 0.3 * t], 1)
demo_n = np.stack([np.cos(t), np.sin(t), 0 * t], 1)
demo_l = (t > 4).astype(int) + (t > 5.5)
fig = plt.figure(figsize=(9, 2.6))
for k in range(4):
    p, n, l = (center(demo_p)[0], demo_n, demo_l) if k == 0 else augment(center(demo_p)[0], demo_n, demo_l, rng)
    ax = fig.add_subplot(1, 4, k + 1, projection="3d")
    ax.scatter(*p.T, c=np.array(["0.6", "tab:red", "tab:blue"])[l], s=6)
    ax.set_title("original" if k == 0 else f"draw {k}", fontsize=9); ax.set_axis_off()
fig.tight_layout(); fig.savefig("seg_augment.png", dpi=80); plt.close(fig)
display(Image("seg_augment.png"))""")
md("""## Real cases and the fixed split

The 80 labeled IntrA aneurysm segments of the data root (`synva fetch intra`) (IntrA has 116; the paper used 762 real
cases) are converted with `synva convert intra`. The split in `data_fetch/splits/intra_annotated.json`
(made by `stratified_split(..., test=0.25, seed=0)`) holds out 20 test cases, stratified by the
aneurysm's share of the points; its 60 training ids are ordered so that each prefix is stratified too,
which makes the 10 / 25 / 50 / 75 / 100 % subsets nested. Each subset keeps 10 % for validation.""")
code("""# NBVAL_CHECK_OUTPUT
split = json.loads(SPLIT.read_text())
print("train", len(split["train"]), "| test", len(split["test"]))
print("subsets:", {f: len(S.fraction(split["train"], f)) for f in (0.1, 0.25, 0.5, 0.75, 1.0)})
if HAVE_REAL:
    from data_fetch import convert
    summary = convert("intra", REAL, work / "real", progress=False)
    clouds = {c.id: c for c in S.load_clouds(work / "real")}
    print("converted:", summary["counts"])
    train_ids, val_ids = S.holdout(S.fraction(split["train"], 0.1), 0.1)
    few = [clouds[i] for i in train_ids]; val = [clouds[i] for i in val_ids]
    test = [clouds[i] for i in split["test"]]
    print("10 %:", len(few), "training cases and", len(val), "for validation;", len(test), "test cases")
else:
    print("IntrA is not in the data root, the real-data cells below are skipped; get it with:", data.fetch_command("intra"))""")
md("""## Four models on the same real test cases

1. **Synthetic only**: the network pretrained on 320 P1 samples for 6 epochs (the table's seed-0 model,
   `models/seg_p1_pretrained.pt`; its command and SHA-256 are in `models/README.md`).
2. **Real only**: trained from scratch on the 5 training cases of the 10 % subset.
3. **Pretrained + fine-tuned** on the same 5 cases, with the same recipe.
4. **Pretrained + fine-tuned on all 54 real training cases** (`models/seg_p1_finetuned.pt`, with its
   command in `models/README.md`): the one to use on your own vessels.

The network is PointNet++ (Qi et al. 2017; 0.86 M parameters; the paper's PTv3 has 46 M and a GPU):
four set-abstraction levels (farthest point sampling, the 32 nearest points of each centre, a shared
MLP, max pooling) take 2,048 points down to 8, and four feature-propagation levels bring the features
back to every point. It replaced a 90 k-parameter EdgeConv network: trained on all the real cases
the same way, EdgeConv reached 45.2 mIoU, DGCNN 48.9 and PointNet++ 52.2 (the segmentation guide's
comparison). Runs are seeded end to end.""")
code("""pre = S.load_model("../models/seg_p1_pretrained.pt")
best = S.load_model("../models/seg_p1_finetuned.pt")
recipe = replace(pre.synva_params, epochs=20, seed=0, threads=1)  # one thread: the same models as two, 25 % less CPU
print({k: getattr(recipe, k) for k in ("backbone", "epochs", "batch_size", "n_points", "lr", "weight_decay",
                                       "grad_clip", "voxel")})
if HAVE_REAL:
    scratch, h_scratch = S.train(few, recipe, val=val, progress=False)
    tuned, h_tuned = S.train(few, recipe, val=val, init=pre, progress=False)
    models = {"synthetic only": pre, "real only (5 cases)": scratch, "pretrained + 5 cases": tuned,
              "pretrained + 54 cases": best}
    reports = {name: S.evaluate(m, test) for name, m in models.items()}
    for name, r in reports.items():
        print(f"{name:24s} mIoU {100 * r['miou']:5.1f}  mAcc {100 * r['macc']:5.1f}  allAcc {100 * r['allacc']:5.1f}  "
              + "  ".join(f"{k} {100 * v:5.1f}" for k, v in r["iou"].items()))""")
code("""# NBVAL_CHECK_OUTPUT
if HAVE_REAL:
    r = {k: v["miou"] for k, v in reports.items()}
    print("pretraining then fine-tuning on 5 cases beats real-only training on them by more than 5 mIoU points:",
          r["pretrained + 5 cases"] - r["real only (5 cases)"] > 0.05)
    print("the model fine-tuned on all the real cases is the best of the four:", max(r, key=r.get))
    print("it labels more than 88 % of the test points right:", reports["pretrained + 54 cases"]["allacc"] > 0.88)
else:
    print("skipped")""")
md("""Five real cases are too few to learn the aneurysm well from scratch; P1 pretraining brings the
geometric prior (a sac is a round bulge off a tube) that the few real cases then adapt, and all 54
real cases make the best model. At 5 cases the models are fragile: 20 epochs on 5 cases turn
last-bit rounding differences between CPUs into a different model (with an earlier network the
aneurysm IoU of the same run was 35.0 on one of our machines and 15.2 on another). That is why the
checks above ask only what holds on both; for the effect itself, read the table's rows with more
real cases and three seeds. Below, one real test vessel: its annotation and the four predictions (grey
vessel, red aneurysm, yellow ostium).""")
code("""if HAVE_REAL:
    sid = split["test"][3]
    s = load_sample(work / "real" / "samples" / sid)
    preds = [S.predict(m, s.vertices, s.normals) for m in models.values()]
    display(Image(render_meshes([(s.mesh, s.labels)] + [(s.mesh, p) for p in preds], "seg_pred.png",
                                window_size=(1500, 340),
                                titles=["annotation", "synthetic only", "real only (5)", "pretrained + 5",
                                        "pretrained + 54"])))""")
md("""**Your own vessel.** `synva segment predict MESH --model models/seg_p1_finetuned.pt --out labeled.ply`
labels every vertex of a surface file in any units (it normalises the mesh as the samples are and
orients the normals outward) and writes the labels as `.npy` beside a PLY coloured as above. In
Python it is `S.predict_surface(model, vertices, faces)`:""")
code("""# NBVAL_CHECK_OUTPUT
if HAVE_REAL:
    mm = 12.0 * s.vertices + 40.0  # the same vessel in "millimetres", moved
    lab = S.predict_surface(best, mm, s.faces)
    print("the same labels as on the normalised sample for more than 99 % of the vertices:",
          bool((lab == preds[-1]).mean() > 0.99))
else:
    print("skipped")""")
md("""## The paper's table at CPU scale

`make tables` runs `figures/table_downstream.py`: the eleven configurations (real only on the five
fractions; P1 pretraining then fine-tuning on each; synthetic only) with three seeds each, plus
pretraining on multi-bifurcation procedural trees (the paper blames its synthetic-only gap on
single-bifurcation anatomy), all evaluated on the same 20 real test cases. The stored result:""")
code("""text = Path("../figures/tables/downstream.md").read_text()
display(Markdown(text[text.index("| Training data"):]))
display(Image("../figures/tables/downstream.png"))""")
md("""## Does more synthetic data help?

The paper pretrains on 40,000 samples; we on 320. `make tables-long` runs
`figures/table_downstream_scaling.py`: pretraining on 100, 320, 1,000 and 3,000 P1 samples for the same
number of steps, each fine-tuned on 10 % and 100 % of the real cases (about 40 minutes on 2 cores).
Once it has run, its table and curve show here:""")
code("""scaling = Path("../figures/tables/downstream_scaling.md")
if scaling.is_file():
    text = scaling.read_text()
    display(Markdown(text[text.index("| synthetic samples"):]))
    display(Image("../figures/tables/downstream_scaling.png"))
else:
    print("not run yet: make tables-long writes", scaling.name, "and downstream_scaling.png")""")
md("""## Your data, and the paper's model

- Any labeled real dataset converted with `synva convert` (the full IntrA, AneuX, CMHA) runs the same
  protocol with one command: `synva segment protocol REAL --synthetic P1_DIR [--trees TREE_DIR] --out WORK`
  (a stratified split is made and stored when `--split` is not given; finished runs are reused).
- For the paper's model, export with `synva export pointcept DIR OUT [--split FILE]` and train Point
  Transformer V3 in Pointcept with `configs/pointcept/synva_ptv3.py` (the paper's settings; a test
  checks them against the CPU recipe used here).

## Summary
- The recipe is the paper's: CE + Lovász-softmax, Pointcept's augmentation and grid sampling, AdamW
  one-cycle, the best validation epoch; only the network and the data sizes are small.
- With 5 real cases, training from scratch misses the aneurysm entirely; P1 pretraining finds part of
  it (aneurysm IoU about 0.45), and more real cases add to that (the table: 58.5 mIoU and 90 % of the
  points right after pretraining and all 54 cases, against the paper's 66.9 with PTv3 and 662 cases).
- Synthetic-only training lags behind real data, as in the paper: the domain gap.
- The network is PointNet++ at CPU scale; the paper's PTv3 runs from the Pointcept export.

## Exercises
1. Fine-tune on the 25 % subset (`S.fraction(split["train"], 0.25)`) and compare with the table's row.
2. Set `lovasz_weight=0` in the recipe and compare the ostium IoU.
3. Generate 100 samples with `synva generate --vessel tree` and pretrain on them instead of P1.""")
nb["cells"] = C
nb["metadata"]["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
nbf.write(nb, "11_segmentation.ipynb")
