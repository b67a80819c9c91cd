import os
from pathlib import Path

import pytest

os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")

REALDATA = Path(__file__).resolve().parents[1].parent / "shared" / "realdata"


@pytest.fixture(scope="session")
def realdata():
    """The shared real meshes, or a skip when the folder is absent."""
    if not REALDATA.is_dir():
        pytest.skip("../shared/realdata is not present")
    return REALDATA


#: A module longer than this is worth a look (split by concept); the layers test guards the structure,
#: so this is reported at the end of the run, not enforced.
LONG_MODULE_LINES = 500


def pytest_terminal_summary(terminalreporter):
    root = Path(__file__).resolve().parents[1]
    long = sorted((str(p.relative_to(root)), n) for pkg in ("synva_lite", "data_fetch")
                  for p in (root / pkg).rglob("*.py") if (n := len(p.read_text().splitlines())) > LONG_MODULE_LINES)
    if long:
        terminalreporter.write_line(f"note: modules over {LONG_MODULE_LINES} lines (consider splitting by concept): "
                                    + ", ".join(f"{p} ({n})" for p, n in long))
