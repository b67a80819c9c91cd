"""The aneurysm-generator protocol: what :func:`synva_lite.editing.add_aneurysm` calls to grow a sac.

A generator is called as ``generator(ostium, rng, vessel=...)`` and returns an open sac surface
``(vertices, faces)`` in the mesh's coordinates whose boundary lies (near) the ostium contour.
``needs_vessel`` says whether it conditions on the vessel around the opening: then ``vessel`` is
the opened vessel (:class:`OpenedVessel`), otherwise None. SynVA-A1
(:class:`synva_lite.a1.model.A1Generator`) and SynVA-A2 (:class:`synva_lite.a2.model.A2Generator`)
implement it; a plain function ``fn(ostium, rng) -> (vertices, faces)`` is adapted by
:func:`as_aneurysm_generator`. SynVA-P1's procedural sac is the string ``"p1"`` instead, since it
opens the vessel itself where its sac enters it.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

from ..errors import SynVAInputError


class OpenedVessel(NamedTuple):
    """The vessel opened at the ostium: what a generator with ``needs_vessel`` is given.

    Attributes
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    loop : (k,) int
        The opening's boundary loop (vertex ids, in order).
    """

    vertices: np.ndarray
    faces: np.ndarray
    loop: np.ndarray


@runtime_checkable
class AneurysmGenerator(Protocol):
    """Anything :func:`~synva_lite.editing.add_aneurysm` can grow a sac with (see the module text).

    Parameters
    ----------
    *args, **kwargs
        Not used: a protocol is not instantiated; any object with ``needs_vessel`` and this
        ``__call__`` satisfies it (``isinstance`` checks both).
    """

    needs_vessel: bool

    def __call__(self, ostium, rng: np.random.Generator, *, vessel: OpenedVessel | None = None):
        ...


class FunctionGenerator:
    """A plain function ``fn(ostium, rng) -> (vertices, faces)`` as an :class:`AneurysmGenerator`.

    Parameters
    ----------
    fn : callable
    """

    needs_vessel = False

    def __init__(self, fn):
        self.fn = fn
        self.__name__ = getattr(fn, "__name__", "callable")

    def __call__(self, ostium, rng, *, vessel=None):
        return self.fn(ostium, rng)


def as_aneurysm_generator(obj) -> AneurysmGenerator:
    """``obj`` as an :class:`AneurysmGenerator`: itself if it is one, a plain callable wrapped.

    Parameters
    ----------
    obj : AneurysmGenerator or callable

    Returns
    -------
    AneurysmGenerator
    """
    if isinstance(obj, AneurysmGenerator):
        return obj
    if callable(obj) and not isinstance(obj, (str, bytes)):
        return FunctionGenerator(obj)
    raise SynVAInputError(f"sac must be 'p1', an AneurysmGenerator (A1Generator, A2Generator) or a "
                          f"callable(ostium, rng) -> (vertices, faces), got {obj!r}")


__all__ = ["AneurysmGenerator", "OpenedVessel", "FunctionGenerator", "as_aneurysm_generator"]
