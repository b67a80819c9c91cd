"""The openings of a vessel surface for CFD, and the closed, tagged surface around them.

The boundary tags (:data:`TAG_IDS`, :func:`outlet_tag`), the openings (:func:`find_openings`: each
boundary loop's centre, outward normal and radius, the inlet chosen), the optional flow extensions
(:func:`extend_opening`) and the caps that close the surface for tetrahedralization
(:func:`close_surface`). The pipeline is described in :mod:`synva_lite.cfd`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import SynVAInputError, check_int
from ..geometry.caps import cap_loop, plane_fit
from ..geometry.topology import boundary_loops, edge_use_counts

#: Fixed tag ids (gmsh physical group ids). ``outlet_k`` (k = 1, 2, ...) gets ``OUTLET_BASE + k``, so
#: the outlets follow the inlet without clashing: 5, 6, ...
TAG_IDS = {"fluid": 1, "wall": 2, "aneurysm": 3, "inlet": 4}
OUTLET_BASE = 4
FLUID, WALL, ANEURYSM, INLET = (TAG_IDS[k] for k in ("fluid", "wall", "aneurysm", "inlet"))


def outlet_tag(k: int) -> int:
    """The tag id of ``outlet_k``.

    Parameters
    ----------
    k : int
        The outlet's number, from 1.

    Returns
    -------
    int
        ``OUTLET_BASE + k`` (distinct from every other tag in :data:`TAG_IDS`).
    """
    if k < 1:
        raise SynVAInputError(f"k must be >= 1 (outlets are numbered from 1), got {k}")
    return OUTLET_BASE + int(k)



@dataclass
class Opening:
    """One boundary loop of the vessel surface.

    Attributes
    ----------
    loop : (k,) int
        Ordered vertex ids.
    center : (3,) float
    normal : (3,) float
        Outward unit normal of the loop's least-squares plane.
    radius : float
        Mean distance of the loop from its centre, in that plane.
    name : str
        ``inlet`` or ``outlet_k``.
    """

    loop: np.ndarray
    center: np.ndarray
    normal: np.ndarray
    radius: float
    name: str = ""



# ---- openings ----------------------------------------------------------------------------------

def find_openings(vertices, faces, *, inlet_point=None, inlet: int | None = None) -> list[Opening]:
    """The openings of an open surface, inlet first, then outlets by decreasing radius.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    inlet_point : (3,) float, optional
        The inlet is the opening nearest this point.
    inlet : int, optional
        Or the inlet's index among the boundary loops (default: the largest opening).

    Returns
    -------
    list of Opening
        Named ``inlet``, ``outlet_1``, ``outlet_2`` ...
    """
    v = np.asarray(vertices, float)
    f = np.asarray(faces, np.int64)
    try:
        loops = boundary_loops(f)
    except SynVAInputError as exc:
        raise SynVAInputError(f"the surface cannot be closed: {exc}") from exc
    if len(loops) < 2:
        raise SynVAInputError(f"the surface has {len(loops)} openings; a vessel needs an inlet and at least "
                              "one outlet (open its ends first)")
    adj_faces = {}
    for i, tri in enumerate(f):
        for a in tri:
            adj_faces.setdefault(int(a), []).append(i)
    ops = []
    for loop in loops:
        p = v[loop]
        c, vt = plane_fit(p)
        n = vt[2]
        inner = np.unique(f[[j for a in loop for j in adj_faces[int(a)]]])
        inner = np.setdiff1d(inner, loop)
        if len(inner) and np.dot(n, c - v[inner].mean(axis=0)) < 0:
            n = -n
        r = float(np.linalg.norm((p - c) - np.outer((p - c) @ n, n), axis=1).mean())
        ops.append(Opening(loop=np.asarray(loop), center=c, normal=n / np.linalg.norm(n), radius=r))
    if inlet is not None:
        k = check_int("inlet", inlet, lo=0, hi=len(ops) - 1)
    elif inlet_point is not None:
        k = int(np.argmin([np.linalg.norm(o.center - np.asarray(inlet_point, float)) for o in ops]))
    else:
        k = int(np.argmax([o.radius for o in ops]))
    first = ops.pop(k)
    ops.sort(key=lambda o: -o.radius)
    first.name = "inlet"
    for j, o in enumerate(ops, 1):
        o.name = f"outlet_{j}"
    return [first] + ops


# ---- extensions and caps -----------------------------------------------------------------------

def extend_opening(points, op: Opening, length: float, spacing: float):
    """Rings of an extrusion of an opening along its normal (a flow extension).

    Parameters
    ----------
    points : (n, 3) float
        The surface vertices (the loop's coordinates are read from them).
    op : Opening
    length : float
        Extension length.
    spacing : float
        Distance between rings.

    Returns
    -------
    new_points : (k, 3) float
        New vertices, numbered from ``len(points)``.
    faces : (j, 3) int
        Faces joining consecutive rings (winding fixed later).
    end_loop : (l,) int
        The last ring, to be capped.
    """
    loop = op.loop
    m = max(1, int(np.ceil(length / spacing)))
    p0 = points[loop]
    rel = p0 - op.center
    proj = rel - np.outer(rel @ op.normal, op.normal)
    dirs = proj / np.maximum(np.linalg.norm(proj, axis=1, keepdims=True), 1e-12)
    rings, faces = [], []
    prev = loop
    base = len(points)
    k = len(loop)
    for j in range(1, m + 1):
        t = length * j / m
        w = min(1.0, j / max(1.0, 0.3 * m))
        ring = op.center + t * op.normal + (1 - w) * proj + w * op.radius * dirs
        ids = base + (j - 1) * k + np.arange(k)
        rings.append(ring)
        nxt = np.roll(np.arange(k), -1)
        faces.append(np.column_stack([prev, prev[nxt], ids[nxt]]))
        faces.append(np.column_stack([prev, ids[nxt], ids]))
        prev = ids
    return np.concatenate(rings), np.concatenate(faces), prev


def close_surface(vertices, faces, face_tags, openings, *, spacing: float, flow_extensions: float = 0.0):
    """Extend and cap every opening.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    face_tags : (m,) int
    openings : list of Opening
    spacing : float
        Ring spacing of the flow extensions.
    flow_extensions : float
        Extension length in local diameters (0: caps only).

    Returns
    -------
    vertices, faces, tags
        A closed, outward-oriented surface; caps carry the inlet and outlet tags, extensions the wall's.
    """
    import trimesh

    V = [np.asarray(vertices, float)]
    F = [np.asarray(faces, np.int64)]
    T = [np.asarray(face_tags, np.int64)]
    for op in openings:
        tag = INLET if op.name == "inlet" else outlet_tag(int(op.name.split("_")[1]))
        allv = np.concatenate(V)
        end, end_center = op.loop, op.center
        if flow_extensions > 0:
            L = flow_extensions * 2 * op.radius
            nv, nf, end = extend_opening(allv, op, L, spacing)
            V.append(nv)
            F.append(nf)
            T.append(np.full(len(nf), WALL))
            allv = np.concatenate(V)
            end_center = op.center + L * op.normal
        cv, cf = cap_loop(allv, end, end_center, op.normal)
        V.append(cv)
        F.append(cf)
        T.append(np.full(len(cf), tag))
    v, f, t = np.concatenate(V), np.concatenate(F), np.concatenate(T)
    if not np.all(edge_use_counts(np.vstack([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])) == 2):
        raise SynVAInputError("the surface cannot be closed: after capping, some edges are not shared by exactly "
                              "two faces (non-manifold input?)")
    m = trimesh.Trimesh(v, f, process=False)
    trimesh.repair.fix_winding(m)
    f2 = np.asarray(m.faces)
    if m.volume < 0:
        f2 = f2[:, ::-1]
    return v, np.ascontiguousarray(f2), t


__all__ = ["TAG_IDS", "OUTLET_BASE", "outlet_tag", "Opening", "find_openings", "extend_opening", "close_surface"]
