"""The standardised SynVA sample and its folder format (DESIGN.md section 3).

One folder per sample, readable without synva_lite (PLY, NumPy, JSON; no pickles):

==========================  =====================================================================
``mesh.ply``                vertices, faces, vertex normals (normalised coordinates in [-1, 1])
``labels.npy``              int8 per vertex: 0 vessel, 1 aneurysm, 2 ostium
``pointcloud.ply``          vertices with normals, labels as colour and as the scalar ``label``
``vessel.ply``              vessel sub-mesh (+ ``vessel_labels.npy``: 0 and 2)
``aneurysm.ply``            aneurysm sub-mesh (+ ``aneurysm_labels.npy``: 1 and 2); the two
                            sub-meshes share the ostium vertices
``ostium.json``             centroid, normal (towards the aneurysm), ordered ring vertex ids
``centerlines.npz``         ``points_<i>`` (n, 3) and ``radii`` per branch (normalised units)
``morphology.json``         the morphological parameters (normalised and physical units)
``meta.json``               version, seed, parameters, normalisation transform, attempts, timings,
                            validation report
==========================  =====================================================================

Physical coordinates are ``x_phys = x * scale + center`` with ``scale`` and ``center`` from
``meta.json["normalization"]``.
"""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh

from .errors import SynVAFormatError, SynVAInputError
from .geometry.meshing import as_mesh
from .geometry.topology import boundary_loops, check_labels
from .io import json_bytes, npy_bytes, ply_bytes, ply_xyz, read_ply
from .labeled import extract_submesh, normalize, ostium_frame, ostium_ring, submeshes
from .output import check_output_dir, mkdtemp, replace_dir
from .palette import label_rgb

FILES = ("mesh.ply", "labels.npy", "pointcloud.ply", "vessel.ply", "vessel_labels.npy", "aneurysm.ply",
         "aneurysm_labels.npy", "ostium.json", "centerlines.npz", "morphology.json", "meta.json")


#: The metadata contract: keys every sample's ``meta`` holds, whoever wrote it (checked by
#: :meth:`SynVASample.validate`), with their meaning. Writers add their own keys beside these
#: (P1: ``seed``, ``params``, ``strategy``, ``bleb``, ``attempts``, draws, ``timings_seconds``;
#: editing: ``edit``; converters: ``dataset``, ``case_id``, ``source``).
META_KEYS = {
    "synva_lite_version": "the version that wrote the sample",
    "generator": "what made it: 'SynVA-P1', 'edit/p1', 'edit/callable', 'real/<dataset>', ...",
    "normalization": "{'center': (3,), 'scale': float}: x_physical = x * scale + center",
    "expected_openings": "the number of boundary loops the mesh must have (3 for P1, the vessel's own for others)",
}


