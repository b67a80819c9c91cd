"""Torch's thread count and global random state, set only for the duration of a ``with`` block.

Every training loop and every sampler that draws from torch's global generator runs inside
:func:`torch_state`, so calling one never changes the thread count or the random state the caller
sees afterwards (a notebook that trains A1 and then draws with torch gets the same draws as one
that does not train).
"""

from __future__ import annotations

import numbers
from contextlib import contextmanager

from ._optional import require
from .errors import SynVAInputError


@contextmanager
def torch_state(*, threads: int | None = None, seed: int | None = None):
    """Run the block with ``threads`` intra-op threads and torch's generator seeded with ``seed``.

    The global random state (CPU) and the thread count are restored on exit, also when the block
    raises.

    Parameters
    ----------
    threads : int, optional
        ``torch.set_num_threads`` inside the block; None leaves the count as it is.
    seed : int, optional
        ``torch.manual_seed`` inside the block; None keeps the current state (forked, so draws in
        the block still do not advance the caller's generator).

    Yields
    ------
    None
    """
    torch = require("torch")
    if threads is not None and (isinstance(threads, bool) or not isinstance(threads, numbers.Integral) or threads < 1):
        raise SynVAInputError(f"threads must be a positive int, got {threads!r}")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0):
        raise SynVAInputError(f"seed must be a non-negative int, got {seed!r}")
    before = torch.get_num_threads()
    with torch.random.fork_rng(devices=[]):
        if seed is not None:
            torch.manual_seed(int(seed))
        if threads is not None and threads != before:
            torch.set_num_threads(int(threads))
        try:
            yield
        finally:
            if torch.get_num_threads() != before:
                torch.set_num_threads(before)


__all__ = ["torch_state"]
