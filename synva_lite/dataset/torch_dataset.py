"""A :class:`torch.utils.data.Dataset` over a dataset folder (points, normals, labels)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .._optional import require
from ..errors import SynVAInputError, check_int
from ..io import ply_xyz, read_ply
from ..sample import read_point_cloud

require("torch")
import torch  # noqa: E402
from torch.utils.data import Dataset  # noqa: E402


class SynVADataset(Dataset):
    """Labeled point clouds of a SynVA dataset folder, ready for a DataLoader.

    Parameters
    ----------
    root : path
        A folder written by :func:`synva_lite.dataset.generate`.
    split : {"train", "test"}, optional
        Use the ids of ``split.json`` (see :func:`synva_lite.dataset.split`); all ok samples if omitted.
    n_points : int, optional
        Return exactly this many points per sample (vertices drawn without replacement, with
        replacement when a sample has fewer). The draw for item ``i`` comes from
        ``default_rng([seed, i, epoch])``: the same every time unless :meth:`set_epoch` changes it.
    with_mesh : bool
        Also return ``vertices`` and ``faces`` (numpy; use :func:`collate` with a DataLoader).
    with_morphology : bool
        Also return the 18 parameters (normalised units) as a float tensor, NaN for healthy samples.
    include_healthy : bool
        Keep samples without an aneurysm.
    seed : int
        Seeds the point subsets.

    Notes
    -----
    Items are dicts: ``points`` (n, 3) float32, ``normals`` (n, 3) float32, ``labels`` (n,) int64,
    ``id`` str, and the optional entries.
    """

    def __init__(self, root, *, split: str | None = None, n_points: int | None = None, with_mesh: bool = False,
                 with_morphology: bool = False, include_healthy: bool = True, seed: int = 0):
        from .folders import read_index

        self.root = Path(root)
        df = read_index(self.root)
        df = df[df.status == "ok"]
        if not include_healthy:
            df = df[~df.healthy]
        ids = sorted(df["id"].tolist())
        if split is not None:
            if split not in ("train", "test"):
                raise SynVAInputError(f"split must be 'train', 'test' or None, got {split!r}")
            sp = self.root / "split.json"
            if not sp.is_file():
                raise SynVAInputError(f"split: {sp} does not exist; make it with synva_lite.dataset.split(root)")
            keep = set(json.loads(sp.read_text())[split])
            ids = [i for i in ids if i in keep]
        self.ids = ids
        self.n_points = None if n_points is None else check_int("n_points", n_points, lo=1)
        self.with_mesh, self.with_morphology = bool(with_mesh), bool(with_morphology)
        self.seed, self.epoch = int(seed), 0

    def set_epoch(self, epoch: int):
        """Change the point subsets drawn (call once per training epoch).

        Parameters
        ----------
        epoch : int
        """
        self.epoch = check_int("epoch", epoch, lo=0)

    def __len__(self):
        return len(self.ids)

    def __getitem__(self, i):
        if not -len(self) <= i < len(self):
            raise IndexError(f"index {i} out of range for {len(self)} samples")
        i = i % len(self)
        folder = self.root / "samples" / self.ids[i]
        pts, nrm, lab = read_point_cloud(folder)
        if self.n_points is not None:
            rng = np.random.default_rng([self.seed, i, self.epoch])
            sel = rng.choice(len(pts), self.n_points, replace=len(pts) < self.n_points)
            pts, nrm, lab = pts[sel], nrm[sel], lab[sel]
        item = {"id": self.ids[i], "points": torch.from_numpy(pts.astype(np.float32)),
                "normals": torch.from_numpy(nrm.astype(np.float32)), "labels": torch.from_numpy(lab)}
        if self.with_mesh:
            m = read_ply(folder / "mesh.ply")
            item["vertices"], item["faces"] = ply_xyz(m["vertex"]), m["faces"]
        if self.with_morphology:
            from ..morphology import PARAMETERS

            morph = json.loads((folder / "morphology.json").read_text())
            item["morphology"] = torch.tensor([float(morph.get(k, np.nan)) for k in PARAMETERS], dtype=torch.float32)
        return item


def collate(items):
    """DataLoader collate: stack the tensors of equal shape, keep the rest as lists.

    Parameters
    ----------
    items : list of dict
        :class:`SynVADataset` items.

    Returns
    -------
    dict
    """
    out = {}
    for k in items[0]:
        vals = [it[k] for it in items]
        if isinstance(vals[0], torch.Tensor) and all(v.shape == vals[0].shape for v in vals):
            out[k] = torch.stack(vals)
        else:
            out[k] = vals
    return out


__all__ = ["SynVADataset", "collate"]
