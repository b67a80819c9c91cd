"""Datasets of SynVA samples: generation (pool or Dask, resumable), validation, splits, consumers.

- :func:`generate` -- make or resume a dataset folder (``synva generate``);
- :func:`validate_dataset` -- check every sample (``synva validate``);
- :func:`split` -- a deterministic train/test split; :func:`read_index` -- ``index.parquet``;
- :class:`SynVADataset` -- a torch Dataset (needs the ``[learn]`` extra);
- :func:`export_pointcept` -- the layout Pointcept reads (``synva export pointcept``);
- :func:`compare` -- a dataset's morphology and shares beside a P1 dataset's (``synva compare``);
  :mod:`~synva_lite.dataset.sources` -- the vessel sources and sac generators of ``generate``.
"""

from .check import validate_dataset
from .compare import compare, reference_p1
from .pointcept import export_pointcept
from .folders import read_index, sample_folders, split
from .index import read_records, write_index
from .writer import content_digest, generate, sample_plan


def __getattr__(name):  # torch is optional and heavy: import it only when asked for
    if name in ("SynVADataset", "collate"):
        from . import torch_dataset

        return getattr(torch_dataset, name)
    raise AttributeError(f"module 'synva_lite.dataset' has no attribute {name!r}")


__all__ = ["generate", "validate_dataset", "compare", "reference_p1", "split", "read_index", "read_records", "sample_plan", "write_index", "content_digest",
           "SynVADataset", "collate", "export_pointcept", "sample_folders"]
