"""Off-screen pictures with pyvista: fixed camera, window size and label colours.

Importing this module sets ``VTK_DEFAULT_OPENGL_WINDOW=vtkEGLRenderWindow`` (unless already set)
before pyvista loads, so that no X warning lands in notebook outputs.
"""

from __future__ import annotations

import os

os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")

import numpy as np  # noqa: E402

from .palette import LABEL_COLORS, LABEL_NAMES, label_rgb  # noqa: E402,F401  (re-exported)
from .palette import TAG_COLORS as _TAG_COLORS  # noqa: E402


def offscreen_pyvista():
    import pyvista as pv

    pv.OFF_SCREEN = True
    return pv


def to_polydata(vertices, faces):
    """A :class:`pyvista.PolyData` from triangle arrays.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int

    Returns
    -------
    pyvista.PolyData
    """
    pv = offscreen_pyvista()
    f = np.asarray(faces, dtype=np.int64)
    cells = np.hstack([np.full((len(f), 1), 3, dtype=np.int64), f]).ravel()
    return pv.PolyData(np.asarray(vertices, dtype=float), cells)


def look(pl, view):
    """Point the current subplot's camera along ``view`` (focal point -> camera) and fit the scene.

    Parameters
    ----------
    pl : pyvista.Plotter
    view : (3,) float
    """
    d = np.asarray(view, float)
    d = d / np.linalg.norm(d)
    pl.view_vector(d, viewup=(0.0, 0.0, 1.0) if abs(d[2]) < 0.95 else (0.0, 1.0, 0.0))
    pl.reset_camera()


def finish(pl, path):
    """Write the plotter's picture to ``path`` or return it as an array, then close the plotter.

    Parameters
    ----------
    pl : pyvista.Plotter
    path : str or Path or None

    Returns
    -------
    str or (h, w, 3) uint8
        The path written, or the image when ``path`` is None.
    """
    if path is not None:
        pl.screenshot(str(path))
        pl.close()
        return str(path)
    img = pl.screenshot(return_img=True)
    pl.close()
    return img


def render_scalars(mesh, values, path=None, *, window_size=(700, 500), view=(1.0, -1.0, 0.6), cmap="coolwarm",
                   clim=None, title=None, markers=None):
    """One mesh coloured by a per-vertex scalar, with a colour bar.

    Parameters
    ----------
    mesh : trimesh.Trimesh
    values : (n,) float
    path : str or Path, optional
    window_size : (int, int)
    view : (3,) float
    cmap : str
    clim : (lo, hi), optional
    title : str, optional
        The scalar's name on the colour bar.
    markers : (k, 3) float, optional
        Points drawn as black spheres.

    Returns
    -------
    str or (h, w, 3) uint8
        The path written, or the image when ``path`` is None.
    """
    pv = offscreen_pyvista()
    pl = pv.Plotter(off_screen=True, window_size=list(window_size))
    pl.set_background("white")
    poly = to_polydata(mesh.vertices, mesh.faces)
    poly.point_data[title or "value"] = np.asarray(values, float)
    pl.add_mesh(poly, scalars=title or "value", cmap=cmap, clim=clim, smooth_shading=True,
                scalar_bar_args={"color": "black", "title": title or "value"})
    if markers is not None:
        pl.add_points(np.asarray(markers, float).reshape(-1, 3), color="black", point_size=14,
                      render_points_as_spheres=True)
    look(pl, view)
    return finish(pl, path)


