"""Analytic test sacs with closed-form morphology (after Ma, Harbaugh and Raghavan 2004).

A sac is the part ``z >= z0`` of the spheroid ``(x^2 + y^2) / a^2 + z^2 / c^2 = 1``, open at the
ostium ring ``z = z0``: a hemisphere (``a = c``, ``z0 = 0``), a spherical cap larger than a hemisphere
(flask-like neck, ``z0 < 0``), a hemi-ellipsoid and a three-quarter ellipsoid (``z0 = -c / 2``).
"""

from __future__ import annotations

import numpy as np
from scipy import integrate

from ..errors import SynVAInputError

KINDS = {
    "hemisphere": dict(a=1.0, c=1.0, phi0=0.0),
    "cap": dict(a=1.0, c=1.0, phi0=-np.arcsin(0.5)),           # base plane at z = -R/2
    "hemi_ellipsoid": dict(a=1.0, c=1.3, phi0=0.0),
    "three_quarter_ellipsoid": dict(a=1.0, c=1.3, phi0=-np.pi / 6),  # z0 = -c/2
}


def spheroid_sac(a: float, c: float, phi0: float, *, n_rings: int = 40, n_az: int | None = None):
    """Mesh of the spheroid part ``phi >= phi0`` (latitude ``phi``), ring ``phi = phi0`` open.

    Parameters
    ----------
    a, c : float
        Equatorial and polar semi-axes.
    phi0 : float
        Latitude of the ostium ring (radians).
    n_rings : int
    n_az : int, optional
        Vertices per ring.

    Returns
    -------
    vertices, faces
        The first ``n_az`` vertices are the ostium ring; faces point outwards.
    """
    if n_rings < 2:
        raise SynVAInputError(f"n_rings must be >= 2, got {n_rings!r}")
    n_az = 4 * n_rings if n_az is None else int(n_az)
    if n_az < 6 or n_az % 2:
        raise SynVAInputError(f"n_az must be an even integer >= 6, got {n_az!r}")
    phi = np.linspace(phi0, np.pi / 2, n_rings + 1)[:-1]
    th = np.linspace(0, 2 * np.pi, n_az, endpoint=False)
    P, T = np.meshgrid(phi, th, indexing="ij")
    v = np.stack([a * np.cos(P) * np.cos(T), a * np.cos(P) * np.sin(T), c * np.sin(P)], axis=-1).reshape(-1, 3)
    v = np.vstack([v, [0.0, 0.0, c]])
    apex = len(v) - 1
    faces = []
    for i in range(n_rings - 1):
        for j in range(n_az):
            p, q = i * n_az + j, i * n_az + (j + 1) % n_az
            r, s = p + n_az, q + n_az
            faces += [[p, q, s], [p, s, r]]
    last = (n_rings - 1) * n_az
    for j in range(n_az):
        faces.append([last + j, last + (j + 1) % n_az, apex])
    return v, np.asarray(faces, np.int64)


def spheroid_reference(a: float, c: float, phi0: float) -> dict:
    """Closed-form (and quadrature) values of the 18 parameters for :func:`spheroid_sac`.

    Parameters
    ----------
    a, c, phi0 : float

    Returns
    -------
    dict
        Parameter name to value.
    """
    rho = lambda p: a * np.cos(p)  # noqa: E731
    zz = lambda p: c * np.sin(p)  # noqa: E731
    speed = lambda p: np.hypot(a * np.sin(p), c * np.cos(p))  # noqa: E731
    A_A = integrate.quad(lambda p: 2 * np.pi * rho(p) * speed(p), phi0, np.pi / 2, epsabs=1e-13, epsrel=1e-13)[0]
    z0 = zz(phi0)
    r0 = rho(phi0)
    V_A = np.pi * a**2 * ((c - c / 3) - (z0 - z0**3 / (3 * c**2)))
    A_O = np.pi * r0**2
    # farthest pair: antipodal azimuths in one meridian plane, dense search then refinement
    g = np.linspace(phi0, np.pi / 2, 2001)
    R1, R2 = np.meshgrid(rho(g), rho(g), indexing="ij")
    Z1, Z2 = np.meshgrid(zz(g), zz(g), indexing="ij")
    D = np.hypot(R1 + R2, Z1 - Z2)
    D_max = float(D.max())
    H = np.hypot(rho(g), zz(g) - z0)
    H_max = float(H.max())
    W = 2 * float(rho(g).max())
    H_ortho = c - z0
    A_CH = A_A + A_O
    C = (18 * np.pi) ** (1 / 3)
    ref = dict(A_A=A_A, V_A=V_A, A_O1=A_O, A_O2=A_O, D_max=D_max, H_max=H_max, W_max=W, H_ortho=H_ortho,
               W_ortho=W, N_max=2 * r0, N_avg=2 * r0, A_CH=A_CH, V_CH=V_A)
    ref.update(AR1=H_ortho / (2 * r0), AR2=H_ortho / (2 * r0), EI=1 - C * V_A ** (2 / 3) / A_CH,
               NSI=1 - C * V_A ** (2 / 3) / A_A, UI=0.0)
    return ref


def analytic_sac(kind: str, *, n_rings: int = 40, scale: float = 1.0):
    """A named test sac (see :data:`KINDS`).

    Parameters
    ----------
    kind : str
    n_rings : int
    scale : float

    Returns
    -------
    vertices, faces
    reference : dict
        The sac's parameters in closed form.
    """
    if kind not in KINDS:
        raise SynVAInputError(f"kind must be one of {sorted(KINDS)}, got {kind!r}")
    k = KINDS[kind]
    v, f = spheroid_sac(k["a"] * scale, k["c"] * scale, k["phi0"], n_rings=n_rings)
    return v, f, spheroid_reference(k["a"] * scale, k["c"] * scale, k["phi0"])


__all__ = ["KINDS", "spheroid_sac", "spheroid_reference", "analytic_sac"]
