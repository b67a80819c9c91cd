"""``make tables``' SynVA-A2 scaling study: validation loss against training compute, and the share of
argmax decodes that give a valid sac, for the knobs that set what a CPU-scale A2 can learn.

Run: python -m figures.a2_scaling [--vessels 800] [--steps 1500] [--workers 2] [--decode-cases 20]

- Data: a corpus of SynVA-P1 sacs (:mod:`synva_lite.a2.corpus`: four ostia and sacs per P1 vessel,
  vessel seeds from one million on); the first 30 vessels' sacs are held out for the validation loss.
- Knobs, each around one base configuration (1,000 training sacs, 80 sac faces, the paper's prefix of
  every vessel face with an ostium vertex, OPT 3 x 128, AMT resolution 256), every run the same number
  of optimizer steps (batch 4):
  training set size 200 / 1,000 / 3,000 sacs; sac face budget 48 / 80 / 160; the prefix (all ostium
  faces, or one face per ring edge); the model 2 x 96 / 3 x 128 / 4 x 192; the resolution 128 / 256.
- Validity: one argmax decode on each of the ``--decode-cases`` held-out SynVA-P1 test ostia of
  ``figures.table_aneurysm`` (its work folder's split), judged by :mod:`synva_lite.evaluation.sacs`
  (stitches into a sample passing ``validate()``, rim within a quarter ostium diameter, no
  self-intersection), on the kept (lowest validation loss) checkpoint; for the base run also on the
  checkpoints along its curve, with the reasons of the failures.

Writes figures/tables/a2_scaling.md, a2_scaling.csv and figures/a2_scaling.png. The work folder
(``--work``, default out/a2_scaling) keeps the corpus, the models and every finished run.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path

from figures._common import HERE, parse

#: the base configuration and the knobs: run name -> (A2Params overrides, training sacs)
BASE = {"max_faces": 80, "prefix": "ostium_faces", "layers": 3, "hidden": 128, "heads": 4, "ffn": 512,
        "resolution": 256}
RUNS = {
    "base": ({}, 1000),
    "data_200": ({}, 200),
    "data_3000": ({}, 3000),
    "faces_48": ({"max_faces": 48, "min_faces": 48}, 1000),
    "faces_160": ({"max_faces": 160, "max_tokens": 3072}, 1000),
    "prefix_ring_edges": ({"prefix": "ring_edges"}, 1000),
    "model_2x96": ({"layers": 2, "hidden": 96, "heads": 4, "ffn": 384}, 1000),
    "model_4x192": ({"layers": 4, "hidden": 192, "heads": 6, "ffn": 768}, 1000),
    "resolution_128": ({"resolution": 128}, 1000),
    "role_embedding": ({"role_embedding": True}, 1000),
}
KNOBS = {  # plot panel -> runs in order
    "training sacs": ["data_200", "base", "data_3000"],
    "sac faces": ["faces_48", "base", "faces_160"],
    "prefix": ["base", "prefix_ring_edges"],
    "model": ["model_2x96", "base", "model_4x192"],
    "resolution": ["resolution_128", "base"],
    "role embedding": ["base", "role_embedding"],
}
HELD_OUT_VESSELS = 30  # their sacs give the validation loss


def params_of(name: str, ctx: dict):
    from synva_lite.a2 import A2Params

    over, _ = RUNS[name]
    cfg = {**BASE, **over}
    return A2Params(**cfg, steps=ctx["steps"], eval_every=max(1, ctx["steps"] // 6), threads=1, seed=0,
                    min_new_tokens=min(150, 2 * cfg["max_faces"]))


def _cases(ctx: dict, p, *, train: int | None = None, val: bool = False):
    """The corpus cases for ``p``'s face budget and prefix, cached per (faces, prefix)."""
    import pickle

    from synva_lite.a2.corpus import load_cases

    key = f"cases_f{p.min_faces}-{p.max_faces}_{p.prefix}_{'val' if val else 'train'}.pkl"
    cache = Path(ctx["work"]) / "cache" / key
    if cache.is_file():
        cases = pickle.loads(cache.read_bytes())
    else:
        cut = ctx["first_seed"] + HELD_OUT_VESSELS
        cases, _ = load_cases(ctx["corpus"], p, vessel_seeds=(0, cut) if val else (cut, 10**8), progress=True)
        from synva_lite.io import write_bytes_atomic

        write_bytes_atomic(cache, pickle.dumps(cases))
    return cases[:train] if train is not None else cases


def _held_out(ctx: dict):
    from synva_lite.evaluation.sacs import HeldOutCase
    from synva_lite.sample import load_sample

    split = json.loads((Path(ctx["p1"]) / "split.json").read_text())
    ids = split["test"][: ctx["decode_cases"]]
    return [HeldOutCase.from_sample(load_sample(Path(ctx["p1"]) / "samples" / i), i) for i in ids]


