import nbformat as nbf
nb = nbf.v4.new_notebook()
C = []
md = lambda s: C.append(nbf.v4.new_markdown_cell(s))
code = lambda s: C.append(nbf.v4.new_code_cell(s))
md("""# 07 — Datasets: generate, resume, index, split, load, export

**Goal.** Make a small SynVA-P1 dataset the way the paper's 50,000 samples are made, and feed it to
training code.

**You will learn**
- how per-sample seeds make every sample's files identical whatever the worker count or scheduler;
- how a dataset folder survives an interruption (resume) and how `validate` finds damage;
- what `index.parquet` and the dataset card hold (the data behind the paper's morphology boxplots);
- the deterministic train/test split, the torch `SynVADataset` with a `DataLoader`, the Pointcept export;
- the same run on a Dask `LocalCluster` (a real cluster only changes the scheduler address).
- datasets from other vessel sources (a folder of real vessels) and sac generators (SynVA-A1).

**Prerequisites:** notebooks 05 and 06. **Runtime:** about 1 minute on 2 cores.

The same steps from a shell: `synva generate --n 8 --out DIR --workers 2`, `synva validate DIR`,
`synva split DIR --test 2`, `synva export pointcept DIR OUT`.""")
code("""import os
os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
from IPython.display import Image, display

from synva_lite import dataset as D
from synva_lite.sample import load_sample
from synva_lite.render import render_meshes

seed = 0                      # the master seed of this notebook's dataset
root = Path("out/07_dataset")
for d in ("07_dataset", "07_pointcept", "07_dask", "07_sources"):  # only this notebook's folders: others may be running
    shutil.rmtree(Path("out") / d, ignore_errors=True)""")
md("""## Seeds per index

Sample `i` gets its seed from `SeedSequence(seed)` with `i` as its spawn key, and whether it is
healthy from a second stream of the same index. Nothing depends on which worker runs it or when.""")
code("""# NBVAL_CHECK_OUTPUT
for i in range(4):
    print(D.sample_plan(seed, i, healthy_fraction=0.25))""")
md("""## Generating, interrupted, resumed

`max_new=5` stops after five new samples, as a crash or a cancelled job would. The folder is then
incomplete, and `validate` says which indices are missing. Rerunning the same call generates only
those: the five finished samples are verified by their SHA-256 hashes and kept.""")
code("""card = D.generate(root, 8, seed=seed, workers=2, healthy_fraction=0.25, max_new=5)   # with a progress bar""")
code("""# NBVAL_CHECK_OUTPUT
print("complete:", card["complete"], "| ok:", card["counts"]["ok"])
rep = D.validate_dataset(root, progress=False)
print("problems:", [(p["id"], p["problem"]) for p in rep["problems"]])
first = {p.name: p.stat().st_mtime_ns for p in (root / "records").glob("*.json")}""")
code("""card = D.generate(root, 8, seed=seed, workers=2, healthy_fraction=0.25)   # the same call again: resumes""")
code("""# NBVAL_CHECK_OUTPUT
print("complete:", card["complete"], "| counts:", card["counts"])
kept = all((root / "records" / k).stat().st_mtime_ns == t for k, t in first.items())
print("the first five were kept, not regenerated:", kept)
print("validate ok:", D.validate_dataset(root, progress=False)["ok"])""")
md("""## The index and the card

One row per index: seed, status (a failed generation is a row with its error), strategy, bleb,
attempts, and every morphological parameter in physical units (NaN for healthy samples). The card
`dataset.json` holds the configuration, the counts, the failure rate and summary statistics.""")
code("""# NBVAL_CHECK_OUTPUT
df = D.read_index(root)
cols = ["id", "status", "healthy", "strategy", "bleb", "attempts", "n_vertices", "D_max", "H_ortho", "N_avg", "AR1", "NSI"]
with pd.option_context("display.width", 160):
    print(df[cols].round(2).to_string(index=False))
print("summary of D_max:", {k: round(v, 2) for k, v in card["morphology_summary"]["D_max"].items()})""")
code("""items = [(s.mesh, s.labels) for s in (load_sample(root / "samples" / i) for i in df.id[:4])]
display(Image(render_meshes(items, "dataset_grid.png", shape=(1, 4), window_size=(1200, 300),
                            titles=list(df.id[:4]))))""")
