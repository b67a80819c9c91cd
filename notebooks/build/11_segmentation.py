import nbformat as nbf
nb = nbf.v4.new_notebook()
C = []
md = lambda s: C.append(nbf.v4.new_markdown_cell(s))
code = lambda s: C.append(nbf.v4.new_code_cell(s))
md("""# 11 — The downstream task: segmenting vessel, aneurysm and ostium

**Goal.** Train a point-cloud network on SynVA samples to label every vertex 0 vessel / 1 aneurysm /
2 ostium, the paper's segmentation downstream task, at a scale that runs on 2 CPU cores.

**You will learn**
- how a dataset folder, its split and `SynVADataset` feed a training loop;
- why EdgeConv (DGCNN) suits the task: the ostium is a local geometric feature (the neck's saddle);
- class weighting for a 1 % class, and per-class IoU as the metric;
- where the paper's setting differs (Point Transformer V3 on GPUs via the Pointcept export, 40,000
  training samples) and how to get there.

**Prerequisites:** notebook 07. **Runtime:** about 2 minutes on 2 cores.""")
code("""import os
os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
import shutil
from pathlib import Path

import numpy as np
import torch
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
from IPython.display import Image, display

from synva_lite import dataset as D
from synva_lite import segmentation as S
from synva_lite.sample import load_sample
from synva_lite.render import render_meshes

seed = 0
root = Path("out/11_segmentation"); shutil.rmtree(root, ignore_errors=True)""")
md("""## The data

32 samples (about an eighth of them healthy) and a split of 6 test samples. The paper trains on 40,000; here the
point is the pipeline, and the numbers show what 26 training samples can and cannot do.""")
code("""# NBVAL_CHECK_OUTPUT
card = D.generate(root, 32, seed=seed, workers=2, healthy_fraction=0.125, progress=False)
sp = D.split(root, test=6, seed=seed)
print(card["counts"], "| train", len(sp["train"]), "test", len(sp["test"]))
freq = np.bincount(np.concatenate([np.load(root / "samples" / i / "labels.npy") for i in sp["train"]]), minlength=3)
print("label share in the training split:", np.round(freq / freq.sum(), 3))""")
md("""## Training

A small EdgeConv network (three EdgeConv layers on k = 16 neighbours, a global max-pooled feature,
a per-point head; 90k parameters). Each epoch draws 1024 points per sample and rotates each sample
at random; the cross entropy is weighted by inverse square-root class frequency.""")
code("""params = S.TrainParams(epochs=20, n_points=1024, seed=seed)
model, hist = S.train(root, params)""")
code("""# NBVAL_CHECK_OUTPUT
print("loss fell by more than a third:", hist["loss"][-1] < 0.67 * hist["loss"][0])
print("class weights:", np.round(hist["class_weights"], 2))""")
code("""fig, ax = plt.subplots(1, 2, figsize=(8, 2.8))
ax[0].plot(hist["loss"]); ax[0].set_title("training loss"); ax[0].set_xlabel("epoch")
ax[1].plot(hist["accuracy"]); ax[1].set_title("point accuracy"); ax[1].set_xlabel("epoch")
fig.tight_layout(); fig.savefig("seg_training.png", dpi=80); plt.close(fig)
display(Image("seg_training.png"))
print(f"{np.mean(hist['seconds']):.1f} s per epoch")""")
md("""## Evaluation

Every vertex of each test sample is labeled at the training density (the vertices are split into
random groups of about 1024, each a uniform subsample) and compared with the truth. The metric is
the per-class intersection over union; a model that calls everything vessel would score about 0.8,
0 and 0.""")
code("""# NBVAL_CHECK_OUTPUT
rep = S.evaluate(model, root, split="test")
print("vessel IoU above 0.8:", rep["iou"]["vessel"] > 0.8, "| aneurysm IoU above the all-vessel baseline (0):",
      rep["iou"]["aneurysm"] > 0.05)
print("test samples:", rep["samples"])""")
code("""print({k: round(v, 3) for k, v in rep["iou"].items()}, "mIoU", round(rep["miou"], 3), "accuracy", round(rep["accuracy"], 3))
s = load_sample(root / "samples" / sp["test"][0])
pred = S.predict(model, s.vertices, s.normals)
display(Image(render_meshes([(s.mesh, s.labels), (s.mesh, pred)], "seg_pred.png", window_size=(900, 400),
                            titles=["truth", "prediction"])))""")
md("""## Saving, and the paper's setting

`save_model` writes weights and settings in one file; `synva segment train DIR --out m.pt` and
`synva segment eval m.pt DIR` do the same from a shell. For the paper's model, export the dataset
with `synva export pointcept DIR OUT` and train Point Transformer V3 with Pointcept on a GPU.

Training is seeded end to end: the same seed and thread count give the same weights, which is
what the tests check.

## Summary
- A dataset folder plus its split is all a training loop needs.
- EdgeConv sees local geometry; class weighting keeps the 1 % ostium class in play.
- With 26 training samples the vessel is easy, the aneurysm partly learned, the ostium hard: the
  paper's scale (40,000 samples) is what closes that gap.

## Exercises
1. Train for 40 epochs or on 100 samples and compare the aneurysm IoU.
2. Turn off `class_weighting` and look at the ostium IoU.
3. Convert the IntrA cases (notebook 10) and evaluate this model on them with `evaluate(..., ids=...)`.""")
nb["cells"] = C
nb["metadata"]["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
nbf.write(nb, "11_segmentation.ipynb")
