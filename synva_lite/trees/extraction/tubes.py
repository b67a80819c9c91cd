"""Bifurcation points fitted as the meeting point of a union of tubes (the default
``junction_point="tubes"`` of :class:`synva_lite.trees.extraction.extract.ExtractParams`).

Near a bifurcation the skeleton, the medial axis of the *union* of the branches, leaves the
branches' own centerlines, and curves fitted to each branch's reliable nodes and extrapolated miss
the bifurcation point by a quarter of a radius (median; two thirds at the 90th percentile) on the
procedural trees. The surface itself is better evidence: away from the crotch every surface point
near a bifurcation lies on one branch's tube. This module fits the model that P1 and the procedural
trees are built from, the union of the branches' tubes (``min`` over the branches of the distance
to the branch's axis minus its radius, as in :func:`synva_lite.geometry.sdf.capsule_sdf`), to the
surface vertices around each bifurcation by robust least squares (:func:`scipy.optimize.least_squares`,
``soft_l1``):

- each incident branch's axis, from the bifurcation point ``J`` to its first reliable node ``P``
  (outside the junction zone, re-centred on its cross-section), is the quadratic Bezier
  ``(J, P - lam * h * T, P)`` with ``T`` the branch's tangent at ``P`` (from its fitted curve), ``h``
  half the arc length to ``P`` and ``lam`` free: the axis meets the reliable part with the same
  tangent; beyond ``P`` the axis follows the branch's reliable nodes, which stay fixed;
- each branch's radius runs linearly from ``r0`` at ``J`` to ``r1`` at ``P`` and stays ``r1`` beyond;
- the unknowns are ``J`` (3), and per branch ``lam``, ``r0`` and ``r1``: 12 numbers for a bifurcation.

The Jacobian is analytic (the closest point's derivative, by the envelope theorem: exact where the
radius is constant along the closest segment; the radius's slope moving the closest point is left
out, which changes the Gauss-Newton step only). The fitted bifurcation point replaces the skeleton's
node, the junction-zone nodes go to the Bezier at their arc-length fraction, and the fitted radius
there is the radius of a zone node's circle ring where its cut is rejected. A bifurcation with fewer
than three incident branches that have reliable nodes, or too few surface points, keeps the
``"axis"`` placement (:func:`synva_lite.trees.extraction.junctions.fit_junctions`).

**The bending prior.** Near the crotch the meshed, noisy and remeshed surface is rounder than the
union of tubes, and a fit free to bend the Beziers explains that fillet by moving ``J``: on procedural
tree 0 the fitted point lay 1.37 thinnest radii off the true one at a surface cost below the cost at
the truth (0.090 against 0.098), a daughter's handle at its lower bound (``lam`` 0.05). A residual per
branch, ``BEND_WEIGHT * sqrt(n)`` times the offset of ``J`` from the branch's tangent line at ``P``
(``n`` the surface points), makes an axis that bends away from its reliable part pay for it.
Measured on the 20 benchmark trees (``benchmarks/bench_trees.py``, the largest error of each tree's
bifurcation points, in thinnest radii): weight 0 gives a median of 0.17 and a worst of 1.37 (tree
0), 0.05 (the first 7 trees only) 0.21 and 0.86, 0.1 0.19 and 0.75 (tree 6; tree 0 0.28), 0.3 0.27
and 0.71 with trees 16 and 17 pulled over 0.3 radii of centerline error (curved branches meet ``J``
off their tangent lines: up to 0.27 units at tree 6's second bifurcation).
"""

from __future__ import annotations

import numpy as np

BEZIER_SEGMENTS = 12
_U = np.linspace(0.0, 1.0, BEZIER_SEGMENTS + 1)
_W = np.stack([(1 - _U) ** 2, 2 * _U * (1 - _U), _U ** 2], axis=1)  # Bezier weights of J, C, P
# surface vertices per bifurcation (an even subsample of their indices above it). 1500 until session
# 27: 31 of the 74 junction balls of the 20 benchmark trees held more (up to 2,973), and fitting all
# their points moved procedural tree 6's worst bifurcation point from 0.75 to 0.55 thinnest radii and
# its centerline from 0.303 to 0.289 local radii (3000 and 6000 gave the same trees; 2000 the same tree
# 6 but a 90th percentile of the points 0.256 against 0.236). P1 vessels (at most 757 points), the 151
# IntrA segments (639) and the complete models' main trees (655) never reach either cap.
MAX_POINTS = 4000
MIN_POINTS = 50
BEND_WEIGHT = 0.1  # the bending prior's weight (module docstring)


def _handle(b, lam):
    """The Bezier's middle control point: on the branch's tangent line at P, ``lam * h`` before it."""
    return b["P"] - lam * b["h"] * b["T"]