def render_meshes(items, path=None, *, shape=None, window_size=(900, 600), view=(1.0, -1.0, 0.6),
                  show_edges=False, titles=None, point_size=None, background="white", zoom=1.0, views=None):
    """Render a grid of meshes off-screen and write a PNG (or return the image array).

    Parameters
    ----------
    items : sequence
        Each item is a :class:`trimesh.Trimesh`, or a tuple ``(mesh, labels)`` (labels colour the
        vertices), or a tuple ``(points, labels)`` with ``points`` an (n, 3) array (point cloud).
    path : str or pathlib.Path, optional
        PNG file to write; when ``None`` the RGB image array is returned.
    shape : (rows, cols), optional
        Subplot grid; defaults to one row.
    view : (3,) float
        Camera direction (from the focal point towards the camera), identical for every panel.
    views : sequence of (3,) float, optional
        One camera direction per panel instead (for example each panel facing its aneurysm).
    window_size : (int, int)
    show_edges : bool
    titles : sequence of str, optional
    point_size : float, optional
        For point-cloud panels.
    background : str
    zoom : float

    Returns
    -------
    str or (h, w, 3) uint8
        The path written, or the image when ``path`` is None.
    """
    pv = offscreen_pyvista()
    items = list(items)
    if not items:
        from .errors import SynVAInputError

        raise SynVAInputError("items must hold at least one mesh")
    shape = shape or (1, len(items))
    pl = pv.Plotter(off_screen=True, shape=shape, window_size=list(window_size), border=False)
    pl.set_background(background)
    for i, it in enumerate(items):
        pl.subplot(i // shape[1], i % shape[1])
        labels = None
        if isinstance(it, tuple):
            it, labels = it
        if isinstance(it, np.ndarray):
            poly = pv.PolyData(np.asarray(it, float))
            kw = dict(render_points_as_spheres=True, point_size=point_size or 4)
        else:
            poly = to_polydata(it.vertices, it.faces)
            kw = dict(smooth_shading=True, show_edges=show_edges, edge_color="#333333", line_width=0.5)
        if labels is not None:
            poly.point_data["rgb"] = label_rgb(labels)
            pl.add_mesh(poly, scalars="rgb", rgb=True, **kw)
        else:
            pl.add_mesh(poly, color="#c8d2e0", **kw)
        if titles is not None:
            pl.add_text(str(titles[i]), font_size=9, color="black")
        look(pl, view if views is None else views[i])
        pl.camera.zoom(zoom)
    return finish(pl, path)


def render_trees(panels, path=None, *, shape=None, window_size=(1000, 500), view=(1.0, -1.0, 0.6), titles=None,
                 rings: bool = True, ring_every: int = 2):
    """Spline trees over translucent surfaces, one panel each.

    Parameters
    ----------
    panels : sequence of (tree, mesh) pairs
        ``tree`` a :class:`synva_lite.trees.VesselTree` or None, ``mesh`` a surface or None.
    rings : bool
        Draw the cross-section rings (every ``ring_every``-th node) as well as the centerline.
    ring_every : int
    path : str or Path, optional
    shape : (rows, cols), optional
    window_size : (int, int)
    view : (3,) float
    titles : sequence of str, optional

    Returns
    -------
    str or (h, w, 3) uint8
        The path written, or the image when ``path`` is None.
    """
    from .trees.representation.rings import ring_points

    pv = offscreen_pyvista()
    panels = list(panels)
    shape = shape or (1, len(panels))
    pl = pv.Plotter(off_screen=True, shape=shape, window_size=list(window_size), border=False)
    pl.set_background("white")
    for i, (tree, mesh) in enumerate(panels):
        pl.subplot(i // shape[1], i % shape[1])
        if mesh is not None:
            pl.add_mesh(to_polydata(mesh.vertices, mesh.faces), color="#c8d2e0", opacity=0.35, smooth_shading=True)
        if tree is not None and len(tree) > 1:
            e = tree.edges
            lines = np.hstack([np.full((len(e), 1), 2), e]).ravel()
            pl.add_mesh(pv.PolyData(tree.position, lines=lines), color="#b2182b", line_width=3)
            bif = tree.position[tree.child_count + (tree.parent >= 0) >= 3]  # graph junctions
            if len(bif):
                pl.add_mesh(pv.PolyData(bif), color="#2166ac", point_size=9, render_points_as_spheres=True)
            if rings:
                for k in range(0, len(tree), max(1, int(ring_every))):
                    r = ring_points(tree.control[k], tree.knots[k], 48) + tree.position[k]
                    n = len(r)
                    seg = np.hstack([np.full((n, 1), 2), np.column_stack([np.arange(n), (np.arange(n) + 1) % n])]).ravel()
                    pl.add_mesh(pv.PolyData(r, lines=seg), color="#1a9850", line_width=1.5)
        if titles is not None:
            pl.add_text(str(titles[i]), font_size=9, color="black")
        look(pl, view)
    return finish(pl, path)


def render_tet_mesh(tm, path, *, window_size=(1100, 480), view=(1.0, -1.0, 0.6)):
    """Two panels: the tagged boundary (legend), and the tets cut by a plane through the inlet axis.

    Parameters
    ----------
    tm : synva_lite.cfd.TetMesh
    path : str or Path or None
    window_size : (int, int)
    view : (3,) float

    Returns
    -------
    str or (h, w, 3) uint8
        The path written, or the image when ``path`` is None.
    """
    pv = offscreen_pyvista()
    pl = pv.Plotter(off_screen=True, shape=(1, 2), window_size=list(window_size), border=False)
    pl.set_background("white")
    names = {i: n for n, i in tm.tag_ids.items()}
    colors = np.array([_TAG_COLORS["outlet" if names[t].startswith("outlet") else names[t]]
                       for t in tm.boundary_tags], dtype=np.uint8)
    f = tm.boundary_faces
    surf = pv.PolyData(tm.points, np.hstack([np.full((len(f), 1), 3), f]).ravel())
    surf.cell_data["rgb"] = colors
    pl.subplot(0, 0)
    pl.add_mesh(surf, scalars="rgb", rgb=True)
    pl.add_legend([[n, np.asarray(_TAG_COLORS[n]) / 255] for n in ("wall", "aneurysm", "inlet", "outlet")
                   if any(k.startswith(n) for k in tm.tag_ids)], bcolor="white", size=(0.22, 0.22))
    pl.add_text("boundary tags", font_size=9, color="black")
    pl.subplot(0, 1)
    cells = np.hstack([np.full((len(tm.tets), 1), 4), tm.tets]).ravel()
    grid = pv.UnstructuredGrid(cells, np.full(len(tm.tets), 10, dtype=np.uint8), tm.points)
    inlet = tm.report["inlet"]
    axis = np.asarray(inlet["outward_normal"])
    side = np.cross(axis, [0.0, 0.0, 1.0] if abs(axis[2]) < 0.9 else [1.0, 0.0, 0.0])
    cut = grid.clip(normal=side, origin=tm.points.mean(axis=0), crinkle=True)
    pl.add_mesh(cut, color="#c8d2e0", show_edges=True, edge_color="#333333", line_width=0.4)
    pl.add_text(f"{len(tm.tets)} tets (clipped)", font_size=9, color="black")

    for i in range(2):
        pl.subplot(0, i)
        # the tag panel looks at the inlet's cap, the cut panel from ``view``
        look(pl, np.asarray(inlet["outward_normal"]) + 0.8 * np.asarray(view) if i == 0 else view)
    return finish(pl, path)


__all__ = ["render_trees", "to_polydata", "look", "finish", "render_scalars", "render_meshes", "render_tet_mesh"]
