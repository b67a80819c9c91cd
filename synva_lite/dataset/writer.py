"""Deterministic, resumable dataset generation on a process pool or a Dask cluster.

Layout of a dataset folder ``DIR``::

    DIR/dataset.json            the card: configuration, counts, failure rate, morphology summary
    DIR/index.parquet           one row per sample index (ok or failed), rebuilt from the records
    DIR/samples/sample_000000/  one SynVA sample folder per successful index (see sample.py)
    DIR/records/sample_000000.json
                                the record of one finished index: its row, and for an ok sample
                                the SHA-256 of every file of its folder

A record is written (atomically) only after its sample folder has been renamed into place, so a
record is the proof that an index is complete. On a rerun an index counts as done when its record
exists and (for an ok sample) the folder's files still hash to the recorded values; anything else
(a folder without a record, a damaged folder, a stray temporary folder) is removed and redone.
A kill at any moment therefore loses at most the samples in flight.

Every per-sample random choice (the sample seed, healthy or not) is derived from the master seed
and the sample *index* only, so the files of sample ``i`` are byte-identical whatever the worker
count, the scheduler or the order of completion. The only fields allowed to differ between two
runs are timings, all under keys named ``*seconds*`` (``meta.json["timings_seconds"]``, the
record's and the index's ``seconds``, the card's ``timings_seconds``).
"""

from __future__ import annotations

import hashlib
import json
import logging
import re
import shutil
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

from .._rng import check_seed, derive_seed
from ..errors import SynVAError, SynVAInputError, check_int, check_range
from ..io import file_sha256, json_bytes, write_bytes_atomic
from ..output import check_output_dir, is_temporary
from .index import read_record, read_records, write_index

log = logging.getLogger(__name__)
_SAMPLE_ID = re.compile(r"sample_\d{6,}")

#: the configuration keys that must match when a dataset folder is resumed or extended
CONFIG_KEYS = ("seed", "healthy_fraction", "params", "generator", "source")
#: columns of ``index.parquet`` before the morphological parameters
def sample_id(index: int) -> str:
    """The folder and record name of a dataset index.

    Parameters
    ----------
    index : int

    Returns
    -------
    str
        ``sample_000042`` for 42.
    """
    return f"sample_{int(index):06d}"


def sample_plan(seed: int, index: int, healthy_fraction: float) -> dict:
    """The per-index choices, which depend on the master seed and the index only.

    Parameters
    ----------
    seed : int
        The dataset's master seed.
    index : int
    healthy_fraction : float

    Returns
    -------
    dict
        ``index``, ``id``, the sample ``seed`` and ``healthy``.
    """
    s = derive_seed(seed, index)
    ss = np.random.SeedSequence(entropy=check_seed(seed), spawn_key=(int(index), 1))
    healthy = bool(np.random.default_rng(ss).random() < healthy_fraction)
    return {"index": int(index), "id": sample_id(index), "seed": int(s), "healthy": healthy}


def folder_hashes(folder: Path) -> dict:
    """The SHA-256 of every file of a sample folder.

    Parameters
    ----------
    folder : Path

    Returns
    -------
    dict
        File name to hex digest.
    """
    return {p.name: file_sha256(p) for p in sorted(Path(folder).iterdir()) if p.is_file()}


