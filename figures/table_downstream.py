"""``make tables``: the paper's Table "point-wise semantic segmentation ... on the held out real test set"
(Appendix "Downstream Task") at CPU scale.

Run: python -m figures.table_downstream [--n-synthetic 400] [--n-trees 150] [--n-sources 150] [--seeds 3]
     [--real-epochs 20] [--pretrain-epochs 6] [--workers 2] [--backbone pointnet2] [--n-points 2048]

- Real cases: the 80 IntrA annotated segments of the data root (``synva fetch intra``) converted with
  ``synva convert intra``, split by ``data_fetch/splits/intra_annotated.json`` (60 train in a
  stratified order whose prefixes are the 10/25/50/75/100 % subsets, 20 test).
- Synthetic: ``--n-synthetic`` SynVA-P1 samples (80 % train / 20 % validation, the paper's
  40,000 / 10,000), and ``--n-trees`` samples on multi-bifurcation procedural trees
  (``synva generate --vessel tree``), the paper's explanation of its synthetic-only gap.
- SynVA's modular sources, ``--n-sources`` samples each (``dataset.generate(vessel=..., sac=...)``):
  SynVA-V1 vessels (``models/v1_real.pt``) with P1 sacs; the IntrA healthy segments of the data
  root with P1 sacs, without the segments of the test split's patients (IntrA names a case
  ``AN<patient>-<segment>``); P1 vessels with SynVA-A1 sacs (``models/a1_p1_real.pt``, fine-tuned on
  the 60 training cases only).
- The eleven configurations of :mod:`synva_lite.segmentation.protocol` with ``--seeds`` seeds each,
  plus, for each extra source, its "100 % synthetic data (...)" row and "Synthetic (...) pretraining +
  10 % real data".

Writes figures/tables/downstream.md, downstream.csv (the table), downstream_runs.csv (every run),
downstream.png (mIoU against the real fraction), and models/seg_p1_pretrained.pt and
seg_p1_finetuned.pt (the seed-0 P1 model, and its fine-tuning on all the real training cases, for
notebook 11 and ``synva segment predict``) with their command and SHA-256 in models/README.md. The work folder
(``--work``, default out/downstream) keeps the converted cases, the datasets and every finished run,
so an interrupted run resumes.
"""

from __future__ import annotations

import json
import re
import shutil
import time
from pathlib import Path


from figures._common import HERE, parse, real_data, record_checkpoint

SPLIT = HERE.parent / "data_fetch" / "splits" / "intra_annotated.json"
MODELS = HERE.parent / "models"
#: the paper's table (percent): mIoU, mAcc, allAcc, vessel, aneurysm, ostium IoU
PAPER = {
    "10 % real data": (50.41, 55.52, 96.72, 96.73, 51.35, 3.16),
    "25 % real data": (60.66, 73.33, 98.21, 98.51, 77.49, 5.97),
    "50 % real data": (63.79, 80.06, 98.61, 98.89, 84.31, 8.17),
    "75 % real data": (64.13, 83.22, 98.61, 98.96, 84.44, 9.00),
    "100 % real data": (64.84, 84.95, 98.66, 98.98, 86.22, 9.33),
    "Synthetic pretraining + 10 % real data": (63.88, 78.35, 98.67, 98.90, 82.94, 9.80),
    "Synthetic pretraining + 25 % real data": (66.42, 82.23, 98.99, 99.18, 88.58, 11.49),
    "Synthetic pretraining + 50 % real data": (67.11, 86.10, 99.03, 99.29, 89.24, 12.82),
    "Synthetic pretraining + 75 % real data": (66.50, 85.52, 98.93, 99.17, 88.81, 11.52),
    "Synthetic pretraining + 100 % real data": (66.93, 87.86, 98.95, 99.20, 88.45, 13.13),
    "100 % synthetic data": (36.78, 42.09, 92.24, 92.15, 17.80, 0.38),
}
#: the table's name of each backbone
NETS = {"edgeconv": "EdgeConv SegNet", "dgcnn": "DGCNN", "pointnet2": "PointNet++"}
COLS = (("miou", "mIoU"), ("macc", "mAcc"), ("allacc", "allAcc"), ("iou_vessel", "Vessel IoU"),
        ("iou_aneurysm", "Aneurysm IoU"), ("iou_ostium", "Ostium IoU"))


