"""Optional heavy dependencies, imported on first use with an error that says how to install them."""

from __future__ import annotations

import importlib

_EXTRAS = {
    "torch": "learn",
    "pytetwild": "cfd",
    "dask": "dask",
    "distributed": "dask",
    "matplotlib": "notebooks",
    "trame": "web",
    "trame_pyvista": "web",
    "trame_vuetify": "web",
}


def require(module: str):
    """Import ``module`` or raise an :class:`ImportError` naming the ``pip install`` that fixes it."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        extra = _EXTRAS.get(module.split(".")[0], "all")
        hint = 'pip install torch==2.13.0 && pip install "synva_lite[learn]"' if extra == "learn" else (
            f'pip install "synva_lite[{extra}]"')
        raise ImportError(f"{module} is needed for this feature but is not installed; fix it with: {hint}") from exc
