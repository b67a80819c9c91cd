"""Multi-bifurcation procedural vessel trees (beyond the paper, whose stated limit is one bifurcation).

:func:`generate_tree` grows a tree of 1 to 4 generations of bifurcations from the P1 recipe:

- The first bifurcation is exactly P1's (diameter ``d0``, flow fraction ``a``, Murray diameters and
  the paper's angle formulas, the tilt and rotation matrix ``R``, jittered smoothed branches).
- Each later bifurcation sits at the far end of a child branch: a new flow fraction ``a`` splits the
  child's end diameter by Murray's law, the two grandchildren leave at the paper's angles measured
  from the child's end tangent, in a plane turned by a uniform angle about that tangent.
- Branches taper linearly: the end radius is ``(1 - taper)`` times the start radius; each branch is
  meshed as ``taper_pieces`` capsule chains with stepped radii (the SDF takes one radius per chain;
  the steps of about 2 % are below the noise and vanish in remeshing).
- The larger child of a bifurcation always continues to the drawn number of generations; the
  smaller one with probability ``branch_probability``; no branch thinner than ``min_radius``
  bifurcates. Branch lengths shrink by ``length_ratio`` per generation.
- Non-adjacent branches must keep ``clearance`` radii apart (no touching vessels, so the surface
  stays genus 0); a draw that violates it is redrawn as the next attempt.
- Meshing is P1's: capsule SDF, marching cubes, noise, isotropic remeshing, the same closedness
  checks.

The true centerlines and radii are kept (:attr:`ProceduralTree.branches`) and
:meth:`ProceduralTree.to_tree` gives the ground-truth spline tree.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from .._rng import stage_rng
from ..errors import SynVAGenerationError, SynVAInputError, check_int, check_interval, check_range
from ..geometry.caps import plane_basis
from ..geometry.precision import grid_exponent, snap
from ..geometry.sdf import segment_distance
from .centerlines import (CenterlineParams, Centerlines, branch_directions, control_points, fit_spline,
                          murray_angles, murray_diameters, rotation_matrix)
from .vessel import HealthyVessel, VesselParams, check_closed_surface, mesh_centerlines


@dataclass(frozen=True)
class TreeParams:
    """Parameters of :func:`generate_tree`; ``vessel`` holds P1's centerline, SDF, noise and remeshing.

    Attributes
    ----------
    generations : (2,) int
        Inclusive interval of the number of bifurcation generations, ``[1, 4]``.
    length_ratio : (2,) float
        A child branch's length relative to its parent branch's, uniform in ``[0.6, 0.85]``.
    taper : (2,) float
        Fractional radius loss along a branch, uniform in ``[0, 0.15]``.
    branch_probability : float
        Probability that the smaller child bifurcates again (the larger always does, until the
        drawn generation count), 0.5.
    min_radius : float
        Branches whose end radius is below this do not bifurcate (0.4: two SDF voxels).
    min_length_radii : float
        Branch length at least this many start radii (4).
    clearance : float
        Required gap between non-adjacent branches, in units of the larger radius (1.0).
    taper_pieces : int
        Capsule chains per branch for the stepped taper (6).
    vessel : VesselParams
        P1's parameters (``vessel.centerlines`` gives ``d0``, ``a``, angles, jitter, lengths).
    max_attempts : int
        Redraws before giving up (12).
    """

    generations: tuple = (1, 4)
    length_ratio: tuple = (0.6, 0.85)
    taper: tuple = (0.0, 0.15)
    branch_probability: float = 0.5
    min_radius: float = 0.4
    min_length_radii: float = 4.0
    clearance: float = 1.0
    taper_pieces: int = 6
    vessel: VesselParams = VesselParams()
    max_attempts: int = 12

    def __post_init__(self):
        g = check_interval("generations", self.generations, 1, 6)
        if any(float(x) != int(x) for x in g):
            raise SynVAInputError(f"generations must be integers, got {self.generations!r}")
        check_interval("length_ratio", self.length_ratio, 0.0, lo_open=True)
        check_interval("taper", self.taper, 0.0, 1.0, hi_open=True)
        check_range("branch_probability", self.branch_probability, 0.0, 1.0)
        check_range("min_radius", self.min_radius, 0.0, lo_open=True)
        check_range("min_length_radii", self.min_length_radii, 0.0)
        check_range("clearance", self.clearance, 0.0)
        check_int("taper_pieces", self.taper_pieces, 1)
        check_int("max_attempts", self.max_attempts, 1)
        if not isinstance(self.vessel, VesselParams):
            raise SynVAInputError(f"vessel must be a VesselParams, got {type(self.vessel).__name__}")


@dataclass
class Branch:
    """One vessel segment between two tree nodes (ends or bifurcations).

    Attributes
    ----------
    points : (m, 3) float
        The centerline, starting at its proximal bifurcation (for the root branch: at the first
        bifurcation, running upstream to the inlet).
    r_start, r_end : float
        Radius at the first and last point (linear in arc length between).
    parent : int
        Index of the branch it leaves (-1 for the root branch and the first two children, which
        meet at the first bifurcation).
    generation : int
        0 for the root branch, 1 for the children of the first bifurcation, ...
    """

    points: np.ndarray
    r_start: float
    r_end: float
    parent: int
    generation: int

    def radius_at(self, s_fraction) -> np.ndarray:
        """The tapered radius along the branch.

        Parameters
        ----------
        s_fraction : array_like
            Arc-length fractions in [0, 1].

        Returns
        -------
        numpy.ndarray
        """
        return self.r_start + (self.r_end - self.r_start) * np.asarray(s_fraction, float)


@dataclass
class ProceduralTree(HealthyVessel):
    """A closed multi-bifurcation vessel with its true centerlines (a :class:`HealthyVessel` whose
    ``centerlines`` are the capsule chains that were meshed, ``taper_pieces`` per branch).

    Attributes
    ----------
    branches : list of Branch
    junctions : (b, 3) float
        The bifurcation points.
    """

    branches: list = field(default_factory=list)
    junctions: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))

    @property
    def n_bifurcations(self) -> int:
        return len(self.junctions)

    def ends(self) -> list:
        """Every open end (leaves and the root inlet).

        Returns
        -------
        list of (point (3,), outward unit tangent (3,), radius)
        """
        has_child = {b.parent for b in self.branches}
        out = []
        for k, b in enumerate(self.branches):
            if k in has_child:
                continue
            p = b.points
            t = p[-1] - p[-4]
            out.append((p[-1].copy(), t / np.linalg.norm(t), float(b.r_end)))
        return out

    def true_centerline(self, spacing: float = 0.05):
        """Dense points on the true centerlines with their radius.

        Parameters
        ----------
        spacing : float

        Returns
        -------
        points : (m, 3) float
        radius : (m,) float
        """
        pts, rad = [], []
        for b in self.branches:
            s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(b.points, axis=0), axis=1))]
            q = np.arange(0.0, s[-1], spacing)
            pts.append(np.stack([np.interp(q, s, b.points[:, d]) for d in range(3)], axis=1))
            rad.append(b.radius_at(q / s[-1]))
        return np.concatenate(pts), np.concatenate(rad)

    def to_tree(self, *, spacing: float | None = None, ring_points: int = 32):
        """The ground-truth spline tree: nodes every ``spacing`` (default the smallest end radius)
        along each branch, circular rings of the true tapered radius.

        Parameters
        ----------
        spacing : float, optional
        ring_points : int

        Returns
        -------
        VesselTree
        """
        from ..trees.extraction.build import circle_ring, resample_polyline, tree_from_graph

        h = min(b.r_end for b in self.branches) if spacing is None else float(spacing)
        # graph nodes: the junctions, then the interior and end nodes of each branch
        jpos = [np.asarray(j, float) for j in self.junctions]
        positions, radii, tangents, edges = list(jpos), [], [], []
        start_node = self._start_nodes()
        jr = {}
        for b, j in zip(self.branches, start_node):
            jr.setdefault(j, b.r_start)
            jr[j] = max(jr[j], b.r_start)
        radii = [jr[j] for j in range(len(jpos))]
        tangents = [None] * len(jpos)
        end_node = {}
        for k, b in enumerate(self.branches):
            q = resample_polyline(b.points, h)
            s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=1))]
            prev = start_node[k]
            kids = [c for c in range(len(self.branches)) if self.branches[c].parent == k]
            last = len(q) - 1
            for i in range(1, len(q)):
                if i == last and kids:
                    node = self._junction_index(q[i])
                else:
                    positions.append(q[i])
                    radii.append(float(b.radius_at(s[i] / s[-1])))
                    tangents.append(q[i] - q[i - 1])
                    node = len(positions) - 1
                edges.append((prev, node))
                prev = node
            end_node[k] = prev
        pos = np.asarray(positions)
        for j in range(len(jpos)):
            nb = [b for a, b in edges if a == j] + [a for a, b in edges if b == j]
            tangents[j] = pos[nb[0]] - pos[j]
        rings = [circle_ring(pos[i], tangents[i], radii[i], ring_points) for i in range(len(pos))]
        return tree_from_graph(pos, edges, rings, meta={"source": "procedural tree", "seed": self.seed,
                                                         "spacing": h})

    def view(self, bifurcation: int = 0) -> TreeCenterlines:
        """The tree's centerlines seen from one bifurcation (see :class:`TreeCenterlines`).

        Parameters
        ----------
        bifurcation : int

        Returns
        -------
        TreeCenterlines
        """
        k = int(bifurcation)
        if not 0 <= k < self.n_bifurcations:
            raise SynVAInputError(f"bifurcation must be in 0..{self.n_bifurcations - 1}, got {bifurcation!r}")
        j = self.junctions[k]
        starts = [i for i, b in enumerate(self.branches) if np.allclose(b.points[0], j)]
        if k == 0:
            parent = 0
            kids = [i for i in starts if i != 0]
            first = [self.branches[0].points]
        else:
            parent = next(i for i, b in enumerate(self.branches) if i and np.allclose(b.points[-1], j)
                          and any(c.parent == i for c in self.branches))
            kids = starts
            first = [self.branches[parent].points[::-1].copy()]
        order = [parent] + kids + [i for i in range(len(self.branches)) if i != parent and i not in kids]
        pts = first + [self.branches[i].points for i in order[1:]]
        radii = np.array([(self.branches[i].r_start + self.branches[i].r_end) / 2 for i in order])
        r_ref = max(min(b.r_end for b in self.branches), 0.5 * self.branches[0].r_start)
        return TreeCenterlines(points=tuple(pts), radii=radii, draws=self.draws, ends=tuple(self.ends()),
                               meshing_radius=r_ref, bifurcation=k)

    def as_vessel(self, bifurcation: int = 0):
        """A :class:`~synva_lite.procedural.vessel.HealthyVessel` for the P1 sample stages, its
        centerlines seen from ``bifurcation``.

        Parameters
        ----------
        bifurcation : int

        Returns
        -------
        HealthyVessel
        """
        draws = dict(self.draws, vessel="tree", bifurcation=int(bifurcation), n_bifurcations=self.n_bifurcations)
        return HealthyVessel(mesh=self.mesh, centerlines=self.view(bifurcation), seed=self.seed,
                             attempt=self.attempt, draws=draws, timings=dict(self.timings))

    def _junction_index(self, point) -> int:
        return int(np.argmin(np.linalg.norm(self.junctions - np.asarray(point), axis=1)))

    def _start_nodes(self) -> list:
        return [self._junction_index(b.points[0]) for b in self.branches]


@dataclass(frozen=True)
class TreeCenterlines(Centerlines):
    """A tree seen from one of its bifurcations, for the P1 sample stages.

    ``points[0]`` is the parent branch of the chosen bifurcation running from it upstream,
    ``points[1:3]`` its two children, then the other branches; ``radii`` their mean radii.
    :meth:`open_ends` lists the tree's true ends (leaves and the root inlet), not the branch ends,
    and :attr:`reference_radius` is the tree's meshing radius.

    Attributes
    ----------
    points : tuple of (k, 3) float
    radii : (b,) float
    draws : dict
    ends : tuple of (point, tangent, radius)
        The tree's open ends.
    meshing_radius : float
    bifurcation : int
        Which bifurcation the view is from.
    """

    ends: tuple = ()
    meshing_radius: float = 1.0
    bifurcation: int = 0

    @property
    def reference_radius(self) -> float:
        """The tree's meshing radius (remeshing and sac edge lengths scale with it)."""
        return float(self.meshing_radius)

    def open_ends(self) -> list:
        """The tree's ends: its leaves and the root inlet.

        Returns
        -------
        list of (point (3,), outward unit tangent (3,), radius)
        """
        return [(np.asarray(p, float), np.asarray(t, float), float(r)) for p, t, r in self.ends]


