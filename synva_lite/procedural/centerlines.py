"""Murray's-law bifurcation centerlines (paper, Appendix SynVA-P1, "Generate Centerlines").

The bifurcation point is the origin. The parent diameter ``d0`` and the flow split ``a`` give the
child diameters by Murray's law, ``d0^3 = d1^3 + d2^3``, and the optimal branching angles by
the cosine formulas of the paper. A rotation ``R = Rz Ry Rx`` orients the two children; the
parent points along ``-z``. Each branch is a jittered chain of control points, smoothed by a
cubic smoothing spline and sampled at 120 points, with one constant radius per branch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import interpolate

from ..geometry.precision import grid_exponent, snap
from ..errors import SynVAInputError, check_int, check_interval, check_range
from .._rng import as_generator

BRANCH_NAMES = ("parent", "child1", "child2")


@dataclass(frozen=True)
class CenterlineParams:
    """Parameters of the bifurcation centerlines (paper, Appendix SynVA-P1, "Generate Centerlines").

    Every ``(low, high)`` pair is a uniform sampling interval; give ``(x, x)`` to fix a value.

    Attributes
    ----------
    d0 : (2,) float
        Parent diameter interval, ``[2, 4]``.
    a : (2,) float
        Flow fraction of child 1, ``d1^3 = a d0^3``; inside ``(0, 1)``, default ``[0.1, 0.9]``.
    tilt_deg : (2,) float
        Tilt about x and about y, degrees, ``[-10, 10]``.
    rot_z : (2,) float
        In-plane rotation about z, radians, ``[0, 2 pi]``.
    n_control : (2,) int
        Number of control points per branch, inclusive integer interval ``[5, 9]``.
    jitter : (2,) float
        Jitter magnitude ``j``, ``[0.7, 1.7]``.
    length : (2,) float
        Branch length ``l``, ``[6, 14]``.
    jitter_ramp : (2,) float
        Linear ramp of the jitter over the first half of the control points, ``[0.5, 1]``.
    spline_degree : int
        Spline degree ``k = 3``.
    spline_smoothing : float
        Smoothing factor ``s = 0.3`` of :func:`scipy.interpolate.splprep`.
    n_points : int
        Samples per branch, ``120``.
    direction_memory : float
        Our reading of "the local direction is updated based on the preceding direction, followed
        by smoothing": each step's direction change is ``memory * previous change + (1 - memory)
        * new jitter``. Not given in the paper; 0.5.
    jitter_angle : float
        Standard deviation (radians) of the direction perturbation per unit jitter; not given in
        the paper, chosen (0.18) so that the parameter-space figure looks like the paper's.
    """

    d0: tuple = (2.0, 4.0)
    a: tuple = (0.1, 0.9)
    tilt_deg: tuple = (-10.0, 10.0)
    rot_z: tuple = (0.0, 2.0 * math.pi)
    n_control: tuple = (5, 9)
    jitter: tuple = (0.7, 1.7)
    length: tuple = (6.0, 14.0)
    jitter_ramp: tuple = (0.5, 1.0)
    spline_degree: int = 3
    spline_smoothing: float = 0.3
    n_points: int = 120
    direction_memory: float = 0.5
    jitter_angle: float = 0.18

    def __post_init__(self):
        check_interval("d0", self.d0, 0.0, lo_open=True)
        check_interval("a", self.a, 0.0, 1.0, lo_open=True, hi_open=True)
        check_interval("tilt_deg", self.tilt_deg, -90.0, 90.0)
        check_interval("rot_z", self.rot_z)
        nc = check_interval("n_control", self.n_control, 2)
        if any(float(x) != int(x) for x in nc):
            raise SynVAInputError(f"n_control must be integers, got {self.n_control!r}")
        if nc[0] <= self.spline_degree:
            raise SynVAInputError(
                f"n_control must exceed spline_degree={self.spline_degree}, got {self.n_control!r}")
        check_interval("jitter", self.jitter, 0.0)
        check_interval("length", self.length, 0.0, lo_open=True)
        check_interval("jitter_ramp", self.jitter_ramp, 0.0)
        if self.spline_degree not in (1, 2, 3, 4, 5):
            raise SynVAInputError(f"spline_degree must be in 1..5, got {self.spline_degree!r}")
        check_range("spline_smoothing", self.spline_smoothing, 0.0)
        check_int("n_points", self.n_points, 4)
        check_range("direction_memory", self.direction_memory, 0.0, 1.0, hi_open=True)
        check_range("jitter_angle", self.jitter_angle, 0.0)


@dataclass(frozen=True)
class Centerlines:
    """The three branch centerlines of a bifurcation.

    Attributes
    ----------
    points : tuple of (n, 3) float
        Parent, child 1, child 2; each starts at the bifurcation point (the origin) and runs
        outwards. Blood flows *towards* the origin in the parent and away from it in the children.
    radii : (3,) float
        Constant radius per branch.
    draws : dict
        The values sampled for this vessel (``d0``, ``a``, ``theta1_deg``, per-branch
        ``n_control``/``jitter``/``length`` ...), JSON-serialisable.
    """

    points: tuple
    radii: np.ndarray
    draws: dict = field(default_factory=dict)

    @property
    def names(self):
        return BRANCH_NAMES[: len(self.points)]

    @property
    def junction(self) -> np.ndarray:
        return np.asarray(self.points[0][0], dtype=float)

    def flow_direction(self, n: int = 5) -> np.ndarray:
        """Parent flow direction at the junction: minus the mean of the first ``n`` directions.

        Parameters
        ----------
        n : int
            Segments of the parent averaged.

        Returns
        -------
        (3,) float
            A unit vector.
        """
        p = np.asarray(self.points[0])
        d = np.diff(p[: n + 1], axis=0)
        length = np.linalg.norm(d, axis=1, keepdims=True)
        d = d[length[:, 0] > 0] / length[length[:, 0] > 0]  # a real tree can repeat a node's position
        v = -d.mean(axis=0)
        return v / np.linalg.norm(v)

    @property
    def reference_radius(self) -> float:
        """The radius that scales remeshing and sac edge lengths (P1: the parent's)."""
        return float(self.radii[0])

    def open_ends(self) -> list:
        """Every vessel end that gets an opening.

        Returns
        -------
        list of (end point (3,), outward unit tangent (3,), radius)
        """
        return [(e, t, float(r)) for (e, t), r in zip(self.end_tangents(), self.radii)]

    def end_tangents(self) -> list:
        """Outward unit tangent at the far end of each branch, with the end point.

        Returns
        -------
        list of (end point (3,), tangent (3,))
        """
        out = []
        for p in self.points:
            p = np.asarray(p)
            t = p[-1] - p[-4]
            out.append((p[-1].copy(), t / np.linalg.norm(t)))
        return out


def murray_diameters(d0: float, a: float) -> tuple[float, float]:
    """Child diameters by Murray's law: ``d1 = (a d0^3)^(1/3)``, ``d2 = (d0^3 - d1^3)^(1/3)``.

    Parameters
    ----------
    d0 : float
        Parent diameter, > 0.
    a : float
        Flow fraction of child 1, in (0, 1).

    Returns
    -------
    d1, d2 : float
    """
    check_range("d0", d0, 0.0, lo_open=True)
    check_range("a", a, 0.0, 1.0, lo_open=True, hi_open=True)
    d1 = np.cbrt(a * d0**3)
    d2 = np.cbrt(d0**3 - d1**3)
    return float(d1), float(d2)


def murray_angles(d0: float, d1: float, d2: float) -> tuple[float, float]:
    """Branching angles (radians) from the paper's cosine formulas, clipped to [-1, 1].

    ``cos t1 = (d0^4 + d1^4 - (d0^3 - d1^3)^(4/3)) / (2 d0^2 d1^2)`` and the same for ``t2``
    with ``d2``.

    Parameters
    ----------
    d0, d1, d2 : float
        Parent and child diameters.

    Returns
    -------
    theta1, theta2 : float
    """
    for name, v in (("d0", d0), ("d1", d1), ("d2", d2)):
        check_range(name, v, 0.0, lo_open=True)

    def ang(di):
        c = (d0**4 + di**4 - np.cbrt(max(d0**3 - di**3, 0.0)) ** 4) / (2.0 * d0**2 * di**2)
        return float(np.arccos(np.clip(c, -1.0, 1.0)))

    return ang(d1), ang(d2)


def rotation_matrix(tilt_x: float, tilt_y: float, rot_z: float) -> np.ndarray:
    """``R = Rz(rot_z) @ Ry(tilt_y) @ Rx(tilt_x)`` (angles in radians), as in the paper.

    Parameters
    ----------
    tilt_x, tilt_y, rot_z : float

    Returns
    -------
    (3, 3) float
    """
    cx, sx = math.cos(tilt_x), math.sin(tilt_x)
    cy, sy = math.cos(tilt_y), math.sin(tilt_y)
    cz, sz = math.cos(rot_z), math.sin(rot_z)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rz @ ry @ rx


def branch_directions(theta1: float, theta2: float, R: np.ndarray) -> np.ndarray:
    """Initial directions (3, 3): parent ``[0, 0, -1]``, children ``R [sin t1, 0, cos t1]`` and
    ``R [-sin t2, 0, cos t2]``.

    Parameters
    ----------
    theta1, theta2 : float
    R : (3, 3) float

    Returns
    -------
    (3, 3) float
        One direction per row: parent, child 1, child 2.
    """
    d0 = np.array([0.0, 0.0, -1.0])
    d1 = R @ np.array([math.sin(theta1), 0.0, math.cos(theta1)])
    d2 = R @ np.array([-math.sin(theta2), 0.0, math.cos(theta2)])
    return np.stack([d0, d1, d2])


def control_points(direction, *, n_control: int, jitter: float, length: float, params: CenterlineParams,
                   rng) -> np.ndarray:
    """Jittered control points of one branch, starting at the origin.

    The chain advances ``length / (n_control - 1)`` per step along a direction that is updated
    from the preceding one: the change is a smoothed random perturbation orthogonal to the current
    direction, of standard deviation ``jitter * jitter_angle``, scaled over the first half of the
    control points by a factor ramping linearly from ``jitter_ramp[0]`` to ``jitter_ramp[1]``.

    Parameters
    ----------
    direction : (3,) float
    n_control : int
    jitter : float
    length : float
    params : CenterlineParams
    rng : numpy.random.Generator

    Returns
    -------
    (n_control, 3) float
    """
    rng = as_generator(rng)
    direction = np.asarray(direction, dtype=float)
    direction = direction / np.linalg.norm(direction)
    n = int(n_control)
    step = float(length) / (n - 1)
    half = max(1, n // 2)
    lo, hi = params.jitter_ramp
    pts = [np.zeros(3)]
    change = np.zeros(3)
    for k in range(1, n):
        ramp = lo + (hi - lo) * min(1.0, (k - 1) / max(half - 1, 1)) if k <= half else 1.0
        g = rng.standard_normal(3)
        g -= g.dot(direction) * direction
        change = params.direction_memory * change + (1.0 - params.direction_memory) * (
            jitter * params.jitter_angle * ramp * g)
        direction = direction + change
        direction /= np.linalg.norm(direction)
        pts.append(pts[-1] + step * direction)
    return np.asarray(pts)


def fit_spline(ctrl: np.ndarray, *, params: CenterlineParams) -> np.ndarray:
    """Cubic smoothing spline through the control points, sampled at ``n_points``.

    The first control point (the bifurcation) gets a large weight and the curve is shifted so that
    it starts exactly at it: the three branches meet at the junction.

    Parameters
    ----------
    ctrl : (k, 3) float
    params : CenterlineParams
        ``n_points`` and the smoothing.

    Returns
    -------
    (n_points, 3) float
    """
    w = np.ones(len(ctrl))
    w[0] = 100.0
    tck, _ = interpolate.splprep(ctrl.T, w=w, k=params.spline_degree, s=params.spline_smoothing)
    u = np.linspace(0.0, 1.0, int(params.n_points))
    pts = np.stack(interpolate.splev(u, tck), axis=1)
    return pts - pts[0] + ctrl[0]


def _uniform(rng, interval):
    lo, hi = interval
    return float(rng.uniform(lo, hi))


def sample_centerlines(seed: int = 0, params: CenterlineParams | None = None, *, attempt: int = 0) -> Centerlines:
    """Sample the three centerlines of one bifurcation.

    Parameters
    ----------
    seed : int
        The sample seed (the same convention as :func:`~synva_lite.generate_vessel`).
    params : CenterlineParams, optional
        Sampling intervals and spline settings (the paper's by default).
    attempt : int
        Retry number. The draws come from the ``"centerlines"`` stage stream of ``(seed, attempt)``,
        sub-stream 0 for the global draws and 1 + i for branch i: changing, say, ``n_control`` of
        one range does not shift the draws of the global parameters.

    Returns
    -------
    Centerlines
    """
    from .._rng import stage_rng

    params = CenterlineParams() if params is None else params
    if not isinstance(params, CenterlineParams):
        raise SynVAInputError(f"params must be a CenterlineParams, got {type(params).__name__}")

    def rng_factory(sub):
        return stage_rng(seed, "centerlines", attempt=attempt, sub=sub)

    g = rng_factory(0)
    d0 = _uniform(g, params.d0)
    a = _uniform(g, params.a)
    tilt_x = math.radians(_uniform(g, params.tilt_deg))
    tilt_y = math.radians(_uniform(g, params.tilt_deg))
    rot_z = _uniform(g, params.rot_z)
    d1, d2 = murray_diameters(d0, a)
    t1, t2 = murray_angles(d0, d1, d2)
    R = rotation_matrix(tilt_x, tilt_y, rot_z)
    dirs = branch_directions(t1, t2, R)
    draws = dict(d0=d0, d1=d1, d2=d2, a=a, theta1_deg=math.degrees(t1), theta2_deg=math.degrees(t2),
                 tilt_x_deg=math.degrees(tilt_x), tilt_y_deg=math.degrees(tilt_y), rot_z=rot_z,
                 branches={})
    points = []
    for i, (name, d) in enumerate(zip(BRANCH_NAMES, dirs)):
        b = rng_factory(1 + i)
        n_control = int(b.integers(int(params.n_control[0]), int(params.n_control[1]) + 1))
        jitter = _uniform(b, params.jitter)
        length = _uniform(b, params.length)
        ctrl = control_points(d, n_control=n_control, jitter=jitter, length=length, params=params, rng=b)
        points.append(fit_spline(ctrl, params=params))
        draws["branches"][name] = dict(n_control=n_control, jitter=jitter, length=length)
    radii = np.array([d0, d1, d2]) / 2.0
    # Round the points onto a grid of about r_parent / 2**20: the spline fit and the rotations round
    # differently on different CPUs, and everything downstream (SDF, openings, ostium search) reads
    # them. The radii come from Python float arithmetic, the same on every CPU, and keep Murray's law exact.
    e = grid_exponent(radii[0])
    return Centerlines(points=tuple(snap(p, e) for p in points), radii=radii, draws=draws)


def curvature(points: np.ndarray) -> np.ndarray:
    """Discrete curvature ``|r' x r''| / |r'|^3`` of a sampled curve from ``np.gradient``.

    Parameters
    ----------
    points : (n, 3) float

    Returns
    -------
    (n,) float
    """
    p = np.asarray(points, dtype=float)
    d1 = np.gradient(p, axis=0)
    d2 = np.gradient(d1, axis=0)
    num = np.linalg.norm(np.cross(d1, d2), axis=1)
    den = np.linalg.norm(d1, axis=1) ** 3
    return num / np.maximum(den, 1e-12)


__all__ = ["CenterlineParams", "Centerlines", "murray_diameters", "murray_angles", "rotation_matrix",
           "branch_directions", "control_points", "fit_spline", "sample_centerlines", "curvature",
           "BRANCH_NAMES"]
