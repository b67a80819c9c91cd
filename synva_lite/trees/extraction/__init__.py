"""Surfaces and centerlines to spline trees: trees from centerline graphs
(:mod:`~synva_lite.trees.extraction.build`), the voxel-skeleton extraction
(:mod:`~synva_lite.trees.extraction.extract` with its network, junction, tube-fit and cross-section
steps) and surfaces in pieces (:mod:`~synva_lite.trees.extraction.pieces`)."""
