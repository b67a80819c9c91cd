"""Seeded random streams: one :class:`numpy.random.SeedSequence` per sample, a child per stage.

The stream for a stage depends only on ``(seed, stage, attempt)``, so changing the parameters
of one stage (say, the bleb) never changes what another stage (say, the vessel) draws. This is
what the paper's parameter-space explorations rely on.
"""

from __future__ import annotations

import numpy as np

from .errors import SynVAInputError

#: Fixed stage identifiers: never renumber, or old seeds produce different samples.
STAGES = {
    "centerlines": 1,
    "vessel_noise": 2,
    "ostium": 3,
    "aneurysm": 4,
    "bleb": 5,
    "assemble": 6,
    "sample": 7,
    "tree": 8,
    "source": 9,
}


def check_seed(seed, *, name: str = "seed", allowed: str = "a non-negative integer") -> int:
    """``seed`` as an int, refused (naming ``name`` and what is ``allowed``) unless an integer >= 0."""
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise SynVAInputError(f"{name} must be {allowed}, got {seed!r}")
    return int(seed)


def as_generator(rng, *, name: str = "rng") -> np.random.Generator:
    """``rng`` as a :class:`numpy.random.Generator`: a generator is returned as it is (its stream goes
    on), a non-negative integer seeds a new one. Anything else, ``None`` included (fresh OS entropy
    would make the result irreproducible), is refused with a message naming ``name``."""
    if isinstance(rng, np.random.Generator):
        return rng
    if isinstance(rng, np.random.SeedSequence):
        return np.random.default_rng(rng)
    return np.random.default_rng(check_seed(rng, name=name,
                                            allowed="a non-negative integer seed or a numpy.random.Generator"))


def stage_rng(seed: int, stage: str, *, attempt: int = 0, sub: int = 0) -> np.random.Generator:
    """Return the generator of one stage (and retry attempt, and sub-stream) of one sample.

    Parameters
    ----------
    seed : int
        The sample seed (non-negative).
    stage : str
        One of :data:`STAGES`.
    attempt : int, optional
        Retry number; attempt 0 is the first try.
    sub : int, optional
        Sub-stream within the stage (for example one per vessel branch).
    """
    if stage not in STAGES:
        raise SynVAInputError(f"stage must be one of {sorted(STAGES)}, got {stage!r}")
    ss = np.random.SeedSequence(entropy=check_seed(seed), spawn_key=(STAGES[stage], int(attempt), int(sub)))
    return np.random.default_rng(ss)


def derive_seed(seed: int, index: int) -> int:
    """Derive the seed of sample ``index`` of a dataset whose master seed is ``seed``.

    Uses ``SeedSequence(seed).spawn``-style derivation (the spawn key is the index), so a
    sample's seed does not depend on the worker count or the order of completion.
    """
    ss = np.random.SeedSequence(entropy=check_seed(seed), spawn_key=(int(index),))
    return int(ss.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1))
