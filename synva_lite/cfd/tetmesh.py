"""Tetrahedralization of a closed, tagged vessel surface (pytetwild), its file formats and a picture.

:func:`tetrahedralize` and :func:`export_tet` run the pipeline described in :mod:`synva_lite.cfd`;
the openings and caps are in :mod:`synva_lite.cfd.openings`.
"""

from __future__ import annotations

import contextlib
import logging
import os
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import SynVAError, SynVAGenerationError, SynVAInputError, check_int, check_range
from ..geometry.precision import unit_scale
from ..geometry.proximity import closest_faces
from ..geometry.tets import boundary_of_tets, tet_quality, tet_volumes
from .openings import ANEURYSM, FLUID, INLET, WALL, close_surface, find_openings, outlet_tag

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class TetParams:
    """Settings of :func:`export_tet`.

    Attributes
    ----------
    edge_length : float
        Target tet edge length as a fraction of the inlet radius (0.35: about 6 edges across the
        inlet diameter). Ignored when ``edge_length_abs`` is given.
    edge_length_abs : float, optional
        Target edge length in the mesh's units.
    flow_extensions : float
        Length of each flow extension in local diameters (0: none).
    epsilon : float
        pytetwild's envelope: the largest distance of the tet boundary from the input surface,
        relative to the bounding-box diagonal.
    optimize : bool
        Let pytetwild improve tet quality (slower).
    num_opt_iter : int
        pytetwild's optimisation iterations.
    threads : int
        pytetwild threads (0: all cores).
    remesh_surface : float, optional
        Remesh the closed surface isotropically to this fraction of the tet edge length before
        pytetwild. pytetwild's time grows steeply with the number of input triangles (the Aneurisk
        artery: 120 s as given, 17 s remeshed to 0.35 mm), at the price of a slightly smaller
        volume (0.7 % there); the tags still come from the surface before remeshing.
    """

    edge_length: float = 0.35
    edge_length_abs: float | None = None
    flow_extensions: float = 0.0
    epsilon: float = 1e-3
    optimize: bool = True
    num_opt_iter: int = 80
    threads: int = 0
    remesh_surface: float | None = None

    def __post_init__(self):
        check_range("edge_length", self.edge_length, 0.0, 10.0, lo_open=True)
        if self.edge_length_abs is not None:
            check_range("edge_length_abs", self.edge_length_abs, 0.0, None, lo_open=True)
        check_range("flow_extensions", self.flow_extensions, 0.0, 50.0)
        check_range("epsilon", self.epsilon, 0.0, 0.1, lo_open=True)
        check_int("num_opt_iter", self.num_opt_iter, lo=0)
        check_int("threads", self.threads, lo=0)
        if self.remesh_surface is not None:
            check_range("remesh_surface", self.remesh_surface, 0.0, 2.0, lo_open=True)


#: a coarse setting for tests and notebooks (a few thousand tets; about 10 s for a P1 sample)
COARSE = TetParams(edge_length=0.8, epsilon=2e-3, num_opt_iter=10)


@dataclass
class TetMesh:
    """The result of :func:`tetrahedralize`.

    Attributes
    ----------
    points : (p, 3) float
    tets : (t, 4) int
    boundary_faces : (b, 3) int
        The tet mesh's boundary triangles.
    boundary_tags : (b,) int
        Their tags (:data:`TAG_IDS`: wall, aneurysm, inlet, outlets).
    tag_ids : dict
        Tag name to id.
    surface_vertices, surface_faces, surface_tags
        The closed, tagged surface that was tetrahedralised.
    report : dict
        Quality (dihedral angles, tet count), volumes, openings and timings.
    """

    points: np.ndarray
    tets: np.ndarray
    boundary_faces: np.ndarray
    boundary_tags: np.ndarray
    tag_ids: dict
    surface_vertices: np.ndarray
    surface_faces: np.ndarray
    surface_tags: np.ndarray
    report: dict

    def __repr__(self) -> str:  # a summary: the arrays hold hundreds of thousands of numbers
        return (f"TetMesh({len(self.tets)} tets, {len(self.points)} points, {len(self.boundary_faces)} boundary faces, "
                f"tags {', '.join(self.tag_ids)})")


# ---- the pipeline ------------------------------------------------------------------------------

