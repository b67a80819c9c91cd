"""Where a dataset's vessels and sacs come from (the paper's modular SynVA).

A dataset names its *vessel source* (``dataset.generate(vessel=...)``, ``synva generate --vessel``):

- ``"p1"``: P1's single bifurcation; ``"tree"``: multi-bifurcation procedural trees;
- ``"dir:<folder>"``: the healthy vessel surfaces of a folder (PLY, STL, OBJ, VTP, VTK; open or
  closed, any scale). Each sample draws one surface (uniformly, from its seed) and extracts its
  centerlines (:func:`synva_lite.trees.from_mesh`, once per surface and worker); the surface
  keeps the openings it has;
- a *vessel generator*: an object with ``healthy_vessel(rng, *, bifurcation, openings)`` that
  returns a closed :class:`~synva_lite.procedural.vessel.HealthyVessel`, such as SynVA-V1
  (``V1Generator.load(path)``; ``--vessel v1:PATH``). Each sample draws its ostium strategy as P1
  does (``params.ostium.p_bifurcation``, unless ``params.ostium.strategy`` forces one); a
  bifurcation draw takes only branched vessels (:func:`generated_sample`);

and its *sac generator* (``sac=``, ``synva generate --sac``): ``"p1"`` (P1's law) or any
:class:`~synva_lite.editing.generators.AneurysmGenerator`, such as SynVA-A1 or SynVA-A2 loaded from
a checkpoint (``A1Generator.load(path)``; ``--sac a1:PATH``).

P1 and tree vessels with P1's sac go through :func:`synva_lite.generate_sample` (the union of the
sac with the closed vessel). Every other pair places the ostium with P1's strategies (bifurcation
or curvature, drawn as P1 draws them) on the vessel's centerlines and grows the sac on the healthy
surface with :func:`synva_lite.editing.add_aneurysm` (a P1 or tree vessel: the healthy sample of
the seed, with its openings). The dataset's configuration records the folder with the SHA-256 of
each of its surfaces, a vessel or sac generator with its checkpoint's SHA-256, so that a resumed
run on other files or another model is refused.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np

from ..errors import SynVAError, SynVAGenerationError, SynVAInputError
from ..io import file_sha256

#: surface files a ``dir:`` source reads
SURFACE_SUFFIXES = (".ply", ".stl", ".obj", ".vtp", ".vtk")


def surface_files(folder) -> list[Path]:
    """The surface files of a folder (not its subfolders, not hidden ones), sorted by name.

    Parameters
    ----------
    folder : path

    Returns
    -------
    list of Path
    """
    return sorted(p for p in Path(folder).iterdir() if p.is_file() and p.suffix.lower() in SURFACE_SUFFIXES
                  and not p.name.startswith("."))


def parse_vessel(spec) -> tuple[str, Path | None]:
    """``(kind, folder)`` of a vessel source: ``"p1"``, ``"tree"`` or ``"dir:<folder>"``.

    Parameters
    ----------
    spec : str

    Returns
    -------
    (str, Path or None)
        The folder resolved to an absolute path.
    """
    expected = "'p1', 'tree' or 'dir:<folder of vessel surfaces>'"
    if not isinstance(spec, str):
        raise SynVAInputError(f"vessel must be {expected}, got {spec!r}")
    kind, _, rest = spec.partition(":")
    if kind in ("p1", "tree") and not rest:
        return kind, None
    if kind == "dir" and rest:
        path = Path(rest).expanduser()
        if not path.is_dir():
            raise SynVAInputError(f"vessel: {spec!r} names no folder ({path} does not exist or is not a folder)")
        if not surface_files(path):
            raise SynVAInputError(f"vessel: the folder {path} holds no surface file ({', '.join(SURFACE_SUFFIXES)})")
        return kind, path.resolve()
    raise SynVAInputError(f"vessel must be {expected}, got {spec!r}")


def describe(vessel: str) -> dict:
    """The configuration entry of a ``dir:`` source: the folder and its surfaces' SHA-256.

    Parameters
    ----------
    vessel : str

    Returns
    -------
    dict
        ``vessel`` (the resolved spec) and ``surfaces`` (file name to SHA-256).
    """
    kind, path = parse_vessel(vessel)
    if path is None:
        return {"vessel": kind}
    return {"vessel": f"{kind}:{path}", "surfaces": {p.name: file_sha256(p) for p in surface_files(path)}}


def _largest_part(m):
    """The largest edge-connected part of a surface (parts that touch only at a vertex are apart).
    trimesh's ``split`` is not used: on some IntrA segments its part held more faces than the mesh."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from ..geometry.topology import extract_submesh

    adj = np.asarray(m.face_adjacency)
    n = len(m.faces)
    _, label = connected_components(coo_matrix((np.ones(len(adj)), (adj[:, 0], adj[:, 1])), shape=(n, n)),
                                    directed=False)
    keep = label == np.argmax(np.bincount(label))
    return extract_submesh(np.asarray(m.vertices), np.asarray(m.faces), keep)


