"""Reject a sac that will surface away from its ostium before paying for the union.

With the paper's placement (the sac sphere centred on the ostium point) a large stretched sac can
reach through the lumen and out of the opposite wall, onto another branch, or around the whole
vessel. The stitched sample then has a second sac region, or an aneurysm region with several
ostium rings, and :func:`synva_lite.procedural.assemble.assemble_sample` rejects it, after the
union, the remeshing and the label transfer (about 0.15 s).

The same outcome shows on the sac alone. Its surface splits into the part inside the vessel (what
the union removes) and the part outside (what becomes the aneurysm region). A valid sample needs
each part to be one connected piece: two outside pieces are two sac regions; two inside pieces make
the outside part an annulus (or worse), whose boundary is several ostium rings. The test is the
exact parity of each sac vertex against the closed vessel surface
(:func:`synva_lite.geometry.skeleton.points_inside`) and two connected-component counts on the
sac's edges: about 10 ms.

It only rejects. A draw that passes still goes through the full assembly and its checks, so the
accepted population is unchanged as long as the test never rejects a draw the assembly would have
accepted; ``benchmarks/bench_placement_check.py`` measures that on consecutive seeds (the test's
verdict beside the assembly's on every attempt).
"""

from __future__ import annotations

import numpy as np

from ..geometry.skeleton import points_inside
from ..geometry.topology import region_components, vertex_adjacency


def sac_split(vessel_mesh, sac_mesh) -> tuple[int, int]:
    """How many connected pieces of the sac's surface lie outside and inside the vessel.

    Parameters
    ----------
    vessel_mesh, sac_mesh : trimesh.Trimesh
        Closed surfaces in the same coordinates.

    Returns
    -------
    (outside, inside) : (int, int)
        Vertex-connected pieces; ``(1, 1)`` for a sac that meets the vessel in one neck.
    """
    sv = np.asarray(sac_mesh.vertices, float)
    inside = points_inside(sv, vessel_mesh.vertices, vessel_mesh.faces)
    adjacency = vertex_adjacency(np.asarray(sac_mesh.faces, np.int64), len(sv))
    return region_components(adjacency, ~inside)[0], region_components(adjacency, inside)[0]


def placement_problems(vessel_mesh, sac_mesh) -> list[str]:
    """The reasons the stitched sample would be rejected, read from the sac alone (empty: go on).

    The messages hold the same phrases as the assembly's ("sac regions", "ostium rings (expected
    1)"), so a dataset's index counts these rejections with the assembly's.

    Parameters
    ----------
    vessel_mesh, sac_mesh : trimesh.Trimesh

    Returns
    -------
    list of str
    """
    outside, inside = sac_split(vessel_mesh, sac_mesh)
    if outside != 1:
        return [f"before the union: {outside} sac regions outside the vessel (expected 1): the sac reaches "
                "the vessel wall away from the ostium (through the opposite wall or onto another branch)"]
    if inside != 1:
        return [f"before the union: {inside} ostium rings (expected 1): the sac meets the vessel in "
                f"{inside} separate places (it reaches around the lumen or onto another branch)"]
    return []


__all__ = ["sac_split", "placement_problems"]
