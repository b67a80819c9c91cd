"""SynVA-A1 at small scale: GHD fitting and a conditional GHD-VAE whose samples plug into editing.

>>> from synva_lite.a1 import prepare_cases, train_a1, sacs_from_dataset   # doctest: +SKIP
>>> gen, hist = train_a1(prepare_cases(sacs_from_dataset("data/p1")))     # doctest: +SKIP
>>> sample = synva_lite.editing.add_aneurysm(vessel, ostium, sac=gen, rng=0)  # doctest: +SKIP
"""

from .ghd import align_sac, canonical_sac, fit_ghd, hemisphere, laplacian_basis
from .model import A1Generator, A1Params, CondGHDVAE
from .train import prepare_cases, sacs_from_dataset, train_a1

__all__ = ["align_sac", "canonical_sac", "fit_ghd", "hemisphere", "laplacian_basis", "A1Generator", "A1Params",
           "CondGHDVAE", "prepare_cases", "sacs_from_dataset", "train_a1"]