def _surface(path: Path):
    """SHA-256, vertices, faces and tree of one surface, read and extracted once per worker while the
    file's size and modification time stay the same (a draw does not hash the file again)."""
    st = path.stat()
    return _prepared(str(path), st.st_size, st.st_mtime_ns)


@lru_cache(maxsize=64)
def _prepared(path: str, size: int, mtime_ns: int):
    import trimesh

    from ..geometry.surface import largest_piece, outward_sign, unpinch
    from ..io import read_surface
    from ..trees import from_mesh

    name = Path(path).name
    # real scans: non-manifold edges repaired; the largest edge-connected part (parts that touch at
    # a vertex come apart), its faces wound consistently and outward; boundary vertices where cut
    # loops touch split (geometry.surface.unpinch)
    m = trimesh.Trimesh(*read_surface(path, name="vessel", repair=True, single_piece=False), process=False)
    m = trimesh.Trimesh(*_largest_part(m)[:2], process=False)
    trimesh.repair.fix_winding(m)
    if not m.is_winding_consistent:
        raise SynVAInputError(f"vessel {name}: its faces cannot be wound consistently (a non-orientable patch)")
    v, f = np.asarray(m.vertices, float), np.asarray(m.faces, np.int64)
    if outward_sign(v, f) < 0:
        f = f[:, ::-1].copy()
    v, f, _ = unpinch(v, f)
    v, f = largest_piece(v, f)  # a pinch can have been a part's only link
    return file_sha256(path), v, f, from_mesh((v, f), name=name)


def sac_description(sac) -> dict:
    """The configuration entry of a sac generator: ``{"sac": "p1"}`` or its name and checkpoint digest.

    Parameters
    ----------
    sac : "p1" or AneurysmGenerator

    Returns
    -------
    dict
        ``sac`` (a name) and, for a learned generator, ``checkpoint_sha256`` (None for a generator
        that was not loaded from a file: a resume cannot check it).
    """
    if isinstance(sac, str):
        if sac != "p1":
            raise SynVAInputError(f"sac must be 'p1' or an aneurysm generator (e.g. A1Generator.load(path)), got {sac!r}")
        return {"sac": "p1"}
    from ..editing.generators import AneurysmGenerator

    if not isinstance(sac, AneurysmGenerator):
        raise SynVAInputError(f"sac must be 'p1' or an aneurysm generator (an object with needs_vessel that is "
                              f"called as sac(ostium, rng, vessel=...)), got {type(sac).__name__}")
    return {"sac": str(getattr(sac, "__name__", type(sac).__name__)),
            "checkpoint_sha256": getattr(sac, "checkpoint_sha256", None)}


def is_vessel_generator(vessel) -> bool:
    """Whether ``vessel`` is a vessel generator (has ``healthy_vessel``), not a source name.

    Parameters
    ----------
    vessel : str or object

    Returns
    -------
    bool
    """
    return not isinstance(vessel, str) and callable(getattr(vessel, "healthy_vessel", None))


def vessel_description(vessel) -> dict:
    """The configuration entry of a vessel source: :func:`describe` for a name, or a generator's name
    and checkpoint digest.

    Parameters
    ----------
    vessel : str or vessel generator

    Returns
    -------
    dict
    """
    if is_vessel_generator(vessel):
        return {"vessel": str(getattr(vessel, "__name__", type(vessel).__name__)),
                "vessel_checkpoint_sha256": getattr(vessel, "checkpoint_sha256", None)}
    return describe(vessel)


