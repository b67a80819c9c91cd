"""data_fetch: downloads against a local server (resume, checksum, traversal), converters on fixtures
built in each dataset's layout, real IntrA cases."""

from __future__ import annotations

import hashlib
import http.server
import io
import json
import socket
import threading
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import data_fetch
from data_fetch import DownloadError, convert, download, extract, fetch, registry
from data_fetch.layouts import write_ad, write_cmha_case, write_obj
from synva_lite import SynVAInputError, generate_sample, load_sample
from synva_lite.geometry.topology import vertex_adjacency
from synva_lite.morphology import PARAMETERS

# ---- a local file server with Range support and scripted failures ------------------------------------

class _Handler(http.server.BaseHTTPRequestHandler):
    files: dict = {}
    cut_once: set = set()
    requests: list = []

    def log_message(self, *a):
        pass

    def do_GET(self):
        name = self.path.lstrip("/").split("?")[0]
        self.requests.append((name, self.headers.get("Range")))
        if name not in self.files:
            self.send_error(404)
            return
        data = self.files[name]
        start = 0
        rng = self.headers.get("Range")
        if rng:
            start = int(rng.split("=")[1].split("-")[0])
            if start >= len(data):
                self.send_response(416)
                self.end_headers()
                return
            self.send_response(206)
            self.send_header("Content-Range", f"bytes {start}-{len(data) - 1}/{len(data)}")
        else:
            self.send_response(200)
        body = data[start:]
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        if name in self.cut_once:
            self.cut_once.discard(name)
            self.wfile.write(body[: len(body) // 2])
            self.wfile.flush()
            self.connection.shutdown(socket.SHUT_RDWR)
            return
        self.wfile.write(body)


@pytest.fixture
def server():
    _Handler.files, _Handler.cut_once, _Handler.requests = {}, set(), []
    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), _Handler)
    t = threading.Thread(target=httpd.serve_forever, daemon=True)
    t.start()
    yield f"http://127.0.0.1:{httpd.server_address[1]}", _Handler
    httpd.shutdown()


def _zip_folder(folder: Path) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for p in sorted(folder.rglob("*")):
            if p.is_file():
                z.write(p, p.relative_to(folder.parent).as_posix())
    return buf.getvalue()


# ---- fixtures in each dataset's layout ------------------------------------------------------------------

@pytest.fixture(scope="module")
def p1():
    s = generate_sample(seed=2)
    return s.to_physical(s.vertices), s.faces, s.labels


def _write_ad(path, v, labels, n_rows=None):
    write_ad(path, np.asarray(v)[:n_rows], np.asarray(labels)[:n_rows])


def _vtp(path, v, f):
    import pyvista as pv

    path.parent.mkdir(parents=True, exist_ok=True)
    pv.PolyData(v, np.hstack([np.full((len(f), 1), 3), f]).ravel()).save(path)


def _dome(v, f, lab):
    from synva_lite.labeled import extract_submesh, submeshes

    _, amask = submeshes(f, lab)
    dv, df, _ = extract_submesh(v, f, amask)
    return dv, df


def _band(v, f, lab):
    """A 'dome' with two rims: a band of vessel faces (for the one-ostium-ring filter)."""
    from synva_lite.labeled import extract_submesh

    cen = v[f].mean(axis=1)
    z = cen[:, 2]
    keep = (np.abs(z - np.median(z)) < 0.8) & (lab[f] == 0).all(axis=1)
    from synva_lite.geometry.topology import boundary_loops

    bv, bf, _ = extract_submesh(v, f, keep)
    assert len(boundary_loops(bf)) >= 2
    return bv, bf


