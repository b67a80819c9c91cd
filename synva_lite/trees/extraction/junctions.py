"""Bifurcation points and the nodes next to them, from the branches' reliable nodes (a step of
:func:`synva_lite.trees.extraction.extract.from_mesh`)."""

from __future__ import annotations

import numpy as np

from .tubes import fit_junction_tubes


def _branch_fits(chains, deg2, n_fit: int):
    """Per junction, for each incident branch: its node ids from the junction outwards, their arc
    lengths from the junction, and the indices (into both) of its first reliable nodes (outside the
    junction zone)."""
    out = {}
    for a, b, ids, q, zone in chains:
        for end, seq, qs, zs in ((a, ids, q, zone), (b, ids[::-1], q[-1] - q[::-1], zone[::-1])):
            if deg2[end] < 3:
                continue
            rel = [k for k in range(1, len(seq) - 1) if not zs[k]][:n_fit]
            if not rel:
                continue
            out.setdefault(end, []).append((seq, qs, rel))
    return out


JUNCTION_POINTS = ("tubes", "curves", "skeleton", "axis")
AXIS_ANGLE = 175.0  # degrees between two branches' tangents above which "axis" projects onto their line


def fit_junctions(positions, chains, deg2, radius, n_fit: int, report: dict, *, point: str = "tubes",
                  vertices=None) -> dict:
    """Bifurcation points and junction-zone nodes from each branch's reliable nodes.

    Near a junction the skeleton (the medial axis of the union of the branches) leaves the branches'
    centerlines, and the branches of P1 and of the procedural trees curve there. A quadratic in arc
    length (from the skeleton's junction node) is fitted to each incident branch's first
    ``n_fit`` reliable nodes (a line where those nodes span less than the distance to
    extrapolate). Except with ``"tubes"``, each zone node lies on its branch's curve plus a shift
    that is the bifurcation point's offset from the curve at the junction, decays as ``(1 - u) ** 2``
    and meets the first
    reliable node (``u`` the node's arc length over the first reliable node's). Measured on the 20
    benchmark trees (``benchmarks/bench_trees.py``): straight lines through the first two reliable
    nodes and a quadratic Bezier for the zone nodes gave a round-trip Hausdorff distance of median
    0.57 local radii (5 of 20 within 0.3); these curves give 0.31 (9 of 20).

    The bifurcation point itself (``point``):

    - ``"curves"``: the mean of the curves' values at arc length 0. Extrapolated over up to two
      radii, the curves can miss a wide trunk's junction by half a radius (tree seed 18: round trip
      0.51 against 0.17 with the skeleton's node), although their points are nearer the true ones in
      the median (0.40 against 0.47 thinnest radii).
    - ``"skeleton"``: the skeleton's junction node. It is pulled into the junction where the
      branches are straight: at a T junction (bar radius 1.2) it sits 0.16 bar radii below the bar's
      axis (curves: 0.05) and the apex radius that editing measures reads 1.36 against 1.26.
    - ``"axis"``: the skeleton's node, projected onto the line through the first
      reliable nodes of the two branches that continue each other where their tangents there are
      more than ``AXIS_ANGLE`` (175) degrees apart (the bar of a T, 180 degrees: 0.0005 bar radii
      off its axis). The near-continuations of the procedural trees (the larger daughter roughly
      continuing a curving parent) reach 172.7 degrees, and projecting them onto the chord between
      their first reliable nodes cuts their corners: at 160 degrees 9 of the 20 trees held the round
      trip within 0.3, at 172 (which projects two of them, trees 11 and 15, at 172.3 and 172.7
      degrees) 13; 175 is chosen on these trees, with a margin of 2.3 degrees over them.

    - ``"tubes"`` (the default): starting from ``"axis"``, the bifurcation point and its zone nodes
      are fitted as the meeting point and the axes of the union of the branches' tubes that best
      matches the surface vertices around it (:mod:`synva_lite.trees.extraction.tubes`); a bifurcation that the
      fit cannot take (fewer than three branches with reliable nodes, or fewer than 50 surface
      vertices near it) keeps ``"axis"``. It removes
      the downstream pull of the other three: the bifurcation points of the 50 P1 vessels are 0.10
      thinnest daughter radii off (median; 90th percentile 0.19; along the daughters' direction
      +0.03), against 0.30 (0.61; +0.25) for ``"axis"``; the 20 trees' 0.13 (0.23) against 0.49
      (0.86).

    Centerline max within 0.3 local radii, round trip Hausdorff within 0.3 (median), on 50 P1 vessels
    and 20 procedural trees, ``bench_trees.py --junction-point ...``, and IntrA segments that
    re-mesh as one genus-0 surface, ``--p1 0 --trees 0 --intra --intra-mesh``:

    ============  ===================  =====================  ====================================
    point         50 P1: line / trip   20 trees: line / trip  151 IntrA segments re-meshed
    ============  ===================  =====================  ====================================
    curves        - / 42               - / 9 (0.308)          136 (before the coarser Poisson retry)
    skeleton      - / 48               - / 14 (0.243)         133 (before the retry)
    axis          44 / 48 (0.181)      8 / 14 (0.243)         139 (with the retry of
                                                              :class:`synva_lite.trees.reconstruction.mesh.MeshParams`)
    tubes         50 / 50 (0.133)      19 / 19 (0.159)        144 (the 7 others: branch contacts)
    ============  ===================  =====================  ====================================

    Parameters
    ----------
    positions : (n, 3) float
        Node positions, changed in place (bifurcation points and junction-zone nodes).
    chains : list of (a, b, ids, q, zone)
        Per branch of :func:`synva_lite.trees.extraction.extract.from_mesh`: its end nodes, node ids, arc
        lengths and junction-zone mask.
    deg2 : (m,) int
        Degree of each event node (3 or more: a junction).
    radius : sequence of float
        Distance-transform radius per node (a refitted point may move at most 2 of them).
    n_fit : int
        Reliable nodes per branch to fit.
    report : dict
        Counts ``junctions_refitted``.
    point : {"tubes", "curves", "skeleton", "axis"}
        The bifurcation point (see above).
    vertices : (v, 3) float, optional
        The surface's vertices (needed by ``"tubes"``).

    Returns
    -------
    dict
        ``"tubes"``: the fitted tube radius per junction-zone node it placed; empty otherwise.
    """
    if point not in JUNCTION_POINTS:
        raise ValueError(f"point must be one of {JUNCTION_POINTS}, got {point!r}")
    fits = _branch_fits(chains, deg2, n_fit)
    curves = {}  # per junction: (seq, qs, rel, coefficients or None) of each incident branch
    for j, items in fits.items():
        curves[j] = []
        for seq, qs, rel in items:
            s_rel = np.asarray([qs[k] for k in rel])
            # a quadratic only where the nodes span at least the distance it is extrapolated over
            deg = min(2 if s_rel[-1] - s_rel[0] >= s_rel[0] else 1, len(rel) - 1)
            c = np.polynomial.polynomial.polyfit(s_rel, positions[[seq[k] for k in rel]], deg) if deg else None
            curves[j].append((seq, qs, rel, c))
        x = _junction_point(positions[j], curves[j], "axis" if point == "tubes" else point)
        if x is not None and np.linalg.norm(x - positions[j]) <= 2.0 * radius[j]:
            positions[j] = x
            report["junctions_refitted"] = report.get("junctions_refitted", 0) + 1
    tube_radius, fitted = {}, set()
    if point == "tubes":
        if vertices is None:
            raise ValueError('point="tubes" needs the surface vertices')
        tube_radius, fitted = fit_junction_tubes(positions, curves, radius, vertices, report)
    polyval = np.polynomial.polynomial.polyval
    for j, items in curves.items():
        if j in fitted:  # placed by the tube fit
            continue
        for seq, qs, rel, c in items:
            k1 = rel[0]
            s1 = qs[k1]
            if c is not None:  # the curve's offsets from the bifurcation point and the first reliable node
                a0 = positions[j] - polyval(0.0, c)
                a1 = positions[seq[k1]] - polyval(s1, c)
            for k in range(1, k1):
                u = qs[k] / s1
                if c is None:
                    positions[seq[k]] = (1 - u) * positions[j] + u * positions[seq[k1]]
                else:
                    positions[seq[k]] = polyval(qs[k], c) + (1 - u) ** 2 * a0 + u * a1
    return tube_radius


