"""Figure MorphologyBoxplot: the 18 parameters over generated datasets, both sac placements side by side.

Run: python -m figures.fig_morphology_boxplot [--out DIR] [--n N] [--workers W] [--data DIR]
Two datasets of ``--n`` samples (default 200; the paper uses 50,000), seed 0, are generated with
``synva_lite.dataset.generate`` into ``--data``/paper and ``--data``/neck (default
``out/figures_dataset``) and resumed if they exist: ``placement="paper"`` (the default, the sac
sphere centred at the ostium point as the paper describes) and ``placement="neck"`` (synva_lite's
earlier default). Besides the picture, the script writes ``tables/placement.md`` and ``.csv`` beside
it: the shape statistics the paper states for its dataset, per placement.
"""

from __future__ import annotations

import time
from pathlib import Path

from figures._common import parse

GROUPS = {
    "lengths (mm)": ["D_max", "H_max", "W_max", "H_ortho", "W_ortho", "N_max", "N_avg"],
    "areas (mm²)": ["A_A", "A_O1", "A_O2", "A_CH"],
    "volumes (mm³)": ["V_A", "V_CH"],
    "ratios": ["AR1", "AR2"],
    "indices": ["EI", "NSI", "UI"],
}
PLACEMENTS = {"paper": "#c0392b", "neck": "#7f8c8d"}


def placement_datasets(n: int, *, workers: int = 2, data="out/figures_dataset") -> dict:
    """``{placement: (aneurysm rows of index.parquet, dataset card)}`` for both placements."""
    from synva_lite import SampleParams, dataset, override

    out = {}
    for placement in PLACEMENTS:
        root = Path(data) / placement
        t = time.perf_counter()
        card = dataset.generate(root, n, seed=0, workers=workers, progress=False,
                                params=override(SampleParams(), **{"aneurysm.placement": placement}))
        card = dict(card, seconds=time.perf_counter() - t)
        df = dataset.read_index(root)
        out[placement] = (df[(df.status == "ok") & ~df.healthy], card)
    return out


def write_table(sets: dict, folder) -> Path:
    """``placement.md`` / ``.csv``: the paper's statements about its dataset, per placement."""
    import pandas as pd

    from synva_lite.morphology import shape_summary

    rows = []
    for placement, (an, card) in sets.items():
        s = shape_summary(an)
        r = card["retries"]
        rows.append({"placement": placement, "samples": s["n"],
                     "H_max < W_max": s["share_H_max_lt_W_max"], "H_ortho < W_ortho": s["share_H_ortho_lt_W_ortho"],
                     "median N_avg / D_max": s["median_N_avg_over_D_max"],
                     "median V_A / V_CH": s["median_V_A_over_V_CH"],
                     "IQR EI": s["iqr_EI"], "IQR NSI": s["iqr_NSI"], "IQR UI": s["iqr_UI"],
                     "retried": r["retry_rate"], "rejected: sac through or around the vessel": r["rejected_sac_through_or_around_vessel"],
                     "rejected: other": r["rejected_other"], "failed": card["counts"]["failed"]})
    df = pd.DataFrame(rows)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    df.to_csv(folder / "placement.csv", index=False, float_format="%.4g")
    head = "| " + " | ".join(df.columns) + " |\n|" + "---|" * len(df.columns) + "\n"
    body = "".join("| " + " | ".join(f"{x:.2f}" if isinstance(x, float) else str(x) for x in r) + " |\n"
                   for r in df.itertuples(index=False))
    md = folder / "placement.md"
    md.write_text("# Sac placement and the paper's dataset statements\n\n"
                  "`python -m figures.fig_morphology_boxplot` (seed 0, aneurysm samples of each dataset). The paper "
                  "(Appendix \"Dataset\"): heights smaller than widths, broad necks, V_A close to V_CH, EI narrower "
                  "than NSI and UI. Shares are fractions of the samples; `retried` is the share that needed more "
                  "than one attempt; a rejected attempt is regenerated (the paper's rule), and `sac through or around the "
                  "vessel` counts the attempts whose sac surfaced away from the ostium: a second sac region (out of "
                  "the opposite wall, onto another branch) or an aneurysm region with several ostium rings (a sac "
                  "that swallows the whole vessel).\n\n" + head + body)
    return md


def make(out, *, n: int = 200, workers: int = 2, data="out/figures_dataset", scale: float = 1.0) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sets = placement_datasets(n, workers=workers, data=data)
    write_table(sets, Path(out) / "tables")
    fig, axes = plt.subplots(1, len(GROUPS), figsize=(18 * scale, 3.9 * scale),
                             gridspec_kw={"width_ratios": [len(v) for v in GROUPS.values()]})
    k = len(PLACEMENTS)
    for ax, (title, cols) in zip(axes, GROUPS.items()):
        for j, (placement, colour) in enumerate(PLACEMENTS.items()):
            an = sets[placement][0]
            pos = [i * (k + 1) + j for i in range(len(cols))]
            ax.boxplot([an[c].dropna() for c in cols], positions=pos, widths=0.8, showfliers=False,
                       patch_artist=True, boxprops={"facecolor": colour, "alpha": 0.6},
                       medianprops={"color": "black"})
        ax.set_xticks([i * (k + 1) + (k - 1) / 2 for i in range(len(cols))], cols, rotation=45)
        ax.set_title(title)
    handles = [plt.Rectangle((0, 0), 1, 1, color=c, alpha=0.6) for c in PLACEMENTS.values()]
    fig.legend(handles, [f'placement="{p}"' + (" (default, the paper)" if p == "paper" else "")
                         for p in PLACEMENTS], loc="upper right", ncol=2)
    na = {p: len(s[0]) for p, s in sets.items()}
    fig.suptitle(f"SynVA-P1 morphology over generated aneurysms ({na['paper']} and {na['neck']})", x=0.3)
    fig.tight_layout(rect=(0, 0, 1, 0.93))
    path = Path(out) / ("morphology_boxplot.png" if scale == 1.0 else f"morphology_boxplot_x{scale:g}.png")
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


if __name__ == "__main__":
    a = parse(__doc__.splitlines()[0], n=(int, 200, "dataset size"), workers=(int, 2, "worker processes"),
              data=(str, "out/figures_dataset", "dataset folder"))
    print(make(a.out, n=a.n, workers=a.workers, data=a.data, scale=a.scale))
