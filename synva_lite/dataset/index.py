"""The index and the card of a dataset folder, rebuilt from its per-sample records.

``records/<id>.json`` holds one finished index's row (and for an ok sample the SHA-256 of each of
its files); :func:`write_index` turns all of them into ``index.parquet`` (one row per index, the
columns :data:`INDEX_COLUMNS` and the morphological parameters) and ``dataset.json`` (the card:
configuration, counts, the failure rate with its Wilson interval, a morphology summary).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from ..version import __version__
from ..io import json_bytes, write_bytes_atomic
from ..morphology import PARAMETERS


INDEX_COLUMNS = ("id", "index", "seed", "status", "healthy", "strategy", "bleb", "attempts", "n_vertices",
                 "error", "seconds")


def read_record(path: Path):
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None


def read_records(root) -> list:
    """Every readable ``records/<id>.json`` of a dataset folder.

    Parameters
    ----------
    root : str or Path

    Returns
    -------
    list of dict
        Sorted by index; unreadable (half-written) records are skipped.
    """
    root = Path(root)
    recs = [read_record(p) for p in sorted((root / "records").glob("sample_*.json"))]
    return sorted((r for r in recs if r is not None), key=lambda r: r["index"])


def records_frame(records):
    """The index table of a list of records: one row per record, the index columns then the parameters.

    Parameters
    ----------
    records : list of dict
        From :func:`read_records`.

    Returns
    -------
    pandas.DataFrame
        Columns :data:`INDEX_COLUMNS` and the morphological parameters (NaN for a failed or healthy
        sample), with fixed dtypes so that an empty and a full index read back alike.
    """
    import pandas as pd

    rows = []
    for r in records:
        row = {k: r.get(k) for k in INDEX_COLUMNS}
        m = r.get("morphology") or {}
        row.update({k: float(m[k]) if k in m else np.nan for k in PARAMETERS})
        rows.append(row)
    df = pd.DataFrame(rows, columns=list(INDEX_COLUMNS) + list(PARAMETERS))
    return df.astype({"index": "int64", "seed": "uint64", "attempts": "int64", "n_vertices": "int64",
                      "healthy": "bool", "bleb": "bool", "seconds": "float64"})


def wilson_interval(k: int, n: int, *, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval for a binomial share ``k / n``.

    Parameters
    ----------
    k, n : int
        Successes and trials.
    z : float
        Normal quantile (1.96: 95 %).

    Returns
    -------
    (lo, hi) : floats
        ``(0, 1)`` when ``n`` is 0.
    """
    if n <= 0:
        return 0.0, 1.0
    p = k / n
    den = 1.0 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return float(max(0.0, mid - half)), float(min(1.0, mid + half))


def _sac_elsewhere(problem: str) -> bool:
    """Whether a rejection means the sac surfaced away from the ostium: out of the opposite wall or onto
    another branch (a second sac region), or around the whole vessel (an aneurysm region with several
    ostium rings)."""
    return "sac regions" in problem or "ostium rings (expected 1)" in problem


def _share(k: int, n: int) -> dict:
    lo, hi = wilson_interval(k, n)
    return {"count": int(k), "share": float(k / n) if n else 0.0, "ci95": [round(lo, 4), round(hi, 4)]}


def write_index(root, *, config: dict | None = None, n: int | None = None, seconds: float = 0.0) -> dict:
    """Rebuild ``index.parquet`` and ``dataset.json`` from the records of ``root``.

    Parameters
    ----------
    root : str or Path
    config : dict, optional
        The dataset's configuration (default: the one in the existing card).
    n : int, optional
        Number of indices (default: the existing card's).
    seconds : float
        Wall time of the run, recorded in the card.

    Returns
    -------
    dict
        The dataset card.
    """

    root = Path(root)
    old = read_record(root / "dataset.json") or {}
    config = config or old.get("config")
    n = int(n if n is not None else old.get("n", 0))
    df = records_frame(read_records(root))
    tmp = root / ".index.parquet.tmp"
    df.to_parquet(tmp, index=False)
    os.replace(tmp, root / "index.parquet")
    ok = df[df.status == "ok"]
    an = ok[~ok.healthy]
    summary = {}
    for k in PARAMETERS:
        x = an[k].dropna().to_numpy()
        if len(x):
            q = np.quantile(x, [0.0, 0.25, 0.5, 0.75, 1.0])
            summary[k] = {"count": int(len(x)), "mean": float(x.mean()), "std": float(x.std()),
                          "min": float(q[0]), "q25": float(q[1]), "median": float(q[2]), "q75": float(q[3]),
                          "max": float(q[4])}
    indices = set(df["index"].tolist())
    rejected = [p for r in read_records(root) for p in (r.get("rejected") or [])]
    far = sum(_sac_elsewhere(p) for p in rejected)
    card = {
        "name": "SynVA-P1 dataset",
        "synva_lite_version": __version__,
        "config": config,
        "n": n,
        "complete": all(i in indices for i in range(n)),
        "counts": {"indices": int(len(df)), "ok": int(len(ok)), "failed": int((df.status == "failed").sum()),
                   "aneurysm": int(len(an)), "healthy": int(ok.healthy.sum()),
                   "bifurcation": int((an.strategy == "bifurcation").sum()),
                   "curvature": int((an.strategy == "curvature").sum()), "bleb": int(an.bleb.sum())},
        "failure_rate": float((df.status == "failed").mean()) if len(df) else 0.0,
        "retries": {"samples_retried": int((an.attempts > 1).sum()),
                    "retry_rate": float((an.attempts > 1).mean()) if len(an) else 0.0,
                    "mean_attempts": float(an.attempts.mean()) if len(an) else 0.0,
                    "rejected_attempts": len(rejected),
                    "rejected_sac_through_or_around_vessel": int(far),
                    "rejected_other": int(len(rejected) - far)},
        "realised": {"note": "shares among the aneurysm samples with Wilson 95 % intervals; the paper draws "
                             "both strategies with probability 0.5 and a bleb with probability 0.3",
                     "bifurcation": _share(int((an.strategy == "bifurcation").sum()), len(an)),
                     "curvature": _share(int((an.strategy == "curvature").sum()), len(an)),
                     "bleb": _share(int(an.bleb.sum()), len(an))},
        "morphology_units": "physical (generator units, millimetre-like); normalised values in each "
                            "sample's morphology.json",
        "morphology_summary": summary,
        "files": {"index": "index.parquet", "samples": "samples/<id>/", "records": "records/<id>.json"},
        "timings_seconds": {"last_run": round(float(seconds), 3), "samples_total": round(float(df.seconds.sum()), 3)},
    }
    write_bytes_atomic(root / "dataset.json", json_bytes(card))
    return card


__all__ = ["INDEX_COLUMNS", "read_records", "records_frame", "wilson_interval", "write_index"]
