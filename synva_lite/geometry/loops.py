"""Boundary loops of surfaces: bringing a loop to a vertex count, and cyclic loop correspondence.

Used by editing's stitching and by the A1 sac preparation.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree

from ..errors import SynVAInputError, check_int
from .topology import extract_submesh


def _boundary_adjacent_face(f, a, b):
    hit = np.flatnonzero(((f == a).any(axis=1)) & ((f == b).any(axis=1)))
    return int(hit[0])


def resample_loop(vertices, faces, loop, n: int):
    """Bring a boundary loop to ``n`` vertices by splitting its longest / collapsing its shortest edges.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    loop : (k,) int
        Ordered boundary loop.
    n : int
        The wanted vertex count.

    Returns
    -------
    vertices, faces, loop
        The modified mesh (interior untouched except the faces on the split or collapsed edges).
    """
    v = np.asarray(vertices, float).copy()
    f = np.asarray(faces, np.int64).copy()
    loop = [int(x) for x in loop]
    n = check_int("n", n, lo=3)
    while len(loop) < n:
        p = v[loop]
        L = np.linalg.norm(p - np.roll(p, -1, axis=0), axis=1)
        i = int(np.argmax(L))
        a, b = loop[i], loop[(i + 1) % len(loop)]
        fi = _boundary_adjacent_face(f, a, b)
        tri = list(f[fi])
        c = [x for x in tri if x not in (a, b)][0]
        m = len(v)
        v = np.vstack([v, 0.5 * (v[a] + v[b])])
        # keep the winding: replace the face (.., a, b, ..) by two
        k = tri.index(a)
        if tri[(k + 1) % 3] == b:
            f[fi] = [a, m, c]
            f = np.vstack([f, [m, b, c]])
        else:
            f[fi] = [m, a, c]
            f = np.vstack([f, [b, m, c]])
        loop.insert(i + 1, m)
    while len(loop) > n:
        p = v[loop]
        L = np.linalg.norm(p - np.roll(p, -1, axis=0), axis=1)
        i = int(np.argmin(L))
        a, b = loop[i], loop[(i + 1) % len(loop)]
        v[a] = 0.5 * (v[a] + v[b])
        f[f == b] = a
        f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])]
        loop.pop((i + 1) % len(loop))
    v, f, ids = extract_submesh(v, f)
    return v, f, np.searchsorted(ids, np.asarray(loop))


def match_loops(a_points, b_points) -> dict:
    """Cyclic correspondence between two loops of equal length.

    A Hungarian assignment on the KD-tree-pruned distances gives a first matching; the direction
    and rotation are taken from it (the most common index offset), then fixed so that the match is
    cyclic (which a manifold seam needs).

    Parameters
    ----------
    a_points, b_points : (k, 3) float
        The two loops, each ordered.

    Returns
    -------
    dict
        ``order`` (the b index for each a vertex), ``reversed`` (bool), ``shift`` (int) and
        ``hungarian_agreement`` (the fraction of Hungarian pairs kept).
    """
    a = np.asarray(a_points, float)
    b = np.asarray(b_points, float)
    n = len(a)
    if len(b) != n:
        raise SynVAInputError(f"loops must have the same vertex count, got {n} and {len(b)}")
    k = min(n, 16)
    tree = cKDTree(b)
    dist, nb = tree.query(a, k=k)
    big = 1e6 * (dist.max() + 1.0)
    cost = np.full((n, n), big)
    cost[np.repeat(np.arange(n), k), nb.ravel()] = dist.ravel()
    rows, cols = linear_sum_assignment(cost)
    best = None
    for rev in (False, True):
        bb = b[::-1] if rev else b
        cols_r = (n - 1 - cols) if rev else cols
        off = np.bincount((cols_r - rows) % n, minlength=n)
        # refine around the most common offset by the exact cyclic cost
        cand = {int(np.argmax(off))} | {int((np.argmax(off) + d) % n) for d in (-2, -1, 1, 2)}
        for sh in cand:
            c = float(np.linalg.norm(a - np.roll(bb, -sh, axis=0), axis=1).sum())
            if best is None or c < best[0]:
                best = (c, rev, sh, off[sh] / n)
    _, rev, sh, agree = best
    idx = np.arange(n)[::-1] if rev else np.arange(n)
    return {"order": np.roll(idx, -sh), "reversed": bool(rev), "shift": int(sh), "hungarian_agreement": float(agree)}


__all__ = ["resample_loop", "match_loops"]
