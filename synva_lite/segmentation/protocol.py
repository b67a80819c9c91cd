"""The paper's downstream protocol (Appendix "Downstream Task"), at CPU scale, on real test cases.

Eleven training configurations, all evaluated on one fixed real test split:

- real only, on 10, 25, 50, 75 and 100 % of the real training split (nested, stratified prefixes);
- synthetic pretraining on SynVA-P1 samples, then fine-tuning on each of those fractions;
- synthetic only (the pretrained model itself).

Each training subset keeps 10 % of its cases for validation (the paper), which picks the epoch
whose weights are kept; the synthetic dataset's own split gives the synthetic validation part (the
paper: 40,000 / 10,000). No mixed batches. Optional extra sources (``synthetic={"tree": ...}``,
multi-bifurcation procedural trees) add their synthetic-only row and fine-tuned rows.

Every run is one job with its own seed and one torch thread, so that a run's result does not depend
on how many jobs run side by side; finished runs are stored as ``out/runs/<name>.json`` (the
pretrained weights, and those fine-tuned on all the real training cases, as ``out/models/<name>.pt``)
and a rerun skips them (resumable).
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import dataclass, field, replace
from pathlib import Path


from ..errors import SynVAInputError, check_int, check_range
from ..io import json_bytes, write_bytes_atomic
from ..output import check_output_dir, write_marker
from .metrics import CLASS_NAMES
from .train import TrainParams
from ..torch_state import torch_state

#: the real-data fractions of the paper's table
FRACTIONS = (0.1, 0.25, 0.5, 0.75, 1.0)


@dataclass(frozen=True)
class ProtocolParams:
    """Settings of :func:`run_protocol`.

    Attributes
    ----------
    fractions : tuple of float
        Real-data fractions (the paper's five).
    seeds : tuple of int
        One run per seed and configuration (mean and spread reported).
    val_fraction : float
        Part of each real training subset held out for validation (the paper: 0.1).
    real, pretrain : TrainParams
        Recipes of the runs on real data (from scratch and fine-tuning) and of synthetic
        pretraining; their ``seed`` is replaced by the run's seed and ``threads`` by 1.
    extra_fractions : tuple of float
        Fractions fine-tuned from the extra synthetic sources (besides ``"p1"``).
    workers : int
        Runs side by side (processes of one thread each).
    synthetic_val_max : int or None
        At most this many clouds of a synthetic dataset's validation split are predicted after each
        pretraining epoch (evenly spaced over its sorted ids; None: all). Validation only picks the
        kept epoch; predicting every full 8-25k-point procedural tree each epoch cost more than the
        training itself (17-20 min of a 20-min pretraining run at 30 clouds).
    """

    fractions: tuple = FRACTIONS
    seeds: tuple = (0, 1, 2)
    val_fraction: float = 0.1
    real: TrainParams = field(default_factory=lambda: TrainParams(epochs=20, threads=1))
    pretrain: TrainParams = field(default_factory=lambda: TrainParams(epochs=6, threads=1))
    extra_fractions: tuple = (0.1,)
    workers: int = 2
    synthetic_val_max: int | None = 16

    def __post_init__(self):
        if not self.fractions or not self.seeds:
            raise SynVAInputError("fractions and seeds must not be empty")
        for f in (*self.fractions, *self.extra_fractions):
            check_range("fractions", f, 0.0, 1.0, lo_open=True)
        for s in self.seeds:
            check_int("seeds", s, lo=0)
        check_range("val_fraction", self.val_fraction, 0.0, 1.0, hi_open=True)
        check_int("workers", self.workers, lo=1)
        if self.synthetic_val_max is not None:
            check_int("synthetic_val_max", self.synthetic_val_max, lo=1)
        for k in ("real", "pretrain"):
            if not isinstance(getattr(self, k), TrainParams):
                raise SynVAInputError(f"{k} must be a TrainParams")


def evenly_spaced(items: list, n: int | None) -> list:
    """At most ``n`` items of ``items``, evenly spaced (first and last included); all when ``n`` is None.

    Parameters
    ----------
    items : list
    n : int or None

    Returns
    -------
    list
        ``items`` itself when it has at most ``n`` entries.
    """
    if n is None or len(items) <= n:
        return items
    if n == 1:
        return [items[0]]
    idx = sorted({round(i * (len(items) - 1) / (n - 1)) for i in range(n)})
    return [items[i] for i in idx]


#: How the table names a synthetic source (others by their key): SynVA's modular sources
#: (``dataset.generate(vessel=..., sac=...)``).
SOURCE_NAMES = {"v1": "V1 vessels", "intra": "IntrA healthy vessels", "a1": "A1 sacs"}


def label(kind: str, source: str | None, fraction: float | None) -> str:
    """The table's row name of a configuration (the paper's wording).

    Parameters
    ----------
    kind : {"real", "finetune", "synthetic"}
    source : str or None
        The synthetic source (``"p1"``, ``"tree"``, a key of :data:`SOURCE_NAMES` ...); None for
        real-only runs.
    fraction : float or None
        The real-data fraction; None for synthetic-only runs.

    Returns
    -------
    str
    """
    pct = None if fraction is None else f"{100 * fraction:g} % real data"
    name = SOURCE_NAMES.get(source, source)
    src = {"p1": "Synthetic", None: "Synthetic"}.get(source, f"Synthetic ({name})")
    if kind == "real":
        return pct
    if kind == "finetune":
        return f"{src} pretraining + {pct}"
    return "100 % synthetic data" if source == "p1" else f"100 % synthetic data ({name})"


def jobs(params: ProtocolParams, sources=("p1",)) -> list:
    """The runs of the protocol, pretraining first.

    Parameters
    ----------
    params : ProtocolParams
    sources : tuple of str
        Synthetic sources; ``"p1"`` gets every fraction fine-tuned, the others
        ``params.extra_fractions``.

    Returns
    -------
    list of dict
        ``name``, ``kind``, ``source``, ``fraction``, ``seed`` and ``requires`` (the pretraining
        run a fine-tuning run starts from).
    """
    out = []
    for src in sources:
        for s in params.seeds:
            out.append({"name": f"synthetic_{src}_s{s}", "kind": "synthetic", "source": src, "fraction": None,
                        "seed": int(s), "requires": None})
    for s in params.seeds:
        for f in params.fractions:
            out.append({"name": f"real_{round(100 * f):03d}_s{s}", "kind": "real", "source": None, "fraction": f,
                        "seed": int(s), "requires": None})
    for src in sources:
        for s in params.seeds:
            for f in (params.fractions if src == "p1" else params.extra_fractions):
                out.append({"name": f"finetune_{src}_{round(100 * f):03d}_s{s}", "kind": "finetune", "source": src,
                            "fraction": f, "seed": int(s), "requires": f"synthetic_{src}_s{s}"})
    return out


def _digest(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _recipe(job, params: ProtocolParams) -> TrainParams:
    base = params.pretrain if job["kind"] == "synthetic" else params.real
    return replace(base, seed=job["seed"], threads=1)


def run_job(job: dict, ctx: dict) -> dict:
    """Train one configuration and evaluate it on the real test split (runs in a worker process).

    Parameters
    ----------
    job : dict
        One entry of :func:`jobs` (with its ``digest``).
    ctx : dict
        ``real_root``, ``split`` (``train``/``test`` ids), ``synthetic`` (source -> dataset folder),
        ``out`` and ``params`` (the :class:`ProtocolParams`).

    Returns
    -------
    dict
        The run's row (also written to ``out/runs/<name>.json``).
    """
    from .data import fraction, holdout, load_clouds
    from .train import evaluate, load_model, save_model, train

    with torch_state(threads=1):
        params: ProtocolParams = ctx["params"]
        p = _recipe(job, params)
        out = Path(ctx["out"])
        t0 = time.perf_counter()
        init = None
        if job["kind"] == "synthetic":
            src = ctx["synthetic"][job["source"]]
            if isinstance(src, dict):  # a subset of a dataset: its train and validation ids
                tr, va = load_clouds(src["root"], ids=src["train"]), load_clouds(src["root"], ids=src["val"])
            else:
                tr, va = load_clouds(src, split="train"), load_clouds(src, split="test")
            va = evenly_spaced(va, params.synthetic_val_max)
        else:
            ids = fraction(ctx["split"]["train"], job["fraction"])
            tr_ids, va_ids = holdout(ids, params.val_fraction)
            tr, va = load_clouds(ctx["real_root"], tr_ids), load_clouds(ctx["real_root"], va_ids)
            if job["kind"] == "finetune":
                init = load_model(out / "models" / f"{job['requires']}.pt")
        model, hist = train(tr, p, val=va or None, init=init, progress=False)
        if job["kind"] == "synthetic" or (job["kind"] == "finetune" and job["fraction"] == 1.0):
            save_model(model, out / "models" / f"{job['name']}.pt")
        rep = evaluate(model, load_clouds(ctx["real_root"], ctx["split"]["test"]))
        row = {**{k: job[k] for k in ("name", "kind", "source", "fraction", "seed")},
               "config": label(job["kind"], job["source"], job["fraction"]), "n_train": len(tr), "n_val": len(va),
               "epochs": len(hist["loss"]), "steps": hist["steps"], "best_epoch": hist["best_epoch"],
               "seconds": round(time.perf_counter() - t0, 1), "points_per_second": round(hist["points_per_second"]),
               "miou": rep["miou"], "macc": rep["macc"], "allacc": rep["allacc"],
               **{f"iou_{c}": rep["iou"][c] for c in CLASS_NAMES}, **{f"acc_{c}": rep["acc"][c] for c in CLASS_NAMES},
               "test_cases": rep["samples"], "digest": job["digest"]}
        data = json_bytes(row)
        write_bytes_atomic(out / "runs" / f"{job['name']}.json", data)
        return json.loads(data)  # the row exactly as a resumed run reads it


def run_protocol(real_root, split: dict, synthetic: dict, out, params: ProtocolParams | None = None, *,
                 select=None, progress: bool = True):
    """Run (or resume) every configuration; returns the per-run rows as a pandas DataFrame.

    Parameters
    ----------
    real_root : path
        Converted real cases (``synva convert``), the ids of ``split`` among them.
    split : dict
        ``{"train": ordered ids, "test": ids}`` (:func:`~synva_lite.segmentation.data.stratified_split`).
    synthetic : dict
        ``{source: dataset folder}`` with a ``split.json`` each (train, and test used as
        validation), or ``{source: {"root": folder, "train": ids, "val": ids}}`` for a part of a
        dataset; ``"p1"`` is required, others (e.g. ``"tree"``) add rows.
    out : path
        Working folder: ``runs/*.json``, ``models/*.pt``, ``split.json``.
    params : ProtocolParams, optional
    select : callable, optional
        Keeps only the runs (entries of :func:`jobs`) for which it is true, and the pretraining
        they start from (e.g. the synthetic-data scaling curve runs no real-only configuration).
    progress : bool

    Returns
    -------
    pandas.DataFrame
        One row per (configuration, seed) run.
    """
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    import pandas as pd
    from tqdm.auto import tqdm

    params = ProtocolParams() if params is None else params
    if "p1" not in synthetic:
        raise SynVAInputError("synthetic must name a 'p1' dataset folder")
    for src, root in synthetic.items():
        if isinstance(root, dict):
            if not {"root", "train", "val"} <= set(root) or not root["train"] or not root["val"]:
                raise SynVAInputError(f"synthetic[{src!r}]: a subset needs 'root' and non-empty 'train' and 'val' id lists")
        elif not (Path(root) / "split.json").is_file():
            raise SynVAInputError(f"synthetic[{src!r}]: {root} has no split.json (make it with dataset.split)")
    if not isinstance(split, dict) or not split.get("train") or not split.get("test"):
        raise SynVAInputError("split must have non-empty 'train' and 'test' id lists")
    overlap = set(split["train"]) & set(split["test"])
    if overlap:
        raise SynVAInputError(f"split: {len(overlap)} ids are in both train and test")
    out = check_output_dir(out, kind="protocol", arg="out", mode="update")
    (out / "runs").mkdir(parents=True, exist_ok=True)
    write_marker(out, "protocol")
    write_bytes_atomic(out / "split.json", json_bytes({"train": list(split["train"]), "test": list(split["test"])}))
    ctx = {"real_root": str(real_root), "split": {"train": list(split["train"]), "test": list(split["test"])},
           "synthetic": {k: (dict(root=str(v["root"]), train=list(v["train"]), val=list(v["val"]))
                             if isinstance(v, dict) else str(v)) for k, v in synthetic.items()},
           "out": str(out), "params": params}
    planned = jobs(params, tuple(synthetic))
    if select is not None:
        keep = {j["name"] for j in planned if select(j)}
        keep |= {j["requires"] for j in planned if j["name"] in keep and j["requires"]}
        planned = [j for j in planned if j["name"] in keep]
    todo, rows = {}, {}
    for j in planned:
        j["digest"] = _digest({"job": {k: j[k] for k in ("kind", "source", "fraction", "seed")},
                               "recipe": _recipe(j, params).to_dict(), "split": ctx["split"],
                               "val_fraction": params.val_fraction,
                               **({"synthetic_val_max": params.synthetic_val_max} if j["kind"] == "synthetic" else {}),
                               "synthetic": ctx["synthetic"].get(j["source"]) if j["source"] else None})
        f = out / "runs" / f"{j['name']}.json"
        old = json.loads(f.read_text()) if f.is_file() else None
        model_ok = j["kind"] != "synthetic" or (out / "models" / f"{j['name']}.pt").is_file()
        if old is not None and old.get("digest") == j["digest"] and model_ok:
            rows[j["name"]] = old
        else:
            todo[j["name"]] = j
    bar = tqdm(total=len(todo), desc="protocol runs", unit="run", disable=not progress or not todo)

    def ready(j):
        return j["requires"] is None or j["requires"] in rows

    if params.workers == 1:
        while todo:
            j = next(j for j in todo.values() if ready(j))
            rows[j["name"]] = run_job(j, ctx)
            del todo[j["name"]]
            bar.update(1)
    else:
        with ProcessPoolExecutor(max_workers=params.workers, mp_context=mp.get_context("spawn")) as ex:
            running = {}
            while todo or running:
                for j in [j for j in todo.values() if ready(j)]:
                    running[ex.submit(run_job, j, ctx)] = j["name"]
                    del todo[j["name"]]
                if not running:
                    raise SynVAInputError(f"runs {sorted(todo)} wait for pretraining that never ran")
                done, _ = wait(running, return_when=FIRST_COMPLETED)
                for fut in done:
                    name = running.pop(fut)
                    rows[name] = fut.result()
                    bar.update(1)
    bar.close()
    return pd.DataFrame([rows[j["name"]] for j in planned])


METRICS = ("miou", "macc", "allacc", "iou_vessel", "iou_aneurysm", "iou_ostium")


def summarise(runs):
    """One row per configuration: mean and standard deviation (over seeds) of each metric, in percent.

    Parameters
    ----------
    runs : pandas.DataFrame or list of dict
        The rows of :func:`run_protocol`.

    Returns
    -------
    pandas.DataFrame
        ``config``, ``kind``, ``source``, ``fraction``, ``seeds``, ``n_train``, ``seconds`` and, for
        each of :data:`METRICS`, its mean and ``<metric>_std``; real-only rows first, then
        fine-tuned, then synthetic-only, extra sources last.
    """
    import pandas as pd

    df = pd.DataFrame(runs)
    rank = {"real": 0, "finetune": 1, "synthetic": 2}
    df = df.assign(_k=df.kind.map(rank), _s=(df.source.fillna("p1") != "p1").astype(int),
                   _f=df.fraction.fillna(2.0))
    out = []
    for cfg, g in df.sort_values(["_s", "_k", "_f"]).groupby("config", sort=False):
        r = {"config": cfg, "kind": g.kind.iloc[0], "source": g.source.iloc[0], "fraction": g.fraction.iloc[0],
             "seeds": len(g), "n_train": int(g.n_train.iloc[0]), "seconds": float(g.seconds.mean())}
        for m in METRICS:
            r[m] = 100 * float(g[m].mean())
            r[m + "_std"] = 100 * float(g[m].std(ddof=1)) if len(g) > 1 else float("nan")
        out.append(r)
    return pd.DataFrame(out)


__all__ = ["ProtocolParams", "FRACTIONS", "METRICS", "SOURCE_NAMES", "jobs", "label", "run_job", "run_protocol", "summarise"]