def make_one(root: str, plan: dict, params_dict: dict, sac="p1", vessel=None) -> dict:
    """Generate, save and record one sample (runs in a worker).

    Parameters
    ----------
    root : str
        The dataset folder.
    plan : dict
        From :func:`sample_plan`.
    params_dict : dict
        ``SampleParams`` as a dict (picklable across processes).
    sac : "p1" or AneurysmGenerator
        The sac generator (:mod:`synva_lite.dataset.sources`).
    vessel : vessel generator, optional
        Draws the vessels instead of ``plan["vessel"]`` (which then holds its name).

    Returns
    -------
    dict
        The record written to ``records/<id>.json``: status (``ok`` or ``failed`` with its error),
        strategy, bleb, attempts, physical morphology and the files' SHA-256.
    """
    from ..params import from_dict
    from ..procedural.assemble import SampleParams, generate_sample
    from ..sample import FILES

    root = Path(root)
    folder = root / "samples" / plan["id"]
    t = time.perf_counter()
    rec = {**plan, "status": "ok", "error": None, "strategy": None, "bleb": False, "attempts": 0,
           "n_vertices": 0, "morphology": None, "files": None}
    try:
        params = from_dict(SampleParams, params_dict)
        if vessel is not None or plan.get("vessel", "p1").startswith("dir:") or not isinstance(sac, str):
            from .sources import make_sample  # the other vessel sources and sac generators

            s = make_sample(plan["seed"], params, plan.get("vessel", "p1") if vessel is None else vessel, sac)
        else:
            s = generate_sample(seed=plan["seed"], params=params, aneurysm=not plan["healthy"],
                                vessel=plan.get("vessel", "p1"))
        s.save(folder)
        rec.update(strategy=s.meta.get("strategy"), bleb=bool(s.meta.get("bleb")),
                   attempts=int(s.meta["attempts"]["total"]), n_vertices=int(len(s.vertices)),
                   rejected=["; ".join(h["problems"]) for h in s.meta["attempts"]["rejected"]],
                   morphology=(s.morphology.get("physical") if s.morphology else None),
                   files=folder_hashes(folder))
        missing = sorted(set(FILES) - set(rec["files"]))
        if missing:  # cannot happen unless the format changed under us
            raise SynVAError(f"sample folder lacks {missing}")
    except SynVAError as exc:  # a generation that failed after its retries: recorded, not dropped
        shutil.rmtree(folder, ignore_errors=True)
        rec.update(status="failed", error=f"{type(exc).__name__}: {exc}")
    rec["seconds"] = round(time.perf_counter() - t, 4)
    write_bytes_atomic(root / "records" / f"{plan['id']}.json", json_bytes(rec))
    return rec


def record_is_complete(root: Path, rec, *, verify: str = "hash") -> bool:
    """Whether a record proves a finished index.

    Parameters
    ----------
    root : Path
    rec : dict or None
    verify : {"hash", "size"}
        For an ok sample: every file's SHA-256 matches, or every file exists.

    Returns
    -------
    bool
    """
    if not isinstance(rec, dict) or rec.get("status") not in ("ok", "failed"):
        return False
    if rec["status"] == "failed":
        return True
    folder = root / "samples" / rec["id"]
    files = rec.get("files") or {}
    if not folder.is_dir() or not files:
        return False
    for name, digest in files.items():
        p = folder / name
        if not p.is_file():
            return False
        if verify == "hash" and file_sha256(p) != digest:
            return False
    return True


GENERATORS = {"p1": "SynVA-P1", "tree": "SynVA-P1 on procedural trees", "dir": "SynVA-P1 sacs on vessel surfaces"}


def _config(seed, healthy_fraction, params_dict, vessel="p1", sac="p1") -> dict:
    from .sources import is_vessel_generator, sac_description, vessel_description

    named = not is_vessel_generator(vessel)
    sac_d = sac_description(sac)
    config = {"seed": int(seed), "healthy_fraction": float(healthy_fraction), "params": params_dict,
              "generator": None}
    if named and vessel in GENERATORS and sac_d["sac"] == "p1":  # P1 on its own vessels: nothing to record
        config["generator"] = GENERATORS[vessel]
        return config
    # the folder's surfaces, the vessel or sac model's digest
    v = vessel_description(vessel)
    where = ({"p1": "SynVA-P1 vessels", "tree": "procedural trees"}.get(vessel, "vessel surfaces") if named
             else f"{v['vessel']} vessels")
    config["generator"] = (GENERATORS["dir"] if named and sac_d["sac"] == "p1"
                           else f"{'SynVA-P1' if sac_d['sac'] == 'p1' else sac_d['sac']} sacs on {where}")
    config["source"] = {**v, **sac_d}
    return config


def _check_config(root: Path, config: dict):
    card = root / "dataset.json"
    if not card.exists():
        return
    try:
        old = json.loads(card.read_text())
    except ValueError as exc:
        raise SynVAInputError(f"out: {card} is not valid JSON ({exc}); move it away to start over") from exc
    diff = [k for k in CONFIG_KEYS if k in old.get("config", {}) and old["config"][k] != config[k]]
    if diff:
        raise SynVAInputError(f"out: {root} holds a dataset made with different {', '.join(diff)}; "
                              f"resume with the same settings or choose another folder")