def validity(gen, cases, seed: int = 0) -> dict:
    """One argmax decode per held-out ostium: the share that succeeds and the failures by reason."""
    import re

    from synva_lite.evaluation import sacs as E

    rows = [E.evaluate_case(c, E.a2_method(gen), name="a2", rng=seed) for c in cases]
    why: dict = {}
    for r in rows:
        if not r["success"]:
            k = re.sub(r"\d+(\.\d+)?", "N", r["error"])[:90]
            why[k] = why.get(k, 0) + 1
    return {"valid": sum(r["success"] for r in rows), "cases": len(rows), "failures": why,
            "decode_seconds": round(sum(r["seconds"] for r in rows), 1)}


def run_job(name: str, ctx: dict) -> dict:
    import torch

    from synva_lite.a2 import A2Generator, A2Model, train_a2

    torch.set_num_threads(1)
    t0 = time.perf_counter()
    p = params_of(name, ctx)
    n_train = RUNS[name][1]
    tr = _cases(ctx, p, train=n_train)
    va = _cases(ctx, p, val=True)
    snaps = []
    gen, hist = train_a2(tr, p, val=va, progress=False, snapshots=snaps if name == "base" else None)
    models = Path(ctx["work"]) / "models"
    gen.save(models / f"{name}.pt")
    held = _held_out(ctx)
    res = {"name": name, "params": p.to_dict(), "train_cases": len(tr), "val_cases": len(va),
           "curve": hist["curve"], "best_val_loss": min(c["val_loss"] for c in hist["curve"]),
           "train_seconds": round(hist["seconds"], 1), "tokens_per_second": round(hist["tokens_per_second"]),
           "validity": validity(gen, held)}
    if snaps:  # validity along the base run's curve
        along = []
        for step, state in snaps:
            m = A2Model(p)
            m.load_state_dict(state)
            m.eval()
            along.append({"step": step, **validity(A2Generator(m), held)})
        res["validity_along"] = along
    res["seconds"] = round(time.perf_counter() - t0, 1)
    from synva_lite.io import json_bytes, write_bytes_atomic

    write_bytes_atomic(Path(ctx["work"]) / "runs" / f"{name}.json", json_bytes(res))
    return res


def redecode(ctx: dict, results: dict) -> dict:
    """The validity of every finished run again, from its saved model, with today's decoder (the
    decoding grammar can change after a run was trained)."""
    from synva_lite.a2 import A2Generator
    from synva_lite.io import json_bytes, write_bytes_atomic

    held = _held_out(ctx)
    for name, res in results.items():
        gen = A2Generator.load(Path(ctx["work"]) / "models" / f"{name}.pt")
        res["validity"] = validity(gen, held)
        res["redecoded"] = True
        write_bytes_atomic(Path(ctx["work"]) / "runs" / f"{name}.json", json_bytes(res))
    return results


def long_run(ctx: dict, every: int = 4) -> dict | None:
    """The committed checkpoint's training (``figures.train_a2``, same work folder): its validation
    curve, and the validity of every ``every``-th saved snapshot and of the last, with today's decoder."""
    from synva_lite.a2 import A2Generator, A2Model, A2Params
    from synva_lite.checkpoint import load_checkpoint

    path = Path(ctx["work"]) / "train_a2.json"
    snaps = sorted((Path(ctx["work"]) / "train_a2_snapshots").glob("step_*.pt"))
    if not path.is_file() or not snaps:
        return None
    info = json.loads(path.read_text())
    held = _held_out(ctx)
    along = []
    for f in snaps[every - 1::every] + ([snaps[-1]] if len(snaps) % every else []):
        ck = load_checkpoint(f, format="synva-a2-1")
        m = A2Model(A2Params(**{**ck["params"], "device": "cpu"}))
        m.load_state_dict(ck["state_dict"])
        m.eval()
        along.append({"step": int(f.stem.split("_")[1]), **validity(A2Generator(m), held)})
    info["validity_along"] = along
    return info


def run_all(ctx: dict, workers: int, names) -> dict:
    from tqdm.auto import tqdm

    runs = Path(ctx["work"]) / "runs"
    runs.mkdir(parents=True, exist_ok=True)
    done = {n: json.loads((runs / f"{n}.json").read_text()) for n in names if (runs / f"{n}.json").is_file()}
    todo = [n for n in names if n not in done]
    # the case caches are written once, before the runs read them side by side
    for n in todo:
        p = params_of(n, ctx)
        _cases(ctx, p)
        _cases(ctx, p, val=True)
    bar = tqdm(total=len(todo), desc="A2 scaling runs", unit="run", disable=not todo)
    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as pool:
        running = {pool.submit(run_job, n, ctx): n for n in todo}
        while running:
            fin, _ = wait(running, return_when=FIRST_COMPLETED)
            for fu in fin:
                done[running.pop(fu)] = fu.result()
                bar.update(1)
    return done


