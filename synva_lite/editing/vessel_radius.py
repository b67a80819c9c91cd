"""The local vessel radius at a wall point: an inscribed ball, the distance to the centerline, and
the combination that editing uses.

Two estimates, each right where the other is weak:

- :func:`local_vessel_radius`, the largest inscribed ball touching the wall at the point. It needs
  nothing but the surface and is exact on a tube, but at a bifurcation apex it is bounded by the
  carina's tight blend, so it runs small there (0.49 to 0.96 of P1's apex radius);
- :func:`centerline_radius`, the distance from the point to the nearest centerline segment of the
  vessel's tree (:func:`synva_lite.trees.from_mesh`). At an apex the point lies on both children's
  walls, so its distance to their centerlines is the child radius (0.74 to 1.06 of P1's truth), but
  it needs an extraction (0.2 to 1 s per mesh) that can fail on odd surfaces.

:func:`vessel_radius_at` takes the centerline distance when it is consistent with the ball (between
1 and 2.5 ball radii: the ball's centre lies on the medial axis, so the centerline cannot be much
nearer; farther than 2.5 ball radii means a branch the extraction missed) and the ball otherwise,
and says which it took and why.
"""

from __future__ import annotations

import logging

import numpy as np
import trimesh

from ..errors import SynVAError, SynVAInputError

log = logging.getLogger(__name__)

#: The centerline distance is used while it lies within these multiples of the ball radius.
CENTERLINE_BALL_RANGE = (1.0, 2.5)


def local_vessel_radius(mesh: trimesh.Trimesh, point, inward, *, exclude: float = 0.0) -> float:
    """Radius of the largest ball inside the vessel that touches the wall at ``point``.

    The shrinking-ball medial radius (Ma, Bae and Choi, 2012): a ball tangent at ``point`` with its
    centre along ``inward`` contains no surface point ``q`` as long as its radius stays below
    ``|q - p|^2 / (2 (q - p) . n)`` for every ``q`` in front of the tangent plane; the minimum over
    the mesh vertices is the radius. On a tube it is the tube's radius; at a bifurcation apex it is
    bounded by the branch walls around the point, where a ray along the inward normal runs down the
    parent vessel (twice the vessel radius and more; issue 19's T-junction: 4.9 against 1.5).

    Parameters
    ----------
    mesh : trimesh.Trimesh
    point : (3,) float
        A point on the wall.
    inward : (3,) float
        The inward direction at ``point`` (need not be unit).
    exclude : float
        Vertices closer than this to ``point`` are ignored (a few edge lengths: surface noise
        there would shrink the ball to the noise's curvature).

    Returns
    -------
    float
        The radius, in mesh units.
    """
    n = np.asarray(inward, float)
    n = n / np.linalg.norm(n)
    d = np.asarray(mesh.vertices, float) - np.asarray(point, float)
    a = d @ n
    ok = (a > 1e-12 * float(np.linalg.norm(mesh.extents))) & (np.einsum("ij,ij->i", d, d) > exclude ** 2)
    if not ok.any():
        raise SynVAInputError("no wall in front of the point along the inward normal: is the point on a vessel "
                              "wall, and the mesh a tube?")
    return float(np.min(np.einsum("ij,ij->i", d[ok], d[ok]) / (2.0 * a[ok])))


def centerline_segments(tree) -> tuple[np.ndarray, np.ndarray]:
    """The centerline segments of a tree.

    Parameters
    ----------
    tree : VesselTree

    Returns
    -------
    starts, ends : (m, 3) float
        Each node's parent position and its own, for every node but the root.
    """
    parent = np.asarray(tree.parent)
    pos = np.asarray(tree.position, float)
    if len(parent) < 2:
        raise SynVAInputError("tree: a centerline needs at least two nodes")
    return pos[parent[1:]], pos[1:]


def centerline_radius(tree, point) -> float:
    """Distance from ``point`` to the nearest segment of the tree's centerline (mesh units).

    Parameters
    ----------
    tree : VesselTree or ((m, 3), (m, 3)) segment end points
    point : (3,) float

    Returns
    -------
    float
    """
    a, b = tree if isinstance(tree, tuple) else centerline_segments(tree)
    p = np.asarray(point, float)
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300), 0.0, 1.0)
    return float(np.min(np.linalg.norm(a + t[:, None] * ab - p, axis=1)))


def vessel_centerline(mesh):
    """The centerline segments of a vessel surface, or the reason there are none.

    The extraction is :func:`synva_lite.trees.from_mesh` (open ends are capped, the largest piece
    is used).

    Parameters
    ----------
    mesh : trimesh.Trimesh or (vertices, faces)

    Returns
    -------
    segments : (starts, ends) or None
    reason : str or None
        Why there are no segments (None when there are).
    """
    from ..trees import from_mesh

    v, f = (np.asarray(mesh.vertices, float), np.asarray(mesh.faces)) if hasattr(mesh, "vertices") else mesh
    try:
        return centerline_segments(from_mesh(trimesh.Trimesh(v, f, process=False), name="edited vessel")), None
    except (SynVAError, ValueError) as exc:
        return None, f"centerline extraction failed ({type(exc).__name__}: {exc})"


def vessel_radius_at(mesh, point, inward, *, exclude: float = 0.0, centerline="auto") -> tuple[float, dict]:
    """The local vessel radius editing uses: the centerline distance, checked against the inscribed ball.

    Parameters
    ----------
    mesh : trimesh.Trimesh
    point, inward : (3,) float
        A wall point and its inward direction.
    exclude : float
        As in :func:`local_vessel_radius`.
    centerline : "auto", None, VesselTree or (starts, ends)
        ``"auto"`` extracts it from ``mesh``; None uses the ball alone.

    Returns
    -------
    radius : float
    info : dict
        ``method`` ("centerline" or "ball"), ``ball_radius``, ``centerline_radius`` (or None) and,
        when the ball was taken although a centerline was asked for, ``reason``.
    """
    ball = local_vessel_radius(mesh, point, inward, exclude=exclude)
    info = {"method": "ball", "ball_radius": ball, "centerline_radius": None}
    if centerline is None:
        return ball, info
    if isinstance(centerline, str):
        if centerline != "auto":
            raise SynVAInputError(f"centerline must be 'auto', None, a VesselTree or segments, got {centerline!r}")
        centerline, reason = vessel_centerline(mesh)
        if centerline is None:
            log.info("local radius: %s; using the inscribed ball", reason)
            return ball, {**info, "reason": reason}
    r = centerline_radius(centerline, point)
    info["centerline_radius"] = r
    lo, hi = CENTERLINE_BALL_RANGE
    if r < lo * ball:  # extraction jitter on a tube: the ball is the better estimate
        return ball, {**info, "reason": f"centerline distance {r:.4g} below the ball radius"}
    if r > hi * ball:
        return ball, {**info, "reason": f"centerline distance {r:.4g} over {hi} ball radii (a missed branch?)"}
    return r, {**info, "method": "centerline"}


__all__ = ["local_vessel_radius", "centerline_radius", "centerline_segments", "vessel_centerline", "vessel_radius_at",
           "CENTERLINE_BALL_RANGE"]
