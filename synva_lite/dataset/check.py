"""``synva validate DIR``: every sample of a dataset folder checked for format and content."""

from __future__ import annotations

from pathlib import Path

from ..errors import SynVAError, SynVAInputError
from .index import read_record
from .writer import record_is_complete, sample_id


def validate_dataset(root, *, progress: bool = True, deep: bool = True) -> dict:
    """Check a dataset folder; returns a report ``{"ok", "checked", "problems": [{id, problem}]}``.

    For every index ``0 .. n-1`` of the card: a record must exist; an ok sample's files must hash
    to the recorded SHA-256 values, load as a sample (format) and, with ``deep``, pass
    ``SynVASample.validate()``. Stray folders (a crash mid-write) and a stale index are reported
    too. A rerun of ``synva generate`` with the same settings redoes every index reported here.

    Parameters
    ----------
    root : str or Path
    progress : bool
    deep : bool
        Also run ``SynVASample.validate()`` on every ok sample.

    Returns
    -------
    dict
        ``{"ok", "checked", "problems": [{id, problem}]}``.
    """
    from tqdm.auto import tqdm

    from ..sample import load_sample

    root = Path(root)
    card = read_record(root / "dataset.json")
    if card is None:
        raise SynVAInputError(f"root: {root} has no readable dataset.json (not a dataset folder)")
    n = int(card.get("n", 0))
    problems = []
    ok = failed = 0
    for i in tqdm(range(n), desc="validate", unit="sample", disable=not progress):
        sid = sample_id(i)
        rec = read_record(root / "records" / f"{sid}.json")
        if rec is None:
            problems.append({"id": sid, "problem": "no record (never generated, or interrupted)"})
            continue
        if rec.get("status") == "failed":
            failed += 1
            continue
        if not record_is_complete(root, rec, verify="hash"):
            problems.append({"id": sid, "problem": "files missing or changed since generation (SHA-256)"})
            continue
        try:
            s = load_sample(root / "samples" / sid)
        except SynVAError as exc:
            problems.append({"id": sid, "problem": f"format: {exc}"})
            continue
        if deep:
            rep = s.validate()
            if not rep["ok"]:
                problems.append({"id": sid, "problem": "content: " + "; ".join(rep["problems"])})
                continue
        ok += 1
    sdir = root / "samples"
    if sdir.is_dir():
        for p in sorted(sdir.iterdir()):
            if p.name.startswith("."):
                problems.append({"id": p.name, "problem": "stray temporary folder (interrupted write)"})
    idx = root / "index.parquet"
    if not idx.is_file():
        problems.append({"id": None, "problem": "no index.parquet"})
    else:
        import pandas as pd

        if len(pd.read_parquet(idx, columns=["id"])) != ok + failed + sum(
                p["problem"].startswith(("files", "format", "content")) for p in problems):
            problems.append({"id": None, "problem": "index.parquet is stale (rerun synva generate to rebuild it)"})
    return {"ok": not problems, "n": n, "checked_ok": ok, "failed_generation": failed, "problems": problems}


__all__ = ["validate_dataset"]