def _clean_strays(root: Path, done_ids: set) -> int:
    """Remove synva_lite's temporary folders and its sample folders without a complete record (only
    names it writes: ``sample_NNNNNNN`` and temporary ``.NAME.XXXX.tmp``); returns the count."""
    n = 0
    sdir = root / "samples"
    if sdir.is_dir():
        for p in sdir.iterdir():
            if is_temporary(p.name) or (_SAMPLE_ID.fullmatch(p.name) and p.name not in done_ids):
                shutil.rmtree(p, ignore_errors=True) if p.is_dir() else p.unlink()
                n += 1
    rdir = root / "records"
    if rdir.is_dir():
        for p in rdir.iterdir():
            if is_temporary(p.name):
                p.unlink()
                n += 1
    return n


def _check_spawnable(workers: int):
    """Spawned workers re-import the main program: impossible when it was read from stdin."""
    import sys

    main_file = getattr(sys.modules.get("__main__"), "__file__", None)
    if main_file is not None and not Path(main_file).exists():  # e.g. "<stdin>"
        raise SynVAInputError(f"workers={workers} needs worker processes, which cannot start from a program read "
                              f"from {main_file}; run it from a file or a notebook, or use workers=1")


def _run_pool(tasks, root, params_dict, workers, sac="p1", vessel=None):
    import multiprocessing as mp
    from concurrent.futures.process import BrokenProcessPool

    # spawn: numba, pymeshlab and torch threads do not survive a fork reliably
    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as ex:
        futs = [ex.submit(make_one, str(root), t, params_dict, sac, vessel) for t in tasks]
        try:
            for f in as_completed(futs):
                yield f.result()
        except BrokenProcessPool as exc:
            raise SynVAError(f"a worker process died ({exc}); the finished samples are kept, rerun to resume "
                             f"(with fewer workers if memory ran out)") from exc


def _check_scheduler(scheduler):
    """Refuse a scheduler that is not 'local' nor the address of a Dask scheduler that answers (5 s)."""
    if scheduler is None or scheduler == "local":
        return
    m = re.fullmatch(r"(?:(?:tcp|tls)://)?\[?([^\]/]+?)\]?:(\d{1,5})", scheduler) if isinstance(scheduler, str) else None
    if m is None:
        raise SynVAInputError(f"scheduler: expected None, 'local' or a Dask scheduler address such as "
                              f"'tcp://host:8786', got {scheduler!r}")
    import socket

    try:
        socket.create_connection((m[1], int(m[2])), timeout=5).close()
    except (OSError, OverflowError) as exc:
        raise SynVAInputError(f"scheduler: nothing answers at {scheduler} ({getattr(exc, 'strerror', None) or exc}); "
                              "start the scheduler (dask scheduler) or use 'local'") from None


