"""Placing an ostium on any vessel surface (:func:`place_ostium`) and opening the surface along its
contour (:func:`clip_ostium`); see :mod:`synva_lite.editing`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import trimesh

from ..errors import SynVAInputError, check_int, check_range
from ..geometry.cut import cut_levelset
from ..geometry.proximity import closest_faces
from ..geometry.surface import outward_sign
from ..geometry.topology import boundary_loops, k_ring, region_components, vertex_adjacency
from .._moved import renamed_fields
from .vessel_radius import local_vessel_radius, vessel_radius_at


@renamed_fields({"radius": "contour_radius", "local_radius": "vessel_radius"})
@dataclass
class EditOstium:
    """An ostium placed on a vessel mesh (in the mesh's coordinates).

    Attributes
    ----------
    centroid : (3,) float
        The surface point the ostium is centred on.
    normal : (3,) float
        Outward unit normal (the growth direction); ``inward = -normal``.
    contour_radius : float
        Contour radius (distance of the ostium contour from the normal axis; ``radius`` before).
    vessel_radius : float
        Local vessel radius (``local_radius`` before; :func:`synva_lite.editing.vessel_radius.vessel_radius_at`: the centerline distance, or the
        largest inscribed ball touching the wall where no consistent centerline exists).
    vertex : int
        The mesh vertex nearest the centroid.
    edge_length : float
        Mean edge length around the ostium.
    """

    centroid: np.ndarray
    normal: np.ndarray
    contour_radius: float
    vessel_radius: float
    vertex: int
    edge_length: float
    info: dict = field(default_factory=dict)

    @property
    def inward(self) -> np.ndarray:
        return -self.normal

    def as_p1(self):
        """The procedural generator's view of this ostium.

        Returns
        -------
        synva_lite.procedural.ostium.Ostium
            Its radius is the local vessel radius (what P1's sac law scales with); the contour
            radius goes into ``info``.
        """
        from ..procedural.ostium import Ostium

        return Ostium(point=self.centroid, normal=self.normal, vessel_radius=self.vessel_radius, strategy="manual",
                      info={"vertex": self.vertex, "contour_radius": self.contour_radius})


def as_arrays(mesh, *, name: str = "mesh", report: bool = False):
    """Vertices and faces of a trimesh, a SynVASample or a (vertices, faces) pair, checked and with
    duplicate vertices merged (:func:`synva_lite.geometry.surface.prepare_surface`); with ``report``,
    also the vertex map from the given to the merged ids (``None`` when nothing was merged)."""
    from ..geometry.surface import prepare_surface
    from ..sample import SynVASample

    if isinstance(mesh, SynVASample):
        out = np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int64)
        return out + (None,) if report else out
    if isinstance(mesh, tuple) and len(mesh) == 2:
        v, f = mesh
    elif hasattr(mesh, "vertices") and hasattr(mesh, "faces"):
        v, f = mesh.vertices, mesh.faces
    else:
        raise SynVAInputError(f"{name} must be a trimesh, a SynVASample or a (vertices, faces) pair, got "
                              f"{type(mesh).__name__}")
    v, f, rep = prepare_surface(v, f, name=name)
    return (v, f, rep.vertex_map if rep.merged_vertices else None) if report else (v, f)


def place_ostium(mesh, vertex_or_point, radius: float | None = None, *, radius_factor: float = 0.7,
                 normal_radius: float = 0.5, centerline="auto") -> EditOstium:
    """Place an ostium on a vessel surface.

    Parameters
    ----------
    mesh : trimesh.Trimesh, SynVASample or (vertices, faces)
        A vessel surface (open ends allowed), consistently oriented.
    vertex_or_point : int or (3,) float
        A vertex index of ``mesh`` as given, or a point (snapped to the nearest vertex of its
        closest face). When ``mesh`` has duplicate vertices (a triangle soup) they are merged first,
        and ``EditOstium.vertex`` is the id in the merged surface, which :func:`add_aneurysm`
        rebuilds the same way from the same mesh.
    radius : float, optional
        Contour radius in mesh units; by default ``radius_factor`` times the local vessel radius.
    radius_factor : float
        Default contour radius over the local vessel radius (0.7, the P1 neck fraction).
    normal_radius : float
        The normal is the area-weighted mean of the face normals within this many local radii
        (estimated from a first, one-ring normal).
    centerline : "auto", None, VesselTree or (starts, ends)
        The local vessel radius is the distance to this centerline, checked against the inscribed
        ball (:func:`synva_lite.vessel_radius.vessel_radius_at`); ``"auto"`` extracts it from the
        mesh (0.2 to 1 s; pass a tree to edit many points of one mesh), None uses the ball alone.

    Returns
    -------
    EditOstium
        ``info["radius"]`` says which radius estimate was used and why.
    """
    v, f, vmap = as_arrays(mesh, report=True)
    check_range("radius_factor", radius_factor, 0.0, 2.0, lo_open=True)
    check_range("normal_radius", normal_radius, 0.0, 5.0, lo_open=True)
    if isinstance(vertex_or_point, (int, np.integer)) and not isinstance(vertex_or_point, bool):
        n_given = len(v) if vmap is None else len(vmap)
        vid = check_int("vertex_or_point", vertex_or_point, lo=0, hi=n_given - 1)
        vid = vid if vmap is None else int(vmap[vid])  # an id of the given mesh -> of the merged one
    else:
        p = np.asarray(vertex_or_point, float)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise SynVAInputError(f"vertex_or_point must be a vertex index or a finite (3,) point, got {vertex_or_point!r}")
        fi, _ = closest_faces(p[None], v, f)
        tri = f[fi[0]]
        vid = int(tri[np.argmin(np.linalg.norm(v[tri] - p, axis=1))])
    tm = trimesh.Trimesh(v, f, process=False)
    sign = outward_sign(v, f)
    fn = np.asarray(tm.face_normals) * sign
    fa = np.asarray(tm.area_faces)
    A = vertex_adjacency(f, len(v))
    ring1 = k_ring(A, [vid], 1)
    faces1 = ring1[f].all(axis=1) | (f == vid).any(axis=1)
    n0 = (fn[faces1] * fa[faces1, None]).sum(0)
    n0 /= np.linalg.norm(n0)
    c = v[vid]
    edges = f[faces1][:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    h = float(np.linalg.norm(v[edges[:, 0]] - v[edges[:, 1]], axis=1).mean())
    r_loc = local_vessel_radius(tm, c, -n0, exclude=2.0 * h)
    cent = v[f].mean(axis=1)
    near = np.linalg.norm(cent - c, axis=1) < normal_radius * r_loc
    near |= faces1
    n = (fn[near] * fa[near, None]).sum(0)
    n /= np.linalg.norm(n)
    r_loc, rinfo = vessel_radius_at(tm, c, -n, exclude=2.0 * h, centerline=centerline)
    rad = radius_factor * r_loc if radius is None else check_range("radius", radius, 0.0, lo_open=True)
    if rad >= 1.5 * r_loc:
        raise SynVAInputError(f"radius {rad:.4g} is too large for the local vessel radius {r_loc:.4g} "
                              f"(at most 1.5 times it)")
    return EditOstium(centroid=c.copy(), normal=n, contour_radius=float(rad), vessel_radius=r_loc, vertex=vid, edge_length=h,
                      info={"orientation_sign": sign, "radius": rinfo})


def _contour_function(v, f, ost: EditOstium):
    """Level set ``radius - distance to the normal axis`` (> 0 inside), on the near wall's patch."""
    rel = v - ost.centroid
    along = rel @ ost.normal
    perp = np.linalg.norm(rel - np.outer(along, ost.normal), axis=1)
    s = ost.contour_radius - perp
    # the near wall only: the connected patch of the centre vertex among near-side vertices
    cand = (along > -0.9 * ost.vessel_radius) & (perp < ost.contour_radius + 3 * ost.edge_length)
    A = vertex_adjacency(f, len(v))
    _, comp = region_components(A, cand)
    patch = cand & (comp == comp[ost.vertex])
    return s, patch


def clip_ostium(mesh, ostium: EditOstium, *, labels=None):
    """Remove the surface patch inside the ostium contour.

    Parameters
    ----------
    mesh : trimesh.Trimesh, SynVASample or (vertices, faces)
    ostium : EditOstium
    labels : (n,) int, optional
        Per-vertex labels carried through the cut (new vertices take their edge's label).

    Returns
    -------
    vertices : (k, 3) float
    faces : (j, 3) int
        The opened mesh.
    loop : (l,) int
        Ordered vertex ids of the new boundary loop (the opening).
    labels : (k,) int
        The carried labels (zeros when none were given).

    Raises
    ------
    SynVAInputError
        When the contour does not give exactly one new opening (a radius that reaches another
        opening or wraps around the vessel).
    """
    v, f = as_arrays(mesh)
    lab = np.zeros(len(v), np.int8) if labels is None else np.asarray(labels)
    try:
        before = len(boundary_loops(f))
    except SynVAInputError as exc:
        raise SynVAInputError(f"mesh: {exc}") from exc
    s, patch = _contour_function(v, f, ostium)
    local = patch[f].all(axis=1)
    v2, f2, l2 = cut_levelset(v, f, lab, s, local, eps=1e-6 * ostium.edge_length)
    loops = boundary_loops(f2)
    if len(loops) != before + 1:
        raise SynVAInputError(f"clipping the ostium gave {len(loops) - before} new openings (expected 1): "
                              f"choose a smaller radius or a point farther from the vessel ends")
    d = [np.linalg.norm(v2[lp].mean(axis=0) - ostium.centroid) for lp in loops]
    loop = loops[int(np.argmin(d))]
    return v2, f2, loop, l2


__all__ = ["EditOstium", "place_ostium", "clip_ostium"]
