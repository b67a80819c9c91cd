"""``make tables-long``: does more synthetic data help? The segmentation's synthetic-data scaling curve.

Run: python -m figures.table_downstream_scaling [--sizes 100 320 1000 3000] [--seeds 1] [--steps 480]
     [--real-epochs 40] [--workers 2]

One SynVA-P1 dataset (seed 0) of ``max(sizes)`` training samples plus ``--n-val`` held-out samples.
Pretraining on its first n samples, for each n of ``--sizes``, for the same number of steps
(``--steps``, batch 4: the downstream table's 6 epochs over 320 clouds; the epochs are stated in the
table), validated on 16 evenly spaced held-out clouds; each pretrained model fine-tuned on 10 % and
100 % of the real training split (the downstream table's recipe and backbone), and all of them
evaluated on the 20 real test cases.

Writes figures/tables/downstream_scaling.md, .csv, _runs.csv and downstream_scaling.png (mIoU
against the number of synthetic samples, log scale). The work folder (``--work``, default
out/downstream_scaling) keeps the dataset and every finished run, so an interrupted run resumes.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from figures._common import HERE, real_data
from figures.table_downstream import SPLIT

COLS = (("miou", "mIoU"), ("allacc", "allAcc"), ("iou_vessel", "Vessel IoU"), ("iou_aneurysm", "Aneurysm IoU"),
        ("iou_ostium", "Ostium IoU"))


def parse_args():
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(HERE), help="output folder (default: figures/)")
    ap.add_argument("--sizes", type=int, nargs="+", default=[100, 320, 1000, 3000],
                    help="synthetic training samples of each pretraining")
    ap.add_argument("--n-val", type=int, default=16, help="held-out synthetic samples (at most 16 of them validate)")
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--steps", type=int, default=480, help="pretraining steps, the same for every size")
    ap.add_argument("--real-epochs", type=int, default=40)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--backbone", default="pointnet2")
    ap.add_argument("--n-points", type=int, default=2048)
    ap.add_argument("--k", type=int, default=32)
    ap.add_argument("--width", type=int, default=64)
    ap.add_argument("--work", default=str(HERE.parent / "out" / "downstream_scaling"), help="work folder (resumable)")
    return ap.parse_args()


def write(rows, out: Path, header: list) -> Path:
    """downstream_scaling.md / .csv / _runs.csv and the plot."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    df = pd.DataFrame(rows)
    pct = (100 * df.fraction.fillna(0)).round().astype(int).astype(str)
    df["kind_f"] = df.kind.where(df.kind == "synthetic", "finetune_" + pct)
    g = df.groupby(["n_synthetic", "kind_f"])
    table = g[[m for m, _ in COLS]].agg(["mean", "std"]) * 100
    table.columns = [f"{m}_{s}" for m, s in table.columns]
    table = table.reset_index()
    table["seeds"] = g.size().values
    table["pretrain_epochs"] = g.pretrain_epochs.first().values
    names = {"synthetic": "synthetic only", "finetune_10": "pretraining + 10 % real",
             "finetune_100": "pretraining + 100 % real"}
    md = header + ["", "| synthetic samples | pretraining epochs | training data | seeds | "
                   + " | ".join(c for _, c in COLS) + " |", "|---|---|---|---|" + "---|" * len(COLS)]
    for _, r in table.sort_values(["kind_f", "n_synthetic"]).iterrows():
        cells = [f"{r[m + '_mean']:.1f}" + ("" if r[m + "_std"] != r[m + "_std"] else f" ± {r[m + '_std']:.1f}")
                 for m, _ in COLS]
        md.append(f"| {r.n_synthetic:,} | {r.pretrain_epochs:g} | {names[r.kind_f]} | {r.seeds} | "
                  + " | ".join(cells) + " |")
    (out / "tables" / "downstream_scaling.md").write_text("\n".join(md) + "\n")
    table.to_csv(out / "tables" / "downstream_scaling.csv", index=False, float_format="%.3f")
    df.drop(columns=["digest", "kind_f"], errors="ignore").to_csv(out / "tables" / "downstream_scaling_runs.csv",
                                                                  index=False, float_format="%.5f")
    fig, ax = plt.subplots(figsize=(5.6, 3.6))
    for kf, c in (("finetune_100", "tab:orange"), ("finetune_10", "tab:green"), ("synthetic", "tab:gray")):
        t = table[table.kind_f == kf].sort_values("n_synthetic")
        ax.errorbar(t.n_synthetic, t.miou_mean, yerr=t.miou_std, marker="o", capsize=3, color=c, label=names[kf])
    ax.set_xscale("log")
    ax.set_xlabel("synthetic SynVA-P1 training samples (same pretraining steps)")
    ax.set_ylabel("mIoU on the real test split (%)")
    ax.legend(fontsize=8, loc="lower right")
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(out / "tables" / "downstream_scaling.png", dpi=110)
    plt.close(fig)
    return out / "tables" / "downstream_scaling.md"


