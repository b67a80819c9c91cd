import json
import multiprocessing as mp

import numpy as np
import pytest

import synva_lite
from synva_lite import SynVAFormatError, SynVAInputError, generate_sample, load_sample
from synva_lite.geometry.topology import boundary_loops
from synva_lite.labeled import submeshes
from synva_lite.procedural.ostium import Ostium
from synva_lite.sample import FILES

N_SEEDS = 200
# Worker processes are spawned, not forked: a fork copies the parent's embree (trimesh's ray caster)
# thread pool in whatever state earlier tests left it, and a forked worker hung for good inside
# embree's first ray query (CI, session 25).
SPAWN = mp.get_context("spawn")


def _summary(seed, placement="paper"):
    params = synva_lite.override(synva_lite.SampleParams(), **{"aneurysm.placement": placement})
    s = generate_sample(seed=seed, params=params)
    lab = s.labels
    vmask, amask = submeshes(s.faces, lab)
    rings = boundary_loops(s.faces[amask])
    return dict(seed=seed, ok=s.validate()["ok"], counts=np.bincount(lab, minlength=3).tolist(),
                loops=len(boundary_loops(s.faces)), maxabs=float(np.abs(s.vertices).max()),
                rings=len(rings), ring_closed=bool(len(rings) == 1 and np.all(lab[rings[0]] == 2)),
                cover=bool(np.all(vmask | amask)), strategy=s.meta["strategy"], bleb=s.meta["bleb"],
                outward=s.meta["ostium_info"].get("outward"), attempts=s.meta["attempts"]["total"],
                morphology=s.morphology["physical"])


def _summary_neck(seed):
    return _summary(seed, "neck")


@pytest.fixture(scope="module")
def many():
    with SPAWN.Pool(2) as pool:
        return pool.map(_summary, range(N_SEEDS), chunksize=4)


def test_two_hundred_seeds_all_valid(many):
    assert len(many) == N_SEEDS
    for r in many:
        assert r["ok"], r
        assert all(c > 0 for c in r["counts"]), r
        assert r["loops"] == 3, r
        assert r["maxabs"] <= 1.0 + 1e-12, r
        assert r["rings"] == 1 and r["ring_closed"], r
        assert r["cover"], r


def _paper_statements(summary) -> dict:
    """The paper's statements about its P1 dataset (Appendix "Dataset"), measured."""
    from synva_lite.morphology import shape_summary

    m = shape_summary([r["morphology"] for r in summary])
    return {"heights below widths": m["share_H_max_lt_W_max"] >= 0.85 and m["share_H_ortho_lt_W_ortho"] >= 0.85,
            "broad necks": m["median_N_avg_over_D_max"] >= 0.7,
            "EI narrower than NSI and UI": m["iqr_EI"] < min(m["iqr_NSI"], m["iqr_UI"])}


def test_default_placement_has_the_papers_shapes(many):
    """Wide, broad-necked sacs (the paper's dataset) with the sac sphere centred at the ostium."""
    assert synva_lite.SampleParams().aneurysm.placement == "paper"
    assert _paper_statements(many) == dict.fromkeys(_paper_statements(many), True)


def test_neck_placement_does_not():
    """The earlier default (the sac pushed out to a 0.7 neck) gives tall narrow-necked sacs: the same
    check fails, so it can fail. 40 seeds are enough: on 200 the shares are 0.36 and 0.46 (the check
    wants 0.85) and the median neck ratio 0.53 (it wants 0.7), several standard errors away at n = 40."""
    with SPAWN.Pool(2) as pool:
        neck = pool.map(_summary_neck, range(40), chunksize=4)
    st = _paper_statements(neck)
    assert not st["heights below widths"] and not st["broad necks"]


def test_strategy_and_bleb_probabilities(many):
    bif = np.mean([r["strategy"] == "bifurcation" for r in many])
    bleb = np.mean([r["bleb"] for r in many])
    # binomial standard errors over 200 seeds: 0.035 and 0.032; allow about 3.5 of them
    assert 0.38 <= bif <= 0.62, bif
    assert 0.19 <= bleb <= 0.41, bleb
    outward = [r["outward"] for r in many if r["strategy"] == "curvature"]
    assert 0.75 <= np.mean(outward) <= 0.99


