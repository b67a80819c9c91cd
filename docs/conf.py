"""Sphinx configuration: the synva_lite user guide and API reference (``make docs`` -> docs/_build/html)."""

import os
import sys
from pathlib import Path

os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

project = "synva_lite"
author = "the synva_lite developers"
extensions = ["sphinx.ext.autodoc", "sphinx.ext.autosummary", "numpydoc", "myst_parser"]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
myst_heading_anchors = 3
suppress_warnings = ["myst.header"]  # the included tables (figures/tables/*.md) skip heading levels
autosummary_generate = True
autosummary_ignore_module_all = False  # document what each module's __all__ exports
numpydoc_show_class_members = False
autodoc_default_options = {"members": True}
exclude_patterns = ["_build"]
html_theme = "alabaster"
numpydoc_validation_checks = {"GL08"}  # every public object has a docstring