def _surface_of(source):
    """``(vertices, faces, vertex_labels or None, inlet_point or None, description)``."""
    from ..sample import SynVASample, load_sample

    if isinstance(source, (str, os.PathLike)):
        p = Path(source)
        if p.is_dir():
            source = load_sample(p)
        elif not p.is_file():
            raise SynVAInputError(f"source: {p} is neither a sample folder nor a mesh file")
        else:
            from ..io import read_surface

            v, f = read_surface(p, name="source")
            return v, f, None, None, str(p)
    if isinstance(source, SynVASample):
        v = source.to_physical(source.vertices)
        start = source.to_physical(np.asarray(source.centerlines[0])[-1]) if source.centerlines else None
        return v, source.faces, source.labels, start, f"SynVA sample seed {source.meta.get('seed')}"
    if hasattr(source, "vertices") and hasattr(source, "faces"):
        from ..geometry.surface import prepare_surface

        v, f, _ = prepare_surface(source.vertices, source.faces, name="source")
        return v, f, None, None, type(source).__name__
    raise SynVAInputError(f"source must be a SynVASample, a sample folder, a mesh file or a trimesh, got "
                          f"{type(source).__name__}")


def tetrahedralize(source, params: TetParams | None = None, *, inlet: int | None = None,
                   progress: bool = True) -> TetMesh:
    """Cap, extend, tetrahedralize and tag (see the module docstring).

    Parameters
    ----------
    source : SynVASample, sample folder, mesh file or trimesh
        An open vessel surface.
    params : TetParams, optional
    inlet : int, optional
        Index of the inlet among the boundary loops.
    progress : bool
        Show the stages.

    Returns
    -------
    TetMesh
    """
    from tqdm.auto import tqdm

    from .._optional import require

    params = TetParams() if params is None else params
    if not isinstance(params, TetParams):
        raise SynVAInputError(f"params must be a TetParams, got {type(params).__name__}")
    pytetwild = require("pytetwild")
    timings = {}
    bar = tqdm(total=4, desc="tet export", disable=not progress, bar_format="{desc}: {n}/{total} {postfix}")
    try:  # the bar is closed however the export ends, so an error message is the last line printed
        return _tetrahedralize(source, params, inlet, pytetwild, timings, bar)
    finally:
        bar.close()