@pytest.fixture(scope="module")
def intra_src(tmp_path_factory, p1):
    v, f, lab = p1
    root = tmp_path_factory.mktemp("intra") / "IntrA"
    write_obj(root / "annotated/obj/AN7_full.obj", v, f)
    _write_ad(root / "annotated/ad/AN7-_norm.ad", v, lab)
    # two aneurysms: a second label-1 patch far from the first
    lab2 = lab.copy()
    far = np.argsort(np.linalg.norm(v - v[lab == 1].mean(0), axis=1))[-5:]
    lab2[far] = 1
    write_obj(root / "annotated/obj/AN8_full.obj", v, f)
    _write_ad(root / "annotated/ad/AN8-_norm.ad", v, lab2)
    # a label file of the wrong length
    write_obj(root / "annotated/obj/AN9_full.obj", v, f)
    _write_ad(root / "annotated/ad/AN9-_norm.ad", v, lab, n_rows=len(v) - 3)
    # a generated healthy segment whose .ad has fewer rows, in another order
    hv = v + np.array([50.0, 0, 0])
    write_obj(root / "generated/vessel/obj/ArteryObjAN7-0.obj", hv, f)
    order = np.random.default_rng(0).permutation(len(v))[:-10]
    _write_ad(root / "generated/vessel/ad/ArteryObjAN7-0.ad", hv[order], np.zeros(len(order)))
    return root


@pytest.fixture(scope="module")
def aneux_src(tmp_path_factory, p1):
    v, f, lab = p1
    root = tmp_path_factory.mktemp("aneux")
    data = root / "data-v1.0" / "data"
    data.mkdir(parents=True)
    pd.DataFrame({"source": ["AneuX", "AneuX", "Aneurisk"], "dataset": ["C001", "C002", "C003"],
                  "status": ["U", "R", "U"], "patientID": ["P1", "P2", "P3"],
                  "vesselFileID": ["V1", "V2", "V9"], "location": ["MCA", "ICA", "ACOM"], "side": ["L", "R", "-"],
                  "sex": ["F", "M", "F"], "age": [50, 60, 70]}).to_csv(data / "clinical.csv", index=False)
    morpho = [["type", "", "", "size", "size", "shape"], ["group", "", "", "global", "global", "index"],
              ["source", "dataset", "cutType", "Dmax", "Hmax", "NSI"],
              ["AneuX", "C001", "dome", "5.5", "4.4", "0.2"], ["AneuX", "C001", "cut1", "6.0", "5.0", "0.3"],
              ["AneuX", "C002", "dome", "7.0", "6.0", "0.25"]]
    pd.DataFrame(morpho).to_csv(data / "morpho-per-cut.csv", index=False, header=False)
    models = root / "models-v1.0" / "models"
    _vtp(models / "vessels/original/V1.vtp", v, f)
    dv, df_ = _dome(v, f, lab)
    _vtp(models / "aneurysms/original/C001_dome.vtp", dv, df_)
    _vtp(models / "aneurysms/original/C001_cut1.vtp", dv, df_)
    _vtp(models / "vessels/original/V2.vtp", v, f)
    _vtp(models / "aneurysms/original/C002_dome.vtp", dv, df_)
    # C003: its vessel file V9 is missing
    return root


@pytest.fixture(scope="module")
def cmha_src(tmp_path_factory, p1):
    v, f, lab = p1
    root = tmp_path_factory.mktemp("cmha") / "CMHA"
    write_cmha_case(root, "P001", v, f, *_dome(v, f, lab))
    write_cmha_case(root, "P002", v, f, *_band(v, f, lab))
    pd.DataFrame([["ID", "Size", "AR"], ["id", "S (mm)", "AR (-)"], ["P001", "5.1", "1.2"],
                  ["P002", "4.0", "0.9"]]).to_csv(root / "morphology.csv", index=False, header=False)
    return root


# ---- converters ----------------------------------------------------------------------------------------

