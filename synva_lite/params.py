"""Helpers shared by the frozen parameter dataclasses: dict round trips and dotted overrides."""

from __future__ import annotations

import dataclasses
from typing import Any

from .errors import SynVAInputError


def to_dict(params) -> dict:
    """Nested plain-dict form of a parameter dataclass (tuples become lists).

    Parameters
    ----------
    params : dataclass instance

    Returns
    -------
    dict
    """
    out = {}
    for f in dataclasses.fields(params):
        v = getattr(params, f.name)
        if dataclasses.is_dataclass(v):
            out[f.name] = to_dict(v)
        elif isinstance(v, tuple):
            out[f.name] = list(v)
        else:
            out[f.name] = v
    return out


def from_dict(cls, data: dict):
    """Build ``cls`` (a parameter dataclass) from a (possibly partial) nested dict; unknown keys raise
    a clear error.

    Parameters
    ----------
    data : dict

    Returns
    -------
    An instance of ``cls``.
    """
    if not isinstance(data, dict):
        raise SynVAInputError(f"parameters for {cls.__name__} must be a dict, got {type(data).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        if key not in fields:
            raise SynVAInputError(
                f"unknown parameter {key!r} for {cls.__name__}; allowed: {sorted(fields)}")
        default = getattr(cls(), key)
        if dataclasses.is_dataclass(default):
            kwargs[key] = from_dict(type(default), value)
        elif isinstance(default, tuple) and isinstance(value, list):
            kwargs[key] = tuple(value)
        else:
            kwargs[key] = value
    return cls(**kwargs)


def override(params, **changes):
    """Return a copy of ``params`` with dotted-path fields replaced.

    Parameters
    ----------
    params : dataclass instance
    **changes
        ``"a.b.c": value`` pairs.

    Returns
    -------
    A new instance of the same class.

    Examples
    --------
    >>> from synva_lite.procedural.vessel import VesselParams
    >>> p = override(VesselParams(), **{"noise.iterations": 0, "centerlines.d0": (3.0, 3.0)})
    >>> p.noise.iterations
    0
    """
    for path, value in changes.items():
        head, _, rest = path.partition(".")
        names = {f.name for f in dataclasses.fields(params)}
        if head not in names:
            raise SynVAInputError(
                f"unknown parameter {path!r} for {type(params).__name__}; allowed: {sorted(names)}")
        if rest:
            value = override(getattr(params, head), **{rest: value})
        params = dataclasses.replace(params, **{head: value})
    return params


__all__ = ["to_dict", "from_dict", "override"]