def _synthetic(root: Path, n: int, vessel, workers: int, sac="p1") -> Path:
    from synva_lite import dataset as D

    t = time.perf_counter()
    card = D.generate(root, n, seed=0, workers=workers, vessel=vessel, sac=sac, progress=True)
    D.split(root, test=0.2, seed=0)
    print(f"{root.name}: {card['counts']['ok']} samples, {card['counts']['failed']} failed "
          f"({time.perf_counter() - t:.0f} s)", flush=True)
    return root


def patient(case: str) -> str:
    """IntrA's patient of a case id or file name (``AN119-4`` and ``intra_annotated_AN119-1``: ``AN119``)."""
    m = re.search(r"AN(\d+)", case)
    if m is None:
        raise ValueError(f"no IntrA patient id (AN<number>) in {case!r}")
    return f"AN{m[1]}"


def healthy_folder(dst: Path, test_ids) -> tuple[Path, int]:
    """A folder of the data root's IntrA healthy segments without those of the test cases' patients."""
    from synva_lite.dataset.sources import surface_files

    src = real_data("intra") / "generated" / "vessel" / "obj"
    held = {patient(t) for t in test_ids}
    files = surface_files(src)
    keep = [f for f in files if patient(f.name) not in held]
    if not dst.is_dir():
        tmp = dst.with_name(dst.name + ".tmp")
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir(parents=True)
        for f in keep:
            shutil.copyfile(f, tmp / f.name)
        tmp.rename(dst)
    return dst, len(files) - len(keep)


def extra_sources(work: Path, n: int, workers: int, test_ids) -> tuple[dict, list]:
    """The modular sources' datasets (V1 vessels, IntrA healthy vessels, A1 sacs) and lines for the header."""
    from synva_lite.a1 import A1Generator
    from synva_lite.v1 import V1Generator

    folder, dropped = healthy_folder(work / "intra_healthy", test_ids)
    out = {"v1": _synthetic(work / "v1", n, V1Generator.load(MODELS / "v1_real.pt"), workers),
           "intra": _synthetic(work / "intra", n, f"dir:{folder}", workers),
           "a1": _synthetic(work / "a1", n, "p1", workers, sac=A1Generator.load(MODELS / "a1_p1_real.pt"))}
    kept = len(list(folder.iterdir()))
    return out, [f"SynVA-V1 vessels (`models/v1_real.pt`) with P1 sacs; {kept} IntrA healthy segments with P1 sacs "
                 f"({dropped} segments of the test cases' patients left out); P1 vessels with SynVA-A1 sacs "
                 "(`models/a1_p1_real.pt`, fine-tuned on the 60 training cases); "
                 f"{n} samples each"]


