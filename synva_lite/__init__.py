"""synva_lite: synthetic vessel meshes with intracranial aneurysms (a compact SynVA).

The main entry points:

- :func:`generate_vessel` -- a SynVA-P1 healthy bifurcation;
- :func:`generate_sample` -- a complete labeled sample (vessel + aneurysm);
- :func:`load_sample` -- read a sample folder;
- :func:`compute_morphology` -- the 18 morphological parameters (module :mod:`synva_lite.morphology`).
"""

from __future__ import annotations

import logging

from .version import __version__  # noqa: E402

from .errors import SynVAError, SynVAFormatError, SynVAGenerationError, SynVAInputError, TreeExtractionError  # noqa: E402
from .params import override  # noqa: E402
from .procedural.vessel import HealthyVessel, VesselParams, generate_vessel  # noqa: E402

logging.getLogger(__name__).addHandler(logging.NullHandler())

from ._moved import install as _install_moved  # noqa: E402

_install_moved()  # old module paths (shapes, explore, sac_eval, gui, web, trees.*) keep working


def __getattr__(name):  # lazy: keep `import synva_lite` light
    if name in ("generate_sample", "SampleParams"):
        from .procedural import assemble
        return getattr(assemble, name)
    if name in ("SynVASample", "load_sample"):
        from . import sample
        return getattr(sample, name)
    if name in ("compute_morphology", "Morphology"):
        from . import morphology
        return getattr(morphology, name)
    raise AttributeError(f"module 'synva_lite' has no attribute {name!r}")


__all__ = ["__version__", "generate_vessel", "VesselParams", "HealthyVessel", "override", "SynVAError",
           "SynVAInputError", "SynVAGenerationError", "SynVAFormatError", "TreeExtractionError", "generate_sample", "SampleParams",
           "SynVASample", "load_sample", "compute_morphology", "Morphology"]
