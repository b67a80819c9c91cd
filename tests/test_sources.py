"""Datasets from other vessel sources: a folder of healthy vessel surfaces (``vessel="dir:<folder>"``)
and SynVA-V1 (``vessel=V1Generator.load(path)``); and from learned sac generators."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import synva_lite
from synva_lite import SynVAInputError
from synva_lite import dataset as D
from synva_lite.dataset import sources
from synva_lite.io import write_surface

N = 4


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """Two healthy P1 vessels with their openings, in physical units: one as PLY, one scaled by 10
    as STL (a source is any format and any scale); a text file that is not a surface."""
    d = tmp_path_factory.mktemp("vessels")
    for seed, scale, name in ((3, 1.0, "a.ply"), (5, 10.0, "b.stl")):
        h = synva_lite.generate_sample(seed=seed, aneurysm=False, morphology=False)
        write_surface(d / name, scale * h.to_physical(h.vertices), h.faces)
    (d / "notes.txt").write_text("not a surface")
    return d


@pytest.fixture(scope="module")
def made(folder, tmp_path_factory):
    root = tmp_path_factory.mktemp("ds") / "from_folder"
    card = D.generate(root, N, seed=0, vessel=f"dir:{folder}", progress=False)
    return root, card


def test_every_sample_is_valid_and_names_its_surface(made, folder):
    root, card = made
    assert card["counts"]["ok"] == N and card["counts"]["failed"] == 0
    assert card["config"]["source"]["vessel"] == f"dir:{folder.resolve()}"
    assert set(card["config"]["source"]["surfaces"]) == {"a.ply", "b.stl"}
    assert D.validate_dataset(root, progress=False)["ok"]
    picked, strategies = set(), set()
    for i in range(N):
        folder_i = root / "samples" / f"sample_{i:06d}"
        meta = json.loads((folder_i / "meta.json").read_text())
        labels = np.load(folder_i / "labels.npy")
        assert {0, 1, 2} <= set(np.unique(labels).tolist())
        assert meta["source"]["sha256"] == card["config"]["source"]["surfaces"][meta["source"]["file"]]
        picked.add(meta["source"]["file"])
        strategies.add(meta["strategy"])
    assert strategies <= {"bifurcation", "curvature"}
    assert picked == {"a.ply", "b.stl"}  # seed 0's four draws use both surfaces


def test_the_scaled_surface_gives_a_sac_of_its_scale(made):
    """b.stl is a vessel ten times larger: its sacs are about ten times larger in physical units."""
    root, _ = made
    by_file = {}
    for i in range(N):
        f = root / "samples" / f"sample_{i:06d}"
        meta = json.loads((f / "meta.json").read_text())
        d_max = json.loads((f / "morphology.json").read_text())["physical"]["D_max"]
        by_file.setdefault(meta["source"]["file"], []).append(d_max)
    ratio = np.median(by_file["b.stl"]) / np.median(by_file["a.ply"])
    assert 3 < ratio < 30, by_file


def test_same_seed_same_sample_and_resume(made, folder, tmp_path):
    """A second folder made in another process with the same settings holds the same samples; a
    rerun on the first has nothing to do; a changed surface is refused before any work."""
    root, _ = made
    other = tmp_path / "again"
    code = ("from synva_lite import dataset as D; "
            f"D.generate({str(other)!r}, {N}, seed=0, vessel={'dir:' + str(folder)!r}, progress=False)")
    subprocess.run([sys.executable, "-c", code], check=True)
    assert D.content_digest(other) == D.content_digest(root)
    before = {p.name: p.stat().st_mtime_ns for p in (root / "records").iterdir()}
    D.generate(root, N, seed=0, vessel=f"dir:{folder}", progress=False)
    assert {p.name: p.stat().st_mtime_ns for p in (root / "records").iterdir()} == before
    changed = tmp_path / "changed"
    shutil.copytree(folder, changed)
    D.generate(tmp_path / "c", N, seed=0, vessel=f"dir:{changed}", max_new=0, progress=False)
    shutil.copy(changed / "b.stl", changed / "a.ply")  # same name, other content
    with pytest.raises(SynVAInputError, match="different source"):
        D.generate(tmp_path / "c", N, seed=0, vessel=f"dir:{changed}", progress=False)


def test_bad_sources_are_named(tmp_path):
    with pytest.raises(SynVAInputError, match="vessel must be"):
        D.generate(tmp_path / "x", 2, vessel="v2")
    with pytest.raises(SynVAInputError, match="names no folder"):
        D.generate(tmp_path / "x", 2, vessel=f"dir:{tmp_path / 'missing'}")
    (tmp_path / "empty").mkdir()
    with pytest.raises(SynVAInputError, match="no surface file"):
        D.generate(tmp_path / "x", 2, vessel=f"dir:{tmp_path / 'empty'}")
    assert not (tmp_path / "x").exists()


def test_real_healthy_segments_give_valid_samples(realdata, tmp_path):
    """Three real IntrA healthy segments (open, real scale) as a source."""
    src = realdata / "intra" / "generated" / "vessel" / "obj"
    d = tmp_path / "intra3"
    d.mkdir()
    for name in ("ArteryObjAN1-0.obj", "ArteryObjAN11-16.obj", "ArteryObjAN116-16.obj"):
        shutil.copy(src / name, d / name)
    ok = 0
    for seed in range(3):
        s = sources.folder_sample(seed, synva_lite.SampleParams(), d)
        assert s.validate()["ok"] and s.meta["source"]["file"] in {p.name for p in d.iterdir()}
        ok += 1
    assert ok == 3


def test_the_cli_takes_a_folder_and_names_a_bad_sac(folder, tmp_path, capsys):
    from synva_lite.cli import main

    out = tmp_path / "cli"
    assert main(["generate", "--n", "1", "--out", str(out), "--vessel", f"dir:{folder}", "--seed", "3"]) == 0
    assert "1 ok" in capsys.readouterr().out
    assert main(["generate", "--n", "1", "--out", str(tmp_path / "bad"), "--sac", "a3:x.pt"]) == 2
    assert "--sac must be p1, a1:CHECKPOINT or a2:CHECKPOINT" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()


def test_a1_sacs_from_the_committed_checkpoint_on_p1_vessels_and_a_folder(folder, tmp_path):
    """``sac=A1Generator.load(models/a1_p1_real.pt)``: the card records the generator and the
    checkpoint's SHA-256 (the one models/README.md gives); the samples are valid and name A1 as
    their sac's generator, on P1 vessels and on a folder's surfaces."""
    from pathlib import Path

    from synva_lite.a1 import A1Generator
    from synva_lite.io import file_sha256

    ckpt = Path(__file__).resolve().parents[1] / "models" / "a1_p1_real.pt"
    gen = A1Generator.load(ckpt)
    assert gen.checkpoint_sha256 == file_sha256(ckpt)
    assert gen.checkpoint_sha256 in (ckpt.parent / "README.md").read_text()
    for vessel in ("p1", f"dir:{folder}"):
        root = tmp_path / vessel[:3]
        card = D.generate(root, 2, seed=1, vessel=vessel, sac=gen, progress=False)
        assert card["counts"]["ok"] == 2, card["counts"]
        src = card["config"]["source"]
        assert (src["sac"], src["checkpoint_sha256"]) == ("SynVA-A1", gen.checkpoint_sha256)
        assert card["config"]["generator"].startswith("SynVA-A1 sacs on ")
        for i in range(2):
            meta = json.loads((root / "samples" / f"sample_{i:06d}" / "meta.json").read_text())
            assert meta["source"]["sac"] == "SynVA-A1" and meta["strategy"] in ("bifurcation", "curvature")
    with pytest.raises(SynVAInputError, match="healthy_fraction must be 0"):
        D.generate(tmp_path / "h", 2, sac=gen, healthy_fraction=0.5)
    with pytest.raises(SynVAInputError, match="sac must be 'p1' or an aneurysm generator"):
        D.generate(tmp_path / "h", 2, sac="a1")


def test_the_comparison_card_against_a_p1_dataset_of_the_same_size(made):
    """``reference_p1`` makes the P1 dataset with the folder dataset's n, seed and parameters;
    ``compare`` writes one table row per parameter with both datasets' quartiles (read back from
    the index) and the strategy and bleb shares inside their Wilson intervals, and the boxplots."""
    from synva_lite.dataset.compare import compare, reference_p1, summary
    from synva_lite.morphology import PARAMETERS

    root, _ = made
    ref = reference_p1(root)
    assert D.read_index(ref)["seed"].tolist() == D.read_index(root)["seed"].tolist()
    res = compare(root, ref)
    text = (root / "comparison.md").read_text()
    rows = [line for line in text.splitlines() if line.startswith("| ") and line.split(" | ")[0][2:] in PARAMETERS]
    assert len(rows) == len(PARAMETERS)
    df = D.read_index(root)
    assert np.allclose(res["this"]["quartiles"]["D_max"], np.percentile(df.D_max, [25, 50, 75]))
    for s in (res["this"], res["reference"]):
        for share, lo, hi in s["shares"].values():
            assert 0 <= lo <= share <= hi <= 1
    assert (root / "comparison.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert summary(ref)["n"] == N
    from synva_lite.cli import main

    (root / "comparison.md").unlink()
    assert main(["compare", str(root), "--reference", str(ref)]) == 0 and (root / "comparison.md").is_file()


V1_CKPT = Path(__file__).resolve().parents[1] / "models" / "v1_real.pt"


def _v1():
    from synva_lite.v1 import V1Generator

    return V1Generator.load(V1_CKPT)


def test_v1_vessels_from_the_committed_checkpoint_take_both_strategies(tmp_path):
    """``vessel=V1Generator.load(models/v1_real.pt)``: valid samples whose strategies follow P1's
    split per seed (seed 4 draws bifurcation, curvature, curvature), a card that records the
    checkpoint's SHA-256, a resume that adds nothing, and the same sample again from its seed."""
    from synva_lite.dataset.folders import read_index
    from synva_lite.io import file_sha256

    gen = _v1()
    assert gen.checkpoint_sha256 == file_sha256(V1_CKPT)
    root = tmp_path / "v1"
    card = D.generate(root, 3, seed=4, vessel=gen, progress=False)
    assert card["counts"]["ok"] == 3, card["counts"]
    src = card["config"]["source"]
    assert src["vessel"] == "SynVA-V1" and src["vessel_checkpoint_sha256"] == gen.checkpoint_sha256
    assert card["config"]["generator"] == "SynVA-P1 sacs on SynVA-V1 vessels"
    strategies = []
    for i in range(3):
        s = synva_lite.load_sample(root / "samples" / f"sample_{i:06d}")
        assert s.validate()["ok"] and set(np.unique(s.labels)) == {0, 1, 2}
        assert s.meta["source"]["vessel"] == "SynVA-V1" and s.meta["source"]["draws"]["drawn"] >= 1
        strategies.append(s.meta["strategy"])
    assert strategies == ["bifurcation", "curvature", "curvature"]
    files = sorted(p.name for p in (root / "samples").iterdir())
    card2 = D.generate(root, 3, seed=4, vessel=gen, progress=False)
    assert card2["counts"]["ok"] == 3 and sorted(p.name for p in (root / "samples").iterdir()) == files
    first = read_index(root).iloc[1]
    again = gen.labeled_sample(int(first["seed"]))
    s1 = synva_lite.load_sample(root / "samples" / "sample_000001")
    np.testing.assert_array_equal(again.vertices, s1.vertices)
    np.testing.assert_array_equal(again.labels, s1.labels)