def write(table, runs, out: Path, header: list) -> Path:
    """downstream.md / .csv / _runs.csv and the plot."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    md = header + ["", "| Training data | seeds | train cases | " + " | ".join(c for _, c in COLS)
                   + " | paper mIoU |", "|---|---|---|" + "---|" * (len(COLS) + 1)]
    for _, r in table.iterrows():
        cells = [f"{r[m]:.1f} ± {r[m + '_std']:.1f}" for m, _ in COLS]
        paper = PAPER.get(r.config)
        ref = f"{paper[0]:.2f}" if paper else "–"
        md.append(f"| {r.config} | {r.seeds} | {r.n_train} | " + " | ".join(cells) + f" | {ref} |")
    (out / "downstream.md").write_text("\n".join(md) + "\n")
    table.to_csv(out / "downstream.csv", index=False, float_format="%.3f")
    runs.drop(columns=["digest"]).to_csv(out / "downstream_runs.csv", index=False, float_format="%.5f")

    fig, ax = plt.subplots(figsize=(6.2, 3.8))
    for kind, src, lab, c in (("real", None, "real only", "tab:blue"),
                              ("finetune", "p1", "P1 pretraining + real", "tab:orange"),
                              ("finetune", "tree", "tree pretraining + real", "tab:green")):
        g = table[(table.kind == kind) & ((table.source == src) if src else table.source.isna())]
        if len(g):
            ax.errorbar(100 * g.fraction, g.miou, yerr=g.miou_std, marker="o", capsize=3, color=c, label=lab)
    for src, c in (("p1", "tab:orange"), ("tree", "tab:green")):
        g = table[(table.kind == "synthetic") & (table.source == src)]
        if len(g):
            ax.axhline(g.miou.iloc[0], color=c, ls=":", label=f"{src} synthetic only")
    from synva_lite.segmentation.protocol import SOURCE_NAMES

    for (src, name), (c, m) in zip(SOURCE_NAMES.items(), (("tab:purple", "s"), ("tab:brown", "D"), ("tab:red", "^"))):
        g = table[(table.kind == "finetune") & (table.source == src)]
        if len(g):  # one fraction each: a point, offset a little so that the error bars do not overlap
            ax.errorbar(100 * g.fraction + 1.5 * (list(SOURCE_NAMES).index(src) + 1), g.miou, yerr=g.miou_std,
                        marker=m, ls="none", capsize=3, color=c, label=f"{name} pretraining + real")
    fr = [10, 25, 50, 75, 100]
    ax.plot(fr, [PAPER[f"{f} % real data"][0] for f in fr], color="tab:blue", ls="--", alpha=0.4,
            label="paper: real only (PTv3)")
    ax.plot(fr, [PAPER[f"Synthetic pretraining + {f} % real data"][0] for f in fr], color="tab:orange", ls="--",
            alpha=0.4, label="paper: pretraining + real")
    ax.set_xlabel("real training data (% of the training split)")
    ax.set_ylabel("mIoU on the real test split (%)")
    ax.legend(fontsize=7, loc="lower right")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "downstream.png", dpi=110)
    plt.close(fig)
    return out / "downstream.md"


def main():
    a = parse(__doc__.splitlines()[0],
              **{"n-synthetic": (int, 400, "SynVA-P1 samples (80 % train, 20 % validation)"),
                 "n-trees": (int, 150, "samples on procedural trees (0: none)"),
                 "n-sources": (int, 150, "samples per modular source: V1 vessels, IntrA healthy vessels, A1 sacs "
                                         "(0: none)"),
                 "seeds": (int, 3, "seeds per configuration"),
                 "real-epochs": (int, 20, "epochs of the runs on real data"),
                 "pretrain-epochs": (int, 6, "epochs of synthetic pretraining"),
                 "workers": (int, 2, "runs side by side"),
                 "synthetic-val-max": (int, 16, "synthetic validation clouds predicted per pretraining epoch"),
                 "backbone": (str, "pointnet2", "edgeconv (the compact SegNet), dgcnn or pointnet2"),
                 "n-points": (int, 2048, "points per cloud per training step"),
                 "k": (int, 32, "neighbours per EdgeConv layer or PointNet++ group"),
                 "width": (int, 64, "base channel width"),
                 "work": (str, str(HERE.parent / "out" / "downstream"), "work folder (resumable)"),
                 "real": (str, "", "IntrA folder with annotated/obj and annotated/ad (default: the data root's, synva fetch intra)")})
    from data_fetch import convert
    from synva_lite.segmentation import TrainParams
    from synva_lite.segmentation import protocol as P

    t0 = time.perf_counter()
    work = Path(a.work)
    tables = Path(a.out) / "tables"
    tables.mkdir(parents=True, exist_ok=True)
    real = work / "real"
    if not (real / "index_intra.parquet").is_file():
        convert("intra", a.real or real_data("intra"), real, progress=True)
    split = json.loads(SPLIT.read_text())
    synthetic = {"p1": _synthetic(work / "p1", a.n_synthetic, "p1", a.workers)}
    if a.n_trees:
        synthetic["tree"] = _synthetic(work / "tree", a.n_trees, "tree", a.workers)
    source_lines = []
    if a.n_sources:
        more, source_lines = extra_sources(work, a.n_sources, a.workers, split["test"])
        synthetic.update(more)
    t_data = time.perf_counter() - t0
    net = dict(backbone=a.backbone, n_points=a.n_points, k=a.k, width=a.width)
    pp = P.ProtocolParams(seeds=tuple(range(a.seeds)), real=TrainParams(epochs=a.real_epochs, threads=1, **net),
                          pretrain=TrainParams(epochs=a.pretrain_epochs, threads=1, **net), workers=a.workers,
                          synthetic_val_max=a.synthetic_val_max)
    t1 = time.perf_counter()
    runs = P.run_protocol(real, split, synthetic, work / "protocol", pp)
    t_runs = time.perf_counter() - t1
    table = P.summarise(runs)
    cmd = (f"python -m figures.table_downstream --n-synthetic {a.n_synthetic} --n-trees {a.n_trees} "
           f"--n-sources {a.n_sources} --seeds "
           f"{a.seeds} --real-epochs {a.real_epochs} --pretrain-epochs {a.pretrain_epochs} --workers {a.workers} "
           f"--synthetic-val-max {a.synthetic_val_max} --backbone {a.backbone} --n-points {a.n_points} --k {a.k} "
           f"--width {a.width}")
    minutes = (time.perf_counter() - t0) / 60
    tp = pp.real
    from synva_lite.checkpoint import n_parameters
    from synva_lite.segmentation import build_model

    n_par = n_parameters(build_model(tp.backbone, k=tp.k, width=tp.width))
    header = [
        "# The downstream task at CPU scale: vessel / aneurysm / ostium segmentation on real IntrA test cases",
        "",
        f"- `{cmd}`: {minutes:.1f} min on 2 cores (data {t_data / 60:.1f} min: conversion and synthetic "
        f"generation; {len(runs)} training runs {t_runs / 60:.1f} min, {a.workers} side by side, one thread "
        "each). Runs finished before an interruption are reused, so the minutes count only this call.",
        f"- Real: 80 IntrA annotated segments, the split of `data_fetch/splits/intra_annotated.json`: "
        f"{len(split['train'])} train (fractions are nested stratified prefixes: "
        + ", ".join(f"{100 * f:g} % = {max(2, round(f * len(split['train'])))}" for f in pp.fractions)
        + f"; 10 % of each held out for validation), {len(split['test'])} test. Paper: 662 train, 100 test.",
        f"- Synthetic: {a.n_synthetic} SynVA-P1 samples (80 % train, 20 % validation, of which "
        f"{a.synthetic_val_max} evenly spaced clouds are predicted after each pretraining epoch); "
        + (f"{a.n_trees} samples on multi-bifurcation procedural trees. " if a.n_trees else "")
        + "Paper: 40,000 + 10,000.",
        *[f"- Modular sources: {x}, each split 80 / 20 as above." for x in source_lines],
        f"- Model: {NETS.get(tp.backbone, tp.backbone)} (k {tp.k}, width {tp.width}; {n_par:,} parameters) instead "
        "of PTv3 "
        "(46 M). Recipe as the paper: CE + Lovász-softmax (1:1, ignore -1), AdamW (weight decay "
        f"{tp.weight_decay}), one-cycle cosine schedule (peak lr {tp.lr}), gradient clip {tp.grad_clip}, "
        f"grid sampling {tp.voxel}, Pointcept's augmentation; {tp.n_points} points per cloud per step, batch "
        f"{tp.batch_size}; {a.real_epochs} epochs on real data, {a.pretrain_epochs} of pretraining (paper: 100); "
        "the weights of the best validation epoch are kept.",
        f"- Every cell: mean ± standard deviation over {a.seeds} seeds, percent; metrics as Pointcept "
        "computes them over all points of the test split. The last column is the paper's mIoU (PTv3).",
    ]
    p = write(table, runs, tables, header)
    print(p.read_text())
    net_name = NETS.get(a.backbone, a.backbone)
    n_real = int(table.loc[table.config == "100 % real data", "n_train"].iloc[0])
    ft = runs.set_index("name").loc["finetune_p1_100_s0"]
    for name, dst, what in (
            ("synthetic_p1_s0", "seg_p1_pretrained.pt",
             f"the segmentation {net_name} pretrained on {int(0.8 * a.n_synthetic)} SynVA-P1 samples for "
             f"{a.pretrain_epochs} epochs (seed 0), used by notebook 11. Made by `{cmd}`."),
            ("finetune_p1_100_s0", "seg_p1_finetuned.pt",
             f"the segmentation {net_name} of seg_p1_pretrained.pt fine-tuned on the {n_real} real IntrA training cases "
             f"for {a.real_epochs} epochs (seed 0; {100 * ft.miou:.1f} mIoU, {100 * ft.allacc:.1f} allAcc on the "
             f"{int(ft.test_cases)} real test cases), used by notebook 11 and `synva segment predict`. Made by the "
             "same command as seg_p1_pretrained.pt (its run finetune_p1_100_s0).")):
        src = work / "protocol" / "models" / f"{name}.pt"
        if src.is_file():
            MODELS.mkdir(exist_ok=True)
            shutil.copyfile(src, MODELS / dst)
            record_checkpoint(MODELS / dst, what)


if __name__ == "__main__":
    main()
