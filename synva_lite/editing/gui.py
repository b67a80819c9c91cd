"""The ostium picker: click a vertex, adjust the contour radius, preview the cut, generate, export.

One class, :class:`OstiumEditor`, holds the state and does the work; three front ends drive it:

- a desktop window (``synva edit MESH`` or ``OstiumEditor(mesh).show()``): a pyvista window with
  point picking (press ``P`` or right-click over the surface), a radius slider, and the keys
  ``g`` (generate the aneurysm), ``e`` (export the sample), ``c`` (clear);
- a web page (``synva edit MESH --web`` or ``OstiumEditor(mesh).web().serve()``) and the same page in a
  JupyterLab cell (``app = OstiumEditor(mesh).web(); await app.ready; app.ui``): trame renders the
  scene on the server and a click on the surface places the ostium (:mod:`synva_lite.editing.web`);
- JupyterLab without trame (``OstiumEditor(mesh).widget()``): ipywidgets controls (vertex id, radius
  slider, buttons) around a static off-screen rendering, so the point is entered rather than clicked;
- code and tests: :meth:`OstiumEditor.on_pick` is the very callback a click triggers.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from . import EditOstium, add_aneurysm, clip_ostium, place_ostium
from .ostium import as_arrays
from ..errors import SynVAInputError, check_int, check_range

log = logging.getLogger(__name__)
_UNSET = object()


class OstiumEditor:
    """Interactive aneurysm editing on one vessel mesh.

    Parameters
    ----------
    mesh : trimesh.Trimesh, SynVASample, (vertices, faces) or a mesh file path
        The healthy vessel.
    radius_factor : float
        Contour radius over the local vessel radius (0.7).
    seed : int
        Seed of the aneurysm generator; :meth:`generate` with no seed uses it and then increments it.
    generator : "p1" or callable
        As in :func:`synva_lite.editing.add_aneurysm`.
    params : AneurysmParams, optional
        P1's sac law, passed to :func:`~synva_lite.editing.add_aneurysm`.
    """

    def __init__(self, mesh, *, radius_factor: float = 0.7, seed: int = 0, generator="p1", params=None):
        if isinstance(mesh, (str, Path)):
            mesh = _read_surface(mesh)
        self.vertices, self.faces = as_arrays(mesh)
        self.radius_factor = check_range("radius_factor", radius_factor, 0.0, 1.5, lo_open=True)
        self.seed = int(seed)
        self.generator, self.params = generator, params
        self.ostium: EditOstium | None = None
        self.opened = None  # (vertices, faces, loop)
        self.sample = None
        self.plotter = None
        self.history: list = []
        self.status_in_scene = True  # the web page shows the status beside the view instead
        self._centerline = _UNSET  # extracted once, on the first pick (synva_lite.editing.vessel_radius)

    # ---- the actions (what clicks, sliders and keys call) ----------------------------------------
    def on_pick(self, point, *args):
        """Place the ostium at a picked point (the pyvista picking callback) and preview the cut.

        Parameters
        ----------
        point : (3,) float
            A point on (or near) the surface, in mesh coordinates.
        *args
            Ignored (pyvista passes the picked mesh too).

        Returns
        -------
        EditOstium
        """
        self.ostium = place_ostium((self.vertices, self.faces), np.asarray(point, float)[:3],
                                   radius_factor=self.radius_factor, centerline=self.centerline())
        self._clip()
        self.history.append(("pick", self.ostium.vertex))
        self._refresh()
        if self.plotter is not None:  # turn the camera to the new ostium
            self.plotter.view_vector(self._view(), viewup=(0.0, 0.0, 1.0))
            self.plotter.reset_camera()
        return self.ostium

    def centerline(self):
        """The vessel's centerline segments, extracted on first use.

        Returns
        -------
        (starts, ends) : two (m, 3) float arrays, or None
            None where extraction failed; the local radius then is the inscribed ball's.
        """
        if self._centerline is _UNSET:
            from .vessel_radius import vessel_centerline

            self._centerline, reason = vessel_centerline((self.vertices, self.faces))
            if reason:
                log.warning("%s: the local radius falls back to the inscribed ball", reason)
        return self._centerline

    def pick_vertex(self, vertex: int):
        """Place the ostium at a vertex id.

        Parameters
        ----------
        vertex : int

        Returns
        -------
        EditOstium

        Raises
        ------
        SynVAInputError
            Unless ``vertex`` is an integer in ``[0, n_vertices)`` (no negative indexing).
        """
        vertex = check_int("vertex", vertex, lo=0, hi=len(self.vertices) - 1)
        return self.on_pick(self.vertices[vertex])

    def set_radius_factor(self, value: float):
        """The slider callback: a new contour radius, relative to the local vessel radius.

        Parameters
        ----------
        value : float
            In (0, 1.5].
        """
        self.radius_factor = check_range("radius_factor", float(value), 0.0, 1.5, lo_open=True)
        if self.ostium is not None:
            self.ostium = place_ostium((self.vertices, self.faces), self.ostium.vertex,
                                       radius_factor=self.radius_factor, centerline=self.centerline())
            self._clip()
        self.history.append(("radius_factor", self.radius_factor))
        self._refresh()

    def generate(self, seed: int | None = None):
        """Generate and stitch the aneurysm for the current ostium.

        Parameters
        ----------
        seed : int, optional
            The generator's seed; by default the editor's seed, which then moves on by one.

        Returns
        -------
        SynVASample
        """
        if self.ostium is None:
            raise SynVAInputError("pick an ostium point first")
        s = self.seed if seed is None else int(seed)
        self.sample = add_aneurysm((self.vertices, self.faces), self.ostium, sac=self.generator, rng=s,
                                   params=self.params)
        if seed is None:
            self.seed += 1
        self.history.append(("generate", s))
        self._refresh()
        return self.sample

    def export(self, path):
        """Save the generated sample folder (atomically).

        Parameters
        ----------
        path : str or Path

        Returns
        -------
        Path
        """
        if self.sample is None:
            raise SynVAInputError("generate an aneurysm before exporting")
        out = self.sample.save(path)
        self.history.append(("export", str(out)))
        return out

    def clear(self):
        """Forget the ostium, the cut and the sample (the ``c`` key, the Clear button)."""
        self.ostium, self.opened, self.sample = None, None, None
        self._refresh()

    def _clip(self):
        v, f, loop, _ = clip_ostium((self.vertices, self.faces), self.ostium)
        self.opened = (v, f, loop)
        self.sample = None

    # ---- pictures --------------------------------------------------------------------------------
    def _add_actors(self, pl):
        from ..render import LABEL_COLORS, to_polydata

        pl.clear_actors()
        if self.sample is not None:
            s = self.sample
            poly = to_polydata(s.to_physical(s.vertices), s.faces)
            poly.point_data["rgb"] = LABEL_COLORS[s.labels]
            pl.add_mesh(poly, scalars="rgb", rgb=True, smooth_shading=True, name="surface", pickable=True)
        elif self.opened is not None:
            v, f, loop = self.opened
            pl.add_mesh(to_polydata(v, f), color="#c8d2e0", smooth_shading=True, name="surface", pickable=True)
            import pyvista as pv

            ring = pv.lines_from_points(np.vstack([v[loop], v[loop[:1]]]))
            pl.add_mesh(ring.tube(radius=0.15 * self.ostium.edge_length), color="#fad228", name="contour",
                        pickable=False)
        else:
            pl.add_mesh(to_polydata(self.vertices, self.faces), color="#c8d2e0", smooth_shading=True, name="surface",
                        pickable=True)
        if self.status_in_scene:
            pl.add_text(self.status(), font_size=9, color="black", name="status")

    def status(self) -> str:
        """One or two lines on the current state.

        Returns
        -------
        str
            The ostium (vertex, contour and local radius) and, after generation, the aneurysm's
            vertex count, ring size and validity.
        """
        if self.ostium is None:
            return f"pick a point (radius factor {self.radius_factor:.2f})"
        o = self.ostium
        txt = (f"ostium at vertex {o.vertex}: contour radius {o.contour_radius:.3g} "
               f"(x{self.radius_factor:.2f} of the local radius {o.vessel_radius:.3g})")
        if self.sample is not None:
            c = self.sample.meta["validation"]  # the report add_aneurysm stored
            txt += f"\naneurysm: {c['label_counts']['1']} vertices, ring {c.get('ostium_ring_vertices', 0)}, valid {c['ok']}"
        return txt

    def _view(self):
        if self.ostium is not None:
            d = self.ostium.normal + np.array([0.3, -0.3, 0.4])
            return d / np.linalg.norm(d)
        return np.array([1.0, -1.0, 0.6]) / np.linalg.norm([1.0, -1.0, 0.6])

    def render(self, path=None, *, window_size=(700, 520)):
        """An off-screen picture of the current state.

        Parameters
        ----------
        path : str or Path, optional
            Where to write the PNG.
        window_size : (int, int)

        Returns
        -------
        str or (h, w, 3) uint8
            The path, or the image when no path is given.
        """
        from ..render import offscreen_pyvista, finish, look

        pl = offscreen_pyvista().Plotter(off_screen=True, window_size=list(window_size))
        pl.set_background("white")
        self._add_actors(pl)
        look(pl, self._view())
        return finish(pl, path)

    def _refresh(self):
        if self.plotter is not None:
            self._add_actors(self.plotter)
            self.plotter.render()

    # ---- front ends ------------------------------------------------------------------------------
    def build_plotter(self, *, off_screen: bool = False, export_dir="edited_sample"):
        """The desktop scene: picking, the radius slider and the keys (off-screen for tests).

        Parameters
        ----------
        off_screen : bool
        export_dir : str or Path
            Where the ``e`` key saves the sample.

        Returns
        -------
        pyvista.Plotter
        """
        import pyvista as pv

        pl = pv.Plotter(off_screen=off_screen, window_size=[1000, 760])
        pl.set_background("white")
        self.plotter = pl
        self._add_actors(pl)
        pl.enable_point_picking(callback=self.on_pick, show_message="P (or right click): place the ostium; "
                                "g: generate, e: export, c: clear", show_point=False, use_picker=False,
                                left_clicking=False)
        pl.add_slider_widget(self.set_radius_factor, [0.2, 1.2], value=self.radius_factor,
                             title="contour radius / local radius", pointa=(0.6, 0.92), pointb=(0.95, 0.92),
                             style="modern")
        pl.add_key_event("g", lambda: self.generate())
        pl.add_key_event("e", lambda: print(f"saved {self.export(export_dir)}"))
        pl.add_key_event("c", self.clear)
        pl.view_vector(self._view(), viewup=(0.0, 0.0, 1.0))
        return pl

    def show(self, export_dir="edited_sample"):
        """Open the desktop window (needs a display).

        Parameters
        ----------
        export_dir : str or Path
            Where the ``e`` key saves the sample.
        """
        import os

        if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
            raise SynVAInputError("no display for a window: pass --vertex or --point to edit without one, or use "
                                  "OstiumEditor.widget() in JupyterLab")
        pl = self.build_plotter(off_screen=False, export_dir=export_dir)
        pl.show()
        self.plotter = None

    def web(self, export_dir="edited_sample", **kwargs):
        """The picker as a trame web application.

        ``.serve(port=...)`` serves it to a browser; in JupyterLab ``await app.ready`` then ``app.ui``
        shows it in the cell, with click-picking on the surface.

        Parameters
        ----------
        export_dir : str or Path
            Where the Export button saves the sample.
        **kwargs
            Passed to :class:`synva_lite.editing.web.WebPicker` (``server``, ``window_size``).

        Returns
        -------
        synva_lite.editing.web.WebPicker
        """
        from .web import WebPicker

        return WebPicker(self, export_dir=export_dir, **kwargs)

    def widget(self, export_dir="edited_sample"):
        """An ipywidgets editor for JupyterLab: vertex entry, radius slider, buttons, a static picture.

        Parameters
        ----------
        export_dir : str or Path
            Where the export button saves the sample.

        Returns
        -------
        ipywidgets.VBox
        """
        import ipywidgets as W

        img = W.Image(format="png", width=640)
        vid = W.BoundedIntText(value=self.ostium.vertex if self.ostium else 0, min=0, max=len(self.vertices) - 1,
                               description="vertex")
        rad = W.FloatSlider(value=self.radius_factor, min=0.2, max=1.2, step=0.05, description="radius x")
        seed = W.IntText(value=self.seed, description="seed")
        out = W.Output()
        b_pick, b_gen, b_exp = W.Button(description="place + cut"), W.Button(description="generate"), W.Button(
            description="export")

        def redraw():
            import tempfile

            with tempfile.NamedTemporaryFile(suffix=".png") as t:
                self.render(t.name)
                img.value = Path(t.name).read_bytes()

        def act(fn):
            def run(_):
                out.clear_output()
                with out:
                    try:
                        fn()
                        print(self.status())
                    except SynVAInputError as exc:
                        print(f"error: {exc}")
                redraw()
            return run

        b_pick.on_click(act(lambda: (setattr(self, "radius_factor", rad.value), self.pick_vertex(vid.value))))
        b_gen.on_click(act(lambda: self.generate(seed.value)))
        b_exp.on_click(act(lambda: print(f"saved {self.export(export_dir)}")))
        rad.observe(lambda ch: act(lambda: self.set_radius_factor(ch["new"]))(None), names="value")
        redraw()
        return W.VBox([W.HBox([vid, b_pick]), rad, W.HBox([seed, b_gen, b_exp]), img, out])


def _read_surface(path):
    from ..io import read_surface

    p = Path(path)
    if p.is_dir():
        from ..sample import load_sample

        return load_sample(p)
    return read_surface(p)


__all__ = ["OstiumEditor"]
