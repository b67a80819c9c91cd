"""The output rule (synva_lite.output): nothing synva_lite did not write is deleted, moved or
overwritten; replacements are atomic; modes follow the umask; results do not depend on the scale."""

from __future__ import annotations

import os
import stat

import numpy as np
import pytest
import trimesh

from synva_lite import SynVAInputError, generate_sample, generate_vessel, load_sample
from synva_lite.cli import main
from synva_lite.output import MARKER, check_output_dir, check_output_file, read_marker


@pytest.fixture(scope="module")
def sample():
    return generate_sample(seed=0)


def test_a_users_folder_and_files_are_refused_before_any_work(tmp_path, sample):
    mine = tmp_path / "mydata"
    mine.mkdir()
    (mine / "notes.txt").write_text("mine")
    with pytest.raises(SynVAInputError, match="not written by synva_lite.*notes.txt"):
        sample.save(mine)
    assert sorted(p.name for p in mine.iterdir()) == ["notes.txt"]
    afile = tmp_path / "afile"
    afile.write_text("mine too")
    with pytest.raises(SynVAInputError, match="not a folder"):
        sample.save(afile)
    assert afile.read_text() == "mine too" and sorted(p.name for p in tmp_path.iterdir()) == ["afile", "mydata"]
    with pytest.raises(SynVAInputError, match="current folder"):
        check_output_dir(".", kind="sample")


def test_a_sample_folder_is_replaced_only_when_it_holds_only_the_samples_files(tmp_path, sample):
    out = sample.save(tmp_path / "s")
    assert read_marker(out)["kind"] == "sample"
    first = (out / "mesh.ply").read_bytes()
    other = generate_sample(seed=1)
    with pytest.raises(SynVAInputError, match="--overwrite"):
        other.save(out, overwrite=False)
    other.save(out)  # the library's default replaces a sample folder it wrote
    assert (out / "mesh.ply").read_bytes() != first and load_sample(out).meta["seed"] == 1
    (out / "my_annotation.txt").write_text("keep me")
    with pytest.raises(SynVAInputError, match="did not write.*my_annotation.txt"):
        sample.save(out)
    assert (out / "my_annotation.txt").read_text() == "keep me" and load_sample(out).meta["seed"] == 1
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary left behind


def test_a_failed_write_leaves_what_was_there(tmp_path, sample, monkeypatch):
    out = sample.save(tmp_path / "s")
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    other = generate_sample(seed=1)

    def boom(self):
        raise OSError("disk full")

    monkeypatch.setattr(type(other), "file_bytes", boom)
    with pytest.raises(OSError, match="disk full"):
        other.save(out)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s"]


@pytest.mark.parametrize("mask", [0o022, 0o077, 0o002])
def test_files_and_folders_follow_the_umask(tmp_path, sample, mask):
    old = os.umask(mask)
    try:
        out = sample.save(tmp_path / "s")
    finally:
        os.umask(old)
    assert stat.S_IMODE(out.stat().st_mode) == 0o777 & ~mask
    for p in out.iterdir():
        assert stat.S_IMODE(p.stat().st_mode) == 0o666 & ~mask, p.name


def test_output_files_need_overwrite_and_a_known_extension(tmp_path):
    f = tmp_path / "v.stl"
    f.write_text("mine")
    with pytest.raises(SynVAInputError, match="exists.*--overwrite"):
        check_output_file(f, suffixes=(".stl",))
    assert check_output_file(f, suffixes=(".stl",), overwrite=True) == f
    with pytest.raises(SynVAInputError, match="extension '.xyz'"):
        check_output_file(tmp_path / "v.xyz", suffixes=(".stl", ".ply"))
    with pytest.raises(SynVAInputError, match="is a folder"):
        check_output_file(tmp_path, suffixes=(".stl",))


def test_cli_vessel_writes_the_format_its_name_says(tmp_path, capsys):
    assert main(["vessel", "--seed", "0", "--out", str(tmp_path / "v.stl")]) == 0
    m = trimesh.load(tmp_path / "v.stl")
    assert isinstance(m, trimesh.Trimesh) and m.is_watertight and len(m.faces) > 1000
    assert main(["vessel", "--seed", "0", "--out", str(tmp_path / "v.stl")]) == 2  # exists: not replaced
    assert "--overwrite" in capsys.readouterr().err


