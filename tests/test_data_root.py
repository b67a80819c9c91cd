"""The data root (synva_lite.data) and `synva fetch NAME --from PATH` on fixtures this test makes."""

import json
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from synva_lite import data
from synva_lite.errors import SynVAInputError

from data_fetch import fetch


def _intra_copy(root: Path, cases=("AN1", "AN2")) -> Path:
    for c in cases:
        for sub, name in (("annotated/obj", f"{c}_full.obj"), ("annotated/ad", f"{c}-_norm.ad")):
            (root / sub).mkdir(parents=True, exist_ok=True)
            (root / sub / name).write_text("v 0 0 0\n")
    (root / "generated/vessel/obj").mkdir(parents=True, exist_ok=True)
    (root / "generated/vessel/obj/ArteryObjAN1-0.obj").write_text("v 0 0 0\n")
    return root


def test_the_root_follows_the_environment_variable_else_the_per_user_folder(tmp_path, monkeypatch):
    import platformdirs

    monkeypatch.setenv(data.ENV, str(tmp_path / "r"))
    assert data.root() == tmp_path / "r"
    monkeypatch.setenv(data.ENV, "~/somewhere")
    assert data.root() == Path.home() / "somewhere"
    monkeypatch.delenv(data.ENV)
    assert data.root() == Path(platformdirs.user_data_dir("synva_lite", appauthor=False))
    monkeypatch.setenv(data.ENV, "  ")  # empty counts as unset
    assert data.root() == Path(platformdirs.user_data_dir("synva_lite", appauthor=False))


def test_a_missing_dataset_names_the_command_that_fetches_it(tmp_path, monkeypatch):
    monkeypatch.setenv(data.ENV, str(tmp_path))
    with pytest.raises(SynVAInputError, match=r"synva fetch intra --from <IntrA.zip"):
        data.locate("intra")
    with pytest.raises(SynVAInputError, match=r"get it with: synva fetch aneurisk$"):
        data.locate("aneurisk")
    with pytest.raises(SynVAInputError, match="dataset must be one of"):
        data.locate("intraa")
    assert not data.available("intra")
    # a folder that merely exists is not a fetched dataset
    _intra_copy(tmp_path / "intra")
    assert not data.available("intra")
    r = subprocess.run([sys.executable, "-m", "synva_lite.data", "intra"], capture_output=True, text=True,
                       env={**__import__("os").environ, data.ENV: str(tmp_path)})
    assert r.returncode == 2 and "synva fetch intra" in r.stderr


def test_fetch_from_a_folder_checks_the_layout_and_copies_only_the_dataset(tmp_path, monkeypatch):
    monkeypatch.setenv(data.ENV, str(tmp_path / "root"))
    src = _intra_copy(tmp_path / "download" / "IntrA")
    (tmp_path / "download" / "notes.txt").write_text("not part of IntrA")
    for d in [p for p in src.rglob("*") if p.is_dir()] + [src]:  # a read-only shared copy
        d.chmod(0o555)
    root = fetch("intra", archive=tmp_path / "download", progress=False)  # the layout sits one level down
    assert root == tmp_path / "root" / "intra"
    assert data.locate("intra") == root and (root / "annotated/obj/AN2_full.obj").is_file()
    assert not (root / "notes.txt").exists() and not (root / "IntrA").exists()
    rec = json.loads((root / data.RECORD).read_text())
    assert rec["surfaces"] == 3 and str(tmp_path / "download") in rec["source"]
    # the shipped split names 80 IntrA cases by IntrA's ids; this copy has two of them, AN1 and AN2
    split = json.loads((Path(__file__).resolve().parents[1] / "data_fetch/splits/intra_annotated.json").read_text())
    named = {i.removeprefix("intra_annotated_") for i in split["train"] + split["test"]}
    assert len(named) == 80 and {"AN1", "AN2"} <= named
    assert set(rec["missing_split_cases"]) == named - {"AN1", "AN2"} and len(rec["missing_split_cases"]) == 78
    # a read-only source gives a writable copy (copytree would copy the source's modes)
    assert (root / "annotated").stat().st_mode & 0o200 and (root / "annotated" / "obj").stat().st_mode & 0o200
    for d in [p for p in src.rglob("*") if p.is_dir()] + [src]:
        d.chmod(0o755)


def test_fetch_from_an_archive_and_a_copy_without_the_layout_is_refused_with_nothing_left(tmp_path):
    src = _intra_copy(tmp_path / "src" / "IntrA")
    arch = tmp_path / "IntrA.zip"
    with zipfile.ZipFile(arch, "w") as z:
        for p in src.rglob("*"):
            if p.is_file():
                z.write(p, p.relative_to(tmp_path / "src"))
    root = fetch("intra", tmp_path / "root", archive=arch, progress=False)
    assert not data.missing_parts("intra", root)
    assert json.loads((root / data.RECORD).read_text())["files"]["IntrA.zip"]
    assert sorted(p.name for p in (tmp_path / "root").iterdir()) == ["intra"]  # no unpacked leftovers
    bad = tmp_path / "bad"
    (bad / "annotated/obj").mkdir(parents=True)
    with pytest.raises(SynVAInputError, match=r"missing \['annotated/ad', 'generated/vessel/obj'\]"):
        fetch("intra", tmp_path / "root2", archive=bad, progress=False)
    assert not (tmp_path / "root2").exists()
    with pytest.raises(SynVAInputError, match="does not exist"):
        fetch("intra", tmp_path / "root3", archive=tmp_path / "nowhere", progress=False)
    assert not (tmp_path / "root3").exists()
    (tmp_path / "notes.txt").write_text("not an archive")
    with pytest.raises(SynVAInputError):
        fetch("intra", tmp_path / "root4", archive=tmp_path / "notes.txt", progress=False)
    assert not (tmp_path / "root4").exists()  # nor its temporary unpacking folder


def test_synva_fetch_from_on_the_command_line(tmp_path):
    src = tmp_path / "vmtk"
    src.mkdir()
    for name in data.LAYOUTS["vmtk4aneurysms"]["expect"]:
        (src / name).write_text("solid x\nendsolid x\n")
    r = subprocess.run([sys.executable, "-m", "synva_lite.cli", "fetch", "vmtk4aneurysms", "--from", str(src),
                        "--dest", str(tmp_path / "root")], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "root" / "vmtk4aneurysms" / "aneurysm_vascular_model.stl").is_file()
    r = subprocess.run([sys.executable, "-m", "synva_lite.cli", "fetch", "aneurisk", "--from", str(src),
                        "--dest", str(tmp_path / "root")], capture_output=True, text=True)
    assert r.returncode == 2 and "artery.vtp" in r.stderr and not (tmp_path / "root" / "aneurisk").exists()


def test_the_registry_pins_every_file_of_the_repository_datasets_to_a_commit_and_a_checksum():
    from data_fetch.registry import DATASETS

    for name in ("vmtk4aneurysms", "aneurisk"):
        files = DATASETS[name]["files"]
        assert {f["name"] for f in files} == set(data.LAYOUTS[name]["expect"])
        for f in files:
            assert len(f["sha256"]) == 64 and f["extract"] is False
            commit = f["url"].split("/")[5]
            assert len(commit) == 40 and all(c in "0123456789abcdef" for c in commit), f["url"]
    assert set(data.LAYOUTS) == set(DATASETS)
    for name, lay in data.LAYOUTS.items():  # synva_lite.data cannot import data_fetch: the two must agree
        assert lay["manual"] == DATASETS[name]["manual"], name
        if lay["manual"]:
            assert lay["archive"] == DATASETS[name]["files"][0]["name"], name