def _tetrahedralize(source, params, inlet, pytetwild, timings, bar) -> TetMesh:
    """The stages of :func:`tetrahedralize`, reporting to ``bar``."""
    t = time.perf_counter()
    bar.set_postfix_str("openings and caps")
    v, f, labels, inlet_point, desc = _surface_of(source)
    if not np.all(np.isfinite(v)):
        raise SynVAInputError("source has non-finite vertex coordinates")
    f = np.asarray(f, np.int64)
    openings = find_openings(v, f, inlet_point=inlet_point, inlet=inlet)
    if labels is not None:
        lf = np.asarray(labels)[f]
        face_tags = np.where((lf == 0).any(axis=1), WALL, np.where((lf == 1).any(axis=1), ANEURYSM, WALL))
    else:
        face_tags = np.full(len(f), WALL)
    r_in = openings[0].radius
    h = params.edge_length_abs if params.edge_length_abs is not None else params.edge_length * r_in
    edge = np.linalg.norm(v[f[:, 0]] - v[f[:, 1]], axis=1).mean()
    sv, sf, st = close_surface(v, f, face_tags, openings, spacing=max(edge, 0.5 * h),
                               flow_extensions=params.flow_extensions)
    import trimesh

    closed = trimesh.Trimesh(sv, sf, process=False)
    if not closed.is_watertight:
        raise SynVAInputError("the surface cannot be closed into a watertight surface (self-touching openings?)")
    timings["close"] = time.perf_counter() - t
    bar.update(1)
    bar.set_postfix_str("pytetwild")
    t = time.perf_counter()
    diag = float(np.linalg.norm(sv.max(0) - sv.min(0)))
    tv, tf = sv, sf
    if params.remesh_surface is not None:
        from ..geometry.remesh import RemeshParams, isotropic_remesh

        rm = isotropic_remesh(closed, params.remesh_surface * h, RemeshParams(feature_angle=45.0))
        if not rm.is_watertight:
            raise SynVAGenerationError("remeshing the closed surface broke it; use remesh_surface=None")
        tv, tf = np.asarray(rm.vertices), np.asarray(rm.faces)
    try:
        # fTetWild writes "<prefix>__tracked_surface.stl" into the current directory and has no option
        # for another folder: run it in a temporary one (the working directory is process-wide, so
        # do not tetrahedralize from several threads of one process at once)
        with tempfile.TemporaryDirectory(prefix="synva_tet_") as work, contextlib.chdir(work):
            # fTetWild has absolute tolerances: it works on the surface scaled exactly (a power of two)
            # to millimetre size, and its points are scaled back
            scale = unit_scale(tv)
            pts, tets = pytetwild.tetrahedralize(tv * scale, tf.astype(np.int32), edge_length_abs=float(h * scale),
                                                 optimize=params.optimize, epsilon=params.epsilon,
                                                 num_opt_iter=params.num_opt_iter, num_threads=params.threads,
                                                 quiet=True)
    except Exception as exc:  # the C++ wrapper raises RuntimeError or ValueError
        raise SynVAGenerationError(f"pytetwild could not tetrahedralize the closed surface: {exc}") from exc
    pts = np.asarray(pts, float) / scale
    tets = np.asarray(tets, np.int64)
    if len(tets) == 0:
        raise SynVAGenerationError("pytetwild returned no tetrahedra")
    vol = tet_volumes(pts, tets)
    if (vol < 0).sum() > len(vol) / 2:
        tets = tets[:, [0, 2, 1, 3]]
        vol = -vol
    timings["tetrahedralize"] = time.perf_counter() - t
    bar.update(1)
    bar.set_postfix_str("tags and quality")
    t = time.perf_counter()
    bf = boundary_of_tets(tets)
    fi, dist = closest_faces(pts[bf].mean(axis=1), sv, sf)
    btags = st[fi]
    tag_ids = {"fluid": FLUID, "wall": WALL}
    if (btags == ANEURYSM).any() or (st == ANEURYSM).any():
        tag_ids["aneurysm"] = ANEURYSM
    for op in openings:
        tag_ids[op.name] = INLET if op.name == "inlet" else outlet_tag(int(op.name.split("_")[1]))
    bareas = 0.5 * np.linalg.norm(np.cross(pts[bf[:, 1]] - pts[bf[:, 0]], pts[bf[:, 2]] - pts[bf[:, 0]]), axis=1)
    sareas = closed.area_faces
    tags_report = {}
    for name, i in tag_ids.items():
        if name == "fluid":
            tags_report[name] = {"id": i, "dim": 3, "cells": int(len(tets)), "volume": float(vol.sum())}
        else:
            tags_report[name] = {"id": i, "dim": 2, "faces": int((btags == i).sum()),
                                 "area": float(bareas[btags == i].sum()),
                                 "area_input_surface": float(sareas[st == i].sum())}

    def frame(op):
        L = params.flow_extensions * 2 * op.radius
        c = op.center + L * op.normal
        return {"center": c.tolist(), "outward_normal": op.normal.tolist(),
                "normal_into_domain": (-op.normal).tolist(), "radius": op.radius,
                "area": tags_report[op.name]["area"], "area_disc": float(np.pi * op.radius ** 2),
                "original_center": op.center.tolist(), "flow_extension_length": float(L)}

    q = tet_quality(pts, tets)
    timings["tags_quality"] = time.perf_counter() - t
    bar.update(1)
    report = {
        "source": desc,
        "units": "physical (the sample's generator units)" if labels is not None else "those of the input mesh",
        "params": {k: getattr(params, k) for k in params.__dataclass_fields__},
        "edge_length_abs": float(h), "bbox_diagonal": diag,
        "tags": tags_report,
        "inlet": frame(openings[0]),
        "outlets": [dict(name=op.name, **frame(op)) for op in openings[1:]],
        "volume": {"tets": float(vol.sum()), "closed_surface": float(closed.volume),
                   "pytetwild_input": float(trimesh.Trimesh(tv, tf, process=False).volume),
                   "pytetwild_input_faces": int(len(tf)),
                   "relative_difference": float(vol.sum() / closed.volume - 1.0)},
        "boundary_tag_distance_max": float(dist.max()),
        "quality": {"tets": int(len(tets)), "points": int(len(pts)), "nonpositive_tets": int((vol <= 0).sum()), **q},
    }
    bar.update(1)
    report["timings_seconds"] = {k: round(x, 3) for k, x in timings.items()}
    return TetMesh(points=pts, tets=tets, boundary_faces=bf, boundary_tags=btags, tag_ids=tag_ids,
                   surface_vertices=sv, surface_faces=sf, surface_tags=st, report=report)