def test_convert_intra(intra_src, p1, tmp_path):
    s = convert("intra", intra_src, tmp_path, progress=False, include_generated=True)
    assert s["counts"] == {"ok": 2, "excluded": 1, "failed": 1}
    assert s["excluded"] == {"annotated_AN8": "more than one aneurysm"}
    assert f"{len(p1[0]) - 3} label rows for {len(p1[0])} vertices" in s["failed"]["annotated_AN9"]
    df = pd.read_parquet(tmp_path / "index_intra.parquet")
    assert set(df.case_id) == {"annotated_AN7", "annotated_AN8", "annotated_AN9", "generated_vessel_ArteryObjAN7-0"}
    smp = load_sample(tmp_path / "samples" / "intra_annotated_AN7")
    assert np.array_equal(smp.labels, p1[2])  # labels survive exactly
    assert np.allclose(smp.to_physical(smp.vertices), p1[0], atol=1e-5)
    assert smp.validate()["ok"]
    healthy = load_sample(tmp_path / "samples" / "intra_generated_vessel_ArteryObjAN7-0")
    assert not healthy.labels.any() and healthy.meta["healthy"]
    summary = json.loads((tmp_path / "convert_intra.json").read_text())
    assert summary["counts"] == {"ok": int((df.status == "ok").sum()), "excluded": int((df.status == "excluded").sum()),
                                 "failed": int((df.status == "failed").sum())}
    assert set(summary["failed"]) == set(df.case_id[df.status == "failed"])


def test_convert_from_a_relative_path_skips_only_hidden_entries_below_it(intra_src, tmp_path, monkeypatch):
    import os
    import shutil

    src = tmp_path / "data" / "IntrA"
    shutil.copytree(intra_src / "annotated", src / "annotated")
    shutil.copytree(intra_src / "annotated", src / ".trash" / "annotated")  # hidden: never read
    (tmp_path / "work").mkdir()
    monkeypatch.chdir(tmp_path / "work")
    rel = os.path.relpath(src)  # ../data/IntrA: the ".." is not a hidden folder
    s = convert("intra", rel, tmp_path / "out", progress=False)
    assert sum(s["counts"].values()) == 3 and s["counts"]["ok"] == 1


def test_convert_aneux_labels_from_the_dome_and_published_join(aneux_src, p1, tmp_path):
    s = convert("aneux", aneux_src, tmp_path, progress=False, exclude=["C002"])
    assert s["counts"] == {"ok": 1, "excluded": 1, "failed": 1}
    assert "V9.vtp" in s["failed"]["C003"]
    smp = load_sample(tmp_path / "samples" / "aneux_C001")
    # the projected dome gives back the generator's labels exactly (vertex order of the file)
    assert np.array_equal(smp.labels, p1[2])
    df = pd.read_parquet(tmp_path / "index_aneux.parquet").set_index("case_id")
    assert df.loc["C001", "published_Dmax"] == "5.5"  # the dome cut's row, not cut1's
    assert df.loc["C001", "D_max"] == pytest.approx(smp.morphology["physical"]["D_max"])
    assert np.isfinite(df.loc["C001", list(PARAMETERS)].astype(float)).all()


def test_convert_cmha_and_the_ostium_ring_filter(cmha_src, p1, tmp_path):
    s = convert("cmha", cmha_src, tmp_path, progress=False)
    assert s["counts"] == {"ok": 1, "excluded": 1, "failed": 0}
    assert "ostium rings" in s["excluded"]["P002"]
    smp = load_sample(tmp_path / "samples" / "cmha_P001")
    from scipy.spatial import cKDTree

    d, i = cKDTree(smp.to_physical(smp.vertices)).query(p1[0])  # STL merges points in its own order
    assert d.max() < 1e-4 and np.array_equal(smp.labels[i], p1[2])
    df = pd.read_parquet(tmp_path / "index_cmha.parquet").set_index("case_id")
    assert df.loc["P001", "published_Size"] == "5.1"


