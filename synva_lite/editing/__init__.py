"""Aneurysm editing on any vessel mesh: place an ostium, open it, stitch an aneurysm surface on.

The three steps, each usable on its own:

- :func:`place_ostium` -- an ostium at a surface point: centroid, outward/inward normals from the
  local geometry, the local vessel radius (the distance to the vessel's centerline, checked against
  the largest inscribed ball touching the wall there: :mod:`synva_lite.editing.vessel_radius`), and the
  contour: the points of the surface at the contour radius from the centroid's normal axis, on the
  near wall;
- :func:`clip_ostium` -- cut the surface exactly along that contour (a level-set cut, as
  vtkSelectPolyData + vtkClipPolyData do) and return the opening with its ordered boundary loop;
- :func:`stitch` -- join an open aneurysm surface to the opened vessel: the two boundary loops are
  brought to the same vertex count (boundary edge splits and collapses), matched by a KD-tree and a
  Hungarian assignment (scipy), aligned cyclically, snapped (the aneurysm side moves, the
  displacement fading over a few rings), merged with the duplicate vertices consolidated, and the
  seam smoothed by N-hop neighbourhood averaging.

:func:`add_aneurysm` composes them with a sac generator (``sac=``): ``"p1"`` (the procedural sac;
the vessel and the sac are both cut along their intersection) or an
:class:`~synva_lite.editing.generators.AneurysmGenerator` (the typed interface SynVA-A1 and
SynVA-A2 implement; a plain ``callable(ostium, rng) -> (vertices, faces)`` is adapted) returning an
open surface whose boundary is the ostium. Sizes are relative to the local vessel radius and edge length, so the same
call works on a P1 vessel in millimetres and on an IntrA case at ten times that scale.
"""

from ..geometry.loops import match_loops, resample_loop
from ..geometry.surface import capped, self_intersections, signed_distance
from .vessel_radius import local_vessel_radius
from .aneurysm import add_aneurysm, p1_aneurysm
from .generators import AneurysmGenerator, OpenedVessel, as_aneurysm_generator
from .ostium import EditOstium, clip_ostium, place_ostium
from .stitching import stitch

__all__ = ["EditOstium", "place_ostium", "clip_ostium", "stitch", "match_loops", "resample_loop", "add_aneurysm",
           "p1_aneurysm", "AneurysmGenerator", "OpenedVessel", "as_aneurysm_generator", "capped", "signed_distance", "local_vessel_radius", "self_intersections"]
