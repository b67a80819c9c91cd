"""Reading dataset folders: the index, the ok sample folders of a dataset or of converted real cases,
and the deterministic train/test split."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .._rng import check_seed
from ..errors import SynVAInputError, check_int, check_range
from ..io import json_bytes, write_bytes_atomic


def read_index(root):
    """The dataset's ``index.parquet``.

    Parameters
    ----------
    root : path
        A dataset folder.

    Returns
    -------
    pandas.DataFrame
    """
    import pandas as pd

    p = Path(root) / "index.parquet"
    if not p.is_file():
        raise SynVAInputError(f"root: {root} has no index.parquet (not a dataset folder, or never finished)")
    return pd.read_parquet(p)


def sample_folders(root) -> dict:
    """The ok sample folders of a dataset or of converted real cases.

    Parameters
    ----------
    root : path
        A dataset folder (``index.parquet``) or a converted real dataset (the
        ``index_<name>.parquet`` files of ``synva convert``).

    Returns
    -------
    dict
        ``{id: folder}``, sorted by id.
    """
    import pandas as pd

    root = Path(root)
    if (root / "index.parquet").is_file():
        df = pd.read_parquet(root / "index.parquet")
        return {i: root / "samples" / i for i in sorted(df.loc[df.status == "ok", "id"])}
    idx = sorted(root.glob("index_*.parquet"))
    if not idx:
        raise SynVAInputError(f"root: {root} has neither index.parquet (a dataset) nor index_<name>.parquet "
                              "(a converted real dataset)")
    out = {}
    for p in idx:
        df = pd.read_parquet(p)
        for rel in df.loc[df.status == "ok", "sample"]:
            out[Path(rel).name] = root / rel
    return dict(sorted(out.items()))


def split(root_or_index, *, test: int | float = 0.2, seed: int = 0, write: bool = True) -> dict:
    """A deterministic train/test split of the ok samples (the paper holds out 10,000 of 50,000).

    The permutation depends only on ``seed`` and the set of sample ids, so the same dataset always
    splits the same way.

    Parameters
    ----------
    root_or_index : path or pandas.DataFrame
        A dataset folder, or its index.
    test : int or float
        A count (int) or a fraction (float in (0, 1)) of the ok samples.
    seed : int
    write : bool
        Save the split as ``split.json`` in the dataset folder.

    Returns
    -------
    dict
        ``{"seed", "train": ids, "test": ids}``, both sorted.
    """
    import pandas as pd

    if isinstance(root_or_index, pd.DataFrame):
        df, root = root_or_index, None
    else:
        root = Path(root_or_index)
        df = read_index(root)
    ids = sorted(df.loc[df.status == "ok", "id"].tolist())
    if isinstance(test, float) and not isinstance(test, bool):
        check_range("test", test, 0.0, 1.0, lo_open=True, hi_open=True)
        n_test = int(round(test * len(ids)))
    else:
        n_test = check_int("test", test, lo=0)
        if n_test > len(ids):
            raise SynVAInputError(f"test must be at most the {len(ids)} ok samples, got {n_test}")
    perm = np.random.default_rng(np.random.SeedSequence(entropy=check_seed(seed), spawn_key=(0x5E1,))).permutation(len(ids))
    test_ids = sorted(ids[i] for i in perm[:n_test])
    tset = set(test_ids)
    out = {"seed": int(seed), "train": [i for i in ids if i not in tset], "test": test_ids}
    if write and root is not None:
        write_bytes_atomic(root / "split.json", json_bytes(out))
    return out


__all__ = ["read_index", "sample_folders", "split"]
