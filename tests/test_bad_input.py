"""The bad-input corpus: every CLI command and main entry point, run on damaged and odd input, ends
with a one-line ``SynVA*Error`` message (rc 2) or an honest result, never a traceback or a signal,
and nothing the user owns is lost.

The corpus is made here: truncated, empty and renamed files, NaN and out-of-range indices, an
unmerged triangle soup, non-manifold, holed, one-triangle, tiny and huge surfaces, damaged sample
folders and fake checkpoints. The cases run in a child process (a crash of a C reader would kill
pytest itself), one ``synva`` main call each, and report as they go, so a crash names its case.
A few run as real ``synva`` processes too, end to end.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import trimesh

from synva_lite import SynVAError, generate_sample, generate_vessel
from synva_lite.io import ply_bytes, read_surface, write_surface

SENTINEL = "the user's own notes\n"


def _vessel():
    m = generate_vessel(seed=4).mesh
    return np.asarray(m.vertices), np.asarray(m.faces)


def make_surfaces(root: Path) -> dict:
    """name -> (path, expected exit statuses of ``synva edit`` on it)."""
    root.mkdir(parents=True, exist_ok=True)
    v, f = _vessel()
    good = ply_bytes(v, f)
    out = {}

    def put(name, data, ok=(2,)):
        p = root / name
        p.write_bytes(data)
        out[name] = (p, ok)

    for frac in (0.02, 0.3, 0.6, 0.99):  # cut in the header's neighbourhood, the vertices, the faces, the end
        put(f"truncated_{int(frac * 100)}.ply", good[:int(len(good) * frac)])
    asc = trimesh.Trimesh(v, f, process=False).export(file_type="ply", encoding="ascii")
    put("truncated_ascii.ply", asc[:len(asc) // 2])
    stl = trimesh.Trimesh(v, f, process=False).export(file_type="stl")
    put("truncated.stl", stl[:len(stl) // 2])
    put("empty.ply", b"")
    put("empty.stl", b"")
    put("huge_count.ply", b"ply\nformat binary_little_endian 1.0\nelement vertex 4000000000\nproperty double x\n"
        b"property double y\nproperty double z\nend_header\n" + b"\0" * 64)
    put("text_named.ply", b"these are not the droids\n" * 10)
    put("ply_named.stl", good)  # a PLY under an .stl name
    put("unknown.xyz", b"1 2 3\n")
    nan_v = v.copy()
    nan_v[5] = np.nan
    put("nan.ply", ply_bytes(nan_v, f))
    put("out_of_range.ply", ply_bytes(v, np.vstack([f, [[0, 1, len(v) + 7]]])))
    nm_v = np.vstack([v, v[f[0, :2]].mean(axis=0, keepdims=True) + [0, 0, 5.0]])
    put("non_manifold.ply", ply_bytes(nm_v, np.vstack([f, [[f[0, 0], f[0, 1], len(v)]]])))
    put("one_triangle.ply", ply_bytes(v[:3], [[0, 1, 2]]))
    put("points_only.ply", ply_bytes(v, None))
    # surfaces that may well work: an unmerged soup, a holed vessel, a tiny and a huge one
    soup = trimesh.Trimesh(v[f].reshape(-1, 3), np.arange(3 * len(f)).reshape(-1, 3), process=False)
    put("unmerged.stl", soup.export(file_type="stl"), ok=(0, 1, 2))
    put("holed.ply", ply_bytes(v, f[50:]), ok=(0, 1, 2))
    put("tiny.ply", ply_bytes(v * 1e-6, f), ok=(0, 1, 2))
    put("huge.ply", ply_bytes(v * 1e6, f), ok=(0, 1, 2))
    return out


def make_samples(root: Path) -> dict:
    """Damaged sample folders: name -> path."""
    s = generate_sample(seed=0)
    base = s.save(root / "intact")
    out = {}
    for name, damage in (("missing_mesh", lambda d: (d / "mesh.ply").unlink()),
                         ("truncated_mesh", lambda d: (d / "mesh.ply").write_bytes((d / "mesh.ply").read_bytes()[:999])),
                         ("bad_json", lambda d: (d / "meta.json").write_text("{not json")),
                         ("short_vessel_labels", lambda d: np.save(d / "vessel_labels.npy", np.zeros(3, np.int8)))):
        d = root / name
        shutil.copytree(base, d)
        damage(d)
        out[name] = d
    return out


def make_checkpoints(root: Path) -> dict:
    root.mkdir(parents=True, exist_ok=True)
    out = {"text.pt": b"hello, I am a text file\n", "empty.pt": b"", "random.pt": bytes(range(256)) * 40,
           "zip_but_not_torch.pt": None}
    for name, data in out.items():
        if data is None:
            import zipfile

            with zipfile.ZipFile(root / name, "w") as z:
                z.writestr("archive/data.pkl", b"\x80\x02}q\x00.")
        else:
            (root / name).write_bytes(data)
    return {k: root / k for k in out}


DRIVER = textwrap.dedent("""
    import contextlib, io, json, sys, traceback
    from synva_lite.cli import main
    cases = json.load(open(sys.argv[1]))
    report = open(sys.argv[2], "w")
    for case in cases:
        report.write(json.dumps({"start": case["id"]}) + "\\n"); report.flush()
        err, outp = io.StringIO(), io.StringIO()
        try:
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(outp):
                rc = main(case["argv"])
        except SystemExit as e:  # argparse
            rc = e.code
        except BaseException as e:
            rc, tb = "traceback", traceback.format_exc()
            err.write(tb)
        report.write(json.dumps({"id": case["id"], "rc": rc, "stderr": err.getvalue()[-2000:]}) + "\\n")
        report.flush()