def _junction_point(node, curves, point: str):
    """The moved bifurcation point of one junction (None: keep the skeleton's node)."""
    fitted = [(qs[rel[0]], c) for _, qs, rel, c in curves if c is not None]
    if point == "skeleton" or len(fitted) < 2:
        return None
    if point == "curves":
        return np.mean([c[0] for _, c in fitted], axis=0)
    poly = np.polynomial.polynomial
    best = None  # the two most antiparallel tangents at the branches' first reliable nodes
    for a in range(len(fitted)):
        for b in range(a + 1, len(fitted)):
            (sa, ca), (sb, cb) = fitted[a], fitted[b]
            da, db = poly.polyval(sa, poly.polyder(ca)), poly.polyval(sb, poly.polyder(cb))
            cos = float(da @ db) / max(float(np.linalg.norm(da) * np.linalg.norm(db)), 1e-12)
            if best is None or cos < best[0]:
                best = (cos, poly.polyval(sa, ca), poly.polyval(sb, cb))
    if best[0] >= np.cos(np.radians(AXIS_ANGLE)):
        return None
    axis = (best[2] - best[1]) / max(float(np.linalg.norm(best[2] - best[1])), 1e-12)
    return best[1] + float((node - best[1]) @ axis) * axis


__all__ = ["fit_junctions", "JUNCTION_POINTS", "AXIS_ANGLE"]