def test_the_openings_of_a_kinked_v1_end_are_fitted(tmp_path):
    """Draw 9 of the committed V1 model has seven ends, one of which ends in a kink (its last segment,
    a quarter radius long, turns 116 degrees from the branch): P1's opening cuts along the last
    segments leave a non-manifold boundary. fit_openings moves the cuts that fail (another tangent
    or further back) until each end opens one loop, and together they open one per end."""
    from synva_lite.geometry.topology import boundary_loops
    from synva_lite.procedural.assemble import AssembleParams, cut_ends
    from synva_lite.procedural.from_tree import tree_vessel

    tree, mesh = _v1().vessels(1, 9)[0]
    plain = tree_vessel(tree, mesh, 0)
    fitted = tree_vessel(tree, mesh, 0, openings=AssembleParams())
    v, f = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    lab = np.zeros(len(v), np.int8)
    n = len(plain.centerlines.open_ends())
    assert n == len(fitted.centerlines.open_ends()) == 7
    _, f0, _ = cut_ends(v, f, lab, plain.centerlines.open_ends(), AssembleParams())
    _, f1, _ = cut_ends(v, f, lab, fitted.centerlines.open_ends(), AssembleParams())
    with pytest.raises(SynVAInputError, match="non-manifold boundary"):
        boundary_loops(f0)
    assert len(boundary_loops(f1)) == n
    moved = [not np.allclose(a[0], b[0]) or not np.allclose(a[1], b[1])
             for a, b in zip(plain.centerlines.open_ends(), fitted.centerlines.open_ends())]
    assert 1 <= sum(moved) < n  # the ends that opened cleanly keep P1's cut


def test_the_cli_loads_a_v1_vessel_source_and_names_a_missing_one(tmp_path, capsys):
    from synva_lite.cli import main

    assert main(["generate", "--n", "1", "--out", str(tmp_path / "bad"), "--vessel", "v1:nowhere.pt"]) == 2
    assert "--vessel: v1:CHECKPOINT names no file (nowhere.pt)" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()


def test_a1_sacs_on_v1_vessels():
    """The V1 source with a learned sac: the sac is grown on the opened healthy V1 vessel."""
    from synva_lite.a1 import A1Generator
    from synva_lite.procedural.assemble import SampleParams

    a1 = A1Generator.load(Path(__file__).resolve().parents[1] / "models" / "a1_p1_real.pt")
    s = sources.generated_sample(5, SampleParams(), _v1(), sac=a1)
    assert s.validate()["ok"] and set(np.unique(s.labels)) == {0, 1, 2}
    assert (s.meta["source"]["vessel"], s.meta["source"]["sac"]) == ("SynVA-V1", "SynVA-A1")
    assert s.meta["strategy"] in ("bifurcation", "curvature")
