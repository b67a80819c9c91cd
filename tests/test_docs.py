"""The API reference builds with warnings as errors: a public object without a docstring, or a
docstring Sphinx/numpydoc cannot parse, fails here (the same build as ``make docs``)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_api_reference_builds_without_warnings(tmp_path):
    pytest.importorskip("sphinx")
    pytest.importorskip("numpydoc")
    r = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html",
                        "-d", str(tmp_path / "doctrees"), str(ROOT / "docs"), str(tmp_path / "html")],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    html = (tmp_path / "html" / "api" / "synva_lite.sample.html").read_text()
    assert "from_labeled_mesh" in html and "META_KEYS" in html


def _all_modules():
    import pkgutil

    import data_fetch
    import synva_lite

    for pkg in (synva_lite, data_fetch):
        yield pkg.__name__
        for m in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + "."):
            yield m.name


def _public_callables(modname):
    import importlib
    import inspect

    mod = importlib.import_module(modname)
    for name in getattr(mod, "__all__", ()):  # private modules (_optional, _rng) have none
        obj = getattr(mod, name)
        if getattr(obj, "__module__", None) != modname or not (inspect.isfunction(obj) or inspect.isclass(obj)):
            continue
        yield f"{modname}.{name}", obj
        if inspect.isclass(obj):
            for k, v in vars(obj).items():
                if not k.startswith("_") and inspect.isfunction(v):
                    yield f"{modname}.{name}.{k}", v


def test_public_api_documents_parameters_and_returns():
    """Every public function and method of synva_lite and data_fetch documents each parameter and
    what it returns (numpydoc's validator), and no public method lacks a docstring."""
    pytest.importorskip("numpydoc")
    from numpydoc.validate import validate

    missing = []
    for modname in _all_modules():
        for full, obj in _public_callables(modname):
            errors = {code: msg for code, msg in validate(full)["errors"]}
            # a dataclass documents its fields (the constructor's parameters) as Attributes
            if isinstance(obj, type) and "Attributes\n" in (obj.__doc__ or ""):
                errors.pop("PR01", None)
            missing += [f"{full}: {errors[c]}" for c in ("GL08", "PR01", "PR02", "RT01") if c in errors]
    assert not missing, "\n".join(missing)