def main():
    a = parse_args()
    from data_fetch import convert
    from synva_lite import dataset as D
    from synva_lite.dataset.folders import sample_folders
    from synva_lite.segmentation import TrainParams
    from synva_lite.segmentation import protocol as P

    t0 = time.perf_counter()
    work = Path(a.work)
    (Path(a.out) / "tables").mkdir(parents=True, exist_ok=True)
    real = work / "real"
    if not (real / "index_intra.parquet").is_file():
        convert("intra", real_data("intra"), real, progress=True)
    sizes = sorted(set(a.sizes))
    n_total = sizes[-1] + a.n_val
    D.generate(work / "p1", n_total, seed=0, workers=a.workers, progress=True)
    ids = sorted(sample_folders(work / "p1"))
    if len(ids) < n_total:
        raise SystemExit(f"{work / 'p1'}: {len(ids)} samples, {n_total} needed (see its index for the failures)")
    train_ids, val_ids = ids[:sizes[-1]], ids[sizes[-1]:n_total]
    t_data = time.perf_counter() - t0
    key = {n: ("p1" if n == 320 else f"p1_{n}") for n in sizes}
    if "p1" not in key.values():
        key[sizes[0]] = "p1"
    synthetic = {key[n]: {"root": work / "p1", "train": train_ids[:n], "val": val_ids} for n in sizes}
    net = dict(backbone=a.backbone, n_points=a.n_points, k=a.k, width=a.width, threads=1)
    pp = P.ProtocolParams(seeds=tuple(range(a.seeds)), fractions=(0.1, 1.0), extra_fractions=(0.1, 1.0),
                          real=TrainParams(epochs=a.real_epochs, **net),
                          pretrain=TrainParams(steps=a.steps, **net), workers=a.workers)
    split = json.loads(SPLIT.read_text())
    t1 = time.perf_counter()
    runs = P.run_protocol(real, split, synthetic, work / "protocol", pp, select=lambda j: j["kind"] != "real")
    t_runs = time.perf_counter() - t1
    n_of = {v: k for k, v in key.items()}
    from synva_lite.segmentation import fraction, holdout

    n_real = {f: len(holdout(fraction(split["train"], f), pp.val_fraction)[0]) for f in (0.1, 1.0)}
    rows = []
    for r in runs.to_dict(orient="records"):
        n = n_of[r["source"]]
        rows.append({**r, "n_synthetic": n, "pretrain_epochs": round(a.steps * 4 / n, 2)})
    cmd = ("python -m figures.table_downstream_scaling --sizes " + " ".join(map(str, sizes))
           + f" --n-val {a.n_val} --seeds {a.seeds} --steps {a.steps} --real-epochs {a.real_epochs} "
           f"--workers {a.workers} --backbone {a.backbone} --n-points {a.n_points} --k {a.k} --width {a.width}")
    header = [
        f"# Does more synthetic data help? Segmentation pretrained on {sizes[0]:,} to {sizes[-1]:,} SynVA-P1 samples",
        "",
        f"- `{cmd}`: {(time.perf_counter() - t0) / 60:.1f} min on 2 cores (data {t_data / 60:.1f} min; "
        f"{len(runs)} training runs {t_runs / 60:.1f} min, {a.workers} side by side, one thread each). Runs "
        "finished before an interruption are reused, so the minutes count only this call.",
        f"- One P1 dataset (seed 0): the first n samples pretrain, the last {a.n_val} are held out (16 evenly "
        f"spaced ones pick the kept epoch). Every pretraining runs {a.steps} steps of batch 4, so the epochs "
        "fall as n grows: the curve measures more distinct samples at the same compute.",
        f"- Backbone {a.backbone} (k {a.k}, width {a.width}), {a.n_points} points per cloud per step; fine-tuning "
        f"on 10 % ({n_real[0.1]} cases) and 100 % ({n_real[1.0]} cases) of the real training split for "
        f"{a.real_epochs} epochs, the downstream table's recipe; evaluation on its {len(split['test'])} real test "
        "cases, every point.",
        f"- Every cell: mean ± standard deviation over {a.seeds} seeds (the mean alone for one), percent. The "
        "paper pretrains on 40,000 synthetic samples.",
    ]
    print(write(rows, Path(a.out), header).read_text())


if __name__ == "__main__":
    main()