def test_labels_match_construction_truth():
    for seed in (0, 2, 7):
        s = generate_sample(seed=seed, keep_parts=True, morphology=False)
        phys = s.to_physical(s.vertices)
        vessel, sac = s.parts["vessel"].mesh, s.parts["sac"].mesh
        an = phys[s.labels == 1]
        # aneurysm vertices lie on the sac side: outside the healthy vessel
        assert (~vessel.contains(an)).mean() >= 0.99
        # vessel vertices are not inside the sac
        assert (~sac.contains(phys[s.labels == 0])).mean() >= 0.99


def test_raycast_labeling_oversegments_and_provenance_is_default():
    from synva_lite.geometry.boolean import union_with_provenance
    from synva_lite.procedural.labeling import raycast_labels, transfer_face_labels
    s = generate_sample(seed=0, keep_parts=True, morphology=False)
    vessel, sac = s.parts["vessel"].mesh, s.parts["sac"]
    union, source = union_with_provenance([vessel, sac.mesh])
    phys = s.to_physical(s.vertices)
    # independent truth: a vertex of the sac side lies outside the healthy vessel
    truth = ~vessel.contains(phys)
    ray = raycast_labels(phys, s.faces, sac.mesh, tolerance=0.05 * sac.radius)
    # it sees the sac ...
    assert ray[truth].mean() > 0.9
    # ... and the vessel wall across the neck as well
    assert ray.sum() > 2 * truth.sum()
    # the default (provenance) labels agree with the truth away from the seam
    prov = transfer_face_labels(phys, union.vertices, union.faces, source) == 1
    assert (prov == truth).mean() > 0.97
    assert synva_lite.SampleParams().assemble.labeling == "provenance"


def test_healthy_sample_same_format(tmp_path):
    s = generate_sample(seed=3, aneurysm=False)
    assert set(np.unique(s.labels)) == {0}
    rep = s.validate()
    assert rep["ok"] and rep["boundary_loops"] == 3
    s.save(tmp_path / "h")
    assert sorted(p.name for p in (tmp_path / "h").iterdir()) == sorted(FILES)
    t = load_sample(tmp_path / "h")
    assert not t.has_aneurysm


def test_forced_strategy_and_manual_ostium():
    s = generate_sample(seed=4, strategy="curvature", morphology=False)
    assert s.meta["strategy"] == "curvature"
    s = generate_sample(seed=4, strategy="bifurcation", morphology=False)
    assert s.meta["strategy"] == "bifurcation"
    v = synva_lite.generate_vessel(seed=4)
    i = int(np.argmax(v.mesh.vertex_normals[:, 0]))
    ost = Ostium(point=v.mesh.vertices[i], normal=v.mesh.vertex_normals[i], vessel_radius=float(v.radii[0]))
    m = generate_sample(seed=4, ostium=ost, morphology=False)
    assert m.meta["strategy"] == "manual" and m.validate()["ok"]


def test_round_trip_and_deterministic_bytes(tmp_path):
    a = generate_sample(seed=5)
    b = generate_sample(seed=5)
    fa, fb = a.file_bytes(), b.file_bytes()
    for name in FILES:
        if name == "meta.json":
            ma, mb = json.loads(fa[name]), json.loads(fb[name])
            ma.pop("timings_seconds"), mb.pop("timings_seconds")
            assert ma == mb
        else:
            assert fa[name] == fb[name], name
    a.save(tmp_path / "s")
    c = load_sample(tmp_path / "s")
    np.testing.assert_array_equal(c.vertices, a.vertices)
    np.testing.assert_array_equal(c.faces, a.faces)
    np.testing.assert_array_equal(c.labels, a.labels)
    assert c.ostium == json.loads(json.dumps(a.ostium))
    for p, q in zip(c.centerlines, a.centerlines):
        np.testing.assert_array_equal(p, q)
    # readable without synva_lite
    import trimesh
    m = trimesh.load(tmp_path / "s" / "mesh.ply", process=False)
    np.testing.assert_allclose(m.vertices, a.vertices)
    assert np.load(tmp_path / "s" / "labels.npy").dtype == np.int8


