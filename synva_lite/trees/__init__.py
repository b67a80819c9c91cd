"""Vessel trees: rooted binary spline trees (the representation SynVA-V1 learns), built from
centerline graphs, with the per-tree features the metrics compare.

Mesh-to-tree extraction and tree-to-mesh reconstruction are not built yet (issue "Vessel trees").
"""

from .build import from_centerlines, tree_from_graph
from .features import FEATURE_NAMES, tree_features
from .rings import fit_ring, ring_points, ring_radius
from .tree import N_CHANNELS, TreeStats, VesselTree, load_tree

__all__ = ["VesselTree", "TreeStats", "load_tree", "N_CHANNELS", "from_centerlines", "tree_from_graph",
           "tree_features", "FEATURE_NAMES", "fit_ring", "ring_points", "ring_radius"]
