"""Aneurysm editing: ostium placement, clipping, stitching, the P1 generator on any vessel, the GUI."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from synva_lite import SynVAInputError, generate_sample, load_sample
from synva_lite import editing as E
from synva_lite.geometry.topology import boundary_edges, boundary_loops, edge_use_counts


def _edges(f):
    return np.vstack([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])


def _interior_vertex(v, f, rank=200):
    b = np.unique(boundary_edges(f))
    d = cKDTree(v[b]).query(v)[0]
    return int(np.argsort(d)[-rank])


@pytest.fixture(scope="module")
def vessel():
    h = generate_sample(seed=0, aneurysm=False)
    return h.to_physical(h.vertices), h.faces, h


def test_place_ostium_normal_and_local_radius(vessel):
    v, f, h = vessel
    vid = _interior_vertex(v, f)
    o = E.place_ostium((v, f), vid)
    # outward: away from the nearest centerline point, whose radius is the local radius
    cl = np.vstack([h.to_physical(np.asarray(c)) for c in h.centerlines])
    r_cl = np.concatenate([np.full(len(c), r) for c, r in zip(h.centerlines, h.radii * h.meta["normalization"]["scale"])])
    j = cKDTree(cl).query(v[vid])[1]
    radial = v[vid] - cl[j]
    assert np.dot(o.normal, radial / np.linalg.norm(radial)) > 0.9
    assert o.vessel_radius == pytest.approx(r_cl[j], rel=0.2)
    assert np.allclose(o.inward, -o.normal)
    # a point off the surface snaps to a nearby vertex
    o2 = E.place_ostium((v, f), v[vid] + 0.01 * o.normal)
    assert np.linalg.norm(v[o2.vertex] - v[vid]) < 2 * o.edge_length
    # the contour radius is what the cut does: the opening's loop lies that far from the centroid, in the
    # tangent plane (0.7 local radii by default, or the radius asked for)
    for ost, want in ((o, 0.7 * r_cl[j]), (E.place_ostium((v, f), vid, radius=0.5), 0.5)):
        ov, _, loop, _ = E.clip_ostium((v, f), ost)
        p = np.asarray(ov)[loop] - ost.centroid
        p -= np.outer(p @ ost.normal, ost.normal)
        assert np.linalg.norm(p, axis=1).mean() == pytest.approx(want, rel=0.25 if ost is o else 0.05)


def test_clip_ostium_cuts_along_the_contour(vessel):
    v, f, _ = vessel
    o = E.place_ostium((v, f), _interior_vertex(v, f))
    ov, of, loop, lab = E.clip_ostium((v, f), o)
    assert len(boundary_loops(of)) == len(boundary_loops(f)) + 1
    rel = ov[loop] - o.centroid
    perp = np.linalg.norm(rel - np.outer(rel @ o.normal, o.normal), axis=1)
    assert np.abs(perp - o.contour_radius).max() < 0.06 * o.edge_length  # linear interpolation along cut edges
    assert len(lab) == len(ov) and not lab.any()
    # nothing changed away from the ostium
    far = np.linalg.norm(v - o.centroid, axis=1) > 3 * o.contour_radius
    assert cKDTree(ov).query(v[far])[0].max() == 0.0


def test_add_aneurysm_on_a_p1_vessel(vessel):
    v, f, _ = vessel
    o = E.place_ostium((v, f), _interior_vertex(v, f))
    s = E.add_aneurysm((v, f), o, rng=3)
    rep = s.validate()
    assert rep["ok"], rep["problems"]
    assert rep["boundary_loops"] == 3 and rep["faces_touching_0_and_1"] == 0
    assert rep["ostium_ring_vertices"] >= 8
    assert np.all(edge_use_counts(_edges(s.faces)) <= 2)
    assert trimesh.Trimesh(s.vertices, s.faces, process=False).is_winding_consistent
    assert E.self_intersections(s.vertices, s.faces) == 0
    m = s.morphology
    assert all(np.isfinite(m[k]) for k in ("A_A", "V_A", "D_max", "N_max", "NSI"))
    assert 0 <= m["NSI"] < 1 and m["V_A"] <= m["V_CH"] * (1 + 1e-9)
    # the snap moved the sac boundary by less than an edge: the loops lie on the same curve
    assert s.meta["edit"]["snap"]["mean"] < o.edge_length
    # the same seed gives the same bytes
    b1 = s.file_bytes()
    b2 = E.add_aneurysm((v, f), o, rng=3).file_bytes()
    assert all(b1[k] == b2[k] for k in b1 if k != "meta.json")
    assert E.add_aneurysm((v, f), o, rng=4).file_bytes()["mesh.ply"] != b1["mesh.ply"]


def test_scale_invariance(vessel):
    v, f, _ = vessel
    vid = _interior_vertex(v, f)
    s1 = E.add_aneurysm((v, f), E.place_ostium((v, f), vid), rng=1)
    s10 = E.add_aneurysm((10 * v, f), E.place_ostium((10 * v, f), vid), rng=1)
    assert len(s1.vertices) == len(s10.vertices)
    assert s10.morphology["physical"]["D_max"] == pytest.approx(10 * s1.morphology["physical"]["D_max"], rel=1e-3)
    assert s10.morphology["NSI"] == pytest.approx(s1.morphology["NSI"], abs=1e-4)


def _tube_and_cap(n_tube=40, n_cap=29, rot=1.3, reverse_cap=True):
    """An open tube (radius 1, z in [-3, 0]) and a hemisphere cap above z = 0 with its own ring."""
    th = 2 * np.pi * np.arange(n_tube) / n_tube
    rings = [np.column_stack([np.cos(th), np.sin(th), np.full(n_tube, z)]) for z in np.linspace(-3, 0, 13)]
    tv = np.vstack(rings)
    tf = []
    for j in range(12):
        a = j * n_tube + np.arange(n_tube)
        b = a + n_tube
        an, bn = np.roll(a, -1), np.roll(b, -1)
        tf += [np.column_stack([a, an, bn]), np.column_stack([a, bn, b])]
    tf = np.vstack(tf)
    top = 12 * n_tube + np.arange(n_tube)
    s = trimesh.creation.icosphere(4)
    cap_v, cap_f = np.asarray(s.vertices), np.asarray(s.faces)
    keep = (cap_v[cap_f][:, :, 2] > -1e-9).all(axis=1)
    cap = trimesh.Trimesh(cap_v, cap_f[keep], process=True)
    cv, cf = np.asarray(cap.vertices).copy(), np.asarray(cap.faces)
    c, si = np.cos(rot), np.sin(rot)
    cv = cv @ np.array([[c, -si, 0], [si, c, 0], [0, 0, 1]]).T
    loop = boundary_loops(cf)[0]
    cv, cf, loop = E.resample_loop(cv, cf, loop, n_cap)
    if reverse_cap:
        cf = cf[:, ::-1]
    return tv, tf, top, cv, cf


def test_stitch_loops_of_different_counts_and_rotations():
    for n_cap, rot, rev in ((29, 1.3, True), (57, -2.0, False), (40, 0.05, True)):
        tv, tf, top, cv, cf = _tube_and_cap(n_cap=n_cap, rot=rot, reverse_cap=rev)
        # the tube's top loop, ordered
        tl = [lp for lp in boundary_loops(tf) if np.allclose(tv[lp, 2], 0)][0]
        st = E.stitch(tv, tf, tl, cv, cf)
        V, F, lab = st["vertices"], st["faces"], st["labels"]
        cnt = edge_use_counts(_edges(F))
        assert cnt.max() == 2  # manifold
        loops = boundary_loops(F)
        assert len(loops) == 1 and np.allclose(V[loops[0], 2], -3)  # only the tube's bottom stays open
        m = trimesh.Trimesh(V, F, process=False)
        assert m.is_winding_consistent
        # a cup: Euler characteristic 1
        n_e = len(np.unique(np.sort(_edges(F), axis=1), axis=0))
        assert len(V) - n_e + len(F) == 1
        assert np.array_equal(np.flatnonzero(lab == 2), np.sort(tl))
        assert (lab[len(tv):] == 1).all()
        assert st["match"]["hungarian_agreement"] > 0.5
        assert E.self_intersections(V, F) == 0


def test_match_loops_recovers_rotation_and_direction():
    rng = np.random.default_rng(0)
    n = 37
    th = 2 * np.pi * np.arange(n) / n
    a = np.column_stack([np.cos(th), np.sin(th), 0.05 * rng.standard_normal(n)])
    for shift, rev in ((5, False), (20, True), (0, True)):
        order = np.roll(np.arange(n), -shift)
        b = a[order] + 0.01 * rng.standard_normal((n, 3))
        if rev:
            b = b[::-1]
        m = E.match_loops(a, b)
        assert np.allclose(b[m["order"]], a, atol=0.05)
        assert m["reversed"] == rev
    with pytest.raises(SynVAInputError, match="same vertex count"):
        E.match_loops(a, a[:-1])


def test_resample_loop_up_and_down():
    s = trimesh.creation.icosphere(3)
    v, f = np.asarray(s.vertices), np.asarray(s.faces)
    keep = (v[f][:, :, 2] > 0.1).all(axis=1)
    m = trimesh.Trimesh(v, f[keep], process=True)
    loop = boundary_loops(m.faces)[0]
    for n in (len(loop) - 7, len(loop) + 11, len(loop)):
        v2, f2, l2 = E.resample_loop(m.vertices, m.faces, loop, n)
        loops = boundary_loops(f2)
        assert len(loops) == 1 and len(loops[0]) == n == len(l2)
        assert set(loops[0]) == set(l2)
        assert edge_use_counts(_edges(f2)).max() == 2
        assert trimesh.Trimesh(v2, f2, process=False).is_winding_consistent


def test_custom_generator_interface(vessel):
    v, f, _ = vessel
    o = E.place_ostium((v, f), _interior_vertex(v, f))

    def dome(ostium, rng):  # an open hemisphere on the contour: the interface learned generators use
        s = trimesh.creation.icosphere(3, radius=ostium.contour_radius)
        sv, sf = np.asarray(s.vertices), np.asarray(s.faces)
        keep = (sv[sf][:, :, 2] > -1e-9).all(axis=1)
        d = trimesh.Trimesh(sv, sf[keep], process=True)
        z = ostium.normal
        x = np.cross(z, [1.0, 0, 0] if abs(z[0]) < 0.9 else [0, 1.0, 0])
        x /= np.linalg.norm(x)
        R = np.column_stack([x, np.cross(z, x), z])
        return np.asarray(d.vertices) @ R.T + ostium.centroid, np.asarray(d.faces)

    s = E.add_aneurysm((v, f), o, sac=dome, rng=0)
    rep = s.validate()
    assert rep["ok"], rep["problems"]
    assert s.meta["generator"] == "edit/callable"
    with pytest.raises(SynVAInputError, match="sac must be 'p1'"):
        E.add_aneurysm((v, f), o, sac="a2")
    with pytest.raises(SynVAInputError, match="sac must be 'p1'"):
        E.add_aneurysm((v, f), o, sac=3)
    with pytest.warns(DeprecationWarning, match="sac="):  # the old keyword still works
        old = E.add_aneurysm((v, f), o, generator=dome, rng=0)
    assert old.file_bytes() == s.file_bytes()


def test_gui_click_path_and_export(vessel, tmp_path):
    from synva_lite.editing.gui import OstiumEditor

    v, f, _ = vessel
    ed = OstiumEditor((v, f), seed=5)
    pl = ed.build_plotter(off_screen=True, export_dir=str(tmp_path / "x"))
    with pytest.raises(SynVAInputError, match="pick"):
        ed.generate()
    vid = _interior_vertex(v, f)
    o = ed.on_pick(v[vid] + 1e-3)  # what a click calls, with the picked point
    assert o.vertex == vid and ed.opened is not None
    ed.set_radius_factor(0.5)  # the slider callback
    assert ed.ostium.contour_radius == pytest.approx(0.5 * ed.ostium.vessel_radius)
    img = pl.screenshot(return_img=True)
    assert img.shape[2] == 3 and (img < 250).any()
    s = ed.generate()
    assert s.validate()["ok"] and ed.seed == 6
    out = ed.export(tmp_path / "edited")
    back = load_sample(out)
    assert np.array_equal(back.labels, s.labels)
    assert [h[0] for h in ed.history] == ["radius_factor", "pick", "radius_factor", "generate", "export"]
    from PIL import Image

    rgb = np.asarray(Image.open(ed.render(tmp_path / "r.png")).convert("RGB")).astype(int)
    # the rendering shows the generated aneurysm: red-dominant pixels (the aneurysm colour)
    red = (rgb[..., 0] > 150) & (rgb[..., 0] > rgb[..., 1] + 60) & (rgb[..., 0] > rgb[..., 2] + 60)
    assert red.mean() > 0.002
    pl.close()


def test_cli_edit_headless(vessel, tmp_path):
    from synva_lite.io import write_ply_atomic

    v, f, _ = vessel
    write_ply_atomic(tmp_path / "vessel.ply", v, f)
    vid = _interior_vertex(v, f)
    r = subprocess.run([sys.executable, "-m", "synva_lite.cli", "edit", str(tmp_path / "vessel.ply"), "--vertex",
                        str(vid), "--out", str(tmp_path / "s"), "--png", str(tmp_path / "s.png")],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert load_sample(tmp_path / "s").validate()["ok"] and (tmp_path / "s.png").is_file()


@pytest.mark.realdata
def test_intra_healthy_segment(realdata):
    path = realdata / "intra" / "generated" / "vessel" / "obj" / "ArteryObjAN1-0.obj"
    if not path.exists():
        pytest.skip("IntrA healthy segment not present")
    m = trimesh.load(path, process=False)
    v, f = np.asarray(m.vertices), np.asarray(m.faces)
    o = E.place_ostium((v, f), np.array([13.99, -45.11, -63.24]))
    s = E.add_aneurysm((v, f), o, rng=0)
    rep = s.validate()
    assert rep["ok"], rep["problems"]
    assert rep["boundary_loops"] == len(boundary_loops(f))
    assert E.self_intersections(s.vertices, s.faces) == 0


def test_bad_input(vessel):
    v, f, _ = vessel
    with pytest.raises(SynVAInputError, match="vertex_or_point"):
        E.place_ostium((v, f), len(v))
    with pytest.raises(SynVAInputError, match="vertex_or_point"):
        E.place_ostium((v, f), [0.0, 1.0])
    with pytest.raises(SynVAInputError, match="too large"):
        E.place_ostium((v, f), _interior_vertex(v, f), radius=100.0)
    with pytest.raises(SynVAInputError, match="mesh must"):
        E.place_ostium("not a mesh", 0)
    with pytest.raises(SynVAInputError, match="ostium must"):
        E.add_aneurysm((v, f), ostium=(0, 0, 0))
    # a contour reaching a vessel end does not give one new opening
    b = np.unique(boundary_edges(f))
    o = E.place_ostium((v, f), int(b[0]))
    with pytest.raises(SynVAInputError, match="openings"):
        E.clip_ostium((v, f), o)


def _t_junction(R=1.0, r_bar=1.0):
    """A parent tube along z meeting a bar along x at its top (the vmtk4aneurysms shape), closed."""
    parent = trimesh.creation.cylinder(radius=R, height=6.0, sections=64)
    parent.apply_translation([0, 0, -1.0])  # z from -4 to 2
    bar = trimesh.creation.cylinder(radius=r_bar, height=10.0, sections=64)
    bar.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
    bar.apply_translation([0, 0, 2.0])
    t = trimesh.boolean.union([parent, bar], engine="manifold")
    v, f = trimesh.remesh.subdivide_to_size(t.vertices, t.faces, max_edge=0.15)
    # split edges lie on chords: put the vertices of the bar's upper half back onto the bar
    up = (v[:, 2] > 2.0 + 0.3 * r_bar) & (np.abs(v[:, 0]) < 4.99)
    yz = v[up][:, 1:] - [0.0, 2.0]
    v[up, 1:] = [0.0, 2.0] + yz * (r_bar / np.linalg.norm(yz, axis=1, keepdims=True))
    return v, f


def test_local_radius_is_the_inscribed_ball_on_tubes_spheres_and_at_apexes():
    sphere = trimesh.creation.icosphere(4, radius=2.0)
    p = sphere.vertices[0]
    assert E.local_vessel_radius(sphere, p, -p) == pytest.approx(2.0, rel=0.01)
    tube = trimesh.creation.cylinder(radius=1.5, height=20.0, sections=128)
    v, f = trimesh.remesh.subdivide_to_size(tube.vertices, tube.faces, max_edge=0.2)
    side = np.abs(v[:, 2]) < 9.999
    v[side, :2] *= 1.5 / np.linalg.norm(v[side, :2], axis=1, keepdims=True)  # every vertex on the cylinder
    o = E.place_ostium((v, f), np.array([1.5, 0.0, 0.0]))
    assert o.vessel_radius == pytest.approx(1.5, rel=0.02)
    # the top of a T: the inward normal runs down the parent (a ray finds the far end of the parent,
    # 6 away), while the largest ball touching the wall there has the bar's radius
    v, f = _t_junction(R=1.0, r_bar=1.2)
    o = E.place_ostium((v, f), np.array([0.0, 0.0, 3.2]))
    assert np.dot(o.normal, [0, 0, 1]) > 0.99
    assert o.vessel_radius == pytest.approx(1.2, rel=0.1)
    with pytest.raises(SynVAInputError, match="inward"):
        E.local_vessel_radius(sphere, p, p)  # outward: nothing in front


def test_apex_of_p1_vessels_gets_a_vessel_sized_ostium_and_sac():
    """At P1's own bifurcation ostium (truth: the mean child radius), the local radius and the sac."""
    for seed in (1, 4):
        s = generate_sample(seed, strategy="bifurcation", keep_parts=True)
        ost, m = s.parts["ostium"], s.parts["vessel"].mesh
        o = E.place_ostium(m, int(np.argmin(np.linalg.norm(np.asarray(m.vertices) - ost.point, axis=1))))
        assert 0.7 * ost.vessel_radius < o.vessel_radius < 1.15 * ost.vessel_radius
        assert o.contour_radius <= 1.2 * ost.vessel_radius
        e = E.add_aneurysm(m, o, rng=seed)
        assert e.validate()["ok"]
        # P1's own sacs on 20 such vessels: D_max 1.87 to 4.64 vessel radii (bench_editing.py --p1-draws 8)
        assert 1.5 < e.morphology["physical"]["D_max"] / ost.vessel_radius < 4.8


def test_apex_of_the_vmtk4aneurysms_t_junction(realdata):
    d = realdata / "vmtk4aneurysms"
    healthy = trimesh.load(d / "aneurysm_model_healthy_vasculature.stl")
    real = trimesh.load(d / "aneurysm_vascular_model.stl")
    far = cKDTree(healthy.vertices).query(real.vertices)[0] > 0.3
    sac = np.asarray(real.vertices)[far]
    d_real = float(np.ptp(sac, axis=0).max())  # about 5.0 across
    apex = int(cKDTree(healthy.vertices).query(sac.mean(axis=0))[1])
    o = E.place_ostium(healthy, apex)
    r_vessel = 0.5 * float(np.ptp(healthy.vertices[:, 1]))  # the bar's radius (its y extent / 2)
    assert 0.7 * r_vessel < o.vessel_radius < 1.2 * r_vessel  # the inward ray gave 3.3 vessel radii
    assert o.contour_radius <= 1.2 * o.vessel_radius
    s = E.add_aneurysm(healthy, o, rng=0)
    assert s.validate()["ok"]
    assert 0.5 * d_real < s.morphology["physical"]["D_max"] < 2.0 * d_real  # was 16.3, three times the real one