md("""## Split, torch Dataset, DataLoader

The split is a permutation drawn from its own seed over the sorted ids: the same dataset always
splits the same way. `SynVADataset` reads only `pointcloud.ply` per item and draws a fixed number of
points per sample (the same draw until `set_epoch` changes it), so batches stack.""")
code("""# NBVAL_CHECK_OUTPUT
import torch
from torch.utils.data import DataLoader

sp = D.split(root, test=2, seed=seed)
print("train", sp["train"], "\\ntest ", sp["test"])
ds = D.SynVADataset(root, split="train", n_points=1024)
loader = DataLoader(ds, batch_size=3, shuffle=False, num_workers=2, collate_fn=D.collate)
for batch in loader:
    frac = torch.bincount(batch["labels"].flatten(), minlength=3) / batch["labels"].numel()
    print(tuple(batch["points"].shape), "label fractions", frac.numpy().round(3))""")
md("""## Pointcept export

Point Transformer V3 (the paper's segmentation model) is trained with Pointcept, which reads
`<split>/<scene>/coord.npy, normal.npy, segment.npy`.""")
code("""# NBVAL_CHECK_OUTPUT
summary = D.export_pointcept(root, "out/07_pointcept", progress=False)
print({k: summary[k] for k in ("train", "test", "points", "class_counts")})
for p in sorted(Path("out/07_pointcept/test").rglob("*.npy"))[:3]:
    a = np.load(p)
    print(p.relative_to("out"), a.dtype, a.shape)""")
md("""## The same run on Dask

`scheduler="local"` starts a `LocalCluster`; pass `"tcp://host:8786"` to use a running cluster
(its workers must see the output folder). The content digest leaves out only the timing fields.""")
code("""# Dask's worker processes may log a warning on a loaded machine (a slow event loop); this cell's
# output is not compared, the next one checks the result
card = D.generate("out/07_dask", 8, seed=seed, workers=2, scheduler="local", healthy_fraction=0.25, progress=False)""")
code("""# NBVAL_CHECK_OUTPUT
print("same samples as the process pool:", D.content_digest("out/07_dask") == D.content_digest(root))""")
md("""## Morphology over the dataset

The card's summary and the index are what the paper's morphology boxplot is drawn from; with 6
aneurysms here it is only a sketch (`figures/` draws it over a larger dataset).""")
code("""import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt

an = df[(df.status == "ok") & ~df.healthy]
fig, axes = plt.subplots(1, 3, figsize=(9, 3))
for ax, group in zip(axes, (["D_max", "H_max", "H_ortho", "N_max", "N_avg"], ["AR1", "AR2"], ["EI", "NSI", "UI"])):
    ax.boxplot([an[k] for k in group])
    ax.set_xticks(range(1, len(group) + 1), group, rotation=45)
axes[0].set_ylabel("mm / ratio / index")
fig.tight_layout()
fig.savefig("dataset_boxplot.png", dpi=80)
plt.close(fig)
display(Image("dataset_boxplot.png"))""")
md("""## Other vessel sources and sac generators

SynVA is modular: healthy vessels from any source, aneurysms from the procedural law or a learned
generator, stitched at an ostium P1's strategies choose. `vessel="dir:<folder>"` draws one surface of
a folder per sample (here three real healthy IntrA segments when IntrA is in the data root, else
three healthy P1 vessels written as STL), extracts its centerlines and grows P1's sac on it;
`sac=A1Generator.load(...)` grows SynVA-A1 sacs instead (the committed `models/a1_p1_real.pt`, P1
pretraining and IntrA fine-tuning); `vessel=V1Generator.load(...)` draws the healthy vessels from
SynVA-V1 (the committed `models/v1_real.pt`, trained on IntrA trees). The card records the folder's
and the checkpoints' SHA-256, so resuming on other files is refused. From a shell:
`synva generate --vessel dir:FOLDER`, `--vessel v1:models/v1_real.pt` and
`--sac a1:models/a1_p1_real.pt`; the two combine.""")
code("""# NBVAL_CHECK_OUTPUT
from synva_lite import data, generate_sample
from synva_lite.a1 import A1Generator
from synva_lite.io import write_surface

vessels = Path("out/07_sources/vessels"); vessels.mkdir(parents=True, exist_ok=True)
if data.available("intra"):
    src = data.locate("intra") / "generated" / "vessel" / "obj"
    for name in ("ArteryObjAN1-0.obj", "ArteryObjAN11-16.obj", "ArteryObjAN116-16.obj"):
        shutil.copy(src / name, vessels / name)
else:
    for k in range(3):
        h = generate_sample(seed=100 + k, aneurysm=False, morphology=False)
        write_surface(vessels / f"p1_{k}.stl", h.to_physical(h.vertices), h.faces)
real_card = D.generate("out/07_sources/folder", 4, seed=seed, vessel=f"dir:{vessels}", progress=False)
a1 = A1Generator.load("../models/a1_p1_real.pt")
a1_card = D.generate("out/07_sources/p1_a1", 4, seed=seed, sac=a1, progress=False)
for card in (real_card, a1_card):
    print(card["config"]["generator"], "|", card["counts"]["ok"], "of 4 valid |",
          len(card["config"]["source"].get("surfaces", {})), "surfaces recorded")
print("A1 checkpoint recorded:", a1_card["config"]["source"]["checkpoint_sha256"] == a1.checkpoint_sha256)""")
md("""A learned vessel source, combined with a learned sac: V1 trees meshed with P1's SDF and noise, an
ostium placed by P1's strategies (bifurcation or curvature, drawn per seed as for P1) and an A1 sac.
V1 redraws a tree that touches itself, has implausible radii or does not mesh (`meta["source"]["draws"]`
counts them); a sample takes about 5 s on one core. Learned generators give the same bytes for the
same CPU and thread count; on another CPU torch's kernels can change a tree, so only the counts are
printed here.""")
code("""# NBVAL_CHECK_OUTPUT
from synva_lite.v1 import V1Generator

v1 = V1Generator.load("../models/v1_real.pt")
v1_card = D.generate("out/07_sources/v1_a1", 2, seed=seed, vessel=v1, sac=a1, progress=False)
print(v1_card["config"]["generator"], "|", v1_card["counts"]["ok"], "of 2 valid")
print("V1 checkpoint recorded:", v1_card["config"]["source"]["vessel_checkpoint_sha256"] == v1.checkpoint_sha256)""")
code("""picks = [load_sample(Path(r) / "samples" / "sample_000000")
         for r in ("out/07_sources/folder", "out/07_sources/p1_a1", "out/07_sources/v1_a1")]
print("first samples:", picks[0].meta["source"]["file"], "with a", picks[0].meta["strategy"], "ostium |",
      picks[1].meta["source"]["sac"], "on the P1 vessel of seed", picks[1].meta["source"]["seed"])
display(Image(render_meshes([(s.mesh, s.labels) for s in picks], "07_sources.png", window_size=(1050, 360),
                            titles=["P1 sac on a folder's vessel", "SynVA-A1 sac on P1", "SynVA-A1 sac on SynVA-V1"])))""")
