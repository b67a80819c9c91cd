"""Remove stored ipywidgets state (and progress-bar widget outputs' model data) from notebooks.

The widget state is a large JSON blob that changes on every execution and that nbval never reads;
``make notebooks`` strips it after executing.

    python tools/strip_widget_state.py notebooks/*.ipynb
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
from pathlib import Path


def strip(path: Path) -> bool:
    nb = json.loads(path.read_text())
    changed = nb.get("metadata", {}).pop("widgets", None) is not None
    for cell in nb.get("cells", []):
        for out in cell.get("outputs", []):
            data = out.get("data", {})
            if "application/vnd.jupyter.widget-view+json" in data:
                data.pop("application/vnd.jupyter.widget-view+json")
                data.setdefault("text/plain", "")
                changed = True
    if changed:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        with os.fdopen(fd, "w") as fh:
            json.dump(nb, fh, indent=1, ensure_ascii=False)
            fh.write("\n")
        os.replace(tmp, path)
    return changed


if __name__ == "__main__":
    for p in sys.argv[1:]:
        if strip(Path(p)):
            print("stripped", p)
