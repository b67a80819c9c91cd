"""Evaluating aneurysm generators on held-out ostia (the paper's A1-vs-A2 table).

Every method gets the ground-truth ostium and vessel of a labeled case and returns an open sac in
the case's coordinates (the normalised units of the sample format: the segment fills [-1, 1]).
A method **succeeds** on a case when its sac stitches onto the ground-truth vessel (KD-tree +
Hungarian matching, :func:`synva_lite.editing.stitch`) into a sample that passes
:meth:`SynVASample.validate`, the sac's rim had to move on average at most a quarter of the ostium
diameter to meet the ring (stitching snaps any rim onto the ring, so a sac elsewhere would
otherwise count), and the stitched surface does not intersect itself. For every success the table reports the absolute differences of the
nine independent morphological parameters (the paper's A_A, A_CH, D_max, H_max, H_ortho, V_A, V_CH,
W_max, W_ortho) against the ground-truth sac, and the Chamfer distance between the two sac surfaces
(mean of the two one-sided mean nearest-neighbour distances of ``n_points`` surface samples each).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..editing.generators import OpenedVessel
from ..errors import SynVAError, SynVAInputError
from .._rng import as_generator

#: the nine independent parameters of the paper's Tables "A1 vs A2", in its row order
SAC_PARAMETERS = ("A_A", "A_CH", "D_max", "H_max", "H_ortho", "V_A", "V_CH", "W_max", "W_ortho")


@dataclass(frozen=True)
class HeldOutCase:
    """The ground truth of one ostium.

    Attributes
    ----------
    vessel_vertices, vessel_faces : arrays
        The vessel part (open at the ostium and at its own ends).
    ring : (k,) int
        Ordered ostium ids into the vessel part.
    normal : (3,) float
        Ostium normal towards the aneurysm.
    sac_vertices, sac_faces : arrays
        The true sac.
    case_id : str
    """

    vessel_vertices: np.ndarray
    vessel_faces: np.ndarray
    ring: np.ndarray
    normal: np.ndarray
    sac_vertices: np.ndarray
    sac_faces: np.ndarray
    case_id: str = ""

    @classmethod
    def from_sample(cls, sample, case_id: str = "") -> "HeldOutCase":
        """The held-out ostium of a labeled sample with an aneurysm (its stored ring and normal)."""
        from ..labeled import split_at_ostium

        ring = np.asarray(sample.ostium.get("ring", []), np.int64)
        if len(ring) < 3:
            raise SynVAInputError("sample: no ostium ring (a healthy sample cannot be a held-out ostium)")
        vv, vf, vring, sv, sf = split_at_ostium(sample.vertices, sample.faces, sample.labels, ring)
        return cls(vv, vf, vring, np.asarray(sample.ostium["normal"], float), sv, sf, case_id)

    def edit_ostium(self, surface=None):
        """The ostium as editing describes it (centroid, normal, contour radius, local radius).

        Parameters
        ----------
        surface : (vertices, faces), optional
            A capped copy of the vessel on which ``vertex`` is the vertex nearest the centroid
            (default: the first ring vertex of the open vessel part).

        Returns
        -------
        EditOstium
        """
        from ..editing import EditOstium, local_vessel_radius

        p = self.vessel_vertices[self.ring]
        c = p.mean(axis=0)
        n = self.normal / np.linalg.norm(self.normal)
        d = p - c
        radius = float(np.linalg.norm(d - np.outer(d @ n, n), axis=1).mean())
        e = np.linalg.norm(self.vessel_vertices[self.vessel_faces[:, 1]] - self.vessel_vertices[self.vessel_faces[:, 0]],
                           axis=1).mean()
        import trimesh

        vid = int(self.ring[0])
        if surface is not None:
            vid = int(np.argmin(np.linalg.norm(np.asarray(surface[0]) - c, axis=1)))
        try:  # the inscribed ball tangent to the ostium plane at its centroid, into the vessel
            m = trimesh.Trimesh(self.vessel_vertices, self.vessel_faces, process=False)
            local = float(local_vessel_radius(m, c, -n, exclude=2 * float(e)))
        except SynVAError:
            local = radius
        return EditOstium(c, n, radius, local, vid, float(e))


def chamfer(a_vertices, a_faces, b_vertices, b_faces, *, n_points: int = 2000, rng=0) -> float:
    """Symmetric Chamfer distance: the mean of the two one-sided mean nearest distances.

    Parameters
    ----------
    a_vertices, a_faces, b_vertices, b_faces : arrays
        The two surfaces.
    n_points : int
        Samples per surface.
    rng : int or numpy.random.Generator

    Returns
    -------
    float
    """
    import trimesh
    from scipy.spatial import cKDTree

    r = as_generator(rng)
    pa = trimesh.sample.sample_surface(trimesh.Trimesh(a_vertices, a_faces, process=False), n_points,
                                       seed=int(r.integers(2**31 - 1)))[0]
    pb = trimesh.sample.sample_surface(trimesh.Trimesh(b_vertices, b_faces, process=False), n_points,
                                       seed=int(r.integers(2**31 - 1)))[0]
    return 0.5 * float(cKDTree(pb).query(pa)[0].mean() + cKDTree(pa).query(pb)[0].mean())


def sac_parameters(vertices, faces) -> dict:
    """The nine independent parameters of an open sac.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
        Open at the ostium (one boundary loop).

    Returns
    -------
    dict
        :data:`SAC_PARAMETERS` to values.
    """
    from ..morphology import morphology_of_open_surface

    m = morphology_of_open_surface(vertices, faces).values()
    return {k: m[k] for k in SAC_PARAMETERS}


def stitched_sample(case: HeldOutCase, sac_vertices, sac_faces, generator: str, *, info: dict | None = None):
    """The sac stitched onto the case's vessel.

    Parameters
    ----------
    case : HeldOutCase
    sac_vertices, sac_faces : arrays
    generator : str
        Recorded as the sample's generator.
    info : dict, optional
        Receives the stitching's ``snap`` distances.

    Returns
    -------
    SynVASample
        Validated or not: the caller reads ``validate()``.
    """
    from ..editing import stitch
    from ..geometry.topology import boundary_loops
    from ..sample import SynVASample

    st = stitch(case.vessel_vertices, case.vessel_faces, case.ring, sac_vertices, sac_faces)
    if info is not None:
        info["snap"] = st["snap"]
    openings = len(boundary_loops(case.vessel_faces)) - 1
    return SynVASample.from_labeled_mesh(st["vertices"], st["faces"], st["labels"], generator=generator,
                                         ring=st["ring"], expected_openings=openings, morphology=False)


def evaluate_case(case: HeldOutCase, method, *, name: str = "method", rng=0, n_points: int = 2000) -> dict:
    """One row: ``method(case, rng) -> (vertices, faces)`` run, stitched, validated and measured
    (a method may return ``(vertices, faces, sample)`` with the sample it made itself).

    A method that raises a :class:`SynVAError` (or whose sac does not stitch into a valid sample)
    fails on the case; the row keeps the reason.

    Parameters
    ----------
    case : HeldOutCase
    method : callable
    name : str
        The row's method name.
    rng : int or numpy.random.Generator
    n_points : int
        Chamfer samples per surface.

    Returns
    -------
    dict
        ``method``, ``case``, ``success``, ``error``, the nine differences, ``chamfer``,
        ``snap_mean`` and ``seconds``.
    """
    row = {"method": name, "case": case.case_id, "success": False, "error": ""}
    t0 = time.perf_counter()
    try:
        from scipy.spatial.distance import pdist

        from ..geometry.surface import self_intersections

        out = method(case, rng)
        sv, sf = out[0], out[1]
        if len(out) > 2:  # the method made its own sample (P1 opens the vessel where its sac enters)
            sample = out[2]
        else:
            info: dict = {}
            sample = stitched_sample(case, sv, sf, name, info=info)
            n_max = float(pdist(case.vessel_vertices[case.ring]).max())
            row["snap_mean"] = info["snap"]["mean"] / n_max
        rep = sample.validate()
        if not rep["ok"]:
            raise SynVAError("; ".join(rep["problems"]))
        if row.get("snap_mean", 0.0) > 0.25:
            raise SynVAError(f"the sac's rim lies {row['snap_mean']:.2f} ostium diameters from the ring (> 0.25)")
        k = self_intersections(sample.vertices, sample.faces)
        if k:
            raise SynVAError(f"the stitched surface intersects itself ({k} face pairs)")
        gen = sac_parameters(sv, sf)
        gt = sac_parameters(case.sac_vertices, case.sac_faces)
        row.update({f"d_{k}": abs(gen[k] - gt[k]) for k in SAC_PARAMETERS})
        row["chamfer"] = chamfer(sv, sf, case.sac_vertices, case.sac_faces, n_points=n_points, rng=rng)
        row["success"] = True
    except (SynVAError, ValueError, np.linalg.LinAlgError) as exc:
        row["error"] = f"{type(exc).__name__}: {exc}"[:200]
    row["seconds"] = round(time.perf_counter() - t0, 3)
    return row


def summarise(rows, *, subset=None):
    """Mean and standard deviation per method of the differences and Chamfer distance over its
    successes (or over ``subset``, a set of case ids, e.g. where every method succeeded), and the
    success rate over all its cases.

    Parameters
    ----------
    rows : list of dict
        From :func:`evaluate_case`.
    subset : set of str, optional

    Returns
    -------
    pandas.DataFrame
        Indexed by method.
    """
    import pandas as pd

    df = pd.DataFrame(rows)
    out = {}
    for m, g in df.groupby("method", sort=False):
        ok = g[g.success] if subset is None else g[g.success & g.case.isin(subset)]
        r = {"cases": int(len(g)), "success_rate": float(g.success.mean()), "n": int(len(ok))}
        for k in [f"d_{p}" for p in SAC_PARAMETERS] + ["chamfer"]:
            r[k + "_mean"] = float(ok[k].mean()) if len(ok) else float("nan")
            r[k + "_std"] = float(ok[k].std(ddof=0)) if len(ok) else float("nan")
        out[m] = r
    return pd.DataFrame(out).T


def common_successes(rows, methods) -> set:
    """Case ids on which every one of ``methods`` succeeded.

    Parameters
    ----------
    rows : list of dict
    methods : sequence of str

    Returns
    -------
    set of str
    """
    sets = [{r["case"] for r in rows if r["method"] == m and r["success"]} for m in methods]
    return set.intersection(*sets) if sets else set()


# ---- the methods ------------------------------------------------------------------------------

def a2_method(generator, *, sample: bool = False):
    """SynVA-A2 on a held-out case: its pre-processing with the true vessel and ring.

    Parameters
    ----------
    generator : A2Generator
    sample : bool
        Nucleus sampling instead of argmax.

    Returns
    -------
    callable
        ``method(case, rng) -> (vertices, faces)``.
    """
    from ..a2.data import case_from_parts

    def run(case: HeldOutCase, rng):
        c = case_from_parts(case.vessel_vertices, case.vessel_faces, case.ring, case.normal,
                            params=generator.params, rng=rng)
        sv, sf, _ = generator.generate(c, rng=rng, sample=sample)
        return c.frame.from_frame(sv), sf

    return run


def a1_method(generator, *, morphology: bool = True):
    """SynVA-A1 on a held-out case; with ``morphology`` conditioned on the true sac's descriptors
    (the paper's paired evaluation), otherwise on a training case's drawn at random.

    Parameters
    ----------
    generator : A1Generator
    morphology : bool

    Returns
    -------
    callable
        ``method(case, rng) -> (vertices, faces)``.
    """

    def run(case: HeldOutCase, rng):
        m = sac_parameters(case.sac_vertices, case.sac_faces) if morphology else None
        vessel = OpenedVessel(case.vessel_vertices, case.vessel_faces, case.ring) if generator.needs_vessel else None
        return generator(case.edit_ostium(), rng, morphology=m, vessel=vessel)

    return run


def p1_method(params=None):
    """The SynVA-P1 sac generator at the true ostium (the vessel's opening capped first).

    P1 sizes its own neck and opens the vessel where its sac enters it, so its sample is judged as
    made (the third returned item), not re-stitched onto the true ring.

    Parameters
    ----------
    params : AneurysmParams, optional

    Returns
    -------
    callable
        ``method(case, rng) -> (vertices, faces, sample)``.
    """
    import trimesh

    from ..editing import add_aneurysm
    from ..geometry.caps import cap_loop
    from ..labeled import extract_submesh, submeshes

    def run(case: HeldOutCase, rng):
        v, f, ring = case.vessel_vertices, case.vessel_faces, case.ring
        p = v[ring]
        extra, cap = cap_loop(v, ring, p.mean(axis=0), case.normal)
        m = trimesh.Trimesh(np.vstack([v, extra]) if len(extra) else v, np.vstack([f, cap]), process=False)
        trimesh.repair.fix_winding(m)  # the cap wound like the vessel around it
        vc, fc = np.asarray(m.vertices), np.asarray(m.faces)
        s = add_aneurysm((vc, fc), case.edit_ostium((vc, fc)), "p1", rng, params=params, morphology=False)
        sv, sf, _ = extract_submesh(s.vertices, s.faces, submeshes(s.faces, s.labels)[1])
        return s.to_physical(sv), sf, s

    return run


__all__ = ["SAC_PARAMETERS", "HeldOutCase", "chamfer", "sac_parameters", "stitched_sample", "evaluate_case",
           "summarise", "common_successes", "a1_method", "a2_method", "p1_method"]
