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


# the modules a user meets first (samples, editing and its pickers, file IO, morphology, P1's
# entry points): every public function and method documents each parameter and what it returns
CORE_MODULES = ("synva_lite.sample", "synva_lite.editing", "synva_lite.gui", "synva_lite.web",
                "synva_lite.vessel_radius", "synva_lite.io", "synva_lite.morphology",
                "synva_lite.procedural.assemble", "synva_lite.procedural.vessel", "synva_lite.dataset.writer",
                "synva_lite.metrics", "synva_lite.cfd", "synva_lite.trees.tree", "synva_lite.a2.tokenizer",
                "synva_lite.a2.data", "synva_lite.a2.generate", "synva_lite.a2.model", "synva_lite.a1.model", "synva_lite.sac_eval",
                "synva_lite.render", "synva_lite.v1.generator", "synva_lite.v1.topology",
                "synva_lite.v1.flow", "synva_lite.trees.build", "synva_lite.trees.rings", "synva_lite.trees.mesh",
                "synva_lite.trees.features", "synva_lite.trees.batch", "synva_lite.trees.extract",
                "synva_lite.dataset.check", "synva_lite.dataset.pointcept", "synva_lite.dataset.torch_dataset",
                "synva_lite.segmentation.data", "synva_lite.segmentation.losses", "synva_lite.segmentation.model",
                "synva_lite.segmentation.protocol", "synva_lite.segmentation.train", "synva_lite.procedural.aneurysm",
                "synva_lite.procedural.centerlines", "synva_lite.procedural.labeling", "synva_lite.procedural.ostium",
                "synva_lite.procedural.tree", "synva_lite.geometry.topology", "synva_lite.geometry.surface",
                "synva_lite.geometry.sdf", "synva_lite.geometry.skeleton", "synva_lite.geometry.noise",
                "synva_lite.geometry.remesh", "synva_lite.geometry.meshing", "synva_lite.geometry.curvature",
                "synva_lite.geometry.tets", "synva_lite.geometry.loops", "synva_lite.geometry.caps",
                "synva_lite.geometry.sampling", "synva_lite.geometry.precision", "synva_lite.geometry.boolean",
                "synva_lite.a1.ghd", "synva_lite.checkpoint", "synva_lite.params", "synva_lite.errors", "synva_lite.shapes",
                "synva_lite.explore", "synva_lite.cli", "synva_lite.trees.sections", "synva_lite.trees.network")


def _public_callables(modname):
    import importlib
    import inspect

    mod = importlib.import_module(modname)
    for name in mod.__all__:
        obj = getattr(mod, name)
        if getattr(obj, "__module__", None) != modname or not (inspect.isfunction(obj) or inspect.isclass(obj)):
            continue
        yield f"{modname}.{name}", obj
        if inspect.isclass(obj):
            for k, v in vars(obj).items():
                if not k.startswith("_") and inspect.isfunction(v):
                    yield f"{modname}.{name}.{k}", v


def test_core_modules_document_parameters_and_returns():
    pytest.importorskip("numpydoc")
    from numpydoc.validate import validate

    missing = []
    for modname in CORE_MODULES:
        for full, obj in _public_callables(modname):
            errors = {code: msg for code, msg in validate(full)["errors"]}
            # a dataclass documents its fields (the constructor's parameters) as Attributes
            if isinstance(obj, type) and "Attributes\n" in (obj.__doc__ or ""):
                errors.pop("PR01", None)
            missing += [f"{full}: {errors[c]}" for c in ("GL08", "PR01", "PR02", "RT01") if c in errors]
    assert not missing, "\n".join(missing)
