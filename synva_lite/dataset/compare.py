"""What a dataset's source changes: its morphology and strategy/bleb shares beside a P1 dataset's.

:func:`compare` reads the two index tables (``index.parquet``) and writes, into the dataset folder,
``comparison.md`` (per parameter the quartiles of both, in physical units; the strategy and bleb
shares with their Wilson intervals) and ``comparison.png`` (side-by-side boxplots of the 18
parameters). :func:`reference_p1` makes the P1 dataset of the same size and seed to compare with.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..io import atomic_path, write_bytes_atomic
from ..morphology import PARAMETERS
from .index import wilson_interval


def _aneurysms(root: Path):
    from .folders import read_index  # a clear error for a folder without an index

    df = read_index(root)
    return df[(df.status == "ok") & ~df.healthy.astype(bool)]


def summary(root) -> dict:
    """Quartiles of every parameter and the strategy/bleb shares of a dataset's aneurysm samples.

    Parameters
    ----------
    root : path
        A dataset folder.

    Returns
    -------
    dict
        ``n``; ``quartiles``: parameter -> (q25, median, q75) in physical units; ``shares``:
        ``bifurcation`` and ``bleb`` -> (share, low, high), the 95 % Wilson interval.
    """
    return _summary_of(_aneurysms(Path(root)))


def _summary_of(an) -> dict:
    n = len(an)
    q = {k: tuple(float(x) for x in np.nanpercentile(an[k].to_numpy(float), [25, 50, 75])) if n else (np.nan,) * 3
         for k in PARAMETERS}
    shares = {}
    for name, hits in (("bifurcation", int((an.strategy == "bifurcation").sum())), ("bleb", int(an.bleb.sum()))):
        shares[name] = (hits / n if n else float("nan"), *wilson_interval(hits, n))
    return {"n": n, "quartiles": q, "shares": shares}


def reference_p1(root, *, workers: int = 1, progress: bool = False) -> Path:
    """The P1 dataset with a dataset's size, seed and parameters, in ``<root>/p1_reference`` (resumable).

    Parameters
    ----------
    root : path
        A dataset folder (its card gives n, the seed and the parameters).
    workers : int
    progress : bool

    Returns
    -------
    Path
    """
    import json

    from ..params import from_dict
    from ..procedural.assemble import SampleParams
    from .writer import generate

    root = Path(root)
    card = json.loads((root / "dataset.json").read_text())
    ref = root / "p1_reference"
    generate(ref, int(card["n"]), seed=int(card["config"]["seed"]), workers=workers, progress=progress,
             params=from_dict(SampleParams, card["config"]["params"]))
    return ref


def compare(root, reference, *, picture: bool = True) -> dict:
    """Write ``comparison.md`` (and ``comparison.png``) into ``root``: its morphology and shares
    beside ``reference``'s.

    Parameters
    ----------
    root : path
        The dataset folder (another source or sac generator).
    reference : path
        A dataset folder to compare with (a P1 dataset of the same size: :func:`reference_p1`).
    picture : bool
        Also draw the boxplots.

    Returns
    -------
    dict
        ``this`` and ``reference`` (:func:`summary` of each) and ``paths``.
    """
    import json

    root, reference = Path(root), Path(reference)
    da, db = _aneurysms(root), _aneurysms(reference)  # each index read once
    a, b = _summary_of(da), _summary_of(db)
    name = lambda r: json.loads((r / "dataset.json").read_text())["config"]["generator"]  # noqa: E731
    na, nb = name(root), name(reference)
    lines = [f"# {na} against {nb}", "",
             f"{a['n']} aneurysm samples of `{root.name}` against {b['n']} of `{reference.name}`; quartiles "
             "(25 %, median, 75 %) in physical units.", "",
             f"| parameter | {na} | {nb} |", "|---|---|---|"]
    fmt = lambda q: " / ".join(f"{x:.3g}" for x in q)  # noqa: E731
    for k in PARAMETERS:
        lines.append(f"| {k} | {fmt(a['quartiles'][k])} | {fmt(b['quartiles'][k])} |")
    lines += ["", "| share (95 % Wilson interval) | " + na + " | " + nb + " |", "|---|---|---|"]
    pct = lambda s: f"{100 * s[0]:.1f} % ({100 * s[1]:.1f} to {100 * s[2]:.1f})"  # noqa: E731
    for k, label in (("bifurcation", "bifurcation strategy"), ("bleb", "bleb")):
        lines.append(f"| {label} | {pct(a['shares'][k])} | {pct(b['shares'][k])} |")
    md = write_bytes_atomic(root / "comparison.md", ("\n".join(lines) + "\n").encode())
    paths = {"markdown": md}
    if picture:
        paths["picture"] = _boxplots(root, da, db, na, nb)
    return {"this": a, "reference": b, "paths": paths}


def _boxplots(root: Path, da, db, na: str, nb: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = list(PARAMETERS)
    fig, axes = plt.subplots(3, 6, figsize=(13, 6.5))
    for ax, k in zip(axes.ravel(), keys):
        data = [d[k].dropna().to_numpy(float) for d in (da, db)]
        ax.boxplot(data, widths=0.6)
        ax.set_xticks([1, 2], ["this", "P1" if "P1" in nb else "ref"], fontsize=8)
        ax.set_title(k, fontsize=9)
        ax.tick_params(labelsize=7)
    fig.suptitle(f"{na} (this) against {nb}", fontsize=10)
    fig.tight_layout()
    out = root / "comparison.png"
    with atomic_path(out, keep_suffix=True) as tmp:
        fig.savefig(tmp, dpi=80)
    plt.close(fig)
    return out


__all__ = ["summary", "compare", "reference_p1"]