def _run_dask(tasks, root, params_dict, workers, scheduler, sac="p1", vessel=None):
    from .._optional import require

    require("distributed")
    from distributed import Client, LocalCluster, as_completed as das_completed

    cluster = None
    # distributed logs warnings such as "event loop was unresponsive" on a loaded machine; they are
    # not errors and would land on stderr (breaking nbval), so only errors are shown
    for name in ("distributed", "distributed.core", "distributed.scheduler", "distributed.worker", "distributed.nanny"):
        logging.getLogger(name).setLevel(logging.ERROR)
    if scheduler == "local":
        import dask

        # a long tick limit: no "event loop was unresponsive" warnings from busy worker processes
        with dask.config.set({"distributed.admin.tick.limit": "600s"}):
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                                   silence_logs=logging.ERROR)
        client = Client(cluster)
    else:
        client = Client(scheduler)
    try:
        sac_arg = sac if isinstance(sac, str) else client.scatter(sac, broadcast=True)  # sent once per worker
        vessel_arg = None if vessel is None else client.scatter(vessel, broadcast=True)
        futs = client.map(make_one, [str(root)] * len(tasks), tasks, [params_dict] * len(tasks),
                          [sac_arg] * len(tasks), [vessel_arg] * len(tasks),
                          key=[f"synva-{t['id']}-{t['seed']}" for t in tasks], pure=False)
        for f in das_completed(futs):
            yield f.result()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def generate(out, n: int, *, seed: int = 0, workers: int = 1, scheduler: str | None = None,
             healthy_fraction: float = 0.0, params=None, progress: bool = True, verify: str = "hash",
             max_new: int | None = None, vessel="p1", sac="p1") -> dict:
    """Generate (or resume, or extend) a dataset of ``n`` labeled samples in the folder ``out``.

    Parameters
    ----------
    out : path
        Dataset folder; created if missing. Rerunning with the same settings resumes.
    n : int
        Number of sample indices (0 .. n-1). A larger ``n`` on an existing folder extends it.
    seed : int
        Master seed; sample ``i`` uses ``derive_seed(seed, i)``.
    workers : int
        Local worker processes (``1`` runs in this process) or Dask workers for ``scheduler="local"``.
    scheduler : str, optional
        ``None`` for the local process pool, ``"local"`` for a Dask ``LocalCluster``, or the address
        of an existing Dask scheduler (``"tcp://host:8786"``); the results are the same.
    healthy_fraction : float in [0, 1]
        Fraction of samples (drawn per index) generated without an aneurysm.
    params : SampleParams, optional
        Generator parameters (the paper's defaults when omitted).
    verify : {"hash", "size"}
        How a rerun checks the samples already on disk: SHA-256 of every file (default) or only
        that every recorded file exists (fast for very large datasets).
    progress : bool
        Show a progress bar.
    max_new : int, optional
        Stop after this many new samples (for demonstrations of resuming).
    vessel : str or vessel generator
        The vessel source (:mod:`synva_lite.dataset.sources`): ``"p1"`` (P1's single
        bifurcation), ``"tree"`` (multi-bifurcation procedural trees), ``"dir:<folder>"`` (the
        healthy vessel surfaces of a folder, one drawn per sample, with P1's ostium strategies and
        sac) or a vessel generator such as ``synva_lite.v1.V1Generator.load(path)``; part of the
        configuration, which records a folder's surfaces' SHA-256 and a generator's checkpoint
        SHA-256, so that a resume on other files or another model is refused.
    sac : "p1" or AneurysmGenerator
        P1's sac law, or a learned generator such as ``synva_lite.a1.A1Generator.load(path)`` (its
        name and checkpoint SHA-256 go into the configuration); the ostium is then placed with P1's
        strategies and the sac grown with :func:`synva_lite.editing.add_aneurysm`.

    Returns
    -------
    dict
        The dataset card (also written to ``out/dataset.json``).
    """
    from ..params import to_dict
    from ..procedural.assemble import SampleParams

    n = check_int("n", n, lo=1)
    workers = check_int("workers", workers, lo=1)
    check_range("healthy_fraction", healthy_fraction, 0.0, 1.0)
    if verify not in ("hash", "size"):
        raise SynVAInputError(f"verify must be 'hash' or 'size', got {verify!r}")
    from .sources import is_vessel_generator, parse_vessel, sac_description

    vessel_gen = vessel if is_vessel_generator(vessel) else None
    folder = None if vessel_gen is not None else parse_vessel(vessel)[1]  # clear errors before any work
    sac_name = sac_description(sac)["sac"]
    if folder is not None:
        vessel = f"dir:{folder}"  # resolved: the workers and a resume read the same files
    if (folder is not None or vessel_gen is not None or sac_name != "p1") and healthy_fraction > 0:
        raise SynVAInputError(f"healthy_fraction must be 0 with vessel={vessel!r} and sac={sac_name!r} (healthy "
                              "samples come from P1 with its own sacs only)")
    params = SampleParams() if params is None else params
    if not isinstance(params, SampleParams):
        raise SynVAInputError(f"params must be a SampleParams, got {type(params).__name__}")
    check_seed(seed)
    _check_scheduler(scheduler)
    if workers > 1 and scheduler is None:
        _check_spawnable(workers)
    root = check_output_dir(out, kind="dataset", arg="out", mode="update")
    root.mkdir(parents=True, exist_ok=True)
    params_dict = to_dict(params)
    config = _config(seed, healthy_fraction, params_dict, vessel, sac)
    _check_config(root, config)
    t0 = time.perf_counter()
    # the card is written first, so that a resumed run can check its settings
    prev = read_record(root / "dataset.json") or {}
    write_bytes_atomic(root / "dataset.json", json_bytes({**prev, "config": config,
                                                          "n": max(n, int(prev.get("n", 0))),
                                                          "complete": False}))

    done = {}
    for i in range(n):
        rec = read_record(root / "records" / f"{sample_id(i)}.json")
        if record_is_complete(root, rec, verify=verify):
            done[sample_id(i)] = rec
    # keep complete records beyond n too (a dataset that was generated larger)
    for p in sorted((root / "records").glob("sample_*.json")) if (root / "records").is_dir() else []:
        if p.stem not in done:
            rec = read_record(p)
            if rec is not None and rec.get("index", n) >= n and record_is_complete(root, rec, verify=verify):
                done[p.stem] = rec
            else:
                p.unlink()
    redone = _clean_strays(root, set(done))
    todo = [sample_plan(seed, i, healthy_fraction) for i in range(n) if sample_id(i) not in done]
    if vessel_gen is not None or vessel != "p1" or sac_name != "p1":
        name = vessel if vessel_gen is None else config["source"]["vessel"]
        todo = [{**t, "vessel": name, **({"sac": sac_name} if sac_name != "p1" else {})} for t in todo]
    if max_new is not None:
        todo = todo[:check_int("max_new", max_new, lo=0)]
    log.info("dataset %s: %d done, %d to generate, %d stray entries removed", root, len(done), len(todo), redone)

    from tqdm.auto import tqdm

    failures = 0
    bar = tqdm(total=len(todo), desc="samples", unit="sample", disable=not progress or not todo, smoothing=0.1)
    try:
        if not todo:
            it = iter(())
        elif scheduler is not None:
            it = _run_dask(todo, root, params_dict, workers, scheduler, sac, vessel_gen)
        elif workers == 1:
            it = (make_one(str(root), t, params_dict, sac, vessel_gen) for t in todo)
        else:
            it = _run_pool(todo, root, params_dict, workers, sac, vessel_gen)
        for rec in it:
            done[rec["id"]] = rec
            failures += rec["status"] == "failed"
            bar.update(1)
            bar.set_postfix(failed=failures, refresh=False)
    finally:
        bar.close()
    card = write_index(root, config=config, n=max(n, int(prev.get("n", 0))),
                       seconds=time.perf_counter() - t0)
    return card


