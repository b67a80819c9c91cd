"""Isotropic explicit remeshing through pymeshlab (paper, Appendix SynVA-P1, "Remesh")."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pymeshlab
import trimesh

from ..errors import SynVAInputError, check_int, check_range
from .meshing import as_mesh
from .precision import grid_exponent, snap


@dataclass(frozen=True)
class RemeshParams:
    """Isotropic remeshing (the paper gives no numbers).

    Attributes
    ----------
    relative_edge_length : float
        Target edge length as a fraction of the parent radius (0.25: about 11 edges around the
        thinnest child the sampling allows).
    iterations : int
        Remeshing iterations (3; 10 costs twice the time for a barely different mesh).
    feature_angle : float
        Crease angle in degrees kept as a feature (pymeshlab ``featuredeg``).
    """

    relative_edge_length: float = 0.25
    iterations: int = 3
    feature_angle: float = 30.0

    def __post_init__(self):
        check_range("relative_edge_length", self.relative_edge_length, 0.0, lo_open=True)
        check_int("iterations", self.iterations, 0)
        check_range("feature_angle", self.feature_angle, 0.0, 180.0)


def to_meshset(mesh: trimesh.Trimesh, *, snap_exponent: int | None = None) -> pymeshlab.MeshSet:
    """A pymeshlab MeshSet holding ``mesh`` (vertices rounded to ``2**snap_exponent`` when given).

    Parameters
    ----------
    mesh : trimesh.Trimesh
    snap_exponent : int, optional

    Returns
    -------
    pymeshlab.MeshSet
    """
    v = np.asarray(mesh.vertices, dtype=np.float64)
    if snap_exponent is not None:
        v = snap(v, snap_exponent)
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=v,
                               face_matrix=np.asarray(mesh.faces, dtype=np.int32)))
    return ms


def from_meshset(ms: pymeshlab.MeshSet) -> trimesh.Trimesh:
    """The current mesh of a pymeshlab MeshSet as a trimesh (vertex order kept).

    Parameters
    ----------
    ms : pymeshlab.MeshSet

    Returns
    -------
    trimesh.Trimesh
    """
    m = ms.current_mesh()
    return as_mesh(m.vertex_matrix(), m.face_matrix())


def isotropic_remesh(mesh: trimesh.Trimesh, target_length: float, params: RemeshParams | None = None) -> trimesh.Trimesh:
    """Remesh towards edges of ``target_length`` (absolute units); returns a new mesh.

    Parameters
    ----------
    mesh : trimesh.Trimesh
    target_length : float
        Target edge length (absolute units), > 0.
    params : RemeshParams, optional
        ``iterations`` and ``feature_angle`` (pymeshlab ``featuredeg``); ``relative_edge_length`` is
        the caller's business (it turns a radius into ``target_length``).

    Returns
    -------
    trimesh.Trimesh

    Notes
    -----
    The input vertices are rounded onto a grid of about ``target_length / 2**20``
    (:mod:`synva_lite.geometry.precision`) before pymeshlab sees them: the remeshing decides splits,
    collapses and flips by comparing lengths and angles, so inputs that differ in their last bits
    (another CPU's rounding) could otherwise give a different mesh.
    """
    check_range("target_length", target_length, 0.0, lo_open=True)
    params = RemeshParams() if params is None else params
    if not isinstance(params, RemeshParams):
        raise SynVAInputError(f"params must be a RemeshParams, got {type(params).__name__}")
    iterations, feature_angle = params.iterations, params.feature_angle
    if iterations == 0:
        return mesh.copy()
    ms = to_meshset(mesh, snap_exponent=grid_exponent(float(target_length)))
    # checksurfdist=False: with the surface-distance check on, pymeshlab 2025.7 gave different meshes
    # for identical input in different processes (1738 vs 1747 vertices); with it off the result
    # is the same everywhere. Reprojection onto the input surface still keeps the shape.
    ms.meshing_isotropic_explicit_remeshing(targetlen=pymeshlab.PureValue(float(target_length)),
                                            iterations=int(iterations), featuredeg=float(feature_angle),
                                            checksurfdist=False)
    return from_meshset(ms)


__all__ = ["RemeshParams", "to_meshset", "from_meshset", "isotropic_remesh"]