#: Tetrahedral mesh formats :func:`write_tet` writes (through meshio), by extension.
TET_SUFFIXES = (".msh", ".vtu", ".vtk", ".xdmf", ".mesh", ".inp")


def _tet_path(out) -> Path:
    """``out`` as a Path, refused unless its extension is one of :data:`TET_SUFFIXES`."""
    out = Path(out)
    if out.suffix.lower() not in TET_SUFFIXES:
        raise SynVAInputError(f"out: {out} has the extension {out.suffix or '(none)'!r}; tetrahedral mesh "
                              f"formats: {', '.join(TET_SUFFIXES)}")
    return out


def write_tet(tm: TetMesh, out) -> dict:
    """Write ``out`` through meshio (``.msh``: gmsh 2.2 with physical groups) and ``<out>.json``.

    Both are written to temporary names and renamed.

    Parameters
    ----------
    tm : TetMesh
    out : str or Path

    Returns
    -------
    dict
        ``{"mesh": path, "sidecar": path}``.
    """
    import meshio

    from ..io import json_bytes, write_bytes_atomic

    out = _tet_path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    cells = [("tetra", tm.tets.astype(np.int64)), ("triangle", tm.boundary_faces.astype(np.int64))]
    vol_tags = np.full(len(tm.tets), FLUID, dtype=np.int32)
    btags = tm.boundary_tags.astype(np.int32)
    tmp = out.with_name(f".{out.stem}.tmp{out.suffix}")
    try:
        if out.suffix == ".msh":
            field_data = {name: np.array([i, 3 if name == "fluid" else 2]) for name, i in tm.tag_ids.items()}
            mesh = meshio.Mesh(tm.points, cells,
                               cell_data={"gmsh:physical": [vol_tags, btags], "gmsh:geometrical": [vol_tags, btags]},
                               field_data=field_data)
            mesh.write(tmp, file_format="gmsh22", binary=False)
        else:
            mesh = meshio.Mesh(tm.points, cells, cell_data={"tag": [vol_tags, btags]})
            mesh.write(tmp)
        os.replace(tmp, out)
    except SynVAError:
        raise
    except Exception as exc:  # meshio raises its own errors for unknown formats
        if tmp.exists():
            tmp.unlink()
        raise SynVAInputError(f"out: meshio cannot write {out.suffix} ({exc})") from exc
    side = out.with_name(out.name + ".json")
    write_bytes_atomic(side, json_bytes({**tm.report, "tag_ids": tm.tag_ids, "file": out.name}))
    return {"mesh": out, "sidecar": side}


def export_tet(source, out, params: TetParams | None = None, *, inlet: int | None = None,
               progress: bool = True) -> TetMesh:
    """Tetrahedral mesh of a sample (or a mesh file with open ends) written to ``out`` plus a sidecar.

    Parameters
    ----------
    source : SynVASample, sample folder, mesh file (``.vtp``, ``.stl``, ``.ply``, ...) or trimesh
        An open vessel surface; its boundary loops are the inlet and outlets.
    out : path
        Output file; its extension picks the meshio format (``.msh`` gets gmsh physical groups).
        The sidecar ``<out>.json`` holds the tags, the inlet/outlet frames and mesh quality.
    params : TetParams, optional
        Edge length, flow extensions, pytetwild settings (:data:`COARSE` for quick checks).
    inlet : int, optional
        Index of the inlet among the boundary loops (default: the parent vessel end for a SynVA
        sample, the largest opening otherwise).
    progress : bool
        Show the stages.

    Returns
    -------
    TetMesh
    """
    _tet_path(out)  # before the minutes of tetrahedralisation
    tm = tetrahedralize(source, params, inlet=inlet, progress=progress)
    write_tet(tm, out)
    return tm



def render_tet(tm: TetMesh, path, *, window_size=(1100, 480), view=(1.0, -1.0, 0.6)):
    """Two panels: the tagged boundary (legend), and the tets cut by a plane through the inlet axis.

    Parameters
    ----------
    tm : TetMesh
    path : str or Path
        The PNG (:func:`synva_lite.render.render_tet_mesh`).
    window_size : (int, int)
    view : (3,) float
        Camera direction.

    Returns
    -------
    str
        The path.
    """
    from ..render import render_tet_mesh

    return render_tet_mesh(tm, path, window_size=window_size, view=view)


__all__ = ["TET_SUFFIXES", "TetParams", "COARSE", "TetMesh", "tetrahedralize", "write_tet", "export_tet", "render_tet"]
