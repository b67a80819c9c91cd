"""A figure regenerated at small size matches the stored image; the figure scripts run."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _read(path):
    import matplotlib.image as mpimg

    return (mpimg.imread(path)[..., :3] * 255).astype(np.float64)


def test_pse_ostium_matches_the_stored_image(tmp_path):
    from figures import fig_pse_ostium

    got = _read(fig_pse_ostium.make(tmp_path, scale=0.5))
    ref = _read(ROOT / "figures" / "reference" / "pse_ostium_x0.5.png")
    assert got.shape == ref.shape
    diff = np.abs(got - ref).max(axis=-1)
    assert diff.mean() < 2.0, f"mean difference {diff.mean():.2f} of 255"
    assert (diff > 40).mean() < 0.01, f"{100 * (diff > 40).mean():.2f} % of the pixels differ clearly"
    # and the comparison can fail: a mirrored picture does not pass
    assert (np.abs(got[:, ::-1] - ref).max(axis=-1) > 40).mean() > 0.01


def test_every_stored_figure_is_listed_in_the_readme():
    readme = (ROOT / "figures" / "README.md").read_text()
    for png in (ROOT / "figures").glob("*.png"):
        assert f"`{png.name}`" in readme, png.name
    for script in (ROOT / "figures").glob("fig_*.py"):
        assert f"`{script.name}`" in readme, script.name


def test_a_figure_script_runs_from_the_command_line(tmp_path):
    r = subprocess.run([sys.executable, "-m", "figures.fig_morphology_boxplot", "--out", str(tmp_path), "--n", "3",
                        "--workers", "1", "--data", str(tmp_path / "ds"), "--scale", "0.5"],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "morphology_boxplot_x0.5.png").stat().st_size > 1000


def test_recording_a_checkpoint_replaces_only_its_own_entry(tmp_path):
    """A table run that retrains one checkpoint rewrites that entry of models/README.md and keeps
    the others (the V1 table once dropped the segmentation checkpoint's entry)."""
    import hashlib

    from figures._common import record_checkpoint

    (tmp_path / "README.md").write_text("# Checkpoints\n\n- `a.pt` (0.0 MB): old a. SHA-256 `" + "0" * 64 + "`.\n"
                                        "- `b.pt` (0.0 MB): b. SHA-256 `" + "1" * 64 + "`.\n")
    (tmp_path / "a.pt").write_bytes(b"new weights")
    digest = record_checkpoint(tmp_path / "a.pt", "new a.")
    text = (tmp_path / "README.md").read_text()
    assert digest == hashlib.sha256(b"new weights").hexdigest()
    assert text.count("`a.pt`") == 1 and f"new a. SHA-256 `{digest}`" in text and "old a." not in text
    assert "- `b.pt` (0.0 MB): b. SHA-256 `" + "1" * 64 + "`." in text
    assert not list(tmp_path.glob("*.tmp"))
