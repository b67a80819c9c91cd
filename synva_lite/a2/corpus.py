"""Many SynVA-P1 training sacs for SynVA-A2, cheaply: several ostia and sacs per P1 vessel.

A2 learns from sacs in the state a labeled sample holds them: unioned with the vessel, remeshed, open
along the ostium ring. That needs the P1 assembly (union, remeshing, labels); what can be shared is
the vessel. :func:`build_corpus` draws one P1 vessel per ``vessel seed`` and then
``sacs_per_vessel`` ostia and sacs on it (:func:`~synva_lite.procedural.assemble.generate_sample_on`,
morphology off), and stores for each what :func:`~synva_lite.a2.data.case_from_parts` needs: the
vessel part near the ostium, the ring, the normal and the sac, so that the same corpus serves every
face budget and prefix of a scaling study. Seeds start at ``first_seed`` (one million by default),
far from the seeds a P1 dataset uses, so the corpus never holds a held-out test ostium.

Measured on this machine (one core): 800 vessels gave 3,193 sacs at 0.35 s per sac (four sacs per
vessel, morphology off; ``figures/tables/a2_scaling.md``), against 0.55 s for a whole labeled sample
(``benchmarks/results/bench_sample.txt``). Seven of the 800 vessels gave fewer than four sacs.

Files: ``<root>/raw/v<seed>_<k>.npz`` (written atomically; an interrupted build resumes),
``<root>/failed.json`` (vessel seeds whose sacs all failed, with why) and ``<root>/corpus.json``
(counts and seconds).
"""

from __future__ import annotations

import io
import json
import time
from pathlib import Path

import numpy as np

from ..errors import SynVAGenerationError, SynVAInputError, check_int

#: half-width (A2 frame units) of the box whose faces the stored vessel crop keeps (the cloud needs [-1, 1]^3)
CROP_HALF = 1.25


def _crop(vv, vf, ring, normal, n_max, z_shift):
    """The vessel faces within ``CROP_HALF`` of the A2 frame's origin box (the cloud and prefix need
    faces inside ``[-1, 1]^3``), as a sub-mesh with the ring remapped."""
    from ..geometry.topology import extract_submesh
    from .data import OstiumFrame

    fr = OstiumFrame.from_ring(vv[ring], normal, n_max=n_max, z_shift=z_shift)
    inside = (np.abs(fr.to_frame(vv)) <= CROP_HALF).all(axis=1)
    keep = inside[vf].any(axis=1)
    on = np.zeros(len(vv), bool)
    on[ring] = True
    keep |= on[vf].any(axis=1)
    cv, cf, ids = extract_submesh(vv, vf, keep)
    where = np.full(len(vv), -1, np.int64)
    where[ids] = np.arange(len(ids))
    return cv, cf, where[ring]


