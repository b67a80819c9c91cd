"""The ostium picker in a real browser: `synva edit MESH --web` served, headless Chromium clicking it.

CI installs Chromium and its driver (`.ci/run`) and sets SYNVA_REQUIRE_BROWSER=1, so there a missing
browser fails the test; elsewhere it skips with the reason.
"""

import asyncio
import os
import shutil
import urllib.request

import numpy as np
import pytest
import trimesh

from synva_lite import generate_vessel
from synva_lite.palette import LABEL_COLORS
from synva_lite.sample import load_sample


def _need(ok: bool, reason: str):
    if ok:
        return
    if os.environ.get("SYNVA_REQUIRE_BROWSER") == "1":
        pytest.fail(reason)
    pytest.skip(reason)


def _need_trame():
    try:
        import trame  # noqa: F401
        import trame_pyvista  # noqa: F401
    except ImportError as exc:
        _need(False, f"the web picker needs trame and trame-pyvista ({exc})")


def camera_ray(camera: dict, window, x: float, y: float):
    """The world ray through display pixel (x, y) (origin bottom left) of a perspective camera.

    Written from the pinhole model, independently of VTK's picker: the server picks with VTK, the test
    predicts the point with this ray and trimesh's ray casting.
    """
    pos, foc, up = (np.asarray(camera[k], float) for k in ("position", "focal_point", "view_up"))
    w, h = window
    d = (foc - pos) / np.linalg.norm(foc - pos)
    r = np.cross(d, up)
    r /= np.linalg.norm(r)
    u = np.cross(r, d)
    t = np.tan(np.radians(camera["view_angle"]) / 2)
    nx, ny = 2.0 * x / w - 1.0, 2.0 * y / h - 1.0
    ray = d + nx * t * (w / h) * r + ny * t * u
    return pos, ray / np.linalg.norm(ray)


def _aneurysm_pixels(img) -> int:
    """Pixels nearer the aneurysm colour than the vessel and ostium colours, and clearly red."""
    px = img.reshape(-1, 3).astype(float)
    dist = np.linalg.norm(px[:, None, :] - LABEL_COLORS[None].astype(float), axis=2)
    red = (px[:, 0] > 110) & (px[:, 0] > 1.8 * px[:, 1]) & (px[:, 0] > 1.8 * px[:, 2])
    return int(np.count_nonzero((dist.argmin(1) == 1) & red))