def _grow(seed: int, attempt: int, params: TreeParams):
    """Draw the branches of one tree (no meshing); None when the clearance check fails."""
    cp: CenterlineParams = params.vessel.centerlines
    g = stage_rng(seed, "tree", attempt=attempt, sub=0)
    n_gen = int(g.integers(int(params.generations[0]), int(params.generations[1]) + 1))
    d0 = float(g.uniform(*cp.d0))
    tilt_x = math.radians(float(g.uniform(*cp.tilt_deg)))
    tilt_y = math.radians(float(g.uniform(*cp.tilt_deg)))
    rot_z = float(g.uniform(*cp.rot_z))
    draws = {"generations": n_gen, "d0": d0, "bifurcations": []}
    branches: list = []
    counter = [0]

    def branch(direction, start, r0, length, parent, gen):
        counter[0] += 1
        b = stage_rng(seed, "tree", attempt=attempt, sub=counter[0])
        n_control = int(b.integers(int(cp.n_control[0]), int(cp.n_control[1]) + 1))
        jitter = float(b.uniform(*cp.jitter))
        taper = float(b.uniform(*params.taper))
        length = max(length, params.min_length_radii * r0)
        ctrl = control_points(direction, n_control=n_control, jitter=jitter, length=length, params=cp, rng=b)
        pts = fit_spline(ctrl, params=cp) + start
        r_end = r0 if parent == -2 else r0 * (1.0 - taper)
        branches.append(Branch(points=pts, r_start=r0, r_end=r_end, parent=max(parent, -1), generation=gen))
        return len(branches) - 1

    # the first bifurcation: P1's construction
    a = float(g.uniform(*cp.a))
    d1, d2 = murray_diameters(d0, a)
    t1, t2 = murray_angles(d0, d1, d2)
    dirs = branch_directions(t1, t2, rotation_matrix(tilt_x, tilt_y, rot_z))
    draws["bifurcations"].append({"a": a, "theta1_deg": math.degrees(t1), "theta2_deg": math.degrees(t2)})
    L0 = float(g.uniform(*cp.length))
    origin = np.zeros(3)
    branch(dirs[0], origin, d0 / 2, L0, -2, 0)  # root: runs upstream, no taper towards the inlet
    frontier = [(branch(dirs[1], origin, d1 / 2, L0, -1, 1), True), (branch(dirs[2], origin, d2 / 2, L0, -1, 1), False)]
    if d2 > d1:
        frontier = [(frontier[0][0], False), (frontier[1][0], True)]
    while frontier:
        k, major = frontier.pop(0)
        par = branches[k]
        if par.generation >= n_gen or par.r_end < params.min_radius:
            continue
        if not major and g.uniform() >= params.branch_probability:
            continue
        d = 2.0 * par.r_end
        a = float(g.uniform(*cp.a))
        da, db = murray_diameters(d, a)
        if min(da, db) / 2 < 0.5 * params.min_radius:
            continue
        ta, tb = murray_angles(d, da, db)
        p = par.points
        u = p[-1] - p[-4]
        u /= np.linalg.norm(u)
        e1, e2 = plane_basis(u)
        phi = float(g.uniform(0.0, 2.0 * math.pi))
        e = math.cos(phi) * e1 + math.sin(phi) * e2
        dir_a = math.cos(ta) * u + math.sin(ta) * e
        dir_b = math.cos(tb) * u - math.sin(tb) * e
        L = float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) * float(g.uniform(*params.length_ratio))
        draws["bifurcations"].append({"a": a, "theta1_deg": math.degrees(ta), "theta2_deg": math.degrees(tb),
                                      "plane_deg": math.degrees(phi), "parent_branch": k})
        ka = branch(dir_a, p[-1], da / 2, L, k, par.generation + 1)
        kb = branch(dir_b, p[-1], db / 2, L, k, par.generation + 1)
        frontier += [(ka, da >= db), (kb, db > da)]
    # clearance between branches that do not share a junction
    starts = [b.points[0] for b in branches]
    for i in range(len(branches)):
        for j in range(i + 1, len(branches)):
            bi, bj = branches[i], branches[j]
            adjacent = (np.allclose(starts[i], starts[j]) or bi.parent == j or bj.parent == i
                        or (bi.parent == bj.parent and bi.parent >= 0)
                        or (min(i, j) == 0 and max(bi.parent, bj.parent) == -1))
            if adjacent:
                continue
            gap = segment_distance(bi.points[::4], bj.points[:-1], bj.points[1:]).min()
            need = bi.r_start + bj.r_start + params.clearance * max(bi.r_start, bj.r_start)
            if gap < need:
                return None, draws, f"branches {i} and {j} come within {gap:.2f} (need {need:.2f})"
    return branches, draws, None