def test_demo_replaces_its_own_folder_without_stale_samples(tmp_path):
    out = tmp_path / "demo"
    assert main(["demo", "--n", "2", "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == [MARKER, "demo.png", "sample_00000", "sample_00001"]
    assert main(["demo", "--n", "1", "--out", str(out)]) == 2  # an existing demo needs --overwrite
    assert main(["demo", "--n", "1", "--out", str(out), "--overwrite"]) == 0
    assert sorted(p.name for p in out.iterdir()) == [MARKER, "demo.png", "sample_00000"]


def test_generate_refuses_a_users_folder_and_keeps_a_users_file_in_its_own(tmp_path):
    from synva_lite.dataset import generate

    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "x.csv").write_text("1,2")
    with pytest.raises(SynVAInputError, match="not written by synva_lite"):
        generate(mine, 1, progress=False)
    ds = tmp_path / "ds"
    generate(ds, 1, progress=False)
    (ds / "README.txt").write_text("my notes about this dataset")
    (ds / "samples" / "my_figure.png").write_bytes(b"png")
    generate(ds, 2, progress=False)  # extend: resumes in place
    assert (ds / "README.txt").read_text() == "my notes about this dataset"
    assert (ds / "samples" / "my_figure.png").read_bytes() == b"png"
    assert sorted(p.name for p in (ds / "samples").iterdir()) == ["my_figure.png", "sample_000000", "sample_000001"]


def test_load_sample_refuses_sub_mesh_labels_of_the_wrong_length(tmp_path, sample):
    from synva_lite import SynVAFormatError

    out = sample.save(tmp_path / "s")
    np.save(out / "vessel_labels.npy", np.zeros(5, np.int8))
    with pytest.raises(SynVAFormatError, match="vessel_labels.npy"):
        load_sample(out)


@pytest.mark.parametrize("scale", [1e-6, 1e6])
def test_tree_extraction_does_not_depend_on_the_scale(scale):
    from synva_lite.trees import from_mesh

    m = generate_vessel(seed=3).mesh
    v, f = np.asarray(m.vertices), np.asarray(m.faces)
    ref, got = from_mesh((v, f)), from_mesh((v * scale, f))
    assert np.array_equal(got.parent, ref.parent)
    np.testing.assert_allclose(got.position / scale, ref.position, rtol=0, atol=1e-9 * np.ptp(v))
    np.testing.assert_allclose(got.control / scale, ref.control, rtol=0, atol=1e-9 * np.ptp(v))
    assert got.meta["pitch"] == pytest.approx(ref.meta["pitch"] * scale, rel=1e-12)
    assert got.meta["unit_scale"] != 1.0 and "unit_scale" not in ref.meta
    r = repr(got)
    assert len(r) < 120 and f"{len(got)} nodes" in r and "1 bifurcations" in r


def test_tet_export_works_at_a_millionth_of_the_size(sample):
    pytest.importorskip("pytetwild")
    from synva_lite.cfd import COARSE, tetrahedralize

    v, f = np.asarray(sample.vertices), np.asarray(sample.faces)
    ref = tetrahedralize(trimesh.Trimesh(v, f, process=False), COARSE, progress=False).report
    got = tetrahedralize(trimesh.Trimesh(v * 1e-6, f, process=False), COARSE, progress=False).report
    assert sorted(got["tags"]) == sorted(ref["tags"])
    assert got["volume"]["tets"] / 1e-18 == pytest.approx(ref["volume"]["tets"], rel=5e-3)
    assert abs(got["volume"]["relative_difference"]) < 0.02
    # the tet count is no measure here: fTetWild's count varies from run to run at one scale (3,076 to
    # 3,861 over 8 runs of this sample; 3,327 to 4,300 at 1e-6), so the check is that every tet is valid
    for rep in (ref, got):
        assert rep["quality"]["nonpositive_tets"] == 0 and rep["quality"]["min_dihedral_deg"] > 1.0


def test_printing_a_sample_gives_one_summary_line(sample):
    r = repr(sample)
    counts = np.bincount(sample.labels, minlength=3)
    assert "\n" not in r and len(r) < 200
    assert f"{len(sample.vertices)} vertices" in r and f"{counts[0]}/{counts[1]}/{counts[2]}" in r


def test_resumable_folders_written_before_markers_are_recognised(tmp_path):
    proto = tmp_path / "protocol"
    (proto / "runs").mkdir(parents=True)
    (proto / "split.json").write_text("{}")
    assert read_marker(proto) == {"kind": "protocol"}
    assert check_output_dir(proto, kind="protocol", mode="update") == proto
    conv = tmp_path / "conv"
    conv.mkdir()
    (conv / "convert_intra.json").write_text("{}")
    assert read_marker(conv) is None  # one of the two files alone is not enough
    (conv / "index_intra.parquet").write_bytes(b"")
    assert read_marker(conv) == {"kind": "converted"}
    with pytest.raises(SynVAInputError, match="holds a converted"):
        check_output_dir(conv, kind="trees", mode="update")