@dataclass
class SynVASample:
    """A labeled vessel (optionally with an aneurysm) in normalised coordinates.

    Attributes
    ----------
    vertices : (n, 3) float
        In [-1, 1].
    faces : (m, 3) int
    labels : (n,) int8
        0 vessel, 1 aneurysm, 2 ostium.
    ostium : dict
        ``centroid`` (3,), ``normal`` (3,) towards the aneurysm, ``ring`` ordered vertex ids; empty
        for a healthy sample.
    centerlines : list of (k, 3) float
        Branch centerlines (normalised).
    radii : (b,) float
        Branch radii (normalised).
    morphology : dict
        Morphological parameters (empty until computed).
    meta : dict
        Seed, parameters, ``normalization`` (center, scale), attempts, timings, strategy, bleb ...
        Timings live under ``meta["timings_seconds"]``: the only field that differs between two
        runs of the same seed.
    parts : dict
        Intermediate parts (only with ``generate_sample(..., keep_parts=True)``; never saved).
    """

    vertices: np.ndarray
    faces: np.ndarray
    labels: np.ndarray
    ostium: dict = field(default_factory=dict)
    centerlines: list = field(default_factory=list)
    radii: np.ndarray = field(default_factory=lambda: np.zeros(0))
    morphology: dict = field(default_factory=dict)
    meta: dict = field(default_factory=dict)
    parts: dict = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self):
        self.vertices = np.asarray(self.vertices, dtype=np.float64)
        self.faces = np.asarray(self.faces, dtype=np.int64)
        self.labels = check_labels(self.labels, len(self.vertices))
        self.radii = np.asarray(self.radii, dtype=np.float64)

    # ---- views -------------------------------------------------------------------------------
    @classmethod
    def from_labeled_mesh(cls, vertices, faces, labels, *, generator: str, meta: dict | None = None,
                          ring=None, ostium: dict | None = None, centerlines=(), radii=(),
                          expected_openings: int | None = None, morphology: bool = True,
                          normalized: tuple | None = None, frame: str = "ring") -> "SynVASample":
        """The one way every writer (P1, editing, the converters) builds a sample.

        Normalises the coordinates, finds the ostium ring and frame, fills the metadata contract
        (:data:`META_KEYS`), computes the morphology and stores the validation report.

        Parameters
        ----------
        vertices : (n, 3) float
            Physical coordinates (or already normalised ones, see ``normalized``).
        faces : (m, 3) int
        labels : (n,) int
            0 vessel, 1 aneurysm, 2 ostium.
        generator : str
            ``meta["generator"]``.
        meta : dict, optional
            The writer's own keys.
        ring : (k,) int, optional
            The ordered ostium ring; found from the labels when omitted.
        ostium : dict, optional
            Extra keys for ``ostium.json`` (the P1 strategy's initial point, ...).
        centerlines : sequence of (k, 3) float, radii : (b,) float
            In physical units; normalised here.
        expected_openings : int, optional
            Defaults to the boundary loops the mesh has.
        morphology : bool
            Compute the 18 parameters (aneurysm samples only).
        normalized : (center, scale), optional
            ``vertices`` are already normalised with this transform.
        frame : {"ring", "labels"}
            The ostium frame from the ring vertices, or from every label-2 vertex (P1's choice, the
            paper's "centre of mass of the ostium vertices"; the two differ when a few ostium
            vertices lie off the ring).

        Returns
        -------
        SynVASample

        Raises
        ------
        SynVAInputError
            Non-finite coordinates, or an aneurysm without a single closed ostium ring.
        """
        v = np.asarray(vertices, float)
        f = np.asarray(faces, np.int64)
        if frame not in ("ring", "labels"):
            raise SynVAInputError(f"frame must be 'ring' or 'labels', got {frame!r}")
        if not np.all(np.isfinite(v)):
            raise SynVAInputError("vertices: non-finite coordinates")
        lab = check_labels(labels, len(v))
        if normalized is None:
            vn, center, scale = normalize(v)
        else:
            vn, (center, scale) = v, (np.asarray(normalized[0], float), float(normalized[1]))
        healthy = not (lab >= 1).any()
        if expected_openings is None:
            expected_openings = len(boundary_loops(f))
        from .version import __version__

        full_meta = {**(meta or {}), "synva_lite_version": __version__, "generator": generator,
                     "normalization": {"center": center.tolist(), "scale": scale,
                                       "note": "x_physical = x * scale + center"},
                     "expected_openings": int(expected_openings)}
        ost: dict = {}
        if not healthy:
            if ring is None:
                ring, problems = ostium_ring(f, lab)
                if ring is None:
                    raise SynVAInputError("labels: no ostium ring: " + "; ".join(problems))
            c, nrm = ostium_frame(vn, lab, ring if frame == "ring" else None)
            ost = {"centroid": c.tolist(), "normal": nrm.tolist(), "ring": [int(i) for i in ring], **(ostium or {})}
        s = cls(vertices=vn, faces=f, labels=lab, ostium=ost,
                centerlines=[(np.asarray(p, float) - center) / scale for p in centerlines],
                radii=np.asarray(radii, float) / scale, meta=full_meta)
        if morphology and not healthy:
            from .morphology import compute_morphology

            s.morphology = compute_morphology(s).to_dict(scale=scale)
        s.meta["validation"] = s.validate()
        return s

    @property
    def mesh(self) -> trimesh.Trimesh:
        return as_mesh(self.vertices, self.faces)

    @property
    def normals(self) -> np.ndarray:
        return np.asarray(self.mesh.vertex_normals)

    @property
    def has_aneurysm(self) -> bool:
        return bool((self.labels == 1).any())

    def __repr__(self) -> str:  # a summary: print(sample) should not dump the arrays
        counts = np.bincount(np.asarray(self.labels, np.int64), minlength=3)[:3]
        seed, strategy = self.meta.get("seed"), self.meta.get("strategy")
        return (f"SynVASample({len(self.vertices)} vertices, {len(self.faces)} faces, labels vessel/aneurysm/ostium "
                f"{counts[0]}/{counts[1]}/{counts[2]}, generator={self.meta.get('generator')!r}"
                + (f", seed={seed}" if seed is not None else "") + (f", strategy={strategy!r}" if strategy else "") + ")")

    def point_cloud(self, label=None):
        """Vertices and normals of the whole sample or of one class.

        Parameters
        ----------
        label : int or None
            0, 1 or 2 for one class; None for every vertex.

        Returns
        -------
        points, normals : (k, 3) float
        """
        m = np.ones(len(self.labels), bool) if label is None else self.labels == label
        return self.vertices[m], self.normals[m]

    def submesh(self, part: str):
        """One part of the sample (see :func:`~synva_lite.labeled.submeshes`).

        Parameters
        ----------
        part : {"vessel", "aneurysm"}

        Returns
        -------
        vertices : (k, 3) float
        faces : (j, 3) int
        labels : (k,) int8
        original_ids : (k,) int
            Vertex ids in the whole sample.
        """
        vmask, amask = submeshes(self.faces, self.labels)
        if part not in ("vessel", "aneurysm"):
            raise SynVAInputError(f"part must be 'vessel' or 'aneurysm', got {part!r}")
        v, f, ids = extract_submesh(self.vertices, self.faces, vmask if part == "vessel" else amask)
        return v, f, self.labels[ids], ids

    def to_physical(self, points) -> np.ndarray:
        """Normalised coordinates to physical units (the generator's millimetre-like units).

        Parameters
        ----------
        points : (..., 3) float
            Points in the sample's normalised frame.

        Returns
        -------
        (..., 3) float
        """
        n = self.meta.get("normalization", {"center": [0, 0, 0], "scale": 1.0})
        return np.asarray(points) * float(n["scale"]) + np.asarray(n["center"])

    # ---- checks ------------------------------------------------------------------------------
    def validate(self) -> dict:
        """Check the sample against the format's invariants.

        Returns
        -------
        dict
            ``ok`` (bool), ``problems`` (list of str) and the individual checks: finiteness, the
            unit box, boundary loops against ``meta["expected_openings"]``, the ostium ring,
            ``label_counts`` and the metadata contract (:data:`META_KEYS`).
        """
        rep: dict = {}
        problems = []
        rep["finite"] = bool(np.all(np.isfinite(self.vertices)))
        if not rep["finite"]:
            problems.append("non-finite coordinates")
        rep["in_unit_box"] = bool(np.all(np.abs(self.vertices) <= 1.0 + 1e-9))
        if not rep["in_unit_box"]:
            problems.append("coordinates outside [-1, 1]")
        missing = [k for k in META_KEYS if k not in self.meta]
        if missing:
            problems.append(f"meta lacks {missing} (see synva_lite.sample.META_KEYS)")
        rep["label_counts"] = {str(k): int((self.labels == k).sum()) for k in (0, 1, 2)}
        try:
            loops = boundary_loops(self.faces)
            rep["boundary_loops"] = len(loops)
        except SynVAInputError as exc:
            rep["boundary_loops"] = -1
            problems.append(str(exc))
        expected_loops = self.meta.get("expected_openings", 3)
        if rep["boundary_loops"] != expected_loops:
            problems.append(f"{rep['boundary_loops']} boundary loops (expected {expected_loops})")
        rep["watertight_before_cuts"] = self.meta.get("watertight_before_cuts")
        if rep["watertight_before_cuts"] is False:
            problems.append("the closed mesh was not watertight before the openings were cut")
        if self.has_aneurysm:
            lf = self.labels[self.faces]
            rep["faces_touching_0_and_1"] = int(((lf == 0).any(axis=1) & (lf == 1).any(axis=1)).sum())
            if rep["faces_touching_0_and_1"]:
                problems.append(f"{rep['faces_touching_0_and_1']} faces touch both vessel and aneurysm")
            ring, ring_problems = ostium_ring(self.faces, self.labels)
            rep["ostium_ring_vertices"] = 0 if ring is None else int(len(ring))
            problems += ring_problems
            for k in (1, 2):
                if rep["label_counts"][str(k)] == 0:
                    problems.append(f"no vertex labeled {k}")
        elif rep["label_counts"]["1"] or rep["label_counts"]["2"]:
            problems.append("healthy sample with aneurysm/ostium labels")
        rep["ok"] = not problems
        rep["problems"] = problems
        return rep

    # ---- disk --------------------------------------------------------------------------------
    def file_bytes(self) -> dict:
        """The bytes of every file of the folder format (deterministic for the same sample).

        Returns
        -------
        dict
            File name (:data:`FILES`) to its bytes.
        """
        normals = self.normals
        vmask, amask = submeshes(self.faces, self.labels)
        vv, vf, vids = extract_submesh(self.vertices, self.faces, vmask)
        av, af, aids = extract_submesh(self.vertices, self.faces, amask)
        cl = {f"points_{i}": np.asarray(p, dtype=np.float64) for i, p in enumerate(self.centerlines)}
        import io

        buf = io.BytesIO()
        np.savez(buf, radii=self.radii, **cl)
        out = {
            "mesh.ply": ply_bytes(self.vertices, self.faces, normals=normals),
            "labels.npy": npy_bytes(self.labels.astype(np.int8)),
            "pointcloud.ply": ply_bytes(self.vertices, None, normals=normals, colors=label_rgb(self.labels),
                                        scalars={"label": self.labels.astype(np.int32)}),
            "vessel.ply": ply_bytes(vv, vf, normals=normals[vids]),
            "vessel_labels.npy": npy_bytes(self.labels[vids].astype(np.int8)),
            "aneurysm.ply": ply_bytes(av, af, normals=normals[aids]),
            "aneurysm_labels.npy": npy_bytes(self.labels[aids].astype(np.int8)),
            "ostium.json": json_bytes(self.ostium),
            "centerlines.npz": buf.getvalue(),
            "morphology.json": json_bytes(self.morphology),
            "meta.json": json_bytes(self.meta),
        }
        return out

    def save(self, path, *, overwrite: bool = True) -> Path:
        """Write the folder atomically: into a temporary sibling folder, then renamed into place.

        The output rule (:mod:`synva_lite.output`): an existing sample folder that synva_lite wrote
        is replaced only once the new one is complete, and only when it holds nothing but the
        sample's files; a regular file, or a non-empty folder synva_lite did not write, is refused
        before anything is written.

        Parameters
        ----------
        path : str or Path
            The sample folder.
        overwrite : bool
            Replace an existing sample folder (``False``: refuse it too).

        Returns
        -------
        Path
            ``path``.

        Raises
        ------
        SynVAInputError
            For a path that the output rule refuses.
        """
        path = check_sample_folder(path, overwrite=overwrite, probe=False)  # mkdtemp below is the probe
        tmp = mkdtemp(path)
        try:
            for name, data in self.file_bytes().items():
                (tmp / name).write_bytes(data)
            replace_dir(tmp, path)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        return path


