"""Voxel skeletons of closed surfaces: the centerline network without VMTK.

Three steps, each a maintained library doing the heavy part:

1. :func:`inside_voxels` rasterises a closed surface by ray parity: one ray per (x, y) column of
   the grid along +z (embree through trimesh), the voxel centres between successive hits are
   inside. A column with an odd number of hits (a ray grazing an edge) is decided point by point
   with :meth:`trimesh.Trimesh.contains`. About 40 ms for 20,000 columns, against seconds for a
   point-by-point inside test of the whole grid.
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


def inside_voxels(mesh: trimesh.Trimesh, pitch: float, *, pad: int = 2) -> VoxelGrid:
    """Voxels whose centres lie inside the closed, outward-oriented surface ``mesh``.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Watertight surface (cap open ends first, e.g. :func:`synva_lite.geometry.surface.capped`).
    pitch : float
        Voxel edge length (> 0).
    pad : int
        Empty voxels around the bounding box.

    Returns
    -------
    VoxelGrid
    """
    pitch = float(pitch)
    if not np.isfinite(pitch) or pitch <= 0:
        raise SynVAInputError(f"pitch must be a positive length, got {pitch!r}")
    lo, hi = mesh.bounds
    shape = np.ceil((hi - lo) / pitch).astype(int) + 1 + 2 * pad
    origin = lo - pad * pitch
    nx, ny, nz = (int(s) for s in shape)
    ii, jj = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    cols = np.column_stack([ii.ravel(), jj.ravel()])
    start = np.column_stack([origin[0] + pitch * cols[:, 0], origin[1] + pitch * cols[:, 1],
                             np.full(len(cols), origin[2] - pitch)])
    direction = np.tile([0.0, 0.0, 1.0], (len(cols), 1))
    loc, ray, _ = mesh.ray.intersects_location(start, direction, multiple_hits=True)
    hits = np.bincount(ray, minlength=len(cols))
    odd = hits % 2 == 1
    keep = ~odd[ray]
    # a voxel centre above a hit has its parity toggled: k = first index with centre z > hit z
    k = np.clip(np.floor((loc[keep, 2] - origin[2]) / pitch).astype(int) + 1, 0, nz)
    toggles = np.zeros((len(cols), nz + 1), np.int32)
    np.add.at(toggles, (ray[keep], k), 1)
    inside = (np.cumsum(toggles[:, :nz], axis=1) % 2 == 1)
    if odd.any():
        bad = np.flatnonzero(odd)
        z = origin[2] + pitch * np.arange(nz)
        pts = np.column_stack([np.repeat(start[bad, 0], nz), np.repeat(start[bad, 1], nz), np.tile(z, len(bad))])
        inside[bad] = mesh.contains(pts).reshape(len(bad), nz)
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


__all__ = ["VoxelGrid", "inside_voxels", "Skeleton", "skeleton_graph", "BranchGraph", "trace_branches"]