@pytest.mark.realdata
def test_real_intra_cases(realdata, tmp_path):
    src = realdata / "intra"
    if not (src / "annotated").is_dir():
        pytest.skip("IntrA cases not present")
    s = convert("intra", src, tmp_path, progress=False)
    assert s["counts"]["ok"] >= 2 and not s["failed"]
    idx = pd.read_parquet(tmp_path / s["index"])
    inner = {}
    for row in idx[idx.status == "ok"].itertuples():
        key = row.case_id[len("annotated_"):]
        ad = np.loadtxt(src / "annotated" / "ad" / f"{key}-_norm.ad")
        smp = load_sample(tmp_path / row.sample)
        lab = smp.labels
        assert np.array_equal(lab, ad[:, 6].astype(np.int8))  # the annotation is kept as it is
        # The ring is the closed curve where the aneurysm part meets the vessel: exactly the ostium
        # vertices with a vessel neighbour, consecutive ones joined by a mesh edge. A human
        # annotation may mark a few more ostium vertices one step inside the aneurysm (no vessel
        # neighbour): they keep label 2 but are not on the ring (AN157, AN185, AN19, AN55).
        A = vertex_adjacency(smp.faces, len(lab))
        ring = np.asarray(smp.ostium["ring"])
        touches_vessel = (A @ (lab == 0).astype(np.int64)) > 0
        assert set(ring.tolist()) == set(np.flatnonzero((lab == 2) & touches_vessel).tolist()), key
        assert len(set(ring.tolist())) == len(ring)
        assert all(A[a, b] for a, b in zip(ring, np.roll(ring, -1))), key
        n_inner = int((lab == 2).sum()) - len(ring)
        if n_inner:
            inner[key] = n_inner
        m = smp.morphology
        assert all(np.isfinite(m[k]) for k in PARAMETERS) and 0 <= m["NSI"] < 1 and 0 <= m["UI"] < 1, key
    if len(idx) >= 80:  # the 80-case folder: the four cases with one inner ostium vertex each
        assert inner == {"AN157": 1, "AN185": 1, "AN19": 1, "AN55": 1}


def test_converter_bad_input(tmp_path):
    with pytest.raises(SynVAInputError, match="dataset must be one of"):
        convert("adam", tmp_path, tmp_path / "o", progress=False)
    with pytest.raises(SynVAInputError, match="does not exist"):
        convert("intra", tmp_path / "missing", tmp_path / "o", progress=False)
    with pytest.raises(SynVAInputError, match="clinical.csv"):
        convert("aneux", tmp_path, tmp_path / "o", progress=False)
    with pytest.raises(SynVAInputError, match="STL"):
        convert("cmha", tmp_path, tmp_path / "o", progress=False)


# ---- downloads -------------------------------------------------------------------------------------------

def test_download_resumes_after_an_interrupted_transfer(server, tmp_path):
    url, h = server
    data = np.random.default_rng(0).bytes(300_000)
    h.files["a.bin"] = data
    h.cut_once.add("a.bin")
    sha = hashlib.sha256(data).hexdigest()
    with pytest.raises(DownloadError, match="resume"):
        download(f"{url}/a.bin", tmp_path / "a.bin", sha256=sha, progress=False)
    assert not (tmp_path / "a.bin").exists() and 0 < (tmp_path / "a.bin.part").stat().st_size < len(data)
    p = download(f"{url}/a.bin", tmp_path / "a.bin", sha256=sha, progress=False)
    assert p.read_bytes() == data and not (tmp_path / "a.bin.part").exists()
    assert h.requests[-1][1] is not None and h.requests[-1][1].startswith("bytes=")  # a Range request
    n = len(h.requests)
    download(f"{url}/a.bin", tmp_path / "a.bin", sha256=sha, progress=False)  # verified file: no request
    assert len(h.requests) == n


def test_download_checksum_mismatch_and_errors(server, tmp_path):
    url, h = server
    h.files["b.bin"] = b"x" * 1000
    with pytest.raises(DownloadError, match="SHA-256 mismatch"):
        download(f"{url}/b.bin", tmp_path / "b.bin", sha256="0" * 64, progress=False)
    assert not list(tmp_path.iterdir())  # nothing half-written left
    with pytest.raises(DownloadError, match="HTTP 404"):
        download(f"{url}/nothing", tmp_path / "c.bin", progress=False)
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    with pytest.raises(DownloadError, match="cannot connect"):
        download(f"http://127.0.0.1:{port}/x", tmp_path / "x", progress=False, timeout=2)


