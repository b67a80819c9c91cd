"""Tetrahedral export: volumes, orientation, tags, files read back, real data, bad input."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import trimesh

pytest.importorskip("pytetwild")

from synva_lite import SynVAInputError, generate_sample  # noqa: E402
from synva_lite import cfd  # noqa: E402
from synva_lite.geometry.topology import boundary_loops, edge_use_counts  # noqa: E402


def _edges(f):
    return np.vstack([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])


@pytest.fixture(scope="module")
def sample():
    # pytetwild is not deterministic (the tets change from run to run, even on one thread), so the
    # tag areas below vary: with seed 0's small sac (area 2.1 inlet radii squared, a few faces at the
    # COARSE edge length) the aneurysm tag area spread -3.5 % to +7.9 % over 30 runs; with seed 7's
    # (7.9 r^2, also a bifurcation sac) -2.5 % to +0.5 % over 8, the other tags within 1.6 %
    return generate_sample(seed=7)


@pytest.fixture(scope="module")
def tet(sample):
    return cfd.tetrahedralize(sample, cfd.COARSE, progress=False)


def test_export_leaves_the_working_directory_unchanged(sample, tmp_path, monkeypatch):
    """fTetWild writes <prefix>__tracked_surface.stl into the current directory; the export must not."""
    monkeypatch.chdir(tmp_path)
    before = sorted(p.name for p in tmp_path.iterdir())
    cfd.tetrahedralize(sample, cfd.COARSE, progress=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_volume_orientation_and_closed_boundary(tet):
    vol = cfd.tet_volumes(tet.points, tet.tets)
    assert (vol > 0).all()
    closed = trimesh.Trimesh(tet.surface_vertices, tet.surface_faces, process=False)
    assert closed.is_watertight and closed.volume > 0
    assert vol.sum() == pytest.approx(closed.volume, rel=0.01)
    assert np.all(edge_use_counts(_edges(tet.boundary_faces)) == 2)  # the tet boundary is closed
    # outward: the boundary's signed volume equals the tets' volume
    b = trimesh.Trimesh(tet.points, tet.boundary_faces, process=False)
    assert b.volume == pytest.approx(vol.sum(), rel=1e-9)


def test_tags_cover_the_surface(tet, sample):
    names = [n for n in tet.tag_ids if n != "fluid"]
    assert names.count("inlet") == 1
    assert sorted(n for n in names if n.startswith("outlet")) == ["outlet_1", "outlet_2"]
    assert "aneurysm" in names and "wall" in names
    assert set(np.unique(tet.boundary_tags)) == {tet.tag_ids[n] for n in names}
    r = tet.report
    total = sum(r["tags"][n]["area"] for n in names)
    closed = trimesh.Trimesh(tet.surface_vertices, tet.surface_faces, process=False)
    assert total == pytest.approx(closed.area, rel=0.01)
    for n in names:  # each tag's area matches the input surface's
        assert r["tags"][n]["area"] == pytest.approx(r["tags"][n]["area_input_surface"], rel=0.05), n
    # the aneurysm tag sits on the aneurysm: its area is the sample's aneurysm area (physical units)
    scale = sample.meta["normalization"]["scale"]
    assert r["tags"]["aneurysm"]["area_input_surface"] == pytest.approx(sample.morphology["A_A"] * scale ** 2, rel=0.1)
    # the inlet is the parent vessel end, the largest opening of a Murray bifurcation
    radii = sample.radii * scale
    assert r["inlet"]["radius"] == pytest.approx(radii[0], rel=0.1)
    assert r["inlet"]["area"] == pytest.approx(np.pi * r["inlet"]["radius"] ** 2, rel=0.1)
    # the inlet normal points into the fluid: towards the tet centroid, along the parent centerline
    n_in = np.asarray(r["inlet"]["normal_into_domain"])
    c_in = np.asarray(r["inlet"]["center"])
    assert np.linalg.norm(n_in) == pytest.approx(1.0)
    assert np.dot(n_in, tet.points.mean(axis=0) - c_in) > 0
    cl = sample.to_physical(np.asarray(sample.centerlines[0]))
    tangent = (cl[-6] - cl[-1]) / np.linalg.norm(cl[-6] - cl[-1])  # from the inlet end inwards
    assert np.dot(n_in, tangent) > 0.9


def test_quality_figures(tet):
    q = tet.report["quality"]
    assert q["nonpositive_tets"] == 0
    assert 0 < q["min_dihedral_deg"] < 70.6 < q["max_dihedral_deg"] < 180
    assert 0 < q["radius_ratio"]["min"] <= q["radius_ratio"]["median"] <= 1
    # an independent computation: dihedral angles from edge-orthogonal vectors, the circumradius from
    # the Cayley-Menger-free formula |a|^2 (b x c) + |b|^2 (c x a) + |c|^2 (a x b) / (12 V)
    p = tet.points[tet.tets]
    a, b, c = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], p[:, 3] - p[:, 0]
    vol6 = np.abs(np.einsum("ij,ij->i", a, np.cross(b, c)))
    num = (np.sum(a * a, 1)[:, None] * np.cross(b, c) + np.sum(b * b, 1)[:, None] * np.cross(c, a)
           + np.sum(c * c, 1)[:, None] * np.cross(a, b))
    r_circ = np.linalg.norm(num, axis=1) / (2 * vol6)
    area = sum(0.5 * np.linalg.norm(np.cross(p[:, j] - p[:, i], p[:, k] - p[:, i]), axis=1)
               for i, j, k in ((1, 2, 3), (0, 2, 3), (0, 1, 3), (0, 1, 2)))
    rr = 3 * (vol6 / 2 / area) / r_circ
    assert q["radius_ratio"]["min"] == pytest.approx(rr.min(), rel=1e-6)
    assert q["radius_ratio"]["median"] == pytest.approx(np.median(rr), rel=1e-6)
    assert q["radius_ratio_histogram"] == np.histogram(rr, bins=10, range=(0, 1))[0].tolist()
    dih = []
    for (i, j), (k, m) in (((0, 1), (2, 3)), ((0, 2), (1, 3)), ((0, 3), (1, 2)), ((1, 2), (0, 3)), ((1, 3), (0, 2)),
                           ((2, 3), (0, 1))):
        e = p[:, j] - p[:, i]
        e /= np.linalg.norm(e, axis=1, keepdims=True)
        u = p[:, k] - p[:, i] - np.sum((p[:, k] - p[:, i]) * e, 1)[:, None] * e
        w = p[:, m] - p[:, i] - np.sum((p[:, m] - p[:, i]) * e, 1)[:, None] * e
        cosang = np.sum(u * w, 1) / (np.linalg.norm(u, axis=1) * np.linalg.norm(w, axis=1))
        dih.append(np.degrees(np.arccos(np.clip(cosang, -1, 1))))
    dih = np.concatenate(dih)
    assert q["min_dihedral_deg"] == pytest.approx(dih.min(), abs=1e-6)
    assert q["max_dihedral_deg"] == pytest.approx(dih.max(), abs=1e-6)


def test_files_read_back_with_tags(tet, tmp_path):
    import meshio

    paths = cfd.write_tet(tet, tmp_path / "case.msh")
    m = meshio.read(paths["mesh"])
    assert set(m.field_data) == set(tet.tag_ids)
    phys = dict(zip([c.type for c in m.cells], m.cell_data["gmsh:physical"]))
    assert len(phys["tetra"]) == len(tet.tets) and set(phys["tetra"]) == {cfd.FLUID}
    assert np.array_equal(np.sort(phys["triangle"]), np.sort(tet.boundary_tags))
    side = json.loads(paths["sidecar"].read_text())
    assert side["tag_ids"] == tet.tag_ids and side["file"] == "case.msh"
    assert side["inlet"]["area"] > 0
    v = meshio.read(cfd.write_tet(tet, tmp_path / "case.vtu")["mesh"])
    tags = dict(zip([c.type for c in v.cells], v.cell_data["tag"]))
    assert np.array_equal(tags["triangle"], tet.boundary_tags)
    assert np.allclose(v.points, tet.points)
    assert not list(tmp_path.glob(".*"))  # no temporary files left


def test_cap_and_extension_geometry():
    # a unit circle loop: the cap is a flat disc with the polygon's area and Euler characteristic 1
    k = 40
    th = 2 * np.pi * np.arange(k) / k
    pts = np.column_stack([np.cos(th), np.sin(th), np.zeros(k)])
    newp, faces = cfd.cap_loop(pts, np.arange(k), np.zeros(3), np.array([0, 0, 1.0]))
    allp = np.vstack([pts, newp])
    m = trimesh.Trimesh(allp, faces, process=False)
    assert len(newp) > 10  # interior lattice points, not a fan
    assert m.area == pytest.approx(0.5 * k * np.sin(2 * np.pi / k), rel=1e-9)
    assert np.allclose(allp[:, 2], 0)
    assert len(allp) - len(np.unique(np.sort(_edges(faces), axis=1), axis=0)) + len(faces) == 1
    assert len(boundary_loops(faces)) == 1
    # the worst cap triangle is not a sliver
    q = 4 * np.sqrt(3) * m.area_faces / (np.linalg.norm(allp[faces] - allp[np.roll(faces, 1, 1)], axis=2) ** 2).sum(1)
    assert q.min() > 0.3
    # an extension of 2 diameters ends 4 radii out, on a circle
    op = cfd.Opening(loop=np.arange(k), center=np.zeros(3), normal=np.array([0, 0, 1.0]), radius=1.0)
    ring_pts, ring_faces, end = cfd.extend_opening(pts, op, 4.0, 0.2)
    allp = np.vstack([pts, ring_pts])
    assert np.allclose(allp[end, 2], 4.0)
    assert np.allclose(np.linalg.norm(allp[end, :2], axis=1), 1.0)
    assert len(ring_faces) == 2 * k * 20


def test_regular_tet_quality():
    p = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], float)
    q = cfd.tet_quality(p, np.array([[0, 1, 2, 3]]))
    assert q["radius_ratio"]["min"] == pytest.approx(1.0)
    assert q["min_dihedral_deg"] == pytest.approx(np.degrees(np.arccos(1 / 3)))


def test_flow_extensions_add_volume(sample):
    p = cfd.TetParams(edge_length=0.8, epsilon=2e-3, num_opt_iter=0, flow_extensions=1.0)
    openings = cfd.find_openings(sample.to_physical(sample.vertices), sample.faces)
    tm = cfd.tetrahedralize(sample, p, progress=False)
    base = cfd.tetrahedralize(sample, cfd.TetParams(edge_length=0.8, epsilon=2e-3, num_opt_iter=0), progress=False)
    added = sum(np.pi * o.radius ** 2 * 2 * o.radius for o in openings)
    assert tm.report["volume"]["tets"] - base.report["volume"]["tets"] == pytest.approx(added, rel=0.05)
    assert tm.report["inlet"]["flow_extension_length"] == pytest.approx(2 * openings[0].radius)


@pytest.mark.realdata
def test_aneurisk_artery(realdata, tmp_path):
    path = realdata / "aneurisk" / "artery.vtp"
    if not path.exists():
        pytest.skip("aneurisk/artery.vtp not present")
    out = tmp_path / "artery.msh"
    r = subprocess.run([sys.executable, "-m", "synva_lite.cli", "export-tet", str(path), "--out", str(out),
                        "--coarse"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    side = json.loads((tmp_path / "artery.msh.json").read_text())
    assert sorted(side["tag_ids"]) == ["fluid", "inlet", "outlet_1", "outlet_2", "wall"]
    assert abs(side["volume"]["relative_difference"]) < 0.01
    assert side["quality"]["nonpositive_tets"] == 0
    assert side["inlet"]["radius"] >= max(o["radius"] for o in side["outlets"])


def test_bad_input(tmp_path, tet):
    with pytest.raises(SynVAInputError, match="openings"):
        cfd.tetrahedralize(trimesh.creation.icosphere(2), progress=False)
    with pytest.raises(SynVAInputError, match="source"):
        cfd.tetrahedralize(42, progress=False)
    with pytest.raises(SynVAInputError, match="source"):
        cfd.tetrahedralize(tmp_path / "missing.vtp", progress=False)
    with pytest.raises(SynVAInputError, match="edge_length"):
        cfd.TetParams(edge_length=0)
    with pytest.raises(SynVAInputError, match="flow_extensions"):
        cfd.TetParams(flow_extensions=-1)
    with pytest.raises(SynVAInputError, match="extension"):
        cfd.write_tet(tet, tmp_path / "noext")
    with pytest.raises(SynVAInputError, match="extension '.nosuchformat'; tetrahedral mesh formats: .msh"):
        cfd.write_tet(tet, tmp_path / "case.nosuchformat")
    with pytest.raises(SynVAInputError, match="extension '.stl'"):  # before any tetrahedralisation
        cfd.export_tet(tmp_path / "missing.vtp", tmp_path / "case.stl")
    assert not list(tmp_path.iterdir())
    # a surface with a non-manifold opening cannot be closed
    box = trimesh.creation.box()
    f = np.vstack([box.faces[2:], box.faces[2:3]])  # two faces removed, one duplicated
    with pytest.raises(SynVAInputError, match="closed|openings"):
        cfd.tetrahedralize(trimesh.Trimesh(box.vertices, f, process=False), progress=False)
