"""Geometry building blocks: SDF, meshing, noise, remeshing, curvature, mesh topology."""