def _pieces(branches, n_pieces: int):
    """Capsule chains with stepped radii: ``(polylines, radii)``."""
    polys, radii = [], []
    for b in branches:
        m = len(b.points)
        cuts = np.linspace(0, m - 1, n_pieces + 1).round().astype(int)
        for a, c in zip(cuts[:-1], cuts[1:]):
            if c <= a:
                continue
            polys.append(b.points[a:c + 1])
            radii.append(float(b.radius_at((a + c) / 2 / (m - 1))))
    return polys, np.asarray(radii)


def generate_tree(seed: int = 0, params: TreeParams | None = None, *, attempt_offset: int = 0) -> ProceduralTree:
    """Generate one closed multi-bifurcation vessel tree.

    Parameters
    ----------
    seed : int
        Non-negative seed; the same seed and parameters give identical arrays.
    params : TreeParams, optional
    attempt_offset : int
        First attempt number (the sample generator passes its vessel retries here).

    Returns
    -------
    ProceduralTree

    Raises
    ------
    SynVAGenerationError
        When no attempt within ``params.max_attempts`` passes the clearance and surface checks.
    """
    params = TreeParams() if params is None else params
    if not isinstance(params, TreeParams):
        raise SynVAInputError(f"params must be a TreeParams, got {type(params).__name__}")
    problems = []
    for attempt in range(attempt_offset, attempt_offset + params.max_attempts):
        timings: dict = {}
        t = time.perf_counter()
        branches, draws, why = _grow(seed, attempt, params)
        timings["centerlines"] = time.perf_counter() - t
        if branches is None:
            problems.append(why)
            continue
        e = grid_exponent(branches[0].r_start)
        for b in branches:
            b.points = snap(b.points, e)
        polys, radii = _pieces(branches, params.taper_pieces)
        cl = Centerlines(points=tuple(polys), radii=radii, draws=draws)
        r_ref = max(min(b.r_end for b in branches), 0.5 * branches[0].r_start)
        mesh = mesh_centerlines(cl, params.vessel, stage_rng(seed, "vessel_noise", attempt=attempt), timings, draws,
                                reference_radius=r_ref)
        bad = check_closed_surface(mesh)
        if bad:
            problems.append("; ".join(bad))
            continue
        junctions = [branches[0].points[0]] + [branches[k].points[-1] for k in sorted({b.parent for b in branches
                                                                                         if b.parent >= 0})]
        timings["total"] = sum(timings.values())
        return ProceduralTree(mesh=mesh, branches=branches, junctions=np.asarray(junctions), centerlines=cl,
                              seed=seed, attempt=attempt, draws=draws, timings=timings)
    raise SynVAGenerationError(f"no valid tree for seed={seed} after {params.max_attempts} attempts; "
                               f"last problems: {problems[-1] if problems else '?'}")


__all__ = ["TreeParams", "TreeCenterlines", "Branch", "ProceduralTree", "generate_tree"]