def check_sample_folder(path, *, arg: str = "path", overwrite: bool = True, probe: bool = True) -> Path:
    """Check a sample folder's path against the output rule (:func:`synva_lite.output.check_output_dir`):
    new, empty, or a sample folder synva_lite wrote that holds only the sample's :data:`FILES`.

    Parameters
    ----------
    path : str or Path
    arg : str
        The argument's name in messages (``"--out"`` from the command line).
    overwrite : bool
        Allow replacing an existing sample folder.
    probe : bool
        Refuse a place where no file can be created (before any work).

    Returns
    -------
    Path
    """
    return check_output_dir(path, kind="sample", arg=arg, overwrite=overwrite, owned=lambda p: p.name in FILES,
                            probe=probe)


def _load_json(path: Path):
    if not path.is_file():
        raise SynVAFormatError(f"missing file: {path}")
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise SynVAFormatError(f"{path}: damaged JSON ({exc})") from None


def _load_npy(path: Path):
    if not path.is_file():
        raise SynVAFormatError(f"missing file: {path}")
    try:
        return np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        raise SynVAFormatError(f"{path}: damaged NumPy file ({exc})") from None


def load_sample(path) -> SynVASample:
    """Read a sample folder written by :meth:`SynVASample.save`.

    Parameters
    ----------
    path : str or Path
        The sample folder.

    Returns
    -------
    SynVASample

    Raises
    ------
    SynVAFormatError
        Naming the file, when a file is missing, truncated or inconsistent with the others.
    """
    path = Path(path)
    if not path.is_dir():
        raise SynVAFormatError(f"not a sample folder: {path}")
    mesh = read_ply(path / "mesh.ply")
    if mesh["faces"] is None:
        raise SynVAFormatError(f"{path / 'mesh.ply'}: no faces")
    vertices = ply_xyz(mesh["vertex"])
    labels = _load_npy(path / "labels.npy")
    if labels.shape != (len(vertices),):
        raise SynVAFormatError(f"{path / 'labels.npy'}: {labels.shape[0] if labels.ndim else 0} labels for "
                               f"{len(vertices)} vertices")
    counts = {name: len(read_ply(path / name)["vertex"]) for name in ("pointcloud.ply", "vessel.ply", "aneurysm.ply")}
    if counts["pointcloud.ply"] != len(vertices):
        raise SynVAFormatError(f"{path / 'pointcloud.ply'}: {counts['pointcloud.ply']} points for the mesh's "
                               f"{len(vertices)} vertices")
    for part in ("vessel", "aneurysm"):  # each sub-mesh's labels, one per vertex of its PLY
        lab = _load_npy(path / f"{part}_labels.npy")
        if lab.shape != (counts[f"{part}.ply"],):
            raise SynVAFormatError(f"{path / f'{part}_labels.npy'}: shape {lab.shape} for the "
                                   f"{counts[f'{part}.ply']} vertices of {part}.ply")
    npz = path / "centerlines.npz"
    if not npz.is_file():
        raise SynVAFormatError(f"missing file: {npz}")
    try:
        with np.load(npz, allow_pickle=False) as z:
            radii = z["radii"]
            cls = [z[f"points_{i}"] for i in range(len(radii))]
    except (ValueError, OSError, KeyError, EOFError) as exc:
        raise SynVAFormatError(f"{npz}: damaged ({exc})") from None
    try:
        return SynVASample(vertices=vertices, faces=mesh["faces"], labels=labels,
                           ostium=_load_json(path / "ostium.json"), centerlines=cls, radii=radii,
                           morphology=_load_json(path / "morphology.json"), meta=_load_json(path / "meta.json"))
    except SynVAInputError as exc:
        raise SynVAFormatError(f"{path / 'labels.npy'}: {exc}") from None


def read_point_cloud(folder):
    """The point cloud of one sample folder, reading only ``pointcloud.ply`` (fast).

    Parameters
    ----------
    folder : str or Path

    Returns
    -------
    points, normals : (n, 3) float
    labels : (n,) int64
    """
    rec = read_ply(Path(folder) / "pointcloud.ply")["vertex"]
    if "label" not in rec.dtype.names:
        raise SynVAFormatError(f"{Path(folder) / 'pointcloud.ply'}: no 'label' property")
    nrm = np.stack([rec["nx"], rec["ny"], rec["nz"]], axis=1).astype(np.float64)
    return ply_xyz(rec), nrm, np.asarray(rec["label"], dtype=np.int64)


__all__ = ["SynVASample", "check_sample_folder", "load_sample", "read_point_cloud", "FILES", "META_KEYS"]