def _branch_axis(J, lam, r0, r1, b):
    """One branch's axis polyline and radii: the Bezier from J to P, then the fixed tail."""
    pts = np.vstack([_W @ np.stack([J, _handle(b, lam), b["P"]]), b["tail"]])
    rad = np.r_[r0 + _U * (r1 - r0), np.full(len(b["tail"]), r1)]
    return pts, rad


def union_sdf(x, points, branches, *, jacobian: bool = False):
    """Signed distance of ``points`` to the union of the branches' tubes (negative inside).

    Parameters
    ----------
    x : (3 + 3 m,) float
        ``J``, then ``lam``, ``r0`` and ``r1`` of each of the ``m`` branches.
    points : (n, 3) float
    branches : list of dict
        Per branch: ``P`` (first reliable node), ``T`` (unit tangent there, away from ``J``), ``h``
        (Bezier handle scale) and ``tail`` ((k, 3) fixed axis points beyond ``P``).
    jacobian : bool
        Also return the Jacobian.

    Returns
    -------
    (n,) float, or ((n,) float, (n, 3 + 3 m) float)
        The signed distances, and with ``jacobian`` their derivatives by ``x``.
    """
    m = len(branches)
    n = len(points)
    rows = np.arange(n)
    best = np.full(n, np.inf)
    owner = np.zeros(n, int)
    seg = np.zeros(n, int)
    tt = np.zeros(n)
    nrm = np.zeros((n, 3))
    for bi, b in enumerate(branches):
        pts, rad = _branch_axis(x[:3], x[3 + bi], x[3 + m + bi], x[3 + 2 * m + bi], b)
        a, e = pts[:-1], pts[1:] - pts[:-1]
        l2 = np.maximum((e ** 2).sum(1), 1e-18)
        t = np.clip(np.einsum("nmk,mk->nm", points[:, None, :] - a[None], e) / l2, 0.0, 1.0)
        diff = points[:, None, :] - (a[None] + t[..., None] * e[None])
        d = np.sqrt((diff ** 2).sum(2))
        g = d - (rad[:-1] + t * (rad[1:] - rad[:-1]))
        k = np.argmin(g, axis=1)
        gk = g[rows, k]
        better = gk < best
        best[better] = gk[better]
        if jacobian:
            owner[better] = bi
            seg[better] = k[better]
            tt[better] = t[rows, k][better]
            nrm[better] = (diff[rows, k] / np.maximum(d[rows, k], 1e-12)[:, None])[better]
    if not jacobian:
        return best
    # d(distance - radius)/d(theta) = -n . dq/d(theta) - dr/d(theta) at the closest point q
    jac = np.zeros((n, 3 + 3 * m))
    on_bezier = seg < BEZIER_SEGMENTS  # the tail's points are fixed
    i0 = np.minimum(seg, BEZIER_SEGMENTS - 1)
    w = (1 - tt)[:, None] * _W[i0] + tt[:, None] * _W[i0 + 1]
    w[~on_bezier] = 0.0
    u = (1 - tt) * _U[i0] + tt * _U[i0 + 1]
    jac[:, :3] = -w[:, :1] * nrm
    for bi, b in enumerate(branches):
        sel = owner == bi
        jac[sel, 3 + bi] = w[sel, 1] * (nrm[sel] @ (b["h"] * b["T"]))
        jac[sel, 3 + m + bi] = -np.where(on_bezier[sel], 1 - u[sel], 0.0)
        jac[sel, 3 + 2 * m + bi] = -np.where(on_bezier[sel], u[sel], 1.0)
    return best, jac


class _Evaluations:
    """The residuals and their Jacobian at the last ``x``, from one pass over the points
    (``least_squares`` asks for both at each accepted step): the union's signed distance at each
    point, then per branch the bending prior, ``weight * sqrt(n)`` times the offset of ``J`` from the
    branch's tangent line at ``P`` (3 numbers, the component along ``T`` zero)."""

    def __init__(self, points, branches, weight: float = 0.0):
        self.points, self.branches, self.x = points, branches, None
        # the prior is linear in J: per branch Q (J - P), Q the weighted projector off the tangent
        # line; its Jacobian block [Q, 0] is constant
        w = weight * np.sqrt(len(points))
        self.Q = [w * (np.eye(3) - np.outer(b["T"], b["T"])) for b in branches] if weight > 0 else []
        self.prior_jac = np.zeros((3 * len(self.Q), 3 + 3 * len(branches)))
        for bi, q in enumerate(self.Q):
            self.prior_jac[3 * bi:3 * bi + 3, :3] = q

    def _at(self, x):
        if self.x is None or not np.array_equal(x, self.x):
            f, jac = union_sdf(x, self.points, self.branches, jacobian=True)
            prior = [q @ (x[:3] - b["P"]) for q, b in zip(self.Q, self.branches)]
            self.f, self.J = np.r_[f, *prior], np.vstack([jac, self.prior_jac])
            self.x = np.array(x, copy=True)

    def fun(self, x):
        self._at(x)
        return self.f

    def jac(self, x):
        self._at(x)
        return self.J


