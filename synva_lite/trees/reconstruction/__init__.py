"""Spline trees to surfaces: :func:`~synva_lite.trees.reconstruction.mesh.to_mesh` (rings, hull
sweep, union, local smoothing, screened Poisson, openings)."""
