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
            if not dataclasses.is_dataclass(getattr(params, head)):
                raise SynVAInputError(f"unknown parameter {path!r} for {type(params).__name__}: {head!r} has no fields")
            value = override(getattr(params, head), **{rest: value})
        else:
            value = _checked_value(params, head, value)
        params = dataclasses.replace(params, **{head: value})
    return params


def _checked_value(params, name: str, value):
    """``value`` for field ``name`` of ``params``, refused unless it has the current value's kind."""
    import numbers

    current = getattr(params, name)
    where = f"{type(params).__name__}.{name}"
    if isinstance(current, bool):
        ok = isinstance(value, bool)
        kind = "a bool"
    elif isinstance(current, numbers.Real):
        ok = isinstance(value, numbers.Real) and not isinstance(value, bool)
        kind = "a number"
    elif isinstance(current, str):
        ok = isinstance(value, str)
        kind = "a string"
    elif isinstance(current, tuple):
        numeric = all(isinstance(x, numbers.Real) for x in current)
        ok = hasattr(value, "__len__") and not isinstance(value, (str, bytes, dict)) and (not numeric or all(
            isinstance(x, numbers.Real) and not isinstance(x, bool) for x in value))
        value = tuple(value) if ok else value
        kind = f"a sequence like {current!r}"
    elif dataclasses.is_dataclass(current):
        ok = isinstance(value, type(current))
        kind = f"a {type(current).__name__}"
    else:
        return value  # None or another kind: the dataclass's own checks decide
    if not ok:
        raise SynVAInputError(f"{where} must be {kind}, got {value!r} ({type(value).__name__})")
    return value


__all__ = ["to_dict", "from_dict", "override"]