md("""What does a source change? `compare` puts a dataset's morphology quartiles and strategy/bleb shares
beside those of the P1 dataset with the same size, seed and parameters (`reference_p1` makes it in
the folder; from a shell: `synva compare DIR`), as `comparison.md` and `comparison.png`. Four samples
only sketch it; the user guide's datasets page has the measured comparison over hundreds.""")
code("""from synva_lite.dataset.compare import compare, reference_p1

res = compare("out/07_sources/folder", reference_p1("out/07_sources/folder"))
print("\\n".join(Path(res["paths"]["markdown"]).read_text().splitlines()[4:9]))
display(Image(str(res["paths"]["picture"])))""")
md("""## Summary
- Sample `i` depends on the master seed and `i` only: 1 or 2 workers, a pool or Dask, in any order,
  give the same files (timings aside, under keys named `*seconds*`).
- A dataset folder is resumable: records prove completion, hashes detect damage, reruns redo only
  what is missing or damaged.
- `vessel="dir:<folder>"`, `vessel=<V1Generator>` and `sac=<generator>` make datasets from any
  healthy vessels and any sac generator, recorded with their files' SHA-256.
- `index.parquet`, `dataset.json`, `split.json` are plain files any tool reads; `SynVADataset` and
  the Pointcept export feed training.

## Exercises
1. Delete one file of a sample folder, run `D.validate_dataset(root)` and then `D.generate(...)` again.
2. Extend the dataset to 12 samples: which samples are generated, and do the first 8 change?
3. Generate with `healthy_fraction=0.5` in a new folder and compare the label fractions per batch.""")
nb["cells"] = C
nb["metadata"]["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
nbf.write(nb, "07_datasets.ipynb")
