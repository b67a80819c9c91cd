"""Tetrahedral meshes for CFD: capped openings, optional flow extensions, tagged boundaries.

The pipeline (:func:`export_tet`):

1. the openings are the surface's boundary loops; each gets a centre, a plane normal (pointing out
   of the vessel) and a radius; the inlet is the parent-vessel end (for a SynVA sample the loop
   nearest the far end of the parent centerline, whose branches all start at the bifurcation;
   for any other mesh the largest opening, or ``inlet=``);
2. optional flow extensions: each opening is extruded ``K`` diameters along its normal, the cross
   section blended to a circle over the first 30 % of the length (as vmtk's flow extensions do),
   so that inflow develops before it reaches the region of interest;
3. each end is closed by a flat cap: its loop's 2-D Delaunay triangulation with interior points on
   a triangular lattice of the boundary spacing (a centroid fan where the loop is not convex);
4. pytetwild tetrahedralizes the closed surface at an edge length relative to the inlet radius;
5. the tet mesh's boundary triangles are tagged by their closest face of the tagged closed surface:
   ``wall`` (healthy wall), ``aneurysm`` (aneurysm wall, from the sample labels), ``inlet``,
   ``outlet_1`` ... (ordered by decreasing radius); flow-extension walls count as ``wall``;
6. meshio writes the file: ``.msh`` as gmsh 2.2 with one physical group per tag (and ``fluid`` for
   the volume), any other meshio format with the tags as the cell data ``tag``; a sidecar JSON
   gives each tag's area, the inlet and outlet frames (for boundary conditions) and quality figures.

The openings, tags and caps are in :mod:`synva_lite.cfd.openings`, the tetrahedralization, the
file formats and the picture in :mod:`synva_lite.cfd.tetmesh`; everything is importable from here.

Units: a SynVA sample is exported in physical units (``sample.to_physical``); a mesh file as it is.
"""

from ..geometry.caps import cap_loop
from ..geometry.tets import boundary_of_tets, tet_quality, tet_volumes
from ..palette import TAG_COLORS
from .openings import (ANEURYSM, FLUID, INLET, OUTLET_BASE, TAG_IDS, WALL, Opening, close_surface, extend_opening,
                       find_openings, outlet_tag)
from .tetmesh import COARSE, TetMesh, TetParams, export_tet, render_tet, tetrahedralize, write_tet

__all__ = ["TetParams", "render_tet", "TAG_COLORS", "TAG_IDS", "OUTLET_BASE", "outlet_tag", "COARSE", "TetMesh",
           "Opening", "find_openings", "close_surface", "cap_loop", "extend_opening", "tetrahedralize", "write_tet",
           "export_tet", "tet_quality", "tet_volumes", "boundary_of_tets", "FLUID", "WALL", "ANEURYSM", "INLET"]
