"""SynVA-A2 data pre-processing (paper, Appendix "SynVA-A2", "Data Pre-processing").

A case is one ostium on one vessel: the aneurysm sac (the target), the ostium prefix mesh (vessel
faces with at least one ostium vertex, force-fed before the sac), and a point cloud with normals of
the vessel cropped around the ostium (the condition), all in the **A2 frame**: ostium centroid at
the origin, ostium normal along +z, isotropic scale so that the ostium's largest diameter N_max is
0.25, then shifted by -0.3 along z. The sac and the prefix must lie in the generation cube
``[-0.5, 0.5]^3`` (radially within 0.5, so that every z-rotation of the augmentation stays inside),
the cloud is cropped to ``[-1, 1]^3``.

Sacs under ``min_faces`` faces are dropped (the paper: 80); larger ones are simplified by quadric
edge collapse (pymeshlab) to at most ``max_faces`` with the boundary, the ostium, kept (the paper:
1600, the MeshAnything limit; the CPU scale here uses 160, see :class:`A2Params`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import SynVAInputError
from ..geometry.topology import boundary_loops
from ..labeled import extract_submesh, split_at_ostium
from . import tokenizer as T
from .._rng import as_generator


@dataclass(frozen=True)
class OstiumFrame:
    """The A2 frame: ``x_frame = ((x - centroid) @ rotation.T) * scale + (0, 0, z_shift)``.

    Attributes
    ----------
    centroid : (3,) float
        The ring's centroid.
    rotation : (3, 3) float
        Takes the ostium normal to +z.
    scale : float
        Makes N_max (the farthest ring pair) ``n_max``.
    z_shift : float
    """

    centroid: np.ndarray
    rotation: np.ndarray
    scale: float
    z_shift: float

    @classmethod
    def from_ring(cls, ring_points, normal, *, n_max: float = 0.25, z_shift: float = -0.3) -> "OstiumFrame":
        """The frame of an ostium ring (ordered points) and its normal towards the aneurysm."""
        from scipy.spatial.distance import pdist

        from ..geometry.caps import rotation_to_z

        p = np.asarray(ring_points, float)
        if p.ndim != 2 or p.shape[1] != 3 or len(p) < 3:
            raise SynVAInputError(f"ring_points must be (k >= 3, 3), got shape {p.shape}")
        nrm = np.asarray(normal, float)
        if nrm.shape != (3,) or not np.isfinite(nrm).all() or np.linalg.norm(nrm) == 0:
            raise SynVAInputError(f"normal must be a finite non-zero 3-vector, got {normal!r}")
        d = float(pdist(p).max())
        if d <= 0:
            raise SynVAInputError("ring_points: the ostium has zero diameter")
        return cls(p.mean(axis=0), rotation_to_z(nrm), n_max / d, z_shift)

    def to_frame(self, x) -> np.ndarray:
        """Points of the vessel's coordinates in the A2 frame.

        Parameters
        ----------
        x : (..., 3) float

        Returns
        -------
        (..., 3) float
        """
        y = (np.asarray(x, float) - self.centroid) @ self.rotation.T * self.scale
        y[..., 2] += self.z_shift
        return y

    def from_frame(self, y) -> np.ndarray:
        """Points of the A2 frame back in the vessel's coordinates.

        Parameters
        ----------
        y : (..., 3) float

        Returns
        -------
        (..., 3) float
        """
        y = np.array(y, float)
        y[..., 2] -= self.z_shift
        return (y / self.scale) @ self.rotation + self.centroid

    def to_dict(self) -> dict:
        """The frame as plain numbers.

        Returns
        -------
        dict
            ``centroid``, ``rotation``, ``scale``, ``z_shift``.
        """
        return {"centroid": self.centroid.tolist(), "rotation": self.rotation.tolist(), "scale": self.scale,
                "z_shift": self.z_shift}


@dataclass(frozen=True)
class A2Case:
    """One pre-processed ostium (everything in the A2 frame).

    Attributes
    ----------
    sac_vertices, sac_faces : arrays
        The target sac (open at the ostium), simplified.
    prefix_vertices, prefix_faces : arrays
        The ostium prefix mesh.
    ring : (k,) int
        The ostium ring as ids into ``prefix_vertices``.
    cloud, cloud_normals : (n, 3) float
        The cropped vessel's surface samples.
    frame : OstiumFrame
    case_id : str
    """

    sac_vertices: np.ndarray
    sac_faces: np.ndarray
    prefix_vertices: np.ndarray
    prefix_faces: np.ndarray
    ring: np.ndarray
    cloud: np.ndarray
    cloud_normals: np.ndarray
    frame: OstiumFrame
    case_id: str = ""


def simplify_keep_boundary(vertices, faces, target_faces: int):
    """Quadric edge collapse to at most ``target_faces`` faces with the boundary vertices kept in place.

    pymeshlab's ``preserveboundary`` keeps boundary vertices fixed; topology and normals are
    preserved (``preservetopology``, ``preservenormal``), as the paper asks.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    target_faces : int

    Returns
    -------
    vertices, faces
        The simplified mesh (unchanged when it already has at most ``target_faces``). Where the
        boundary leaves no room (a disk bounded by ``k`` vertices needs ``k - 2`` faces), the fewest
        faces the collapse reached, a few over the target.
    """
    import pymeshlab

    v = np.asarray(vertices, float)
    f = np.asarray(faces, np.int32)
    if len(f) <= target_faces:
        return v.copy(), f.astype(np.int64)
    best = None
    for target in range(int(target_faces), max(0, int(target_faces) - 8), -2):
        # the collapse can stop a few faces above its target where the fixed boundary and the kept
        # topology block the last collapses: ask for a little less, at most four times
        ms = pymeshlab.MeshSet()
        ms.add_mesh(pymeshlab.Mesh(vertex_matrix=v, face_matrix=f))
        ms.apply_filter("meshing_decimation_quadric_edge_collapse", targetfacenum=target,
                        preserveboundary=True, boundaryweight=10.0, preservenormal=True, preservetopology=True,
                        optimalplacement=True, planarquadric=True, autoclean=True)
        m = ms.current_mesh()
        got = (np.asarray(m.vertex_matrix(), float), np.asarray(m.face_matrix(), np.int64))
        if best is None or len(got[1]) < len(best[1]):
            best = got
        if len(best[1]) <= target_faces:
            break
    return best


def crop_cloud(vertices, faces, n_points: int, rng, *, half: float = 1.0):
    """Surface samples (with face normals) of the faces wholly inside ``[-half, half]^3``.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    n_points : int
    rng : int or numpy.random.Generator
    half : float

    Returns
    -------
    points, normals : (n_points, 3) float
    """
    import trimesh

    v = np.asarray(vertices, float)
    f = np.asarray(faces, np.int64)
    keep = (np.abs(v[f]) <= half).all(axis=(1, 2))
    if not keep.any():
        raise SynVAInputError("no vessel face lies inside the conditioning box")
    m = trimesh.Trimesh(v, f[keep], process=False)
    seed = int(as_generator(rng).integers(2**31 - 1))
    pts, fid = trimesh.sample.sample_surface(m, n_points, seed=seed)
    return np.asarray(pts, float), np.asarray(m.face_normals[fid], float)


#: the ostium prefixes :func:`prefix_mesh` knows
PREFIXES = ("ostium_faces", "ring_edges")


def prefix_mesh(vertices, faces, ring, kind: str = "ostium_faces"):
    """The ostium prefix: the vessel faces holding at least one ring vertex (the paper's), or only those
    holding a ring edge.

    ``"ring_edges"`` keeps one vessel face per ring edge (about a third as many faces for a P1
    ring): every ring vertex and edge is still in it, so it fixes the ring the sac must close on
    with a shorter sequence.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    ring : (k,) int
        Ordered ring vertex ids.
    kind : {"ostium_faces", "ring_edges"}

    Returns
    -------
    vertices, faces
        The prefix mesh.
    ring_ids : (k,) int
        The ring as ids into the prefix's vertices.
    """
    if kind not in PREFIXES:
        raise SynVAInputError(f"kind must be one of {PREFIXES}, got {kind!r}")
    f = np.asarray(faces, np.int64)
    ring = np.asarray(ring, np.int64)
    on = np.zeros(len(vertices), bool)
    on[ring] = True
    if kind == "ostium_faces":
        keep = on[f].any(axis=1)
    else:
        edges = {frozenset((int(a), int(b))) for a, b in zip(ring, np.roll(ring, -1))}
        keep = np.array([any(frozenset((int(t[i]), int(t[(i + 1) % 3]))) in edges for i in range(3)) for t in f])
        missing = len(edges) - int(keep.sum())
        if missing > 0:
            raise SynVAInputError(f"ring: {missing} of its {len(edges)} edges are not vessel edges")
    pv, pf, ids = extract_submesh(vertices, f, keep)
    remap = {int(g): i for i, g in enumerate(ids)}
    return pv, pf, np.array([remap[int(r)] for r in ring], np.int64)


def _inside(points, half: float, *, radial: bool) -> bool:
    p = np.asarray(points)
    if radial:
        return bool(np.hypot(p[:, 0], p[:, 1]).max() <= half and np.abs(p[:, 2]).max() <= half)
    return bool(np.abs(p).max() <= half)


def case_from_parts(vessel_vertices, vessel_faces, ring, normal, sac_vertices=None, sac_faces=None, *,
                    params=None, rng=0, case_id: str = "") -> A2Case:
    """Pre-process one ostium given the vessel side and (for training) the sac, in any units.

    Parameters
    ----------
    vessel_vertices, vessel_faces : arrays
        The vessel without the aneurysm (the vessel part of a labeled sample, or an opened vessel).
    ring : (k,) int
        Ordered ostium vertex ids into ``vessel_vertices``.
    normal : (3,) float
        Ostium normal towards the aneurysm.
    sac_vertices, sac_faces : arrays, optional
        The aneurysm sac (its boundary is the ring); None at inference.
    params : A2Params, optional
    rng : int or numpy.random.Generator
        Seeds the point sampling.
    case_id : str

    Returns
    -------
    A2Case

    Raises
    ------
    SynVAInputError
        With the reason when the case does not meet the paper's checks (sac too small, outside the
        generation cube, ...).
    """
    from .model import A2Params

    p = params or A2Params()
    vv = np.asarray(vessel_vertices, float)
    vf = np.asarray(vessel_faces, np.int64)
    ring = np.asarray(ring, np.int64)
    frame = OstiumFrame.from_ring(vv[ring], normal, n_max=p.n_max, z_shift=p.z_shift)
    fv = frame.to_frame(vv)
    pv, pf, pring = prefix_mesh(fv, vf, ring, p.prefix)
    if not _inside(pv, 0.5, radial=True):
        raise SynVAInputError("the ostium prefix leaves the generation cube [-0.5, 0.5]")
    cloud, normals = crop_cloud(fv, vf, p.n_points, rng)
    sv = np.zeros((0, 3))
    sf = np.zeros((0, 3), np.int64)
    if sac_vertices is not None:
        sf0 = np.asarray(sac_faces, np.int64)
        if len(sf0) < p.min_faces:
            raise SynVAInputError(f"the sac has {len(sf0)} faces (< min_faces {p.min_faces})")
        sv, sf = simplify_keep_boundary(frame.to_frame(sac_vertices), sf0, p.max_faces)
        if not _inside(sv, 0.5, radial=True):
            raise SynVAInputError("the sac leaves the generation cube [-0.5, 0.5] (radially or along z)")
    return A2Case(sv, sf, pv, pf, pring, cloud, normals, frame, case_id)


def case_from_labeled(vertices, faces, labels, *, ring=None, normal=None, params=None, rng=0,
                      case_id: str = "") -> A2Case:
    """:func:`case_from_parts` of a labeled mesh (0 vessel, 1 aneurysm, 2 ostium).

    ``ring`` (ordered ostium ids) and ``normal`` default to :func:`~synva_lite.labeled.ostium_ring` and
    :func:`~synva_lite.labeled.ostium_frame` of the labels.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    labels : (n,) int
    ring : (k,) int, optional
    normal : (3,) float, optional
    params : A2Params, optional
    rng : int or numpy.random.Generator
    case_id : str

    Returns
    -------
    A2Case
    """
    from ..labeled import ostium_frame, ostium_ring

    v = np.asarray(vertices, float)
    f = np.asarray(faces, np.int64)
    lab = np.asarray(labels)
    if ring is None:
        ring, problems = ostium_ring(f, lab)
        if ring is None:
            raise SynVAInputError("no usable ostium ring: " + "; ".join(problems))
    ring = np.asarray(ring, np.int64)
    if len(ring) < 3:
        raise SynVAInputError("the ostium ring has fewer than 3 vertices (healthy sample?)")
    if normal is None:
        normal = ostium_frame(v, lab, ring)[1]
    vv, vf, vring, sv, sf = split_at_ostium(v, f, lab, ring)
    loops = boundary_loops(sf)
    if len(loops) != 1:
        raise SynVAInputError(f"the sac has {len(loops)} boundary loops (expected 1, the ostium)")
    return case_from_parts(vv, vf, vring, np.asarray(normal, float), sv, sf, params=params, rng=rng,
                           case_id=case_id)


def case_from_sample(sample, *, params=None, rng=0, case_id: str = "") -> A2Case:
    """:func:`case_from_labeled` of a :class:`~synva_lite.sample.SynVASample` with an aneurysm.

    Parameters
    ----------
    sample : SynVASample
        Its stored ring and normal are used.
    params : A2Params, optional
    rng : int or numpy.random.Generator
    case_id : str

    Returns
    -------
    A2Case
    """
    ring = sample.ostium.get("ring", [])
    if len(ring) < 3:
        raise SynVAInputError("the sample has no ostium ring (healthy, or the ring failed validation)")
    return case_from_labeled(sample.vertices, sample.faces, sample.labels, ring=ring, normal=sample.ostium["normal"],
                             params=params, rng=rng, case_id=case_id)


def sequence(case: A2Case, resolution: int = 256):
    """``(tokens, n_prefix)``: BOS, the prefix's AMT tokens, a separator, the sac's tokens, EOS.

    Parameters
    ----------
    case : A2Case
    resolution : int

    Returns
    -------
    tokens : (t,) int64
    n_prefix : int
        BOS, the prefix and its separator: the tokens that are force-fed and not learned (the loss
        starts at the sac's first token).
    """
    pre = T.tokenize(case.prefix_vertices, case.prefix_faces, resolution).tokens
    sac = T.tokenize(case.sac_vertices, case.sac_faces, resolution).tokens if len(case.sac_faces) else np.zeros(0, int)
    head = np.concatenate([[T.BOS], pre, [T.separator(resolution)]])
    return np.concatenate([head, sac, [T.EOS]]).astype(np.int64), len(head)


__all__ = ["OstiumFrame", "A2Case", "simplify_keep_boundary", "crop_cloud", "PREFIXES", "prefix_mesh", "case_from_parts",
           "case_from_labeled", "case_from_sample", "sequence"]
