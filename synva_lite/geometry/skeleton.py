"""Voxel skeletons of closed surfaces: the centerline network without VMTK.

Three steps, each a maintained library doing the heavy part:

1. :func:`inside_voxels` rasterises a closed surface by column parity: the vertical line through
   each (x, y) column of the grid crosses the surface an even number of times, and the voxel
   centres between successive crossings are inside. The crossings come from an exact 2-D
   point-in-triangle test (hand-written, see :func:`column_crossings`) rather than embree's rays:
   embree's multi-hit casting counted a line through a mesh edge or vertex once or twice depending
   on its multithreaded BVH build, so that one IntrA segment (AN209-3) rasterised to one voxel more
   in a quarter of the runs and its tree had 16 nodes instead of 14. Marching-cubes meshes put
   many edges on such lines. The exact test is the same on every run and every CPU.
2. :func:`skeleton_graph` thins the inside voxels to a one-voxel-wide skeleton
   (:func:`skimage.morphology.skeletonize`, Lee's 3-D method) and takes the Euclidean distance
   transform (:func:`scipy.ndimage.distance_transform_edt`) as the local radius.
3. The skeleton voxels become a graph (26-neighbourhood); :func:`trace_branches` splits it at ends
   and junctions into branches: voxel paths from one event node (end or junction cluster) to the
   next.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from ..errors import SynVAInputError


@dataclass
class VoxelGrid:
    """Boolean occupancy on a regular grid: voxel ``(i, j, k)`` has its centre at
    ``origin + pitch * (i, j, k)``.

    Attributes
    ----------
    inside : (nx, ny, nz) bool
    origin : (3,) float
    pitch : float
    """

    inside: np.ndarray
    origin: np.ndarray
    pitch: float

    def centers(self, ijk) -> np.ndarray:
        """World coordinates of voxel indices.

        Parameters
        ----------
        ijk : (m, 3) int

        Returns
        -------
        (m, 3) float
        """
        return self.origin + self.pitch * np.asarray(ijk, float)


_CCW_ERRBOUND = 3.3306690738754716e-16  # Shewchuk's ccwerrboundA, (3 + 16 eps) eps with eps = 2**-53


def _orientation(ax, ay, bx, by) -> np.ndarray:
    """Sign of ``ax * by - ay * bx``, exact: the orientation of the origin, symbolically moved to
    ``(e, e**2)``, against the segment from ``a`` to ``b``, so that it is never 0 unless ``a == b``.

    Float64 decides where the result is larger than its rounding-error bound (Shewchuk's
    orient2d filter); the rare rest is computed with rationals. Swapping ``a`` and ``b`` negates the
    result exactly, so the two triangles that share an edge always agree on which side of it a
    column lies: a closed surface is crossed an even number of times by every column.
    """
    p, q = ax * by, ay * bx
    det = p - q
    sign = np.sign(det)
    unsure = np.flatnonzero(np.abs(det) <= _CCW_ERRBOUND * (np.abs(p) + np.abs(q)))
    if len(unsure):
        from fractions import Fraction

        sign[unsure] = [np.sign(Fraction(float(ax[k])) * Fraction(float(by[k]))
                                - Fraction(float(ay[k])) * Fraction(float(bx[k]))) for k in unsure]
    zero = sign == 0  # the origin on the line through a and b: the perturbation decides
    if zero.any():
        tie = np.sign(ay[zero] - by[zero])  # exact (a comparison); the e term
        tie = np.where(tie == 0, np.sign(bx[zero] - ax[zero]), tie)  # the e**2 term
        sign[zero] = tie
    return sign


def _ragged(counts: np.ndarray):
    """Owner and rank of every item of a flattened ragged range where owner ``i`` holds
    ``counts[i]`` items: ``owner = [0] * counts[0] + [1] * counts[1] + ...``, ``rank`` 0, 1, ... within each."""
    owner = np.repeat(np.arange(len(counts)), counts)
    return owner, np.arange(len(owner)) - np.repeat(np.cumsum(counts) - counts, counts)


def _line_crossings(tri: np.ndarray, t: np.ndarray, qx: np.ndarray, qy: np.ndarray):
    """For the pairs (triangle ``t[p]``, vertical line through ``(qx[p], qy[p])``): which cross, by
    the exact orientation signs of :func:`_orientation`, and the crossing heights of those that do.

    Returns
    -------
    hit : (p,) bool
    z : (hit.sum(),) float
    """
    dx = tri[t, :, 0] - qx[:, None]  # the vertices seen from the line
    dy = tri[t, :, 1] - qy[:, None]
    s = [_orientation(dx[:, a], dy[:, a], dx[:, b], dy[:, b]) for a, b in ((1, 2), (2, 0), (0, 1))]
    hit = ((s[0] > 0) & (s[1] > 0) & (s[2] > 0)) | ((s[0] < 0) & (s[1] < 0) & (s[2] < 0))
    dx, dy, t = dx[hit], dy[hit], t[hit]
    w0, w1, w2 = (dx[:, b] * dy[:, c] - dy[:, b] * dx[:, c] for b, c in ((1, 2), (2, 0), (0, 1)))
    z = tri[t, :, 2]
    # the barycentric height, written out (elementwise operations round the same on every CPU)
    return hit, (w0 * z[:, 0] + w1 * z[:, 1] + w2 * z[:, 2]) / (w0 + w1 + w2)


def column_crossings(vertices, faces, x0: float, y0: float, pitch: float, nx: int, ny: int,
                     max_pairs: int = 2_000_000):
    """Where the vertical lines through the columns ``(x0 + pitch i, y0 + pitch j)`` cross a
    triangle mesh: ``(column, z)`` with column ``i * ny + j``.

    Hand-written (not a ray caster) for determinism: each (triangle, column) pair of the
    triangle's bounding box is tested with exact orientation signs (:func:`_orientation`) and a
    symbolic perturbation of the column, so that a line through an edge or a vertex crosses exactly
    the triangles that a line an infinitesimal step away would: the same crossings on every run and
    every CPU (the heights are elementwise float64 arithmetic), and an even number of them per
    column for a closed surface. Vectorised over pairs, in chunks of at most ``max_pairs``; about
    40 ms for a P1 vessel at pitch 0.1, where embree's rays took 8 ms of a 42 ms rasterisation.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    x0, y0, pitch : float
    nx, ny : int
    max_pairs : int

    Returns
    -------
    column : (h,) int
    z : (h,) float
    """
    tri = np.asarray(vertices, float)[np.asarray(faces, np.int64)]
    gx, gy = (tri[:, :, 0] - x0) / pitch, (tri[:, :, 1] - y0) / pitch
    i0 = np.clip(np.floor(gx.min(axis=1)).astype(np.int64), 0, nx - 1)
    i1 = np.clip(np.ceil(gx.max(axis=1)).astype(np.int64), 0, nx - 1)
    j0 = np.clip(np.floor(gy.min(axis=1)).astype(np.int64), 0, ny - 1)
    j1 = np.clip(np.ceil(gy.max(axis=1)).astype(np.int64), 0, ny - 1)
    nj = j1 - j0 + 1
    count = (i1 - i0 + 1) * nj
    cols, zs = [], []
    bounds = np.searchsorted(np.cumsum(count), np.arange(max_pairs, int(count.sum()), max_pairs))
    for lo, hi in zip(np.r_[0, bounds], np.r_[bounds, len(tri)]):
        if hi <= lo:
            continue
        t, local = _ragged(count[lo:hi])
        t = t + lo
        ci, cj = i0[t] + local // nj[t], j0[t] + local % nj[t]
        hit, z = _line_crossings(tri, t, x0 + pitch * ci, y0 + pitch * cj)
        cols.append((ci * ny + cj)[hit])
        zs.append(z)
    if not cols:
        return np.zeros(0, np.int64), np.zeros(0)
    return np.concatenate(cols), np.concatenate(zs)


def points_inside(points, vertices, faces, *, max_pairs: int = 2_000_000) -> np.ndarray:
    """Which points lie inside a closed triangle surface, by the parity of the crossings of the
    vertical ray above each point (the exact line test of :func:`column_crossings`).

    Hand-written for determinism, in place of ``trimesh.Trimesh.contains`` (embree's rays): a ray
    through an edge or a vertex crosses exactly the triangles that a ray an infinitesimal step away
    would, so the answer is the same on every run and every CPU. A point on the surface (a crossing
    at its own height, to the last bit) may go either way. The candidates of each point are the
    triangles whose (x, y) bounding box holds it, found through a uniform 2-D grid of bins.

    Parameters
    ----------
    points : (k, 3) float
    vertices : (n, 3) float
    faces : (m, 3) int
        A closed surface (the orientation of its faces does not matter).
    max_pairs : int
        Largest number of (point, triangle) pairs tested at once.

    Returns
    -------
    (k,) bool
    """
    q = np.asarray(points, float).reshape(-1, 3)
    tri = np.asarray(vertices, float)[np.asarray(faces, np.int64)]
    if not len(q) or not len(tri):
        return np.zeros(len(q), bool)
    lo, hi = tri[:, :, :2].min(axis=1), tri[:, :, :2].max(axis=1)
    # only triangles whose (x, y) box meets the points' (x, y) box can be crossed (exact; it keeps a
    # query of a few points against a large surface cheap)
    near = (hi >= q[:, :2].min(axis=0)).all(axis=1) & (lo <= q[:, :2].max(axis=0)).all(axis=1)
    if not near.any():
        return np.zeros(len(q), bool)
    if not near.all():
        tri, lo, hi = tri[near], lo[near], hi[near]
    # a triangle wholly below a point cannot cross the ray above it (the margin covers the rounding
    # of the interpolated crossing height)
    ztop = tri[:, :, 2].max(axis=1) + 1e-9 * float(np.ptp(tri[:, :, 2]) or 1.0)
    # bins about twice a typical triangle's extent wide; the same monotone map for boxes and points,
    # so a box that holds a point in exact arithmetic covers the point's bin
    origin = lo.min(axis=0)
    h = max(2.0 * float(np.median((hi - lo).max(axis=1))), 1e-12 * float(np.ptp(tri[:, :, :2]) or 1.0))
    nb = np.maximum(np.floor((hi.max(axis=0) - origin) / h).astype(np.int64) + 1, 1)
    b0 = np.floor((lo - origin) / h).astype(np.int64)
    b1 = np.floor((hi - origin) / h).astype(np.int64)
    nj = b1[:, 1] - b0[:, 1] + 1
    count = (b1[:, 0] - b0[:, 0] + 1) * nj
    t, local = _ragged(count)
    cell = (b0[t, 0] + local // nj[t]) * nb[1] + b0[t, 1] + local % nj[t]
    order = np.argsort(cell, kind="stable")
    cell, t = cell[order], t[order]
    pb = np.floor((q[:, :2] - origin) / h).astype(np.int64)
    valid = np.flatnonzero((pb >= 0).all(axis=1) & (pb < nb).all(axis=1))
    pc = pb[valid, 0] * nb[1] + pb[valid, 1]
    start, stop = np.searchsorted(cell, pc, "left"), np.searchsorted(cell, pc, "right")
    n = stop - start
    ends = np.cumsum(n)
    bounds = np.searchsorted(ends, np.arange(max_pairs, int(ends[-1]) if len(ends) else 0, max_pairs))
    crossings = np.zeros(len(q), np.int64)
    for a, b in zip(np.r_[0, bounds], np.r_[bounds, len(valid)]):
        if b <= a:
            continue
        owner, rank = _ragged(n[a:b])
        pid = valid[a:b][owner]
        k = start[a:b][owner] + rank
        above = ztop[t[k]] > q[pid, 2]
        pid, k = pid[above], k[above]
        hit, z = _line_crossings(tri, t[k], q[pid, 0], q[pid, 1])
        np.add.at(crossings, pid[hit][z > q[pid[hit], 2]], 1)
    return crossings % 2 == 1


def inside_voxels(mesh: trimesh.Trimesh, pitch: float, *, pad: int = 2) -> VoxelGrid:
    """Voxels whose centres lie inside the closed surface ``mesh`` (by column parity, see the
    module docstring; the orientation of the faces does not matter).

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Closed surface (cap open ends first, e.g. :func:`synva_lite.geometry.surface.capped`).
    pitch : float
        Voxel edge length (> 0).
    pad : int
        Empty voxels around the bounding box.

    Returns
    -------
    VoxelGrid

    Raises
    ------
    SynVAInputError
        A column crosses the surface an odd number of times: it is not closed.
    """
    pitch = float(pitch)
    if not np.isfinite(pitch) or pitch <= 0:
        raise SynVAInputError(f"pitch must be a positive length, got {pitch!r}")
    lo, hi = mesh.bounds
    shape = np.ceil((hi - lo) / pitch).astype(int) + 1 + 2 * pad
    origin = lo - pad * pitch
    nx, ny, nz = (int(s) for s in shape)
    col, z = column_crossings(mesh.vertices, mesh.faces, origin[0], origin[1], pitch, nx, ny)
    odd = np.bincount(col, minlength=nx * ny) % 2 == 1
    if odd.any():
        raise SynVAInputError(f"mesh must be a closed surface: {int(odd.sum())} of the {nx * ny} grid columns "
                              "cross it an odd number of times")
    # a voxel centre above a crossing has its parity toggled: k = first index with centre z > crossing z
    k = np.clip(np.floor((z - origin[2]) / pitch).astype(int) + 1, 0, nz)
    toggles = np.zeros((nx * ny, nz + 1), np.int32)
    np.add.at(toggles, (col, k), 1)
    inside = np.cumsum(toggles[:, :nz], axis=1) % 2 == 1
    return VoxelGrid(inside=inside.reshape(nx, ny, nz), origin=origin, pitch=pitch)


_OFFSETS = np.array([(a, b, c) for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1)
                     if (a, b, c) > (0, 0, 0)])  # 13 half-neighbourhood offsets


@dataclass
class Skeleton:
    """Skeleton voxels with their radii and 26-neighbourhood graph.

    Attributes
    ----------
    points : (m, 3) float
        Voxel centres (world coordinates).
    radius : (m,) float
        Distance transform at each voxel (distance to the nearest outside voxel centre).
    adjacency : scipy.sparse.csr_matrix
        (m, m) symmetric, edge weight = Euclidean distance.
    """

    points: np.ndarray
    radius: np.ndarray
    adjacency: object

    @property
    def degree(self) -> np.ndarray:
        """The number of skeleton neighbours of every voxel.

        Returns
        -------
        (n,) int
        """
        return np.diff(self.adjacency.indptr)


def skeleton_graph(grid: VoxelGrid) -> Skeleton:
    """Thin ``grid.inside`` to a skeleton and build its voxel graph (see the module docstring).

    Parameters
    ----------
    grid : VoxelGrid

    Returns
    -------
    Skeleton
        Voxel centres, their distance-transform radii and the 26-neighbour adjacency.
    """
    from skimage.morphology import skeletonize

    if not grid.inside.any():
        raise SynVAInputError("the surface encloses no voxel centre: pitch too large or the surface is not closed")
    edt = ndimage.distance_transform_edt(grid.inside) * grid.pitch
    sk = skeletonize(grid.inside)
    ijk = np.argwhere(sk)
    index = -np.ones(grid.inside.shape, np.int64)
    index[tuple(ijk.T)] = np.arange(len(ijk))
    rows, cols, w = [], [], []
    shape = np.array(grid.inside.shape)
    for off in _OFFSETS:
        nb = ijk + off
        ok = np.all((nb >= 0) & (nb < shape), axis=1)
        j = np.full(len(ijk), -1)
        j[ok] = index[tuple(nb[ok].T)]
        m = j >= 0
        rows.append(np.flatnonzero(m))
        cols.append(j[m])
        w.append(np.full(int(m.sum()), grid.pitch * float(np.linalg.norm(off))))
    r, c, ww = np.concatenate(rows), np.concatenate(cols), np.concatenate(w)
    n = len(ijk)
    A = coo_matrix((np.r_[ww, ww], (np.r_[r, c], np.r_[c, r])), shape=(n, n)).tocsr()
    return Skeleton(points=grid.centers(ijk), radius=edt[tuple(ijk.T)], adjacency=A)


@dataclass
class BranchGraph:
    """A skeleton reduced to event nodes and the voxel paths between them.

    Attributes
    ----------
    node_voxels : list of (k,) int
        Skeleton voxels of each event node (one for an end, a cluster for a junction).
    branches : list of (a, b, path)
        Event nodes ``a``, ``b`` and the voxel path from ``a`` to ``b`` (node voxels at both ends).
    """

    node_voxels: list
    branches: list

    def degree(self) -> np.ndarray:
        """The number of branches at every node.

        Returns
        -------
        (k,) int
        """
        d = np.zeros(len(self.node_voxels), int)
        for a, b, _ in self.branches:
            d[a] += 1
            d[b] += 1
        return d


def trace_branches(skel: Skeleton, alive=None) -> BranchGraph:
    """Split the skeleton (restricted to ``alive`` voxels) at ends (degree 1) and junction
    clusters (connected voxels of degree >= 3). A closed loop without events becomes one node.

    Parameters
    ----------
    skel : Skeleton
    alive : (n,) bool
        The voxels kept (after pruning).

    Returns
    -------
    BranchGraph
    """
    n = len(skel.points)
    alive = np.ones(n, bool) if alive is None else np.asarray(alive, bool)
    A = skel.adjacency.tocoo()
    m = alive[A.row] & alive[A.col]
    A = coo_matrix((A.data[m], (A.row[m], A.col[m])), shape=(n, n)).tocsr()
    deg = np.diff(A.indptr)
    event = alive & (deg != 2)
    # junction clusters: connected event voxels of degree >= 3 form one node
    J = _mask_matrix(A, event).tocsr()
    _, lab = connected_components(J, directed=False)
    node_of = -np.ones(n, np.int64)
    ev = np.flatnonzero(event)
    uniq, inv = np.unique(lab[ev], return_inverse=True)
    node_of[ev] = inv
    node_voxels = [ev[inv == k] for k in range(len(uniq))]
    visited_edge = set()
    branches = []
    indptr, indices = A.indptr, A.indices
    for start in ev:
        for nb in indices[indptr[start]:indptr[start + 1]]:
            if node_of[nb] >= 0 and node_of[nb] == node_of[start]:
                continue  # inside a junction cluster
            key = (min(start, nb), max(start, nb))
            if key in visited_edge:
                continue
            path = [start, nb]
            visited_edge.add(key)
            prev, cur = start, nb
            while node_of[cur] < 0:
                nbs = indices[indptr[cur]:indptr[cur + 1]]
                nxt = nbs[0] if nbs[0] != prev else nbs[1]
                visited_edge.add((min(cur, nxt), max(cur, nxt)))
                prev, cur = cur, nxt
                path.append(cur)
            branches.append((int(node_of[start]), int(node_of[cur]), np.asarray(path)))
    # cycles without any event voxel: give each one node at its first voxel
    seen = np.zeros(n, bool)
    for _, _, p in branches:
        seen[p] = True
    seen[ev] = True
    rest = alive & ~seen
    if rest.any():
        k, lab2 = connected_components(A[rest][:, rest], directed=False)
        idx = np.flatnonzero(rest)
        for c in range(k):
            vox = idx[lab2 == c]
            node_voxels.append(vox[:1])
            branches.append((len(node_voxels) - 1, len(node_voxels) - 1, np.r_[vox, vox[:1]]))
    return BranchGraph(node_voxels=node_voxels, branches=branches)


def _mask_matrix(A, mask):
    """``A`` restricted to entries whose row and column are both in ``mask`` (as a 0/1 matrix)."""
    A = A.tocoo()
    m = mask[A.row] & mask[A.col]
    return coo_matrix((np.ones(int(m.sum())), (A.row[m], A.col[m])), shape=A.shape)


__all__ = ["VoxelGrid", "column_crossings", "inside_voxels", "Skeleton", "skeleton_graph", "BranchGraph",
           "trace_branches"]