""")


def run_cases(cases, tmp: Path, timeout=900):
    """Run ``cases`` ({id, argv}) in one child process; returns id -> {rc, stderr} (a crash is reported)."""
    spec, rep = tmp / "cases.json", tmp / "report.jsonl"
    spec.write_text(json.dumps(cases))
    proc = subprocess.run([sys.executable, "-c", DRIVER, str(spec), str(rep)], capture_output=True, text=True,
                          timeout=timeout)
    lines = [json.loads(x) for x in rep.read_text().splitlines()]
    done = {x["id"]: x for x in lines if "id" in x}
    started = [x["start"] for x in lines if "start" in x]
    assert proc.returncode == 0, (f"the child died (rc {proc.returncode}) while running {started[-1]!r}: "
                                  f"{proc.stderr[-1500:]}")
    assert len(done) == len(cases)
    return done


def _check(result, ok, case_id):
    rc, err = result["rc"], result["stderr"]
    assert rc != "traceback", f"{case_id}: a traceback\n{err}"
    assert rc in ok, f"{case_id}: rc {rc} (expected {ok})\n{err}"
    if rc == 2:
        lines = [x.split("\r")[-1] for x in err.strip().splitlines() if x.strip()]  # progress bars use \r
        assert "Traceback" not in err, f"{case_id}: {err}"
        errors = [x for x in lines if x.startswith("synva ") and ": error: " in x]
        assert len(errors) == 1 and errors[0] == lines[-1], f"{case_id}: not one error line at the end\n{err}"


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    root = tmp_path_factory.mktemp("corpus")
    return {"root": root, "surfaces": make_surfaces(root / "surfaces"), "samples": make_samples(root / "samples"),
            "checkpoints": make_checkpoints(root / "checkpoints")}


def _workdir(tmp: Path, name: str) -> Path:
    d = tmp / "work" / name
    d.mkdir(parents=True)
    (d / "sentinel.txt").write_text(SENTINEL)
    return d


def test_every_command_on_the_corpus_ends_with_a_clear_error(corpus, tmp_path):
    cases, expect, works = [], {}, {}

    def add(cid, argv, ok):
        w = _workdir(tmp_path, cid)
        argv = [a.replace("{W}", str(w)) for a in argv]
        cases.append({"id": cid, "argv": argv})
        expect[cid], works[cid] = ok, w

    for name, (path, ok) in corpus["surfaces"].items():
        add(f"edit:{name}", ["edit", str(path), "--vertex", "0", "--out", "{W}/edited"], ok)
        add(f"extract:{name}", ["trees", "extract", str(path), "--out", "{W}/trees"],
            (2,) if name == "unknown.xyz" else (0, 1))  # one file of a batch: a failed row, rc 1
        if ok == (2,):
            add(f"tet:{name}", ["export-tet", str(path), "--out", "{W}/m.msh", "--coarse"], (2,))
    for name, d in corpus["samples"].items():
        add(f"edit:{name}", ["edit", str(d), "--vertex", "0", "--out", "{W}/edited"], (2,))
        add(f"tet:{name}", ["export-tet", str(d), "--out", "{W}/m.msh", "--coarse"], (2,))
    for name, p in corpus["checkpoints"].items():
        add(f"eval:{name}", ["segment", "eval", str(p), str(corpus["root"] / "samples")], (2,))
        add(f"treemesh:{name}", ["trees", "mesh", str(p), "--out", "{W}/m.ply"], (2,))
    # bad arguments of every kind
    for cid, argv in {"seed-neg": ["sample", "--seed", "-1", "--out", "{W}/s"],
                      "seed-float": ["vessel", "--seed", "1.5", "--out", "{W}/v.ply"],
                      "n-zero": ["demo", "--n", "0", "--out", "{W}/d"],
                      "split-test": ["split", str(corpus["root"]), "--test", "abc"],
                      "out-dot": ["sample", "--out", "."],
                      "out-ext": ["vessel", "--out", "{W}/v.xyz"],
                      "out-sentinel-file": ["sample", "--out", "{W}/sentinel.txt"],
                      "out-user-folder": ["sample", "--out", "{W}"],
                      "vertex-neg": ["edit", str(corpus["surfaces"]["unmerged.stl"][0]), "--vertex", "-1"],
                      "vertex-big": ["edit", str(corpus["surfaces"]["unmerged.stl"][0]), "--vertex", "99999",
                                     "--out", "{W}/e"],
                      "scheduler": ["generate", "--n", "1", "--out", "{W}/ds", "--scheduler", "tcp://127.0.0.1:9"],
                      "params": ["generate", "--n", "1", "--out", "{W}/ds", "--params", "{W}/sentinel.txt"],
                      "validate-none": ["validate", "{W}/nothing"],
                      "tree-missing": ["trees", "mesh", "{W}/none.npz", "--out", "{W}/m.ply"],
                      "generate-user-folder": ["generate", "--n", "1", "--out", "{W}"],
                      "extract-user-folder": ["trees", "extract", str(corpus["surfaces"]["holed.ply"][0]),
                                              "--out", "{W}"],
                      "pointcept-split": ["export", "pointcept", str(corpus["root"] / "samples"), "{W}/pc",
                                          "--split", "{W}/sentinel.txt"],
                      "convert-missing": ["convert", "intra", "{W}/nothing", "{W}/conv"],
                      "fetch-bad-archive": ["fetch", "intra", "--dest", "{W}/dl", "--archive", "{W}/sentinel.txt"],
                      "segment-train-nothing": ["segment", "train", "{W}/nothing", "--out", "{W}/m.pt"],
                      "segment-train-ext": ["segment", "train", "{W}/nothing", "--out", "{W}/m.txt"],
                      "trees-generate-zero": ["trees", "generate", "--n", "0", "--out", "{W}/t"],
                      "tet-out-ext": ["export-tet", str(corpus["samples"]["bad_json"]), "--out", "{W}/m.stl"],
                      "eval-split-file": ["segment", "eval", str(corpus["checkpoints"]["text.pt"]),
                                          str(corpus["root"] / "samples"), "--split-file", "{W}/sentinel.txt"],
                      }.items():
        add(f"arg:{cid}", argv, (2,))
    res = run_cases(cases, tmp_path)
    for cid, r in res.items():
        _check(r, expect[cid], cid)
        w = works[cid]
        assert (w / "sentinel.txt").read_text() == SENTINEL, f"{cid}: the user's file changed"
        left = sorted(p.name for p in w.iterdir())
        if r["rc"] == 2:  # refused or failed: nothing half-written beside the user's file
            assert left == ["sentinel.txt"], f"{cid}: left {left}"
    # a folder batch records each bad file with its reason, writes its index and exits 1
    batch = _workdir(tmp_path, "batch")
    (tmp_path / "b").mkdir()
    res = run_cases([{"id": "batch", "argv": ["trees", "extract", str(corpus["root"] / "surfaces"),
                                               "--out", str(batch / "trees")]}], tmp_path / "b")
    assert res["batch"]["rc"] == 1, res["batch"]["stderr"]
    import pandas as pd

    idx = pd.read_parquet(batch / "trees" / "index.parquet")
    names = {p.stem for p, ok in corpus["surfaces"].values() if p.suffix in (".ply", ".stl")}
    assert set(idx.case) == names
    bad = idx[idx.case.str.startswith(("truncated", "empty", "huge_count", "text_named"))]
    assert (bad.status == "failed").all() and bad.reason.str.contains("SynVAFormatError").all()
    assert (batch / "sentinel.txt").read_text() == SENTINEL


@pytest.mark.parametrize("name", ["truncated_30.ply", "truncated_99.ply", "truncated_ascii.ply", "truncated.stl",
                                  "huge_count.ply", "empty.ply"])
def test_a_damaged_file_is_refused_in_a_real_process(corpus, name, tmp_path):
    """End to end, as a user runs it: no signal, rc 2, one error line naming the file."""
    path = corpus["surfaces"][name][0]
    r = subprocess.run([sys.executable, "-m", "synva_lite.cli", "edit", str(path), "--vertex", "0", "--out",
                        str(tmp_path / "e")], capture_output=True, text=True, timeout=300)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and name in lines[0] and lines[0].startswith("synva edit: error:"), r.stderr
    assert not (tmp_path / "e").exists()


def test_surface_file_check_agrees_with_the_readers_on_every_cut(tmp_path):
    """Every truncation of a small binary PLY is refused, and the intact file reads as trimesh reads it."""
    m = trimesh.creation.icosphere(1)
    data = ply_bytes(m.vertices, m.faces)
    p = tmp_path / "s.ply"
    p.write_bytes(data)
    v, f = read_surface(p)
    ref = trimesh.load(p, process=False)
    # VTK's PLY reader (behind read_surface) keeps float32 precision of the float64 file
    assert np.allclose(v, ref.vertices, atol=1e-6) and np.array_equal(f, ref.faces)
    for cut in range(0, len(data), 7):
        p.write_bytes(data[:cut])
        with pytest.raises(SynVAError):
            read_surface(p)


def test_output_format_follows_the_extension(tmp_path):
    v, f = _vessel()
    for ext in (".ply", ".stl", ".obj", ".vtp", ".vtk"):
        p = write_surface(tmp_path / f"v{ext}", v, f)
        v2, f2 = read_surface(p)
        assert len(f2) == len(f) and len(v2) == len(v), ext
        # the same surface, whatever the format's precision and vertex order
        assert abs(trimesh.Trimesh(v2, f2).volume - trimesh.Trimesh(v, f).volume) < 1e-4 * abs(
            trimesh.Trimesh(v, f).volume), ext
    assert (tmp_path / "v.stl").read_bytes()[:5] != b"ply\nf"  # a real STL, not PLY bytes
    assert trimesh.load(tmp_path / "v.stl").faces.shape == f.shape
    from synva_lite import SynVAInputError

    with pytest.raises(SynVAInputError, match="extension"):
        write_surface(tmp_path / "v.xyz", v, f)
    assert not (tmp_path / "v.xyz").exists()


def test_library_entry_points_name_the_bad_argument(tmp_path):
    """The same checks from Python: the argument, what came, what is allowed."""
    import synva_lite
    from synva_lite import SynVAInputError
    from synva_lite.checkpoint import load_checkpoint
    from synva_lite.editing.gui import OstiumEditor

    with pytest.raises(SynVAInputError, match=r"AneurysmParams.p_bleb must be a number, got 'x'"):
        synva_lite.override(synva_lite.SampleParams(), **{"aneurysm.p_bleb": "x"})
    for seed in (-1, 1.5, "3", True):
        with pytest.raises(SynVAInputError, match="seed"):
            synva_lite.generate_vessel(seed=seed)
    v, f = _vessel()
    ed = OstiumEditor((v, f))
    for bad in (-1, len(v), 2.5):
        with pytest.raises(SynVAInputError, match=rf"vertex must be an integer in \[0, {len(v) - 1}\]"):
            ed.pick_vertex(bad)
    (tmp_path / "c.pt").write_text("not a checkpoint")
    with pytest.raises(SynVAInputError, match="not a readable checkpoint"):
        load_checkpoint(tmp_path / "c.pt", format="segnet")
    from synva_lite.dataset import generate

    with pytest.raises(SynVAInputError, match="scheduler: nothing answers at tcp://127.0.0.1:9"):
        generate(tmp_path / "ds", 1, scheduler="tcp://127.0.0.1:9", progress=False)
    assert not (tmp_path / "ds").exists()  # refused before anything was written


@pytest.mark.skipif(os.geteuid() == 0 if hasattr(os, "geteuid") else True,
                    reason="root writes into read-only folders; the probe is tested where permissions hold")
def test_a_read_only_folder_is_refused_before_any_work(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        r = subprocess.run([sys.executable, "-m", "synva_lite.cli", "vessel", "--out", str(ro / "v.ply")],
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 2 and "does not accept new files" in r.stderr
    finally:
        ro.chmod(0o755)


def test_rng_arguments_take_a_seed_or_a_generator_and_name_themselves():
    from synva_lite import SynVAInputError
    from synva_lite._rng import as_generator
    from synva_lite.geometry.noise import apply_noise

    g = np.random.default_rng(5)
    assert as_generator(g) is g  # a generator's stream goes on
    assert as_generator(7).random() == np.random.default_rng(7).random()
    for bad in (-1, 1.5, None, "3", True):
        with pytest.raises(SynVAInputError, match=r"rng must be a non-negative integer seed or a numpy.random.Generator"):
            as_generator(bad)
    with pytest.raises(SynVAInputError, match="rng must be"):  # numpy's "expected non-negative integer" before
        apply_noise(trimesh.creation.icosphere(2), -1, reference_radius=1.0)
