"""Old import paths of modules that moved, kept working with a ``DeprecationWarning``.

``import synva_lite.shapes`` or ``from synva_lite.trees.extract import from_mesh`` still work: a finder
at the end of :data:`sys.meta_path` (asked only after the real module was not found) hands out a
module that forwards every attribute to the module's new home.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys
import types
import warnings

#: old module path -> where it lives now
MOVED = {
    "synva_lite.shapes": "synva_lite.geometry.analytic_sacs",
    "synva_lite.explore": "synva_lite.procedural.sweeps",
    "synva_lite.sac_eval": "synva_lite.evaluation.sacs",
    "synva_lite.gui": "synva_lite.editing.gui",
    "synva_lite.web": "synva_lite.editing.web",
    "synva_lite.trees.tree": "synva_lite.trees.representation.tree",
    "synva_lite.trees.rings": "synva_lite.trees.representation.rings",
    "synva_lite.trees.frames": "synva_lite.trees.representation.frames",
    "synva_lite.trees.features": "synva_lite.trees.representation.features",
    "synva_lite.trees.build": "synva_lite.trees.extraction.build",
    "synva_lite.trees.extract": "synva_lite.trees.extraction.extract",
    "synva_lite.trees.junctions": "synva_lite.trees.extraction.junctions",
    "synva_lite.trees.network": "synva_lite.trees.extraction.network",
    "synva_lite.trees.pieces": "synva_lite.trees.extraction.pieces",
    "synva_lite.trees.sections": "synva_lite.trees.extraction.sections",
    "synva_lite.trees.tubes": "synva_lite.trees.extraction.tubes",
    "synva_lite.trees.mesh": "synva_lite.trees.reconstruction.mesh",
}


class _Forward(types.ModuleType):
    def __getattr__(self, name):
        return getattr(importlib.import_module(MOVED[self.__name__]), name)

    def __dir__(self):
        return dir(importlib.import_module(MOVED[self.__name__]))


class MovedModuleFinder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Finds the old paths in :data:`MOVED`; the module it returns forwards to the new one."""

    def find_spec(self, fullname, path=None, target=None):
        return importlib.util.spec_from_loader(fullname, self) if fullname in MOVED else None

    def create_module(self, spec):
        return _Forward(spec.name)

    def exec_module(self, module):
        new = MOVED[module.__name__]
        warnings.warn(f"{module.__name__} moved to {new}; import it from there (the old path will be "
                      "removed in a later release)", DeprecationWarning, stacklevel=2)
        module.__doc__ = f"Moved to :mod:`{new}`."
        module.__all__ = list(getattr(importlib.import_module(new), "__all__", []))


def install() -> None:
    """Put the finder at the end of :data:`sys.meta_path` (once)."""
    if not any(isinstance(f, MovedModuleFinder) for f in sys.meta_path):
        sys.meta_path.append(MovedModuleFinder())


def renamed_fields(mapping: dict):
    """Class decorator: attributes and constructor keywords renamed ``old -> new`` keep working under
    their old names with a ``DeprecationWarning`` (a read-only property, and a keyword mapped on)."""

    def deco(cls):
        init = cls.__init__

        def __init__(self, *args, **kwargs):
            for old, new in mapping.items():
                if old in kwargs:
                    if new in kwargs:
                        raise TypeError(f"{cls.__name__}: give {new}, not both {old} and {new}")
                    warnings.warn(f"{cls.__name__}({old}=...) is now {new}=", DeprecationWarning, stacklevel=2)
                    kwargs[new] = kwargs.pop(old)
            init(self, *args, **kwargs)

        __init__.__doc__, __init__.__wrapped__ = init.__doc__, init
        cls.__init__ = __init__
        for old, new in mapping.items():
            def getter(self, _old=old, _new=new):
                warnings.warn(f"{type(self).__name__}.{_old} is now .{_new}", DeprecationWarning, stacklevel=2)
                return getattr(self, _new)
            setattr(cls, old, property(getter, doc=f"Deprecated name of :attr:`{new}`."))
        return cls

    return deco