def test_extract_refuses_path_traversal(tmp_path):
    bad = tmp_path / "bad.zip"
    with zipfile.ZipFile(bad, "w") as z:
        z.writestr("ok/a.txt", "fine")
        z.writestr("../../escape.txt", "evil")
    with pytest.raises(SynVAInputError, match="outside the destination"):
        extract(bad, tmp_path / "out")
    assert not (tmp_path / "out").exists() and not (tmp_path.parent / "escape.txt").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
    good = tmp_path / "good.zip"
    with zipfile.ZipFile(good, "w") as z:
        z.writestr("d/a.txt", "fine")
    assert (extract(good, tmp_path / "out") / "d" / "a.txt").read_text() == "fine"
    (tmp_path / "x.rar").write_bytes(b"Rar!")
    with pytest.raises(SynVAInputError, match="rar|not a zip"):
        extract(tmp_path / "x.rar", tmp_path / "r")


def test_fetch_from_a_mirror_then_convert(server, aneux_src, tmp_path, monkeypatch):
    url, h = server
    files = {"data-v1.0.zip": _zip_folder(aneux_src / "data-v1.0"),
             "models-v1.0.zip": _zip_folder(aneux_src / "models-v1.0")}
    h.files.update(files)
    entry = json.loads(json.dumps(registry.DATASETS["aneux"]))
    with pytest.raises(DownloadError, match="no checksum recorded"):
        fetch("aneux", tmp_path / "dl", mirror=url, progress=False)
    for fi in entry["files"]:
        fi["sha256"] = hashlib.sha256(files[fi["name"]]).hexdigest()
    monkeypatch.setitem(registry.DATASETS, "aneux", entry)
    h.cut_once.add("models-v1.0.zip")
    with pytest.raises(DownloadError):
        fetch("aneux", tmp_path / "dl", mirror=url, progress=False)
    root = fetch("aneux", tmp_path / "dl", mirror=url, progress=False)  # resumes the cut transfer
    assert (root / ".synva-fetch.json").is_file()
    s = convert("aneux", root, tmp_path / "conv", progress=False)
    assert s["counts"]["ok"] == 2


def test_fetch_manual_datasets_need_an_archive(intra_src, tmp_path):
    with pytest.raises(SynVAInputError, match="--from"):
        fetch("intra", tmp_path / "dl", progress=False)
    with pytest.raises(SynVAInputError, match="dataset must be one of"):
        fetch("adam", tmp_path / "dl", progress=False)
    arch = tmp_path / "IntrA.zip"
    arch.write_bytes(_zip_folder(intra_src))
    root = fetch("intra", tmp_path / "dl", archive=arch, progress=False)
    s = convert("intra", root, tmp_path / "conv", progress=False)
    assert s["counts"]["ok"] == 1
    assert data_fetch.DATASETS["intra"]["manual"]


def test_intra_healthy_segments_convert_into_trees(tmp_path):
    import pandas as pd

    from data_fetch.convert import convert_trees
    from synva_lite import generate_vessel
    from synva_lite.cli import main

    seg = tmp_path / "IntrA" / "generated" / "vessel" / "obj"
    seg.mkdir(parents=True)
    generate_vessel(seed=2).mesh.export(seg / "ArteryObjAN1-1.obj")
    (seg / "ArteryObjAN1-2.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")  # a single triangle
    r = convert_trees("intra", tmp_path, tmp_path / "out")
    assert (r["ok"], r["failed"]) == (1, 1)
    idx = pd.read_parquet(r["index"]).set_index("case")
    assert idx.loc["ArteryObjAN1-1", "bifurcations"] == 1
    assert idx.loc["ArteryObjAN1-2", "status"] == "failed"
    assert "encloses no volume" in idx.loc["ArteryObjAN1-2", "reason"], idx.loc["ArteryObjAN1-2", "reason"]
    # one of the two segments failed: exit status 1 (some items failed, each listed)
    assert main(["convert", "intra", str(tmp_path), str(tmp_path / "cli"), "--trees"]) == 1
    assert (tmp_path / "cli" / "trees" / "ArteryObjAN1-1.npz").exists()