def make_sample(seed: int, params, vessel: str, sac="p1"):
    """One labeled sample from a vessel source and a sac generator other than P1 with P1's sac.

    Parameters
    ----------
    seed : int
    params : SampleParams
    vessel : str or vessel generator
        ``"p1"``, ``"tree"``, ``"dir:<folder>"`` or an object such as ``V1Generator``.
    sac : "p1" or AneurysmGenerator

    Returns
    -------
    SynVASample
    """
    if is_vessel_generator(vessel):
        return generated_sample(seed, params, vessel, sac=sac)
    kind, folder = parse_vessel(vessel)
    if folder is not None:
        return folder_sample(seed, params, folder, sac=sac)
    return procedural_sample(seed, params, kind, sac)


def procedural_sample(seed: int, params, kind: str, sac):
    """A sac from ``sac`` on the healthy P1 (or tree) sample of ``seed``, at an ostium P1's
    strategies choose on its centerlines.

    Parameters
    ----------
    seed : int
    params : SampleParams
    kind : {"p1", "tree"}
    sac : "p1" or AneurysmGenerator

    Returns
    -------
    SynVASample
        ``meta["source"]`` names the vessel and its seed.
    """
    from ..procedural.assemble import generate_sample

    h = generate_sample(seed=seed, params=params, aneurysm=False, vessel=kind, keep_parts=True, morphology=False)
    hv = h.parts["vessel"]
    segments = _segments(hv.centerlines)
    v, f = h.to_physical(h.vertices), h.faces
    rejected = []
    for va in range(params.vessel_attempts):  # the seed's vessel, more ostia and sacs on it
        s = _grow(seed, params, v, f, hv, segments, va, rejected, sac)
        if s is not None:
            s.meta["source"] = {"vessel": kind, "seed": int(seed), "sac": sac_description(sac)["sac"]}
            return s
    raise SynVAGenerationError(f"no valid sample for seed={seed} on its {kind} vessel after {len(rejected)} "
                               f"attempts; last problems: {rejected[-1]['problems'] if rejected else []}")


def folder_sample(seed: int, params, folder, *, sac="p1"):
    """One labeled sample on a surface drawn from ``folder`` (see the module text).

    Parameters
    ----------
    seed : int
        The sample seed: it draws the surface, the ostium and the sac.
    params : SampleParams
        P1's parameters: the ostium strategies, the sac law and the attempts (up to
        ``vessel_attempts`` surfaces, ``aneurysm_attempts`` ostia on each).
    folder : path
    sac : "p1" or AneurysmGenerator

    Returns
    -------
    SynVASample
        ``meta["source"]`` names the surface file and its SHA-256; ``meta["strategy"]`` the ostium
        strategy; ``meta["attempts"]`` the attempts and the rejected ones' problems.

    Raises
    ------
    SynVAGenerationError
        When no valid sample results within the attempts.
    """
    import trimesh

    from .._rng import stage_rng
    from ..procedural.from_tree import tree_vessel

    files = surface_files(folder)
    rejected = []
    for va in range(params.vessel_attempts):
        pick = stage_rng(seed, "source", attempt=va)  # the surface, then the bifurcation seen as P1's
        path = files[int(pick.integers(len(files)))]
        try:
            digest, v, f, tree = _surface(path)
            hv = tree_vessel(tree, trimesh.Trimesh(v, f, process=False), int(pick.integers(2**31 - 1)))
        except SynVAError as exc:
            rejected.append({"vessel_attempt": va, "aneurysm_attempt": None, "problems": [f"{path.name}: {exc}"]})
            continue
        s = _grow(seed, params, v, f, hv, tree, va, rejected, sac)
        if s is not None:
            s.meta["source"] = {"file": path.name, "sha256": digest, "sac": sac_description(sac)["sac"]}
            return s
    raise SynVAGenerationError(f"no valid sample for seed={seed} from the surfaces of {folder} after "
                               f"{len(rejected)} attempts; last problems: {rejected[-1]['problems'] if rejected else []}")