def vessel_sacs(vessel_seed: int, sacs_per_vessel: int = 4, *, n_max: float = 0.25, z_shift: float = -0.3) -> list:
    """One P1 vessel and up to ``sacs_per_vessel`` labeled sacs on it, as raw A2 parts.

    Parameters
    ----------
    vessel_seed : int
        Seeds the vessel; sac ``k`` uses the sample seed ``vessel_seed * sacs_per_vessel + k``.
    sacs_per_vessel : int
    n_max, z_shift : float
        The A2 frame the crop is made for (:class:`~synva_lite.a2.model.A2Params`).

    Returns
    -------
    list of dict
        ``vessel_vertices``, ``vessel_faces``, ``ring``, ``normal``, ``sac_vertices``, ``sac_faces``
        (sample units, float32 / int32), ``seed``, ``strategy``, ``bleb``; failed draws are left out
        and listed under ``"failed"`` in the last element's ``errors``.
    """
    from ..labeled import split_at_ostium
    from ..procedural.assemble import generate_sample_on
    from ..procedural.vessel import generate_vessel

    check_int("vessel_seed", vessel_seed, lo=0)
    check_int("sacs_per_vessel", sacs_per_vessel, lo=1)
    out, errors = [], []
    try:
        vessel = generate_vessel(vessel_seed)
    except SynVAGenerationError as exc:
        return [{"errors": [f"vessel: {exc}"]}]
    for k in range(sacs_per_vessel):
        seed = vessel_seed * sacs_per_vessel + k
        try:
            s = generate_sample_on(vessel, seed=seed, morphology=False)
        except SynVAGenerationError as exc:
            errors.append(f"sac {k}: {exc}")
            continue
        ring = np.asarray(s.ostium.get("ring", []), np.int64)
        if len(ring) < 3:
            errors.append(f"sac {k}: no ostium ring")
            continue
        vv, vf, vring, sv, sf = split_at_ostium(s.vertices, s.faces, s.labels, ring)
        normal = np.asarray(s.ostium["normal"], float)
        cv, cf, cring = _crop(vv, vf, vring, normal, n_max, z_shift)
        out.append({"vessel_vertices": cv.astype(np.float32), "vessel_faces": cf.astype(np.int32),
                    "ring": cring.astype(np.int32), "normal": normal, "sac_vertices": sv.astype(np.float32),
                    "sac_faces": sf.astype(np.int32), "seed": seed, "strategy": s.meta.get("strategy"),
                    "bleb": bool(s.meta.get("bleb"))})
    out.append({"errors": errors})
    return out


def _job(args):
    vseed, k, root, n_max, z_shift = args
    from ..io import write_bytes_atomic

    t0 = time.perf_counter()
    got = vessel_sacs(vseed, k, n_max=n_max, z_shift=z_shift)
    errors = got.pop()["errors"]
    for i, raw in enumerate(got):
        buf = io.BytesIO()
        np.savez_compressed(buf, **{a: np.asarray(b) for a, b in raw.items() if a not in ("strategy",)},
                            strategy=np.asarray(str(raw["strategy"])))
        write_bytes_atomic(Path(root) / "raw" / f"v{vseed:08d}_{i}.npz", buf.getvalue())
    # the vessel's marker: a resumed build skips it
    write_bytes_atomic(Path(root) / "raw" / f"v{vseed:08d}.done", json.dumps({"sacs": len(got), "errors": errors}).encode())
    return vseed, len(got), errors, time.perf_counter() - t0


def build_corpus(root, n_vessels: int, *, sacs_per_vessel: int = 4, first_seed: int = 1_000_000, workers: int = 1,
                 n_max: float = 0.25, z_shift: float = -0.3, progress: bool = True) -> dict:
    """Draw ``n_vessels`` P1 vessels with ``sacs_per_vessel`` sacs each into ``root`` (resumable).

    Parameters
    ----------
    root : str or Path
    n_vessels : int
    sacs_per_vessel : int
    first_seed : int
        The first vessel seed.
    workers : int
        Processes (spawned, one thread each).
    n_max, z_shift : float
        The A2 frame of the stored crop.
    progress : bool

    Returns
    -------
    dict
        ``sacs``, ``vessels``, ``seconds`` (this call), ``seconds_per_sac`` (of the sacs this call made,
        or as recorded when it made none) and ``errors`` (counts by reason); also written to
        ``<root>/corpus.json``.
    """
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    from tqdm.auto import tqdm

    from ..io import json_bytes, write_bytes_atomic

    check_int("n_vessels", n_vessels, lo=1)
    check_int("workers", workers, lo=1)
    root = Path(root)
    (root / "raw").mkdir(parents=True, exist_ok=True)
    meta_path = root / "corpus.json"
    old = {}
    if meta_path.is_file():
        old = json.loads(meta_path.read_text())
        if (old.get("n_max"), old.get("z_shift"), old.get("sacs_per_vessel")) != (n_max, z_shift, sacs_per_vessel):
            raise SynVAInputError(f"root {root} holds a corpus made with n_max={old.get('n_max')}, z_shift="
                                  f"{old.get('z_shift')}, sacs_per_vessel={old.get('sacs_per_vessel')}; use another root")
    seeds = [first_seed + i for i in range(n_vessels)]
    todo = [s for s in seeds if not (root / "raw" / f"v{s:08d}.done").is_file()]
    t0 = time.perf_counter()
    busy, new = 0.0, 0
    bar = tqdm(total=len(todo), desc="A2 corpus vessels", unit="vessel", disable=not progress or not todo)
    jobs = [(s, sacs_per_vessel, str(root), n_max, z_shift) for s in todo]
    if workers == 1:
        for _, got, _, dt in map(_job, jobs):
            busy, new = busy + dt, new + got
            bar.update(1)
    else:
        with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"),
                                 initializer=_one_thread) as pool:
            for _, got, _, dt in pool.map(_job, jobs):
                busy, new = busy + dt, new + got
                bar.update(1)
    bar.close()
    errors: dict = {}
    n_sacs = 0
    for s in seeds:
        d = json.loads((root / "raw" / f"v{s:08d}.done").read_text())
        n_sacs += d["sacs"]
        for e in d["errors"]:
            key = e.split(":", 1)[1].strip()[:80] if ":" in e else e
            errors[key] = errors.get(key, 0) + 1
    info = {"sacs": n_sacs, "vessels": n_vessels, "sacs_per_vessel": sacs_per_vessel, "first_seed": first_seed,
            "n_max": n_max, "z_shift": z_shift, "seconds": round(time.perf_counter() - t0, 1),
            "seconds_per_sac": round(busy / new, 3) if new else old.get("seconds_per_sac"),
            "errors": errors}
    write_bytes_atomic(meta_path, json_bytes(info))
    return info