def test_damaged_folder_errors(tmp_path):
    s = generate_sample(seed=6, morphology=False)
    d = s.save(tmp_path / "s")
    data = (d / "mesh.ply").read_bytes()
    (d / "mesh.ply").write_bytes(data[: len(data) // 2])
    with pytest.raises(SynVAFormatError, match="mesh.ply"):
        load_sample(d)
    s.save(d)  # overwrite restores it
    load_sample(d)
    (d / "labels.npy").unlink()
    with pytest.raises(SynVAFormatError, match="labels.npy"):
        load_sample(d)
    s.save(d)
    np.save(d / "labels.npy", np.zeros(3, np.int8))
    with pytest.raises(SynVAFormatError, match="labels.npy"):
        load_sample(d)
    with pytest.raises(SynVAFormatError, match="not a sample folder"):
        load_sample(tmp_path / "nope")


def test_bad_arguments():
    with pytest.raises(SynVAInputError, match="strategy"):
        generate_sample(seed=0, strategy="random")
    with pytest.raises(SynVAInputError, match="ostium"):
        generate_sample(seed=0, ostium="here")


_HASH_SCRIPT = """
import hashlib, json, sys
import synva_lite
for seed in range(4):
    files = synva_lite.generate_sample(seed=seed).file_bytes()
    meta = json.loads(files.pop("meta.json"))
    meta.pop("timings_seconds")
    files["meta.json"] = json.dumps(meta, sort_keys=True).encode()
    print(seed, hashlib.sha256(b"".join(files[k] for k in sorted(files))).hexdigest())
"""


def test_same_bytes_across_concurrent_processes():
    # libraries with internal threads (pymeshlab's APSS, manifold3d) once made runs differ under load
    import subprocess
    import sys
    procs = [subprocess.Popen([sys.executable, "-c", _HASH_SCRIPT], stdout=subprocess.PIPE, text=True)
             for _ in range(3)]
    outs = [p.communicate(timeout=600)[0] for p in procs]
    assert all(p.returncode == 0 for p in procs)
    assert len(outs[0].splitlines()) == 4
    assert outs[0] == outs[1] == outs[2]


def test_dome_placement_keeps_p1s_height_on_a_narrower_neck():
    """Editing's "dome": from the same draws as "paper", the sac rises as high above the ostium
    plane (R (1 + stretch)), is as wide (R), and meets the plane in the neck circle."""
    from synva_lite.procedural.aneurysm import AneurysmParams, generate_sac
    from synva_lite.procedural.ostium import Ostium

    quiet = synva_lite.override(AneurysmParams(), **{"noise.iterations": 0, "p_bleb": 0.0})
    o = Ostium(point=np.zeros(3), normal=np.array([0.0, 0.0, 1.0]), vessel_radius=1.0, strategy="manual")
    for seed in range(5):
        paper = generate_sac(o, seed, quiet)
        dome = generate_sac(o, seed, synva_lite.override(quiet, placement="dome", neck_fraction=0.6))
        R, s = paper.draws["radius"], paper.draws["stretch"]
        assert dome.draws["radius"] == R and dome.draws["stretch"] == s
        top = np.asarray(dome.mesh.vertices)[:, 2].max()
        assert top == pytest.approx(np.asarray(paper.mesh.vertices)[:, 2].max(), rel=1e-3)
        assert top == pytest.approx(R * (1 + s), rel=2e-3)
        # the section by the ostium plane z = 0 is the neck circle (slice the mesh there)
        sec = dome.mesh.section(plane_origin=[0, 0, 0], plane_normal=[0, 0, 1])
        rad = np.linalg.norm(np.asarray(sec.vertices)[:, :2], axis=1)
        assert rad.mean() == pytest.approx(0.6 * min(R, 1.0), rel=0.01)
        lateral = np.linalg.norm(np.asarray(dome.mesh.vertices)[:, :2], axis=1).max()
        assert lateral == pytest.approx(R, rel=2e-3)
