"""The synva_lite error family.

``SynVAInputError`` subclasses :class:`ValueError` (bad input: the message names the
argument, what came and what is allowed); ``SynVAGenerationError`` subclasses
:class:`RuntimeError` (a generation that failed after its retries); ``SynVAFormatError``
is raised when a sample folder on disk is missing a file or is damaged.
"""

from __future__ import annotations


class SynVAError(Exception):
    """Base class of every error synva_lite raises on purpose."""


class SynVAInputError(SynVAError, ValueError):
    """Bad input: a parameter or array that is not what the function accepts."""


class SynVAGenerationError(SynVAError, RuntimeError):
    """A procedural generation that failed after all of its retries."""


class TreeExtractionError(SynVAError, RuntimeError):
    """A vessel surface that could not be converted into a spline tree (the message says why)."""


class SynVAFormatError(SynVAError, ValueError):
    """A sample folder (or file in it) that is missing or damaged."""


def check_range(name: str, value, lo=None, hi=None, *, lo_open=False, hi_open=False):
    """Raise :class:`SynVAInputError` unless ``lo <= value <= hi`` (bounds optional/open).

    Parameters
    ----------
    name : str
        The argument's name, for the message.
    value : float
    lo, hi : float, optional
    lo_open, hi_open : bool
        Exclude the bound itself.

    Returns
    -------
    float or array
        ``value``, unchanged.
    """
    import numpy as np

    v = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(v)):
        raise SynVAInputError(f"{name} must be finite, got {value!r}")
    bad = False
    if lo is not None:
        bad |= bool(np.any(v <= lo) if lo_open else np.any(v < lo))
    if hi is not None:
        bad |= bool(np.any(v >= hi) if hi_open else np.any(v > hi))
    if bad:
        lb = "(" if lo_open else "["
        hb = ")" if hi_open else "]"
        lo_s = "-inf" if lo is None else f"{lo:g}"
        hi_s = "inf" if hi is None else f"{hi:g}"
        raise SynVAInputError(f"{name} must lie in {lb}{lo_s}, {hi_s}{hb}, got {value!r}")
    return value


def check_int(name: str, value, lo=None, hi=None):
    """Raise :class:`SynVAInputError` unless ``value`` is an integer within ``[lo, hi]``.

    Parameters
    ----------
    name : str
    value : int
    lo, hi : int, optional

    Returns
    -------
    int
    """
    ok = isinstance(value, (int,)) or (hasattr(value, "is_integer") and float(value).is_integer())
    if isinstance(value, bool) or not ok or (lo is not None and value < lo) or (hi is not None and value > hi):
        lo_s = "-inf" if lo is None else str(lo)
        hi_s = "inf" if hi is None else str(hi)
        raise SynVAInputError(f"{name} must be an integer in [{lo_s}, {hi_s}], got {value!r}")
    return int(value)


def check_interval(name: str, interval, lo=None, hi=None, *, lo_open=False, hi_open=False):
    """Validate a ``(low, high)`` sampling interval whose ends lie within the given bounds.

    Parameters
    ----------
    name : str
    interval : (2,) float
    lo, hi : float, optional
    lo_open, hi_open : bool

    Returns
    -------
    tuple of float
    """
    try:
        a, b = (float(x) for x in interval)
    except (TypeError, ValueError):
        raise SynVAInputError(f"{name} must be a (low, high) pair of numbers, got {interval!r}") from None
    if a > b:
        raise SynVAInputError(f"{name} must have low <= high, got {interval!r}")
    check_range(name, (a, b), lo, hi, lo_open=lo_open, hi_open=hi_open)
    return (a, b)


__all__ = ["SynVAError", "SynVAInputError", "SynVAGenerationError", "SynVAFormatError", "TreeExtractionError", "check_range",
           "check_int", "check_interval"]
