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
