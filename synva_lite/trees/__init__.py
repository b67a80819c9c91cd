"""Vessel trees: rooted binary spline trees (the representation SynVA-V1 learns), their conversions
from and to surfaces, and the per-tree features the metrics compare.

- :func:`from_mesh`: surface to tree without VMTK (voxel skeleton, the paper's pruning, cut-plane
  rings), :mod:`synva_lite.trees.extract`;
- :func:`to_mesh`: tree to surface (rings, hull sweep, union, local smoothing, screened Poisson),
  :mod:`synva_lite.trees.mesh`;
- :func:`from_centerlines`: the ground-truth tree of a P1 vessel; procedural multi-bifurcation trees
  are :func:`synva_lite.procedural.tree.generate_tree`.
"""

from .build import from_centerlines, tree_from_graph
from .extract import ExtractParams, TreeExtractionError, from_mesh
from .features import FEATURE_NAMES, branch_contacts, ring_alignment, tree_features
from .mesh import MeshParams, to_mesh
from .pieces import vessel_pieces
from .rings import fit_ring, ring_points, ring_radius
from .tree import N_CHANNELS, TreeStats, VesselTree, load_tree

__all__ = ["VesselTree", "TreeStats", "load_tree", "N_CHANNELS", "from_centerlines", "tree_from_graph",
           "from_mesh", "vessel_pieces", "ExtractParams", "TreeExtractionError", "to_mesh", "MeshParams",
           "tree_features", "FEATURE_NAMES", "ring_alignment", "branch_contacts", "fit_ring", "ring_points",
           "ring_radius"]
