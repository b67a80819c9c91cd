"""The spline tree itself: :class:`~synva_lite.trees.representation.tree.VesselTree` (nodes in
pre-order, the 39-channel node vectors and their statistics), the cross-section rings as periodic
B-splines (:mod:`~synva_lite.trees.representation.rings`), centerline frames
(:mod:`~synva_lite.trees.representation.frames`) and the 13 per-tree features
(:mod:`~synva_lite.trees.representation.features`). Nothing here reads or writes surfaces."""