def plot(results: dict, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, len(KNOBS), figsize=(4 * len(KNOBS), 7), constrained_layout=True)
    for j, (knob, names) in enumerate(KNOBS.items()):
        ax, bx = axes[0, j], axes[1, j]
        names = [n for n in names if n in results]
        for n in names:
            r = results[n]
            ax.plot([c["train_tokens"] / 1e6 for c in r["curve"]], [c["val_loss"] for c in r["curve"]], marker=".",
                    label=n)
        long = results.get("_long")
        if long:
            ax.plot([c["train_tokens"] / 1e6 for c in long["curve"]], [c["val_loss"] for c in long["curve"]],
                    color="grey", ls="--", lw=1, label="committed checkpoint (its own settings)")
        ax.set_title(knob)
        ax.set_xlabel("training tokens (millions)")
        ax.set_ylabel("validation loss (nats per sac token)")
        ax.legend(fontsize=8)
        v = [100 * results[n]["validity"]["valid"] / results[n]["validity"]["cases"] for n in names]
        bx.bar(range(len(names)), v, color="#4c72b0")
        bx.set_xticks(range(len(names)), names, rotation=20, fontsize=8)
        bx.set_ylim(0, 100)
        bx.set_ylabel("valid argmax decodes (%)")
    fig.suptitle("SynVA-A2 at CPU scale: held-out loss against training tokens (top), valid sacs (bottom)")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def write(results: dict, ctx: dict, header: list, tables: Path) -> Path:
    import pandas as pd

    rows = []
    for n in RUNS:
        if n not in results:
            continue
        r = results[n]
        p = r["params"]
        rows.append({"run": n, "training sacs": r["train_cases"], "sac faces": p["max_faces"], "prefix": p["prefix"],
                     "model": f"{p['layers']} x {p['hidden']}", "resolution": p["resolution"],
                     "tokens per s": r["tokens_per_second"], "train min": round(r["train_seconds"] / 60, 1),
                     "best val loss": round(r["best_val_loss"], 3),
                     "valid decodes": f"{r['validity']['valid']}/{r['validity']['cases']}"})
    df = pd.DataFrame(rows)
    md = list(header) + ["", "| " + " | ".join(df.columns) + " |", "|" + "---|" * len(df.columns)]
    md += ["| " + " | ".join(str(x) for x in row) + " |" for row in df.itertuples(index=False)]
    base = results.get("base", {})
    if base.get("validity_along"):
        md += ["", "### The base run: validity along its curve" + (" (decoded when it was trained, with the "
                                                                     "token-structure grammar only)"
                                                                     if base.get("redecoded") else ""), "",
               "| step | validation loss | valid decodes | why the others failed |", "|---|---|---|---|"]
        loss = {c["step"]: c["val_loss"] for c in base["curve"]}
        for a in base["validity_along"]:
            why = "; ".join(f"{k} x {v}" for k, v in sorted(a["failures"].items(), key=lambda kv: -kv[1]))
            md.append(f"| {a['step']} | {loss.get(a['step'], float('nan')):.3f} | {a['valid']}/{a['cases']} | {why} |")
    long = ctx.get("long_run")
    if long:
        p = long["params"]
        loss = {c["step"]: c["val_loss"] for c in long["curve"]}
        md += ["", f"### The committed checkpoint's training: {p['steps']} steps (`python -m figures.train_a2`, "
                   f"{long['train_seconds'] / 60:.0f} min of training)", "",
               f"Its configuration: {p['max_faces']} sac faces, the {p['prefix'].replace('_', '-')} prefix, OPT "
               f"{p['layers']} x {p['hidden']}, resolution {p['resolution']}, role embedding {p['role_embedding']}; "
               "the same held-out loss and ostia as above, decoded with today's decoder.", "",
               "| step | validation loss | valid decodes | why the others failed |", "|---|---|---|---|"]
        for a in long["validity_along"]:
            why = "; ".join(f"{k} x {v}" for k, v in sorted(a["failures"].items(), key=lambda kv: -kv[1]))
            near = min(loss, key=lambda k: abs(k - a["step"])) if loss else None
            md.append(f"| {a['step']} | {loss.get(near, float('nan')):.3f} | {a['valid']}/{a['cases']} | {why} |")
    md += ["", "### Why the kept checkpoints' decodes failed", ""]
    for n in RUNS:
        if n in results:
            f = results[n]["validity"]["failures"]
            md.append(f"- {n}: " + ("; ".join(f"{v} x `{k}`" for k, v in sorted(f.items(), key=lambda kv: -kv[1]))
                                    or "none"))
    tables.mkdir(parents=True, exist_ok=True)
    (tables / "a2_scaling.md").write_text("\n".join(md) + "\n")
    df.to_csv(tables / "a2_scaling.csv", index=False)
    return tables / "a2_scaling.md"


