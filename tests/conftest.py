import os
from pathlib import Path

import pytest

os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")

class RealData:
    """The real datasets of the data root (synva_lite.data): ``realdata / "intra"`` is the fetched IntrA
    folder, or a skip that names the command that fetches it."""

    def __truediv__(self, name):
        from synva_lite import data

        try:
            return data.locate(str(name))
        except Exception as exc:  # SynVAInputError: not fetched
            pytest.skip(str(exc))


@pytest.fixture(scope="session")
def realdata():
    """The real datasets of the data root (``realdata / "intra"``), each a skip when not fetched."""
    return RealData()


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