def test_web_picker_in_headless_chromium(tmp_path):
    _need_trame()
    try:
        import selenium  # noqa: F401
    except ImportError:
        _need(False, "the browser test needs selenium (pip install selenium)")
    _need(bool(shutil.which("chromium") and shutil.which("chromedriver")),
          "no Chromium for the browser test (Debian: apt-get install chromium chromium-driver)")
    from web_page import PickerPage, serve_in_subprocess

    hv = generate_vessel(seed=0)
    mesh = trimesh.Trimesh(hv.mesh.vertices, hv.mesh.faces, process=False)
    ply = tmp_path / "vessel.ply"
    mesh.export(ply)
    proc, url = serve_in_subprocess(ply, tmp_path / "edited")
    page = None
    try:
        page = PickerPage(url)
        # a corner of the view is background: the click is recorded, no ostium is placed
        miss = page.click_view(4, 4)
        assert miss["point"] is None and page.state()["ostium"] is None
        assert "no vessel surface" in page.text("error")

        # choose a pixel on the vessel from the camera the server reported, by ray casting with trimesh
        cam, (w, h) = miss["camera"], miss["window"]
        _, _, W, H = page.view_rect()
        best = None
        for cy in range(8, int(H) - 8, 6):
            for cx in range(8, int(W) - 8, 6):
                # PickerPage clicks at whole-pixel offsets from the centre; predict that pixel exactly
                px, py = W // 2 + int(cx - W // 2), H // 2 + int(cy - H // 2)
                dx, dy = px * w / W, (H - py) * h / H
                o, ray = camera_ray(cam, (w, h), dx, dy)
                loc, _, tri = mesh.ray.intersects_location([o], [ray])
                if not len(loc):
                    continue
                k = np.argmin(np.linalg.norm(loc - o, axis=1))
                facing = -float(mesh.face_normals[tri[k]] @ ray)
                score = np.hypot(cx - W / 2, cy - H / 2)
                if facing > 0.7 and (best is None or score < best[0]):
                    best = (score, cx, cy, (dx, dy), loc[k])
        assert best is not None, "no front-facing vessel pixel in the view"
        _, cx, cy, disp, expected = best
        pick = page.click_view(cx, cy)
        assert np.allclose(pick["display"], disp, atol=1.0), (pick["display"], disp)
        assert pick["point"] is not None and np.linalg.norm(np.subtract(pick["point"], expected)) < 0.1 * mesh.edges_unique_length.mean()
        ost = page.state()["ostium"]
        landed = mesh.vertices[ost["vertex"]]
        assert np.linalg.norm(landed - expected) <= ost["edge_length"], (landed, expected, ost)
        assert _aneurysm_pixels(page.screenshot()) < 50  # the cut preview: grey vessel, yellow contour

        st = page.press("generate", until=lambda s: s["valid"] is not None)
        assert st["valid"] is True and st["aneurysm_vertices"] > 50, (st, page.text("error"))
        shot = tmp_path / "generated.png"
        page.screenshot(shot)
        from PIL import Image

        assert _aneurysm_pixels(np.asarray(Image.open(shot).convert("RGB"))) > 400

        st = page.press("export", until=lambda s: s["exported"])
        s = load_sample(st["exported"])
        rep = s.validate()
        assert rep["ok"] and int(rep["label_counts"]["1"]) == st["aneurysm_vertices"]
        assert set(np.unique(s.labels)) == {0, 1, 2}
    finally:
        if page is not None:
            page.close()
        proc.terminate()
        proc.wait(20)


def test_web_picker_starts_as_a_task_in_a_running_event_loop(tmp_path):
    """The JupyterLab path: `await app.ready` starts the server inside the kernel's loop on a free port."""
    _need_trame()
    from synva_lite.editing.gui import OstiumEditor

    hv = generate_vessel(seed=1)
    app = OstiumEditor(hv.mesh).web(export_dir=tmp_path / "out")

    async def main():
        await app.ready
        url = app.ui.url
        assert url.startswith("http://") and ":0/" not in url
        html = await asyncio.get_running_loop().run_in_executor(
            None, lambda: urllib.request.urlopen(url, timeout=20).read().decode())
        await app.server.stop()
        return url, html

    url, html = asyncio.run(main())
    assert "<html" in html.lower()
    # a pick through the same code path a click takes: a pixel at the centre of the render window
    w, h = app.plotter.window_size
    for x, y in ((w / 2, h / 2), (w * 0.45, h * 0.5), (w * 0.55, h * 0.5)):
        if app.pick_display(x, y) is not None:
            break
    st = app.server.state
    assert st.ostium is not None and st.error == ""
    lp = st.last_pick
    assert lp["window"] == [w, h] and np.isfinite(lp["point"]).all()
    # the slider: a new radius factor in the state re-places the contour at the same vertex
    r0, vertex = st.ostium["radius"], st.ostium["vertex"]
    st.radius_factor = 0.4
    st.flush()
    assert app.editor.radius_factor == 0.4 and st.ostium["vertex"] == vertex
    assert abs(st.ostium["radius"] - r0 * 0.4 / 0.7) < 1e-6 * r0
    # generate and export as the buttons do
    app.generate()
    assert st.valid is True and st.aneurysm_vertices > 0
    app.export()
    assert load_sample(st.exported).validate()["ok"]


def test_web_flag_refuses_a_preset_ostium(tmp_path, capsys):
    from synva_lite.cli import main

    hv = generate_vessel(seed=0)
    ply = tmp_path / "v.ply"
    hv.mesh.export(ply)
    assert main(["edit", str(ply), "--web", "--vertex", "3"]) == 2
    assert "--web picks the ostium in the browser" in capsys.readouterr().err