def _branches(positions, items, radius, J0):
    poly = np.polynomial.polynomial
    out = []
    for seq, qs, rel, c in items:
        P = positions[seq[rel[0]]].copy()
        d = poly.polyval(qs[rel[0]], poly.polyder(c)) if c is not None else P - J0
        T = d / max(float(np.linalg.norm(d)), 1e-12)
        R = positions[[seq[k] for k in rel]]
        tail = np.vstack([R[1:], R[-1] + T * radius[seq[rel[-1]]]])
        out.append(dict(seq=seq, qs=qs, rel=rel, P=P, T=T, h=0.5 * qs[rel[0]], tail=tail,
                        r=float(radius[seq[rel[0]]]), reach=float(np.linalg.norm(R[min(1, len(R) - 1)] - J0))))
    return out


def fit_junction_tubes(positions, curves, radius, vertices, report: dict) -> dict:
    """Fit the union of tubes at every bifurcation of ``curves`` (see the module docstring).

    Parameters
    ----------
    positions : (n, 3) float
        Node positions, changed in place (bifurcation points and their junction-zone nodes).
    curves : dict
        Per junction node: ``(seq, qs, rel, coefficients or None)`` of each incident branch with
        reliable nodes (:func:`synva_lite.trees.extraction.junctions.fit_junctions`).
    radius : sequence of float
        Distance-transform radius per node (the starting radii; ``J`` may move 2 of them).
    vertices : (v, 3) float
        The surface's vertices.
    report : dict
        Counts ``junction_tubes`` (fitted) and ``junction_tube_fallbacks``.

    Returns
    -------
    radii : dict
        Fitted tube radius per junction-zone node it placed.
    fitted : set
        The junctions it fitted (the others keep their ``"axis"`` placement).
    """
    from scipy.optimize import least_squares
    from scipy.spatial import cKDTree

    kd = None
    out = {}
    fitted = set()
    for j in sorted(curves):
        items = curves[j]
        if len(items) < 3:
            report["junction_tube_fallbacks"] = report.get("junction_tube_fallbacks", 0) + 1
            continue
        if kd is None:
            kd = cKDTree(vertices)
        J0 = positions[j].copy()
        br = _branches(positions, items, radius, J0)
        m = len(br)
        r_ref = min(b["r"] for b in br)
        idx = np.asarray(sorted(kd.query_ball_point(J0, max(b["reach"] for b in br))), int)
        if len(idx) > MAX_POINTS:
            idx = idx[np.linspace(0, len(idx) - 1, MAX_POINTS).astype(int)]
        x0 = np.r_[J0, np.ones(m), [b["r"] for b in br], [b["r"] for b in br]]
        pts = vertices[idx]
        if len(pts):  # leave out other vessels inside the ball (far from every tube at the start)
            pts = pts[np.abs(union_sdf(x0, pts, br)) < r_ref]
        if len(pts) < MIN_POINTS:
            report["junction_tube_fallbacks"] = report.get("junction_tube_fallbacks", 0) + 1
            continue
        r_lo, r_hi = [0.3 * b["r"] for b in br], [3.0 * b["r"] for b in br]
        lo = np.r_[J0 - 2 * radius[j], np.full(m, 0.05), r_lo, r_lo]
        hi = np.r_[J0 + 2 * radius[j], np.full(m, 3.0), r_hi, r_hi]
        model = _Evaluations(pts, br, BEND_WEIGHT)
        sol = least_squares(model.fun, np.clip(x0, lo, hi), jac=model.jac, bounds=(lo, hi),
                            loss="soft_l1", f_scale=0.05 * r_ref, max_nfev=100,
                            x_scale=np.r_[np.full(3, r_ref), np.ones(m), np.full(2 * m, r_ref)])
        J = sol.x[:3]
        positions[j] = J
        fitted.add(j)
        report["junction_tubes"] = report.get("junction_tubes", 0) + 1
        uu = np.linspace(0.0, 1.0, 201)
        for bi, b in enumerate(br):
            lam, r0, r1 = sol.x[3 + bi], sol.x[3 + m + bi], sol.x[3 + 2 * m + bi]
            B = ((1 - uu) ** 2)[:, None] * J + (2 * uu * (1 - uu))[:, None] * _handle(b, lam) \
                + (uu ** 2)[:, None] * b["P"]
            s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(B, axis=0), axis=1))]
            s1 = b["qs"][b["rel"][0]]
            for k in range(1, b["rel"][0]):  # zone nodes at their arc-length fraction of the Bezier
                u = float(np.interp(b["qs"][k] / s1 * s[-1], s, uu))
                positions[b["seq"][k]] = [np.interp(u, uu, B[:, d]) for d in range(3)]
                out[b["seq"][k]] = float(r0 + u * (r1 - r0))
    return out, fitted


__all__ = ["union_sdf", "fit_junction_tubes", "BEZIER_SEGMENTS"]