def _one_thread():
    import os

    os.environ["OMP_NUM_THREADS"] = "1"


def corpus_files(root) -> list:
    """The stored sacs of a corpus, in seed order.

    Parameters
    ----------
    root : str or Path

    Returns
    -------
    list of Path
    """
    files = sorted((Path(root) / "raw").glob("v*_*.npz"))
    if not files:
        raise SynVAInputError(f"root {root} holds no A2 corpus (build_corpus writes <root>/raw/v*_*.npz)")
    return files


def load_cases(root, params=None, *, limit: int | None = None, vessel_seeds: tuple | None = None,
               progress: bool = False) -> tuple:
    """A2 cases of a corpus for ``params`` (face budget, prefix, frame), in seed order.

    Parameters
    ----------
    root : str or Path
    params : A2Params, optional
    limit : int, optional
        At most this many cases (the first ones that pass the paper's checks).
    vessel_seeds : (int, int), optional
        Only the sacs of vessel seeds ``lo <= seed < hi`` (to hold vessels out).
    progress : bool

    Returns
    -------
    cases : list of A2Case
    dropped : dict
        Case id -> why the paper's checks dropped it.
    """
    from tqdm.auto import tqdm

    from .data import case_from_parts
    from .model import A2Params

    p = params or A2Params()
    info = json.loads((Path(root) / "corpus.json").read_text()) if (Path(root) / "corpus.json").is_file() else {}
    if info and (info["n_max"], info["z_shift"]) != (p.n_max, p.z_shift):
        raise SynVAInputError(f"params: the corpus was cropped for n_max={info['n_max']}, z_shift={info['z_shift']}, "
                              f"got {p.n_max}, {p.z_shift}")
    cases, dropped = [], {}
    files = corpus_files(root)
    if vessel_seeds is not None:
        lo, hi = vessel_seeds
        files = [f for f in files if lo <= int(f.stem[1:9]) < hi]
    for fp in tqdm(files, desc="A2 cases", disable=not progress):
        if limit is not None and len(cases) >= limit:
            break
        z = np.load(fp)
        try:
            cases.append(case_from_parts(z["vessel_vertices"].astype(float), z["vessel_faces"], z["ring"], z["normal"],
                                         z["sac_vertices"].astype(float), z["sac_faces"], params=p,
                                         rng=int(z["seed"]), case_id=fp.stem))
        except SynVAInputError as exc:
            dropped[fp.stem] = str(exc)
    return cases, dropped


__all__ = ["vessel_sacs", "build_corpus", "corpus_files", "load_cases"]
