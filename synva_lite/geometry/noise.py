"""OpenSimplex surface noise and Taubin smoothing (paper, Appendix SynVA-P1, "Noise").

Each iteration displaces the vertices along their normals by ``A_i * r_local * n_i(p f_i / r)``,
where ``n_i`` is 3-D OpenSimplex noise with its own seed, the frequency ``f_i`` grows per
iteration (the noise scale grows as 1/r with the reference radius ``r``), the amplitude
``A_i ~ U[0, 1 / a_r,i]`` with the reduction factor ``a_r`` incremented per iteration, and a mild
Taubin filter follows. The noise kernel is opensimplex's own, called from a numba loop over the
points (about 200x faster than a Python loop over ``opensimplex.noise3``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from numba import njit
from opensimplex.internals import _init as _os_init
from opensimplex.internals import _noise3 as _os_noise3

from ..errors import SynVAInputError, check_int, check_range
from .._rng import as_generator


@njit(cache=True)
def _noise3_points(x, y, z, perm, perm_grad_index3):
    out = np.empty(x.shape[0])
    for i in range(x.shape[0]):
        out[i] = _os_noise3(x[i], y[i], z[i], perm, perm_grad_index3)
    return out


def simplex_noise(points, seed: int) -> np.ndarray:
    """3-D OpenSimplex noise (values in about [-0.9, 0.9]) at scattered points.

    Parameters
    ----------
    points : (n, 3) float
    seed : int
        OpenSimplex permutation seed.

    Returns
    -------
    (n,) float
    """
    p = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 3))
    perm, pgi = _os_init(int(seed))
    return _noise3_points(p[:, 0].copy(), p[:, 1].copy(), p[:, 2].copy(), perm, pgi)


@dataclass(frozen=True)
class NoiseParams:
    """Multi-scale noise (paper: 3 iterations; scales and amplitude ranges "determined empirically").

    Attributes
    ----------
    iterations : int
        Number of noise scales, 3.
    base_frequency : float
        Frequency of the first scale times the reference radius (0.25: features about 4 r wide).
    frequency_growth : float
        Factor between consecutive scales (2).
    reduction_start, reduction_step : float
        ``a_r`` of iteration i is ``reduction_start + i * reduction_step`` (5, 3: amplitude ranges
        r/5, r/8, r/11).
    taubin_iterations : int
        Taubin passes after each iteration (mild: 5; lambda 0.5, mu -0.53).
    """

    iterations: int = 3
    base_frequency: float = 0.25
    frequency_growth: float = 2.0
    reduction_start: float = 5.0
    reduction_step: float = 3.0
    taubin_iterations: int = 5
    taubin_lambda: float = 0.5
    taubin_mu: float = 0.53

    def __post_init__(self):
        check_int("iterations", self.iterations, 0)
        check_range("base_frequency", self.base_frequency, 0.0, lo_open=True)
        check_range("frequency_growth", self.frequency_growth, 0.0, lo_open=True)
        check_range("reduction_start", self.reduction_start, 1.0)
        check_range("reduction_step", self.reduction_step, 0.0)
        check_int("taubin_iterations", self.taubin_iterations, 0)


def taubin(mesh: trimesh.Trimesh, *, iterations: int, lamb: float = 0.5, mu: float = 0.53,
           mask=None, laplacian=None) -> trimesh.Trimesh:
    """Taubin (lambda|mu) smoothing in place; with ``mask`` only the masked vertices move.

    Parameters
    ----------
    mesh : trimesh.Trimesh
    iterations : int
    lamb, mu : float
    mask : (n,) bool, optional
    laplacian : scipy.sparse matrix, optional
        ``trimesh.smoothing.laplacian_calculation(mesh)``, when the caller smooths the same
        connectivity several times (it depends on the faces only; the result is the same).

    Returns
    -------
    trimesh.Trimesh
        ``mesh``.
    """
    if iterations <= 0:
        return mesh
    if mask is None:
        trimesh.smoothing.filter_taubin(mesh, lamb=lamb, nu=mu, iterations=int(iterations),
                                        laplacian_operator=laplacian)
        return mesh
    mask = np.asarray(mask, bool)
    keep = np.asarray(mesh.vertices)[~mask].copy()
    trimesh.smoothing.filter_taubin(mesh, lamb=lamb, nu=mu, iterations=int(iterations),
                                    laplacian_operator=laplacian)
    v = np.asarray(mesh.vertices).copy()
    v[~mask] = keep
    mesh.vertices = v
    return mesh


def apply_noise(mesh: trimesh.Trimesh, rng, params: NoiseParams | None = None, *, reference_radius: float,
                local_radius=None, record=None) -> trimesh.Trimesh:
    """Displace ``mesh`` (in place) by multi-scale OpenSimplex noise along vertex normals.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Closed, outward-oriented mesh.
    rng : numpy.random.Generator or int
        Source of the per-iteration noise seeds and amplitudes.
    reference_radius : float
        ``r`` of the paper: sets the noise frequency ``f_i / r``.
    local_radius : (n,) float, optional
        Per-vertex radius that scales the amplitude (defaults to ``reference_radius``), so that a
        thin child branch gets proportionally thin noise.
    record : list, optional
        Receives one dict per iteration (seed, frequency, amplitude) for provenance.
    params : NoiseParams

    Returns
    -------
    trimesh.Trimesh
        ``mesh``.
    """
    params = NoiseParams() if params is None else params
    rng = as_generator(rng)
    check_range("reference_radius", reference_radius, 0.0, lo_open=True)
    n = len(mesh.vertices)
    lr = np.full(n, float(reference_radius)) if local_radius is None else np.asarray(local_radius, float)
    if lr.shape != (n,):
        raise SynVAInputError(f"local_radius must have shape ({n},), got {lr.shape}")
    # the displacement moves vertices only, so one Laplacian serves every iteration's smoothing
    lap = trimesh.smoothing.laplacian_calculation(mesh) if params.iterations and params.taubin_iterations else None
    for i in range(int(params.iterations)):
        seed = int(rng.integers(0, 2**31 - 1))
        a_r = params.reduction_start + i * params.reduction_step
        amp = float(rng.uniform(0.0, 1.0 / a_r))
        freq = params.base_frequency * params.frequency_growth**i / reference_radius
        v = np.asarray(mesh.vertices)
        nrm = np.asarray(mesh.vertex_normals)
        disp = amp * lr * simplex_noise(v * freq, seed)
        mesh.vertices = v + nrm * disp[:, None]
        taubin(mesh, iterations=params.taubin_iterations, lamb=params.taubin_lambda, mu=params.taubin_mu,
               laplacian=lap)
        if record is not None:
            record.append(dict(seed=seed, frequency=freq, amplitude=amp, reduction=a_r))
    return mesh


__all__ = ["simplex_noise", "NoiseParams", "taubin", "apply_noise"]