def main():
    a = parse(__doc__.splitlines()[0],
              **{"vessels": (int, 800, "P1 vessels of the corpus (four sacs each)"),
                 "steps": (int, 1500, "optimizer steps of every run (batch 4)"),
                 "workers": (int, 2, "runs side by side (one thread each)"),
                 "decode-cases": (int, 20, "held-out P1 ostia decoded per checkpoint"),
                 "runs": (str, ",".join(RUNS), "comma-separated run names"),
                 "redecode": (int, 0, "1: decode every finished run's saved model again with the current decoder"),
                 "work": (str, str(HERE.parent / "out" / "a2_scaling"), "work folder (resumable)"),
                 "corpus": (str, "", "the P1 sac corpus folder (default: <work>/corpus; made or completed here)"),
                 "aneurysm-work": (str, str(HERE.parent / "out" / "aneurysm"),
                                   "figures.table_aneurysm's work folder (its held-out P1 ostia)")})
    from figures.table_aneurysm import prepare
    from synva_lite.a2.corpus import build_corpus

    t0 = time.perf_counter()
    work = Path(a.work)
    corpus = Path(a.corpus) if a.corpus else work / "corpus"
    info = build_corpus(corpus, a.vessels, workers=a.workers, progress=True)
    actx = prepare(Path(a.aneurysm_work), 220, 20, a.workers)
    ctx = {"work": str(work), "corpus": str(corpus), "first_seed": info["first_seed"], "steps": a.steps,
           "decode_cases": a.decode_cases, "p1": actx["p1"]}
    t_data = time.perf_counter() - t0
    names = [n for n in a.runs.split(",") if n]
    bad = [n for n in names if n not in RUNS]
    if bad:
        raise SystemExit(f"--runs: unknown {bad}; known: {list(RUNS)}")
    results = run_all(ctx, a.workers, names)
    if a.redecode:
        results = redecode(ctx, results)
    ctx["long_run"] = long_run(ctx)
    cmd = (f"python -m figures.a2_scaling --vessels {a.vessels} --steps {a.steps} --workers {a.workers} "
           f"--decode-cases {a.decode_cases}")
    header = [
        "# SynVA-A2 scaling study at CPU scale",
        "",
        f"- `{cmd}`: {(time.perf_counter() - t0) / 60:.1f} min on 2 cores (data {t_data / 60:.1f} min; finished "
        "runs are reused, so the minutes count only this call). Corpus: "
        f"{info['sacs']} P1 sacs from {info['vessels']} vessels, {info['seconds_per_sac']} s per sac on one core "
        "(four sacs per vessel).",
        f"- Every run: {a.steps} optimizer steps of batch 4, one thread; the validation loss (nats per sac token) on "
        f"the held-out corpus sacs every {max(1, a.steps // 6)} steps, and the kept checkpoint is the lowest.",
        f"- Valid decodes: one argmax decode on each of the {a.decode_cases} held-out SynVA-P1 test ostia of "
        "`figures/tables/aneurysm.md`, with the true vessel and ostium; success as `synva_lite.evaluation.sacs` "
        "defines it.",
        "- Reading it: at this compute no knob gives a valid decode, and the training set size (200 to 3,000), "
        "the face budget and the model size move the loss by 0.1 nats at most; the two that move it are the "
        "resolution (128: 3.67 against 4.44, most of it the smaller vocabulary) and the role embedding (3.83 "
        "against 4.44 at the same resolution). At equal steps the 2 x 96 model matches 3 x 128 in 58 % of the "
        "time and 4 x 192 is no better: the runs are compute-bound, not capacity-bound.",
        "- The choice (`figures/train_a2.py`): the role embedding and resolution 128 (the two measured gains), "
        "the ring-edge prefix (4.41 against 4.44, and 25 % fewer tokens per step), 80 sac faces (48 leaves "
        "sacs with one interior vertex where the ring is long, 160 costs 1.8 x the time for 0.05 nats), 3 x 128 "
        "(the smaller model's speed matters less once training runs 8,000 steps), and all 2,982 corpus sacs "
        "(more data costs nothing per step). Its own curve is below.",
    ]
    md = write(results, ctx, header, Path(a.out) / "tables")
    plot({**results, "_long": ctx["long_run"]}, Path(a.out) / "a2_scaling.png")
    print(md.read_text())


if __name__ == "__main__":
    main()