def _drop_timings(obj):
    if isinstance(obj, dict):
        return {k: _drop_timings(v) for k, v in obj.items() if "seconds" not in k}
    if isinstance(obj, list):
        return [_drop_timings(v) for v in obj]
    return obj


def content_digest(root) -> dict:
    """One SHA-256 per finished index, over its record and its files with the timing keys left out.

    Two dataset folders hold the same samples exactly when their digests are equal; this is how the
    tests compare runs with different worker counts, schedulers or interruptions.

    Parameters
    ----------
    root : str or Path
        A dataset folder.

    Returns
    -------
    dict
        Sample id to hex digest.
    """
    root = Path(root)
    out = {}
    for rec in read_records(root):
        h = hashlib.sha256(json.dumps(_drop_timings({k: v for k, v in rec.items() if k != "files"}),
                                      sort_keys=True).encode())
        folder = root / "samples" / rec["id"]
        if rec["status"] == "ok":
            for p in sorted(folder.iterdir()):
                data = p.read_bytes()
                if p.suffix == ".json":
                    data = json.dumps(_drop_timings(json.loads(data)), sort_keys=True).encode()
                h.update(p.name.encode() + b"\0" + data)
        out[rec["id"]] = h.hexdigest()
    return out


__all__ = ["generate", "make_one", "sample_plan", "sample_id", "record_is_complete", "folder_hashes", "content_digest"]
