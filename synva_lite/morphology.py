"""The 18 morphological parameters of an aneurysm (paper, Appendix "Morphological Parameters").

Definitions follow the paper (after Niemann et al. 2018 and Saalfeld et al. 2018). Choices the
paper leaves open, and ours:

- *Aneurysm surface*: the faces with no vessel (0) vertex, i.e. the aneurysm side of the ostium
  ring, ring included. Its boundary loop, ordered, is the ostium ring: ``C_O`` and the ostium sizes
  use the ring vertices (the vertices the cut passes through), not every label-2 vertex, so that
  an irregular band of ostium labels does not bias them.
- ``C_O`` is the mean of the ring vertices (the paper's "centre of mass" of the ostium vertices);
  the ostium normal is the least-squares plane normal, oriented towards the aneurysm.
- ``V_A``: the ostium is closed by a fan of triangles from ``C_O`` (a hole-closing operation that
  always succeeds for a single boundary loop); the volume is the divergence-theorem sum, in which
  the fan triangles contribute nothing because they contain ``C_O``. If the open surface is not a
  disc with a single boundary loop (no watertight closure), the convex-hull volume is used and
  ``volume_fallback`` is set, as in the paper. The indices then use the quantities the fallback
  implies, so that they stay in their closed-surface ranges: the closed surface is the hull, so
  ``UI = 1 - V_CH / V_CH = 0`` and ``NSI = 1 - C V_CH^(2/3) / A_CH`` (equal to ``EI``; with the open
  surface's ``A_A`` it could come out negative, which no closed surface allows).
- ``A_O1`` is that fan's area; ``A_O2`` the area of the ring projected onto the plane through
  ``C_O``. vmtk4aneurysms instead caps the ostium with a smooth surface for its ostium area, which
  is larger on saddle-shaped necks; we keep the paper's fan, which is exact for planar necks.
- ``H_max`` is measured from ``C_O``; ``H_ortho`` is the largest distance to the ostium plane
  (vmtk4aneurysms' "height" is this orthogonal one).
- ``W_max`` / ``W_ortho``: from every aneurysm vertex a ray towards its closest point on the axis
  (the line through ``C_O`` along the ``H_max`` direction, respectively the normal) is cast against
  the capped surface; the first hit past the axis gives the chord length. Vertices on the axis cast
  no ray.
- ``D_max`` and ``N_max`` are searched over convex-hull vertices only (the farthest pair of a point
  set lies on its hull), so no O(n^2) loop over all vertices.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
from scipy.spatial import ConvexHull

from .errors import SynVAInputError
from .geometry.caps import plane_fit
from .geometry.extent import farthest_pair_distance, max_chord_width
from .geometry.topology import boundary_loops, check_labels, edge_use_counts

#: parameter name -> physical dimension (0: index, 1: length, 2: area, 3: volume)
PARAMETERS = {
    "A_A": 2, "V_A": 3, "A_O1": 2, "A_O2": 2, "D_max": 1, "H_max": 1, "W_max": 1, "H_ortho": 1,
    "W_ortho": 1, "N_max": 1, "N_avg": 1, "AR1": 0, "AR2": 0, "A_CH": 2, "V_CH": 3, "EI": 0, "NSI": 0,
    "UI": 0,
}
_C = (18.0 * np.pi) ** (1.0 / 3.0)


@dataclass
class Morphology:
    """The 18 parameters plus the ostium frame.

    Lengths, areas and volumes are in the units of the input coordinates; ``to_dict(scale=s)``
    adds the values for coordinates multiplied by ``s``.

    Attributes
    ----------
    A_A, V_A : float
        Aneurysm surface area and volume (the ostium closed by a fan from ``C_O``).
    A_O1, A_O2 : float
        Ostium area: the fan's, and the ring projected onto its plane.
    D_max, H_max, W_max, H_ortho, W_ortho : float
        Maximal diameter, height from ``C_O`` and its width, height orthogonal to the ostium
        plane and its width.
    N_max, N_avg : float
        Maximal and mean neck diameter.
    AR1, AR2 : float
        Aspect ratios ``H_ortho / N_max`` and ``H_ortho / N_avg``.
    A_CH, V_CH : float
        Convex-hull area and volume.
    EI, NSI, UI : float
        Ellipticity, non-sphericity and undulation indices.
    ostium_centroid, ostium_normal : (3,) float
        ``C_O`` and the least-squares ostium plane normal, towards the aneurysm.
    volume_fallback : bool
        True when the surface was no disc and the hull volume stood in for ``V_A``.
    n_aneurysm_vertices, n_ring_vertices : int
    """

    A_A: float
    V_A: float
    A_O1: float
    A_O2: float
    D_max: float
    H_max: float
    W_max: float
    H_ortho: float
    W_ortho: float
    N_max: float
    N_avg: float
    AR1: float
    AR2: float
    A_CH: float
    V_CH: float
    EI: float
    NSI: float
    UI: float
    ostium_centroid: np.ndarray = field(default_factory=lambda: np.zeros(3))
    ostium_normal: np.ndarray = field(default_factory=lambda: np.zeros(3))
    volume_fallback: bool = False
    n_aneurysm_vertices: int = 0
    n_ring_vertices: int = 0

    def values(self) -> dict:
        """The 18 parameters.

        Returns
        -------
        dict
            Parameter name to value, in the input's units.
        """
        return {k: float(getattr(self, k)) for k in PARAMETERS}

    def scaled(self, s: float) -> dict:
        """Parameter values for the input coordinates multiplied by ``s``.

        Each parameter scales with ``s`` to its dimension (lengths 1, areas 2, volumes 3, ratios 0).

        Parameters
        ----------
        s : float

        Returns
        -------
        dict
            Parameter name to value.
        """
        return {k: float(getattr(self, k)) * s ** PARAMETERS[k] for k in PARAMETERS}

    def to_dict(self, scale: float | None = None) -> dict:
        """Every field, JSON-ready.

        Parameters
        ----------
        scale : float, optional
            Also add ``physical``: the values for the coordinates multiplied by ``scale`` (a sample's
            normalisation scale gives physical units).

        Returns
        -------
        dict
        """
        d = asdict(self)
        d["ostium_centroid"] = np.asarray(self.ostium_centroid).tolist()
        d["ostium_normal"] = np.asarray(self.ostium_normal).tolist()
        if scale is not None:
            d["physical"] = self.scaled(float(scale))
            d["physical_scale"] = float(scale)
        return d

    def to_series(self):
        """One row of a table.

        Returns
        -------
        pandas.Series
            The 18 parameters and ``volume_fallback``.
        """
        import pandas as pd

        return pd.Series({**self.values(), "volume_fallback": self.volume_fallback})


def _aneurysm_surface(vertices, faces, labels):
    lab = check_labels(labels, len(vertices))
    if not (lab == 1).any():
        raise SynVAInputError("labels hold no aneurysm vertex (label 1)")
    if not (lab == 2).any():
        raise SynVAInputError("labels hold no ostium vertex (label 2)")
    f = np.asarray(faces, np.int64)
    amask = ~(lab[f] == 0).any(axis=1)
    if not amask.any():
        raise SynVAInputError("no aneurysm face (every face touches a vessel vertex)")
    return f[amask]


def _check_vertices(vertices):
    v = np.asarray(vertices, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 3:
        raise SynVAInputError(f"vertices must have shape (n, 3), got {v.shape}")
    if not np.all(np.isfinite(v)):
        raise SynVAInputError("vertices hold NaN or infinite coordinates")
    return v


def morphology_of_open_surface(vertices, faces) -> Morphology:
    """Parameters of an open aneurysm surface whose single boundary loop is the ostium.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
        The aneurysm faces; their boundary (edges used once) must form the ostium loop.

    Returns
    -------
    Morphology
    """
    v = _check_vertices(vertices)
    f = np.asarray(faces, np.int64)
    if f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
        raise SynVAInputError(f"faces must have shape (m > 0, 3), got {f.shape}")
    used = np.unique(f)
    loops = boundary_loops(f)
    if not loops:
        raise SynVAInputError("the aneurysm surface has no boundary: no ostium (label 2) ring to measure")
    ring = loops[0]
    rp = v[ring]
    c, vt = plane_fit(rp)
    n = vt[-1]
    av = v[used]
    if (av.mean(axis=0) - c) @ n < 0:
        n = -n
    # areas and volume
    tri = v[f]
    A_A = float(np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum() / 2.0)
    cnt = edge_use_counts(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]))
    closed = len(loops) == 1 and bool(cnt.max() <= 2 and (cnt == 1).sum() == len(ring))  # a disc: the fan closes it
    rel = tri - c
    V_signed = float(np.einsum("ij,ij->i", rel[:, 0], np.cross(rel[:, 1], rel[:, 2])).sum() / 6.0)
    rnext = np.roll(rp, -1, axis=0)
    A_O1 = float(np.linalg.norm(np.cross(rp - c, rnext - c), axis=1).sum() / 2.0)
    e1 = vt[0]
    e2 = np.cross(n, e1)
    x, y = (rp - c) @ e1, (rp - c) @ e2
    A_O2 = float(abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))) / 2.0)
    try:
        hull = ConvexHull(av)
        A_CH, V_CH = float(hull.area), float(hull.volume)
    except Exception as exc:  # noqa: BLE001 - qhull raises its own error type for flat sets
        raise SynVAInputError(f"aneurysm vertices are degenerate (flat or too few): {exc}") from None
    fallback = not closed
    V_A = V_CH if fallback else abs(V_signed)
    # extents
    D_max = farthest_pair_distance(av, hull.vertices)
    dc = np.linalg.norm(av - c, axis=1)
    H_max = float(dc.max())
    h_axis = (av[int(np.argmax(dc))] - c) / max(H_max, 1e-300)
    H_ortho = float(np.abs((av - c) @ n).max())
    vc = np.vstack([v, c])
    fc = np.ascontiguousarray(np.vstack([f, _fan(ring, len(v))]))
    W_max = max_chord_width(vc, fc, av, c, h_axis)
    W_ortho = max_chord_width(vc, fc, av, c, n)
    N_max = farthest_pair_distance(rp)
    N_avg = float(2.0 * np.linalg.norm(rp - c, axis=1).mean())
    return Morphology(
        A_A=A_A, V_A=V_A, A_O1=A_O1, A_O2=A_O2, D_max=D_max, H_max=H_max, W_max=W_max, H_ortho=H_ortho,
        W_ortho=W_ortho, N_max=N_max, N_avg=N_avg, AR1=H_ortho / N_max, AR2=H_ortho / N_avg, A_CH=A_CH,
        V_CH=V_CH, EI=1.0 - _C * V_CH ** (2 / 3) / A_CH, NSI=1.0 - _C * V_A ** (2 / 3) / (A_CH if fallback else A_A),
        UI=1.0 - V_A / V_CH, ostium_centroid=c, ostium_normal=n, volume_fallback=fallback,
        n_aneurysm_vertices=int(len(used)), n_ring_vertices=int(len(ring)))


def _fan(ring, apex) -> np.ndarray:
    r = np.asarray(ring)
    # boundary loops follow the face orientation; the cap must run the other way to close it
    return np.stack([np.roll(r, -1), r, np.full(len(r), apex)], axis=1)


def compute_morphology(sample_or_vertices, faces=None, labels=None) -> Morphology:
    """The 18 morphological parameters.

    Parameters
    ----------
    sample_or_vertices : SynVASample or (n, 3) float
        A sample, or the vertices of a labeled mesh / of an open aneurysm surface.
    faces : (m, 3) int, optional
        Needed with vertices.
    labels : (n,) int, optional
        0 vessel, 1 aneurysm, 2 ostium. Without labels, ``faces`` is taken to be an open aneurysm
        surface whose boundary is the ostium.

    Returns
    -------
    Morphology

    Examples
    --------
    >>> import synva_lite
    >>> s = synva_lite.generate_sample(seed=0, morphology=False)
    >>> m = synva_lite.compute_morphology(s)
    >>> m.V_A <= m.V_CH
    True
    """
    if all(hasattr(sample_or_vertices, a) for a in ("vertices", "faces", "labels", "has_aneurysm")):
        s = sample_or_vertices  # a SynVASample (read by its arrays: morphology sits below the sample class)
        if not s.has_aneurysm:
            raise SynVAInputError("the sample has no aneurysm (no vertex labeled 1)")
        return morphology_of_open_surface(s.vertices, _aneurysm_surface(s.vertices, s.faces, s.labels))
    if faces is None:
        raise SynVAInputError("faces are required when vertices are given")
    from .geometry.surface import prepare_surface

    # the labels are per given vertex, so duplicates are refused rather than merged
    v, faces, _ = prepare_surface(sample_or_vertices, faces, name="vertices/faces", merge=False, single_piece=False)
    if labels is None:
        return morphology_of_open_surface(v, faces)
    return morphology_of_open_surface(v, _aneurysm_surface(v, faces, labels))


def shape_summary(table) -> dict:
    """The shape statistics the paper states for its P1 dataset (Appendix "Dataset").

    Parameters
    ----------
    table : pandas.DataFrame or sequence of dict
        One row per aneurysm with the 18 parameters (any consistent units).

    Returns
    -------
    dict
        ``n``; ``share_H_max_lt_W_max`` and ``share_H_ortho_lt_W_ortho`` (fractions of rows);
        ``median_N_avg_over_D_max`` and ``median_V_A_over_V_CH``; ``iqr_EI``, ``iqr_NSI``,
        ``iqr_UI`` (interquartile ranges).
    """
    import pandas as pd

    df = pd.DataFrame(table)
    if len(df) == 0:
        raise SynVAInputError("table: no rows")
    missing = [k for k in ("H_max", "W_max", "H_ortho", "W_ortho", "N_avg", "D_max", "V_A", "V_CH", "EI", "NSI", "UI")
               if k not in df.columns]
    if missing:
        raise SynVAInputError(f"table: missing columns {missing}")

    def iqr(c):
        q = df[c].quantile([0.25, 0.75])
        return float(q.iloc[1] - q.iloc[0])

    return {"n": int(len(df)),
            "share_H_max_lt_W_max": float((df.H_max < df.W_max).mean()),
            "share_H_ortho_lt_W_ortho": float((df.H_ortho < df.W_ortho).mean()),
            "median_N_avg_over_D_max": float((df.N_avg / df.D_max).median()),
            "median_V_A_over_V_CH": float((df.V_A / df.V_CH).median()),
            "iqr_EI": iqr("EI"), "iqr_NSI": iqr("NSI"), "iqr_UI": iqr("UI")}


__all__ = ["Morphology", "compute_morphology", "morphology_of_open_surface", "shape_summary", "PARAMETERS"]

