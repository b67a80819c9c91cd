import nbformat as nbf
nb = nbf.v4.new_notebook()
C = []
md = lambda s: C.append(nbf.v4.new_markdown_cell(s))
code = lambda s: C.append(nbf.v4.new_code_cell(s))
md("""# 10 — The public datasets: fetch and convert

**Goal.** Bring AneuX, IntrA and CMHA into the SynVA sample format, as the paper does for its 769
real samples, with a few commands.

**You will learn**
- where each dataset lives, which ones need a manual step, and how downloads are verified;
- how a resumable, checksummed download behaves (and fails);
- how a converter turns a dataset's files into labeled samples, and how every case is accounted for
  (`ok`, `excluded` with the paper's filters, `failed` with the reason);
- how labels come from a separate dome surface (AneuX, CMHA) or from per-vertex label files (IntrA).

**Prerequisites:** notebook 05. **Runtime:** about 20 s on 2 cores. No network is used: the cases
below are built here in IntrA's and CMHA's exact layouts from P1 samples.

From a shell: `synva fetch aneux --dest data/`, `synva fetch intra --dest data/ --archive IntrA.zip`,
`synva convert intra data/intra out/intra`.""")
code("""import os
os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
import hashlib
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
from IPython.display import Image, display

import synva_lite
import data_fetch
from data_fetch.layouts import write_cmha_case, write_intra_case
from synva_lite.render import render_meshes

seed = 0
work = Path("out/10_real"); shutil.rmtree(work, ignore_errors=True); work.mkdir(parents=True)""")
md("""## The registry

Checksums are recorded in `data_fetch/registry.py`. Where a checksum is not pinned yet, `synva
fetch` refuses unless `--allow-unpinned` is given, and prints the checksum it computed.""")
code("""# NBVAL_CHECK_OUTPUT
for name, d in data_fetch.DATASETS.items():
    pinned = all(f["sha256"] for f in d["files"])
    print(f"{name:6s} manual={d['manual']!s:5s} pinned={pinned!s:5s} files={[f['name'] for f in d['files']]}")""")
md("""## A verified download

`download` streams into `<file>.part`, resumes it with an HTTP Range request after an
interruption, checks the announced length and the SHA-256, and only then renames the file into
place. A `file://` URL stands in for a server here (the tests use a local HTTP server that cuts
transfers half-way).""")
code("""# NBVAL_CHECK_OUTPUT
src = work / "archive.bin"
src.write_bytes(np.random.default_rng(seed).bytes(200_000))
sha = hashlib.sha256(src.read_bytes()).hexdigest()
p = data_fetch.download(src.resolve().as_uri(), work / "dl" / "archive.bin", sha256=sha, progress=False)
print("verified:", p.name, p.stat().st_size, "bytes")
try:
    data_fetch.download(src.resolve().as_uri(), work / "dl" / "other.bin", sha256="0" * 64, progress=False)
except data_fetch.DownloadError as exc:
    print("mismatch:", str(exc).split(";")[0].split(": ", 1)[1][:40], "...; left behind:",
          sorted(q.name for q in (work / "dl").iterdir()))""")
md("""## An IntrA-like folder, converted

Three cases from P1 samples in IntrA's layout (`annotated/obj/AN<k>_full.obj`,
`annotated/ad/AN<k>-_norm.ad`): two plain ones, and one with a second aneurysm patch, which the
paper's filter excludes.""")
code("""# NBVAL_CHECK_OUTPUT
intra = work / "IntrA"
truth = {}
for k, sd in ((1, seed), (2, seed + 1), (3, seed + 2)):
    s = synva_lite.generate_sample(seed=sd)
    v, lab = s.to_physical(s.vertices), s.labels.copy()
    if k == 3:  # a second aneurysm far from the first
        far = np.argsort(np.linalg.norm(v - v[lab == 1].mean(0), axis=1))[-6:]
        lab[far] = 1
    write_intra_case(intra, f"AN{k}", v, s.faces, lab)
    truth[f"annotated_AN{k}"] = lab
summary = data_fetch.convert("intra", intra, work / "converted", progress=False)
print(summary["counts"], summary["excluded"])
df = pd.read_parquet(work / "converted" / "index_intra.parquet")
print(df[["case_id", "status", "n_vertices", "D_max", "N_avg", "NSI"]].round(2).to_string(index=False))""")
code("""# NBVAL_CHECK_OUTPUT
smp = synva_lite.load_sample(work / "converted" / "samples" / "intra_annotated_AN1")
print("labels identical to the .ad file:", np.array_equal(smp.labels, truth["annotated_AN1"]))
print("ostium ring:", len(smp.ostium["ring"]), "vertices; normal", np.round(smp.ostium["normal"], 3))
print("coordinates in [-1, 1]:", bool(np.abs(smp.vertices).max() <= 1.0), "| openings:", smp.meta["expected_openings"])""")
md("""## Labels from a dome surface (AneuX, CMHA)

AneuX and CMHA give the vessel and, separately, the aneurysm dome. Vessel vertices within a quarter
edge of the dome surface become aneurysm, the largest such region is kept, and its rim becomes the
ostium. A 'dome' with two rims (here a band around the vessel) fails the one-ostium-ring filter.""")
code("""# NBVAL_CHECK_OUTPUT
from synva_lite.labeled import extract_submesh, submeshes

s = synva_lite.generate_sample(seed=seed)
v, f, lab = s.to_physical(s.vertices), s.faces, s.labels
dome_v, dome_f, _ = extract_submesh(v, f, submeshes(f, lab)[1])
write_cmha_case(work / "CMHA", "P001", v, f, dome_v, dome_f)
z = v[f].mean(axis=1)[:, 2]
band = (np.abs(z - np.median(z)) < 0.8) & (lab[f] == 0).all(axis=1)
write_cmha_case(work / "CMHA", "P002", v, f, *extract_submesh(v, f, band)[:2])
summary = data_fetch.convert("cmha", work / "CMHA", work / "converted", progress=False)
print(summary["counts"], summary["excluded"])
c = synva_lite.load_sample(work / "converted" / "samples" / "cmha_P001")
print("aneurysm / ostium vertices:", int((c.labels == 1).sum()), int((c.labels == 2).sum()),
      "| generator's:", int((lab == 1).sum()), int((lab == 2).sum()))""")
code("""display(Image(render_meshes([(smp.mesh, smp.labels), (c.mesh, c.labels)], "real_converted.png",
                            window_size=(900, 400), titles=["IntrA layout: labels from .ad", "CMHA layout: labels from the dome"])))""")
md("""## With the real data

On a machine with the datasets: `synva fetch aneux --dest data` downloads the two Zenodo archives
(resuming after interruptions); IntrA and CMHA need a browser download first (`--archive`). The
tests convert the real IntrA cases of the data root when they have been fetched (`synva fetch intra --from ...`) and check
that their labels survive exactly.

## Summary
- Downloads are resumable and verified; archives are unpacked without letting any member escape.
- Every case of a dataset becomes a row of the index: converted, excluded (with the filter) or failed (with the error).
- The converted samples have the same format as P1 samples, so everything downstream works on both.

## Exercises
1. Write an `.ad` file with two rows fewer than the OBJ has vertices and convert: what does the index say?
2. Convert the IntrA cases of the data root (`synva_lite.data.locate("intra")`) with `include_generated=True`.
3. Join the index of a converted dataset with its published morphology table and compare `D_max`.""")
nb["cells"] = C
nb["metadata"]["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
nbf.write(nb, "10_real_datasets.ipynb")