def test_an_unpinned_checksum_is_recorded_at_the_first_download_and_checked_after(server, aneux_src, tmp_path):
    url, h = server
    good = {"data-v1.0.zip": _zip_folder(aneux_src / "data-v1.0"), "models-v1.0.zip": _zip_folder(aneux_src / "models-v1.0")}
    h.files.update(good)
    root = fetch("aneux", tmp_path / "r", mirror=url, allow_unpinned=True, progress=False)
    seen = json.loads((tmp_path / "r" / ".synva-checksums.json").read_text())
    assert seen["aneux/data-v1.0.zip"] == hashlib.sha256(good["data-v1.0.zip"]).hexdigest()
    # the mirror now serves other bytes: a new fetch into the same root refuses them, without the flag too
    import shutil
    shutil.rmtree(root)
    shutil.rmtree(tmp_path / "r" / ".downloads")
    h.files["data-v1.0.zip"] = _zip_folder(aneux_src / "models-v1.0")
    with pytest.raises(DownloadError, match="(?i)sha-?256|checksum"):
        fetch("aneux", tmp_path / "r", mirror=url, progress=False)
    assert not (tmp_path / "r" / "aneux").exists()
    assert json.loads((tmp_path / "r" / ".synva-checksums.json").read_text()) == seen


def test_a_missing_triangle_in_the_dome_is_filled_not_a_second_ostium_ring(p1):
    """IntrA AN27: one ostium ring and a 3-edge hole in the dome, which ostium_ring used to count as a
    second ring (the case was excluded). The hole is found, filled with that very triangle, and the
    case converts; a larger hole excludes the case by its size."""
    from scipy.spatial import cKDTree

    from data_fetch.convert import Excluded, to_sample
    from synva_lite.labeled import aneurysm_holes, ostium_ring

    v, f, lab = p1
    inner = np.flatnonzero((lab[f] == 1).all(axis=1))
    k = int(inner[len(inner) // 2])
    holed = np.delete(f, k, axis=0)
    (hole,) = aneurysm_holes(holed, lab)
    assert sorted(hole.tolist()) == sorted(f[k].tolist())
    ring, problems = ostium_ring(holed, lab)
    assert problems == [] and np.array_equal(ring, ostium_ring(f, lab)[0])
    s = to_sample(v, holed, lab, dataset="intra", case_id="AN27")
    assert s.meta["filled_holes"] == [3] and s.validate()["ok"]
    # the filled triangle is the deleted one, wound the same way (up to a rotation of its corners)
    back = s.faces[-1].tolist()
    assert back in [np.roll(f[k], r).tolist() for r in range(3)]
    assert np.array_equal(np.sort(np.sort(s.faces, axis=1), axis=0), np.sort(np.sort(f, axis=1), axis=0))
    # a vertex's fan (a hexagon or so) is filled too; a wide hole (the faces within a few edges of a
    # dome point) is not a hole but another ring: the case is excluded as before
    centre = int(f[k, 0])
    fan = (f == centre).any(axis=1)
    assert (lab[f[fan]] == 1).all()
    s6 = to_sample(v, f[~fan], lab, dataset="intra", case_id="X6")
    assert s6.meta["filled_holes"] == [int(fan.sum())] and s6.validate()["ok"]
    cen = v[f].mean(axis=1)
    edge = np.linalg.norm(v[f[:, 0]] - v[f[:, 1]], axis=1).mean()
    dome = np.flatnonzero(lab == 1)
    apex = dome[np.argmax(cKDTree(v[ring]).query(v[dome])[0])]  # farthest from the ostium
    wide = f[np.linalg.norm(cen - v[apex], axis=1) > 2.5 * edge]
    assert aneurysm_holes(wide, lab) == []
    assert "2 ostium rings" in ostium_ring(wide, lab)[1][0]
    with pytest.raises(Excluded, match="2 ostium rings"):
        to_sample(v, wide, lab, dataset="intra", case_id="X")
