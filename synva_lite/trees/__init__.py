"""Vessel trees: rooted binary spline trees (the representation SynVA-V1 learns), their conversions
from and to surfaces, and the per-tree features the metrics compare. Three layers:
:mod:`~synva_lite.trees.representation` (the tree, its rings and features),
:mod:`~synva_lite.trees.extraction` (surfaces and centerlines to trees) and
:mod:`~synva_lite.trees.reconstruction` (trees to surfaces); :mod:`~synva_lite.trees.batch` runs
either over folders.

- :func:`from_mesh`: surface to tree without VMTK (voxel skeleton, the paper's pruning, cut-plane
  rings), :mod:`synva_lite.trees.extraction.extract`;
- :func:`to_mesh`: tree to surface (rings, hull sweep, union, local smoothing, screened Poisson),
  :mod:`synva_lite.trees.reconstruction.mesh`;
- :func:`from_centerlines`: the ground-truth tree of a P1 vessel; procedural multi-bifurcation trees
  are :func:`synva_lite.procedural.tree.generate_tree`.
"""

from .extraction.build import from_centerlines, tree_from_graph
from .extraction.extract import ExtractParams, TreeExtractionError, from_mesh
from .extraction.pieces import vessel_pieces
from .reconstruction.mesh import MeshParams, to_mesh
from .representation.features import FEATURE_NAMES, branch_contacts, ring_alignment, tree_features
from .representation.rings import fit_ring, ring_points, ring_radius
from .representation.tree import N_CHANNELS, TreeStats, VesselTree, load_tree

__all__ = ["VesselTree", "TreeStats", "load_tree", "N_CHANNELS", "from_centerlines", "tree_from_graph",
           "from_mesh", "vessel_pieces", "ExtractParams", "TreeExtractionError", "to_mesh", "MeshParams",
           "tree_features", "FEATURE_NAMES", "ring_alignment", "branch_contacts", "fit_ring", "ring_points",
           "ring_radius"]
