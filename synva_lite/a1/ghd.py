"""Graph harmonic deformation (GHD): a canonical open sac, its graph-harmonic basis, per-case fits.

Following the paper's Appendix SynVA-A1 (after AneuG): every aneurysm sac is brought into an
ostium-aligned frame (ring centroid at the origin, ring normal along +z, mean ring radius 1), a
canonical sac is the per-ray median of the aligned training sacs, and each case is represented by
the ``K`` coefficients (per coordinate) of its deformation of the canonical sac in the basis of the
``K`` smoothest eigenvectors of the canonical mesh's graph Laplacian, plus a scale.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._optional import require
from ..errors import SynVAInputError, check_int
from ..geometry.caps import plane_fit, rotation_to_z
from ..geometry.topology import boundary_loops
from .._rng import as_generator
from ..torch_state import torch_state


@dataclass
class Aligned:
    """A sac in the ostium frame: ``x_frame = (R @ (x - t)) / s``.

    Attributes
    ----------
    vertices : (n, 3) float
        In the frame.
    faces : (m, 3) int
    ring : (k,) int
        Ordered ostium ring ids.
    R : (3, 3) float
    t : (3,) float
    s : float
        The ostium radius (the frame's unit).
    """

    vertices: np.ndarray
    faces: np.ndarray
    ring: np.ndarray
    R: np.ndarray
    t: np.ndarray
    s: float

    def to_world(self, x):
        """Frame coordinates back to the vessel's.

        Parameters
        ----------
        x : (..., 3) float

        Returns
        -------
        (..., 3) float
        """
        return (np.asarray(x) * self.s) @ self.R + self.t


def align_sac(vertices, faces) -> Aligned:
    """Align an open sac (its one boundary loop is the ostium ring) to the ostium frame.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int

    Returns
    -------
    Aligned
    """
    v = np.asarray(vertices, float)
    f = np.asarray(faces, np.int64)
    loops = boundary_loops(f)
    if len(loops) != 1:
        raise SynVAInputError(f"an aneurysm sac must have exactly one boundary loop (the ostium), got {len(loops)}")
    ring = loops[0]
    c, vt = plane_fit(v[ring])
    n = vt[2]
    used = np.unique(f)
    if (v[used].mean(axis=0) - c) @ n < 0:
        n = -n
    R = rotation_to_z(n)
    x = (v - c) @ R.T
    s = float(np.linalg.norm(x[ring, :2], axis=1).mean())
    return Aligned(vertices=x / s, faces=f, ring=ring, R=R, t=c, s=s)


def hemisphere(n_lat: int = 10, n_lon: int = 32):
    """An open unit hemisphere (z >= 0): latitude rings, a pole vertex, the rim ring at z = 0 first.

    Parameters
    ----------
    n_lat, n_lon : int
        Latitude rings and vertices per ring.

    Returns
    -------
    vertices : (n, 3) float
    faces : (m, 3) int
    rim : (n_lon,) int
    """
    n_lat = check_int("n_lat", n_lat, lo=2)
    n_lon = check_int("n_lon", n_lon, lo=8)
    verts, faces = [], []
    for i in range(n_lat):
        phi = 0.5 * np.pi * i / n_lat  # 0 at the rim
        th = 2 * np.pi * np.arange(n_lon) / n_lon + (np.pi / n_lon) * (i % 2)
        verts.append(np.column_stack([np.cos(phi) * np.cos(th), np.cos(phi) * np.sin(th), np.full(n_lon, np.sin(phi))]))
    verts.append(np.array([[0.0, 0.0, 1.0]]))
    for i in range(n_lat - 1):
        a = i * n_lon + np.arange(n_lon)
        b = a + n_lon
        an = np.roll(a, -1)
        bn = np.roll(b, -1)
        if i % 2 == 0:
            faces += [np.column_stack([a, an, b]), np.column_stack([an, bn, b])]
        else:
            faces += [np.column_stack([a, an, bn]), np.column_stack([a, bn, b])]
    top = (n_lat - 1) * n_lon + np.arange(n_lon)
    pole = n_lat * n_lon
    faces.append(np.column_stack([top, np.roll(top, -1), np.full(n_lon, pole)]))
    return np.vstack(verts), np.vstack(faces), np.arange(n_lon)


def canonical_sac(aligned, *, n_lat: int = 10, n_lon: int = 32):
    """The canonical sac: along each hemisphere direction, the median distance at which rays from
    the origin leave the aligned training sacs (the paper's ray-median template).

    The rim is the per-azimuth median of the aligned ostium rings themselves (radius and height
    interpolated around each ring), since a ring is rarely planar and rays along the ostium plane
    would pass above or below it. A ray that misses a sac uses that sac's farthest vertex distance.

    Parameters
    ----------
    aligned : list of Aligned
        The training sacs.
    n_lat, n_lon : int
        The hemisphere's resolution.

    Returns
    -------
    vertices : (n, 3) float
    faces : (m, 3) int
    rim : (n_lon,) int
    """
    import trimesh

    d, f, rim = hemisphere(n_lat, n_lon)
    dirs = d.copy()
    th_rim = np.arctan2(d[rim, 1], d[rim, 0])
    rims = []
    for a in aligned:
        p = a.vertices[a.ring]
        th = np.arctan2(p[:, 1], p[:, 0])
        o = np.argsort(th)
        th, r, z = th[o], np.linalg.norm(p[o, :2], axis=1), p[o, 2]
        thp = np.concatenate([th - 2 * np.pi, th, th + 2 * np.pi])
        rims.append(np.column_stack([np.interp(th_rim, thp, np.tile(r, 3)), np.interp(th_rim, thp, np.tile(z, 3))]))
    rz = np.median(np.asarray(rims), axis=0)
    dist = []
    for a in aligned:
        m = trimesh.Trimesh(a.vertices, a.faces, process=False)
        locs, idx, _ = m.ray.intersects_location(np.zeros((len(dirs), 3)), dirs, multiple_hits=True)
        far = np.full(len(dirs), np.linalg.norm(a.vertices, axis=1).max())
        r = np.zeros(len(dirs))
        if len(idx):
            np.maximum.at(r, idx, np.linalg.norm(locs, axis=1))
        dist.append(np.where(r > 0, r, far))
    med = np.median(np.asarray(dist), axis=0)
    out = dirs * med[:, None]
    out[rim] = np.column_stack([rz[:, 0] * np.cos(th_rim), rz[:, 0] * np.sin(th_rim), rz[:, 1]])
    return out, f, rim


def laplacian_basis(vertices, faces, k: int) -> np.ndarray:
    """The ``k`` smoothest eigenvectors of the combinatorial graph Laplacian (orthonormal).

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    k : int

    Returns
    -------
    (n, k) float


    A symmetric mesh (the canonical hemisphere is one) has repeated eigenvalues, and LAPACK returns
    an arbitrary rotation of each repeated eigenspace, one that changed with the number of BLAS
    threads. So each eigenspace is given a canonical basis: fixed probe vectors (seeded) projected
    onto it and orthonormalised (QR with a positive diagonal). The basis then depends only on the
    mesh, and so do the GHD coefficients fitted in it.
    """
    from ..geometry.topology import vertex_adjacency

    n = len(vertices)
    k = check_int("k", k, lo=1, hi=n)
    A = vertex_adjacency(np.asarray(faces), n).toarray().astype(float)
    L = np.diag(A.sum(1)) - A
    lam, vec = np.linalg.eigh(L)
    tol = 1e-8 * max(float(lam[-1]), 1.0)
    probes = np.random.default_rng(0).standard_normal((n, n))
    out = np.empty((n, k))
    i = 0
    while i < k:
        j = i + 1
        while j < n and lam[j] - lam[j - 1] < tol:
            j += 1
        V = vec[:, i:j]
        q, r = np.linalg.qr(V.T @ probes[:, : j - i])
        q = q * np.sign(np.diag(r))[None, :]
        W = V @ q
        m = min(j, k) - i
        out[:, i:i + m] = W[:, :m]
        i = j
    return out


def fit_ghd(canonical_vertices, basis, rim, target: Aligned, *, iterations: int = 300, lr: float = 0.02,
            weights: dict | None = None, seed: int = 0, max_points: int = 800):
    """Fit GHD coefficients ``C`` (k, 3) and a scale so that ``scale * (V0 + basis @ C)`` matches ``target``.

    Losses (paper, Table "GHD fitting", a subset at small scale): symmetric Chamfer distance to the
    target vertices (1.5), ordered rim to the target ring resampled to the rim count and aligned
    cyclically (8), Laplacian smoothness of the deformation (0.12; higher modes cost more). The
    target is subsampled (seeded) to at most ``max_points`` vertices for the Chamfer term.

    Parameters
    ----------
    canonical_vertices : (n, 3) float
    basis : (n, k) float
    rim : (r,) int
    target : Aligned
    iterations : int
    lr : float
    weights : dict, optional
        ``chamfer``, ``rim``, ``smooth`` loss weights.
    seed : int
    max_points : int

    Returns
    -------
    dict
        ``coeffs`` (k, 3), ``scale``, ``chamfer`` (final mean distance) and ``rim`` (final rim error).
    """
    torch = require("torch")
    from ..geometry.loops import match_loops

    w = {"chamfer": 1.5, "rim": 8.0, "laplacian": 0.12, **(weights or {})}
    with torch_state(seed=seed):
        V0 = torch.tensor(canonical_vertices, dtype=torch.float32)
        Phi = torch.tensor(basis, dtype=torch.float32)
        used = np.unique(target.faces)
        if len(used) > max_points:
            used = np.sort(as_generator(seed, name="seed").choice(used, max_points, replace=False))
        T = torch.tensor(target.vertices[used], dtype=torch.float32)
        # the target ring resampled by arc length to the rim count, then matched cyclically
        ring = target.vertices[target.ring]
        seg = np.linalg.norm(np.diff(np.vstack([ring, ring[:1]]), axis=0), axis=1)
        s = np.concatenate([[0], np.cumsum(seg)])
        q = np.linspace(0, s[-1], len(rim), endpoint=False)
        rs = np.column_stack([np.interp(q, s, np.append(ring[:, j], ring[0, j])) for j in range(3)])
        order = match_loops(canonical_vertices[rim], rs)["order"]
        RT = torch.tensor(rs[order], dtype=torch.float32)
        C = torch.zeros((Phi.shape[1], 3), dtype=torch.float32, requires_grad=True)
        log_s = torch.zeros(1, dtype=torch.float32, requires_grad=True)
        opt = torch.optim.Adam([C, log_s], lr=lr)
        evals = torch.arange(Phi.shape[1], dtype=torch.float32) / Phi.shape[1]  # smoother modes cost less
        for _ in range(int(iterations)):
            V = torch.exp(log_s) * (V0 + Phi @ C)
            d = torch.cdist(V, T)
            chamfer = d.min(dim=1)[0].mean() + d.min(dim=0)[0].mean()
            rim_l = ((V[rim] - RT) ** 2).sum(dim=1).mean()
            smooth = (evals[:, None] * C ** 2).sum()
            loss = w["chamfer"] * chamfer + w["rim"] * rim_l + w["laplacian"] * smooth
            opt.zero_grad()
            loss.backward()
            opt.step()
        with torch.no_grad():
            V = torch.exp(log_s) * (V0 + Phi @ C)
            d = torch.cdist(V, T)
            chamfer = float(0.5 * (d.min(dim=1)[0].mean() + d.min(dim=0)[0].mean()))
            rim_err = float(((V[rim] - RT) ** 2).sum(dim=1).sqrt().mean())
        return {"coeffs": C.detach().numpy().copy(), "scale": float(torch.exp(log_s.detach())), "chamfer": chamfer,
                "rim": rim_err}


def decode(canonical_vertices, basis, coeffs, scale):
    """Vertices of the deformed canonical sac (ostium frame).

    Parameters
    ----------
    canonical_vertices : (n, 3) float
    basis : (n, k) float
    coeffs : (k, 3) float
    scale : float

    Returns
    -------
    (n, 3) float
    """
    return float(scale) * (np.asarray(canonical_vertices) + np.asarray(basis) @ np.asarray(coeffs))


__all__ = ["Aligned", "align_sac", "rotation_to_z", "hemisphere", "canonical_sac", "laplacian_basis", "fit_ghd",
           "decode"]