def generated_sample(seed: int, params, vessels, *, sac="p1", max_tries: int = 20):
    """One labeled sample on a vessel from a vessel generator (SynVA-V1 or any object with
    ``healthy_vessel``).

    The seed draws the ostium strategy as P1 does (``params.ostium.p_bifurcation``, unless
    ``params.ostium.strategy`` forces one); up to ``params.vessel_attempts`` vessels are drawn
    (``vessels.healthy_vessel``, branched ones only for the bifurcation strategy, each from up to
    ``max_tries`` trees) and each gets up to ``params.aneurysm_attempts`` ostia and sacs: P1's
    sac stitched by union (:func:`~synva_lite.procedural.assemble.generate_sample_on`), or a learned
    sac grown on the opened healthy vessel (:func:`~synva_lite.editing.add_aneurysm`).

    Parameters
    ----------
    seed : int
    params : SampleParams
    vessels : vessel generator
    sac : "p1" or AneurysmGenerator
    max_tries : int

    Returns
    -------
    SynVASample
        ``meta["source"]`` names the generator, the seed and the vessel draws (``draws``: trees drawn
        and why the others were redrawn).

    Raises
    ------
    SynVAGenerationError
        When no valid sample results within the attempts.
    """
    from dataclasses import replace

    from .._rng import stage_rng
    from ..procedural.assemble import generate_sample_on

    name = str(getattr(vessels, "__name__", type(vessels).__name__))
    sac_name = sac_description(sac)["sac"]
    op = params.ostium
    strategy = op.strategy or ("bifurcation" if stage_rng(seed, "source").random() < op.p_bifurcation
                               else "curvature")
    p = replace(params, ostium=replace(op, strategy=strategy))
    rejected, report = [], {}
    for va in range(params.vessel_attempts):
        try:
            hv = vessels.healthy_vessel(stage_rng(seed, "source", attempt=va + 1), bifurcation=strategy == "bifurcation",
                                        openings=params.assemble, max_tries=max_tries, report=report)
            # P1's sac by union, or the healthy vessel with its openings for a learned sac
            s = generate_sample_on(hv, p, seed=seed, generator=name, aneurysm=sac_name == "p1",
                                   morphology=sac_name == "p1")
        except SynVAGenerationError as exc:
            rejected.append({"vessel_attempt": va, "aneurysm_attempt": None, "problems": [str(exc)]})
            continue
        if sac_name == "p1":
            rejected += [{**r, "vessel_attempt": va} for r in s.meta["attempts"]["rejected"]]
        else:
            s = _grow(seed, p, s.to_physical(s.vertices), s.faces, hv, _segments(hv.centerlines), va, rejected, sac)
            if s is None:
                continue
        s.meta["strategy"] = strategy
        s.meta["attempts"] = {"total": len(rejected) + 1, "rejected": list(rejected)}
        s.meta["source"] = {"vessel": name, "seed": int(seed), "sac": sac_name, "draws": dict(report)}
        return s
    raise SynVAGenerationError(f"no valid sample for seed={seed} on {name} vessels after {len(rejected)} "
                               f"attempts; last problems: {rejected[-1]['problems'] if rejected else []}")


def _segments(centerlines):
    """``(starts, ends)`` of the centerlines' segments, the form ``place_ostium(centerline=...)`` takes."""
    pts = centerlines.points
    return np.concatenate([q[:-1] for q in pts]), np.concatenate([q[1:] for q in pts])


def _grow(seed, params, v, f, hv, centerline, va, rejected, sac):
    """Up to ``params.aneurysm_attempts`` ostia (P1's strategies) and sacs on one surface."""
    from .._rng import stage_rng
    from ..editing import add_aneurysm, place_ostium
    from ..procedural.ostium import select_ostium, vessel_curvature

    curv = None
    for aa in range(params.aneurysm_attempts):
        attempt = va * params.aneurysm_attempts + aa
        try:
            if curv is None:
                curv = vessel_curvature(hv.mesh, hv.centerlines, params.ostium)
            ost = select_ostium(hv.mesh, hv.centerlines, params.ostium,
                                rng=stage_rng(seed, "ostium", attempt=attempt), curv=curv)
            s = add_aneurysm((v, f), place_ostium((v, f), ost.point, centerline=centerline), sac,
                             rng=stage_rng(seed, "aneurysm", attempt=attempt),
                             params=params.aneurysm if isinstance(sac, str) else None)
            report = s.validate()
            problems = [] if report["ok"] else ["invalid sample: " + "; ".join(map(str, report.get("problems", [])))]
        except SynVAError as exc:
            problems = [str(exc)]
        if problems:
            rejected.append({"vessel_attempt": va, "aneurysm_attempt": aa, "problems": problems})
            continue
        s.meta["strategy"] = ost.strategy
        s.meta["attempts"] = {"total": len(rejected) + 1, "rejected": list(rejected)}
        return s
    return None


__all__ = ["SURFACE_SUFFIXES", "surface_files", "parse_vessel", "describe", "sac_description",
           "is_vessel_generator", "vessel_description", "make_sample", "procedural_sample", "folder_sample",
           "generated_sample"]
