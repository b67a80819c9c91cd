"""Notebooks are stored executed, without errors or stderr (nbval then re-runs and compares them)."""

import json
from pathlib import Path

import pytest

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_stored_executed_and_clean(path):
    nb = json.loads(path.read_text())
    code = [c for c in nb["cells"] if c["cell_type"] == "code" and "".join(c["source"]).strip()]
    assert code, "no code cells"
    assert all(c.get("execution_count") is not None for c in code), "stored unexecuted"
    outs = [o for c in code for o in c.get("outputs", [])]
    assert not [o for o in outs if o["output_type"] == "error"], "stored with an error"
    assert not [o for o in outs if o.get("name") == "stderr"], "stderr output"
    assert nb["cells"][0]["cell_type"] == "markdown" and "Runtime" in "".join(nb["cells"][0]["source"])
    checked = [c for c in code if "NBVAL_CHECK_OUTPUT" in "".join(c["source"])]
    assert checked, "no cell prints numbers for nbval to guard"


BUILD = Path(__file__).resolve().parents[1] / "notebooks" / "build"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_stored_notebook_matches_its_build_script(path, tmp_path):
    """The stored notebook is what its script in notebooks/build writes (edit the script, then `make notebooks`)."""
    import subprocess
    import sys

    script = BUILD / f"{path.stem}.py"
    assert script.is_file(), f"no build script {script.name}"
    subprocess.run([sys.executable, str(script)], cwd=tmp_path, check=True, capture_output=True, timeout=120)
    built = json.loads((tmp_path / path.name).read_text())
    stored = json.loads(path.read_text())

    def cells(nb):
        return [(c["cell_type"], "".join(c["source"])) for c in nb["cells"]]

    assert cells(stored) == cells(built), "stored notebook differs from its build script: run `make notebooks`"
    assert "widgets" not in stored.get("metadata", {}), "stored widget state: run tools/strip_widget_state.py"
