"""The ostium picker in a web page: trame (pyvista's web framework) around one :class:`~synva_lite.editing.gui.OstiumEditor`.

``synva edit MESH --web`` serves it on 127.0.0.1; in JupyterLab the same page sits in a cell::

    app = OstiumEditor("vessel.stl").web()
    await app.ready     # starts the trame server inside the kernel's event loop
    app.ui              # the page, in an iframe under the cell

The scene is rendered on the server (a trame ``VtkRemoteView`` of an off-screen pyvista plotter): the
browser sends mouse events and receives pictures, so nothing but a browser is needed on the client.
A click on the surface is picked on the server with VTK's cell picker at the clicked pixel, then
goes to :meth:`OstiumEditor.on_pick` as a desktop pick would; dragging turns the camera. A slider sets
the contour radius, and buttons generate the aneurysm, export the sample folder, clear and reset
the view. Every state change is also in ``app.server.state`` (``status``, ``last_pick``, ``exported``),
which is what the browser test reads (its page object, which drives headless Chromium, lives in
``tests/web_page.py``).
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from ..errors import SynVAError, SynVAInputError

log = logging.getLogger(__name__)


def _camera(pl) -> dict:
    c = pl.camera
    return {"position": [float(x) for x in c.position], "focal_point": [float(x) for x in c.focal_point],
            "view_up": [float(x) for x in c.up], "view_angle": float(c.view_angle),
            "parallel": bool(c.GetParallelProjection())}


class WebPicker:
    """A trame application that drives an :class:`~synva_lite.editing.gui.OstiumEditor` from a browser.

    Parameters
    ----------
    editor : OstiumEditor
        The editor whose state the page shows and changes.
    export_dir : str or path
        Where the Export button saves the sample folder (replaced atomically on each export).
    server : trame server, str or None
        A trame server or its name; None makes a new one, so that several pickers can live in one
        Jupyter kernel.
    window_size : (int, int)
        Initial size of the server-side render window in pixels; the page resizes it to the view.
    """

    def __init__(self, editor, *, export_dir="edited_sample", server=None, window_size=(900, 640)):
        from .._optional import require

        require("trame_pyvista.widgets")  # fails early, naming pip install "synva_lite[web]"
        from trame.app import get_server

        from ..render import offscreen_pyvista

        pv = offscreen_pyvista()
        self.editor = editor
        self.export_dir = Path(export_dir)
        if server is None:
            server = f"synva_picker_{id(self)}"
        self.server = get_server(server, client_type="vue3")
        self.plotter = pv.Plotter(off_screen=True, window_size=list(window_size))
        self.plotter.set_background("white")
        editor.plotter = self.plotter  # the editor's actions redraw this scene
        editor.status_in_scene = False
        editor._add_actors(self.plotter)
        self._reset_view()
        st = self.server.state
        st.setdefault("radius_factor", float(editor.radius_factor))
        st.update({"status": editor.status(), "last_pick": None, "exported": None, "error": "",
                   "aneurysm_vertices": 0, "valid": None, "ostium": None, "actions": 0})
        st.change("radius_factor")(self._on_radius)
        self.ui = self._build_ui()

    # ---- actions -----------------------------------------------------------------------------------
    def _reset_view(self):
        from ..render import look

        look(self.plotter, self.editor._view())

    def _push(self, error: str = ""):
        st, ed = self.server.state, self.editor
        st.status = ed.status()
        st.error = error
        st.actions = int(st.actions or 0) + 1
        o = ed.ostium
        st.ostium = None if o is None else {
            "vertex": int(o.vertex), "centroid": [float(x) for x in o.centroid], "radius": float(o.contour_radius),
            "local_radius": float(o.vessel_radius), "edge_length": float(o.edge_length)}
        if ed.sample is not None:
            rep = ed.sample.meta["validation"]  # the report add_aneurysm stored
            st.aneurysm_vertices, st.valid = int(rep["label_counts"]["1"]), bool(rep["ok"])
        else:
            st.aneurysm_vertices, st.valid = 0, None
        self.view.update()

    def _guard(self, fn, *args):
        try:
            fn(*args)
        except (SynVAError, ValueError) as exc:  # a clear message on the page, the server goes on
            log.warning("picker: %s", exc)
            self._push(f"{type(exc).__name__}: {exc}")
            return
        self._push()

    def pick_display(self, x: float, y: float, size=None):
        """Place the ostium at the surface under a display pixel (what a click on the view does).

        Parameters
        ----------
        x, y : float
            The pixel, VTK's convention (origin at the bottom left).
        size : (int, int), optional
            The browser canvas size the coordinates refer to; they are rescaled to the render
            window's size.

        Returns
        -------
        list of 3 float or None
            The picked world point, or None when the pixel shows no vessel surface (the page then
            says so).
        """
        import vtk

        w, h = self.plotter.window_size
        if size is not None and size[0] and size[1]:
            x, y = x * w / float(size[0]), y * h / float(size[1])
        camera = _camera(self.plotter)
        picker = vtk.vtkCellPicker()
        picker.SetTolerance(1e-4)
        picker.Pick(float(x), float(y), 0.0, self.plotter.renderer)
        actor = picker.GetActor()
        surface = self.plotter.actors.get("surface")
        hit = picker.GetCellId() >= 0 and actor is not None and (surface is None or actor is surface)
        point = [float(v) for v in picker.GetPickPosition()] if hit else None
        self.server.state.last_pick = {"display": [float(x), float(y)], "window": [int(w), int(h)],
                                       "camera": camera, "point": point}
        if point is None:
            self._push("no vessel surface under that point: click on the vessel")
            return None
        self._guard(self.editor.on_pick, np.asarray(point))
        return point

    def _on_click(self, event):
        if not event or "position" not in event:
            return
        p = event["position"]
        self.pick_display(float(p["x"]), float(p["y"]), event.get("size"))

    def _on_radius(self, radius_factor, **_):
        if radius_factor is None or abs(float(radius_factor) - self.editor.radius_factor) < 1e-12:
            return
        self._guard(self.editor.set_radius_factor, float(radius_factor))

    def generate(self):
        """The Generate button."""
        self._guard(self.editor.generate)

    def export(self):
        """The Export button: save the sample folder and record its path in the state."""
        def run():
            self.server.state.exported = str(self.editor.export(self.export_dir))
        self._guard(run)

    def clear(self):
        """The Clear button."""
        self._guard(self.editor.clear)

    def reset_view(self):
        """The Reset view button."""
        self._reset_view()
        self._push()

    # ---- page --------------------------------------------------------------------------------------
    def _build_ui(self):
        from trame.ui.vuetify3 import SinglePageLayout
        from trame.widgets import html
        from trame.widgets import vuetify3 as v3
        from trame_pyvista.widgets import PyVistaRemoteView

        with SinglePageLayout(self.server) as layout:
            layout.title.set_text("synva_lite ostium picker")
            with layout.toolbar:
                v3.VSpacer()
                html.Span("contour radius / local radius: {{ Number(radius_factor).toFixed(2) }}",
                          classes="text-body-2 mr-3")
                v3.VSlider(v_model=("radius_factor", float(self.editor.radius_factor)), min=0.2, max=1.2, step=0.05,
                           hide_details=True, density="compact", style="max-width: 240px;", id="radius")
                v3.VBtn("Generate", click=self.generate, id="generate", color="primary", classes="mx-1")
                v3.VBtn("Export", click=self.export, id="export", classes="mx-1")
                v3.VBtn("Clear", click=self.clear, id="clear", classes="mx-1")
                v3.VBtn("Reset view", click=self.reset_view, id="reset", classes="mx-1")
            with layout.content:
                with v3.VContainer(fluid=True, classes="pa-0 fill-height", style="position: relative;"):
                    self.view = PyVistaRemoteView(self.plotter, picking_modes=("picking_modes", ["click"]),
                                                  click=(self._on_click, "[$event]"), interactive_ratio=1,
                                                  still_ratio=1, id="view")
                    # machine-readable state for scripts and the browser test
                    html.Pre("{{ JSON.stringify({actions, last_pick, ostium, exported, valid, aneurysm_vertices, error}) }}",
                             id="state", style="display: none;")
                    html.Div("{{ status }}", id="status",
                             style="position: absolute; left: 12px; bottom: 12px; white-space: pre; "
                                   "background: rgba(255,255,255,0.8); padding: 4px 8px; font: 13px monospace;")
                    html.Div("{{ error }}", id="error", v_show="error",
                             style="position: absolute; left: 12px; top: 12px; color: #b00020; "
                                   "background: rgba(255,255,255,0.9); padding: 4px 8px;")
                    html.Div("{{ exported ? 'saved ' + exported : '' }}", id="exported",
                             style="position: absolute; right: 12px; bottom: 12px; font: 13px monospace;")
        return layout

    # ---- running -----------------------------------------------------------------------------------
    @property
    def ready(self):
        """Start the server inside a running event loop (JupyterLab) and return its readiness future."""
        return self.ui.ready

    def serve(self, *, host: str = "127.0.0.1", port: int = 8080, open_browser: bool = False):
        """Serve the page until interrupted (blocking).

        Parameters
        ----------
        host : str
            The address to listen on (127.0.0.1: this machine only).
        port : int
            0 picks a free port.
        open_browser : bool
            Open the page in the default browser.
        """
        if not isinstance(port, int) or isinstance(port, bool) or not 0 <= port < 65536:
            raise SynVAInputError(f"port must be an integer in [0, 65535], got {port!r}")
        if port == 0:  # pick the free port here, so that the printed address is the real one
            import socket

            with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as sock:
                try:
                    sock.bind((host, 0))
                except OSError as exc:
                    raise SynVAInputError(f"host: cannot listen on {host!r} ({exc.strerror})") from None
                port = sock.getsockname()[1]
        print(f"synva picker: http://{host}:{port}/  (Ctrl+C stops it; exports go to "
              f"{self.export_dir})", flush=True)
        self.server.start(host=host, port=port, open_browser=open_browser, show_connection_info=True)


__all__ = ["WebPicker"]
