"""``make tables``: the paper's Tables "Quantitative comparison of SynVA-A1 and SynVA-A2" and
"Comparison of SynVA-A2 training configurations" at CPU scale.

Run: python -m figures.table_aneurysm [--n-p1 220] [--n-p1-test 20] [--seeds 2] [--a2-ft-epochs 20]
     [--a2-nopc-steps 1000] [--a2-snap 0] [--workers 2]

- Held-out ostia: ``--n-p1-test`` SynVA-P1 samples (a split of ``--n-p1`` generated ones) and the 20
  real IntrA test cases of ``data_fetch/splits/intra_annotated.json``; every method is conditioned on
  the ground-truth ostium (ring and normal) and vessel of the case (:mod:`synva_lite.evaluation.sacs`).
- Training: SynVA-P1 training sacs (synthetic), then the 60 real training cases (fine-tuning at a
  tenth of the learning rate), as the paper does for both models; 10 % of each training set is held
  out for validation (the epoch with the lowest validation loss is kept for A2). SynVA-A2's synthetic
  training is the committed checkpoint ``models/a2_p1.pt`` (``python -m figures.train_a2``, on the
  P1 sac corpus of ``figures.a2_scaling``), which this script evaluates and fine-tunes.
- Methods: SynVA-P1's own sac generator (the baseline, no training); SynVA-A1 with every part of the
  paper (``A1Params.paper()``: vessel branch, interface losses, latent 108), conditioned on the true
  sac's nine descriptors (the paper's paired evaluation); SynVA-A2 synthetic only, synthetic + real
  fine-tuning, and synthetic without the point-cloud condition (the paper's ablation).
- Units: the normalised units of the sample format (each case's segment fills [-1, 1]).

Writes figures/tables/aneurysm.md, aneurysm.csv (per method, domain and subset) and
aneurysm_cases.csv (every evaluated case). The work folder (``--work``, default out/aneurysm) keeps
the data, the models and every finished run, so an interrupted run resumes.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path

import numpy as np

from figures._common import HERE, parse, real_data

SPLIT = HERE.parent / "data_fetch" / "splits" / "intra_annotated.json"
#: the paper's Table "A1 vs A2" on real test cases: (SynVA-A1 N=100, SynVA-A1 n=66, SynVA-A2 n=66)
PAPER = {
    "A_A": (0.1560, 0.1634, 0.1963), "A_CH": (0.1539, 0.1606, 0.1986), "D_max": (0.0842, 0.0866, 0.1028),
    "H_max": (0.0796, 0.0826, 0.1100), "H_ortho": (0.0715, 0.0764, 0.1035), "V_A": (0.0214, 0.0224, 0.0330),
    "V_CH": (0.0214, 0.0224, 0.0257), "W_max": (0.0574, 0.0581, 0.0694), "W_ortho": (0.0567, 0.0572, 0.0703),
    "chamfer": (0.0864, 0.0919, 0.1001),
}
METHODS = {  # run name prefix -> table label
    "p1": "SynVA-P1 sac generator",
    "a1_synreal": "SynVA-A1 (syn + real)",
    "a1_syn": "SynVA-A1 (syn only)",
    "a2_synreal": "SynVA-A2 (syn + real)",
    "a2_syn": "SynVA-A2 (syn only)",
    "a2_nopc": "SynVA-A2 (syn, no point cloud)",
}


# ---- data --------------------------------------------------------------------------------------

def _samples(root: Path, ids):
    from synva_lite.sample import load_sample

    return [(sid, load_sample(root / "samples" / sid)) for sid in ids]


def _splits(ctx) -> dict:
    p1 = json.loads((Path(ctx["p1"]) / "split.json").read_text())
    real = json.loads(Path(ctx["split"]).read_text())
    return {"p1_train": p1["train"], "p1_test": p1["test"][: ctx["n_p1_test"]], "real_train": real["train"],
            "real_test": real["test"]}


def _a2_cases(pairs, params):
    from synva_lite.a2.data import case_from_sample
    from synva_lite.errors import SynVAInputError

    cases, dropped = [], {}
    for sid, s in pairs:
        try:
            cases.append(case_from_sample(s, params=params, case_id=sid))
        except SynVAInputError as exc:
            dropped[sid] = str(exc)
    return cases, dropped


def _a1_sacs(pairs):
    """A1's training tuples in the samples' normalised units (the units of the evaluation)."""
    from synva_lite.morphology import morphology_of_open_surface

    out = []
    for _, s in pairs:
        v, f, _, _ = s.submesh("aneurysm")
        out.append((v, f, morphology_of_open_surface(v, f).values(), s.submesh("vessel")[0]))
    return out


def _holdout(items, fraction=0.1):
    n = max(1, int(round(fraction * len(items))))
    return items[n:], items[:n]


# ---- one run -----------------------------------------------------------------------------------

def run_job(job: dict, ctx: dict) -> dict:
    """Train (or load) one model, evaluate it on every held-out case, store the rows."""
    import torch

    from synva_lite.evaluation import sacs as E

    torch.set_num_threads(1)
    out = Path(ctx["work"])
    t0 = time.perf_counter()
    sp = _splits(ctx)
    kind, seed = job["kind"], job["seed"]
    info = {"name": job["name"], "kind": kind, "seed": seed}
    models = out / "models"
    models.mkdir(parents=True, exist_ok=True)
    if kind == "p1":
        method = E.p1_method()
    elif kind.startswith("a2"):
        from synva_lite.a2 import A2Generator, A2Params, train_a2

        ck = A2Generator.load(ctx["a2_checkpoint"])
        info["checkpoint_sha256"] = ck.checkpoint_sha256
        if kind == "a2_syn":  # the committed checkpoint (figures.train_a2), as it is
            gen = ck.with_params(snap=ctx["a2_snap"])
            info.update(train_cases=None, dropped=None)
        else:
            if kind == "a2_synreal":  # fine-tuned at a tenth of the learning rate on the real training sacs
                p = A2Params(**{**ck.params.to_dict(), "epochs": ctx["a2_ft_epochs"], "lr": ck.params.lr / 10,
                                "warmup_steps": 10, "steps": 0, "eval_every": 0, "seed": seed, "threads": 1})
                cases, dropped = _a2_cases(_samples(Path(ctx["real"]), sp["real_train"]), p)
                init = ck
            else:  # the paper's ablation: the same recipe without the point cloud, from scratch on the corpus
                from figures.a2_scaling import HELD_OUT_VESSELS
                from synva_lite.a2.corpus import corpus_files, load_cases

                p = A2Params(**{**ck.params.to_dict(), "use_condition": False, "steps": ctx["a2_nopc_steps"],
                                "eval_every": max(1, ctx["a2_nopc_steps"] // 10), "seed": seed, "threads": 1})
                first = int(corpus_files(ctx["a2_corpus"])[0].stem[1:9])
                cases, dropped = load_cases(ctx["a2_corpus"], p, vessel_seeds=(first + HELD_OUT_VESSELS, 10**8))
                val, _ = load_cases(ctx["a2_corpus"], p, vessel_seeds=(0, first + HELD_OUT_VESSELS))
                init = None
            tr, va = (_holdout(cases) if kind == "a2_synreal" else (cases, val))
            gen, hist = train_a2(tr, p, val=va, init=init, progress=False)
            gen.save(models / f"{job['name']}.pt")
            gen = gen.with_params(snap=ctx["a2_snap"])
            info.update(train_cases=len(tr), val_cases=len(va), dropped=len(dropped), best_epoch=hist["best_epoch"],
                        val_loss=min(hist["val_loss"]), train_seconds=round(hist["seconds"], 1),
                        tokens_per_second=round(hist["tokens_per_second"]), steps=hist["steps"])
        method = E.a2_method(gen)
    else:
        from synva_lite import a1

        p = a1.A1Params.paper(k=96, fit_iterations=150, epochs=600, kl_warmup=150, seed=seed, threads=1)
        if kind == "a1_syn":
            pre = a1.prepare_cases(_a1_sacs(_samples(Path(ctx["p1"]), sp["p1_train"])), p, progress=False)
            gen, hist = a1.train_a1(pre, p, progress=False)
            gen.save(models / f"{job['name']}.pt")
        else:  # fine-tuning the synthetic model at a tenth of its learning rate
            gen = a1.A1Generator.load(models / f"a1_syn_s{seed}.pt")
            ft = a1.A1Params(**{**p.__dict__, "lr": p.lr / 10, "epochs": 300, "kl_warmup": 1})
            data = a1.prepare_cases(_a1_sacs(_samples(Path(ctx["real"]), sp["real_train"])), ft, progress=False,
                                    reference=gen)
            gen, hist = a1.train_a1(data, ft, progress=False, init=gen)
            gen.save(models / f"{job['name']}.pt")
        info.update(train_seconds=round(hist["seconds"], 1))
        method = E.a1_method(gen)
    rows = []
    for domain, root in (("p1", ctx["p1"]), ("real", ctx["real"])):
        for sid, s in _samples(Path(root), sp[f"{domain}_test"]):
            case = E.HeldOutCase.from_sample(s, sid)
            r = E.evaluate_case(case, method, name=job["name"], rng=seed)
            rows.append({**r, "domain": domain, "kind": kind, "seed": seed})
    info["seconds"] = round(time.perf_counter() - t0, 1)
    res = {"info": info, "rows": rows}
    from synva_lite.io import json_bytes, write_bytes_atomic

    write_bytes_atomic(out / "runs" / f"{job['name']}.json", json_bytes(res))
    return res


def jobs(seeds: int) -> list:
    js = [{"name": "p1", "kind": "p1", "seed": 0, "requires": None}]
    for s in range(seeds):
        js.append({"name": f"a2_syn_s{s}", "kind": "a2_syn", "seed": s, "requires": None})
    js.append({"name": "a2_nopc_s0", "kind": "a2_nopc", "seed": 0, "requires": None})
    for s in range(seeds):
        js.append({"name": f"a2_synreal_s{s}", "kind": "a2_synreal", "seed": s, "requires": None})
        js.append({"name": f"a1_syn_s{s}", "kind": "a1_syn", "seed": s, "requires": None})
        js.append({"name": f"a1_synreal_s{s}", "kind": "a1_synreal", "seed": s, "requires": f"a1_syn_s{s}"})
    return js


def run_all(ctx: dict, workers: int, only=None) -> list:
    from tqdm.auto import tqdm

    runs = Path(ctx["work"]) / "runs"
    runs.mkdir(parents=True, exist_ok=True)
    done = {}
    todo = {}
    for j in jobs(ctx["seeds"]):
        f = runs / f"{j['name']}.json"
        if f.is_file():
            done[j["name"]] = json.loads(f.read_text())
        elif only is None or j["kind"] in only:
            todo[j["name"]] = j
    bar = tqdm(total=len(todo), desc="aneurysm runs", unit="run", disable=not todo)
    # spawned workers: a fork would copy this process's embree thread pool (used by the conversion
    # above) in whatever state it is in, and a forked worker can hang in its first ray query
    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as pool:
        running = {}
        while todo or running:
            for name, j in list(todo.items()):
                if len(running) < workers and (j["requires"] is None or j["requires"] in done):
                    running[pool.submit(run_job, j, ctx)] = name
                    del todo[name]
            fin, _ = wait(running, return_when=FIRST_COMPLETED)
            for fu in fin:
                done[running.pop(fu)] = fu.result()
                bar.update(1)
    return [done[j["name"]] for j in jobs(ctx["seeds"]) if j["name"] in done]


# ---- the table ---------------------------------------------------------------------------------

def _label(kind: str) -> str:
    return METHODS[kind]


def summarise(results: list):
    """Per method and domain: all successes, and the subset where A1 (syn + real), A2 (syn + real)
    and P1 all succeeded (on a case, every seed of a method must succeed)."""
    import pandas as pd

    from synva_lite.evaluation import sacs as E

    rows = [dict(r, method=_label(r["kind"])) for res in results for r in res["rows"]]
    df = pd.DataFrame(rows)
    per_case_ok = df.groupby(["method", "domain", "case"]).success.all()
    keys = [METHODS["a1_synreal"], METHODS["a2_synreal"], METHODS["p1"]]
    out = []
    for domain in ("real", "p1"):
        d = df[df.domain == domain]

        def both(ks):
            return set.intersection(*[set(c for (m, dm, c), ok in per_case_ok.items() if ok and m == k and dm == domain)
                                      for k in ks])

        common, common2 = both(keys), both(keys[::2])
        for subset, name, n in ((None, "all", 0), (common, "common", len(common)), (common2, "common_a1_p1", len(common2))):
            t = E.summarise(d.to_dict("records"), subset=subset)
            t["domain"], t["subset"], t["common_cases"] = domain, name, n
            out.append(t.reset_index().rename(columns={"index": "method"}))
    return pd.concat(out, ignore_index=True), df


def write(table, cases, tables: Path, header: list, runs: list) -> Path:
    from synva_lite.evaluation.sacs import SAC_PARAMETERS

    order = list(METHODS.values())
    md = list(header)
    for domain, title in (("real", "real IntrA test cases"), ("p1", "SynVA-P1 test cases")):
        for subset in ("all", "common", "common_a1_p1"):
            t = table[(table.domain == domain) & (table.subset == subset)].set_index("method")
            t = t.loc[[m for m in order if m in t.index]]
            if subset == "all":
                head = f"### {title}: every success of each method"
            elif subset == "common":
                head = (f"### {title}: the {int(t.common_cases.iloc[0])} cases where SynVA-P1, SynVA-A1 (syn + real) "
                        "and SynVA-A2 (syn + real) all succeeded")
            else:
                head = (f"### {title}: the {int(t.common_cases.iloc[0])} cases where SynVA-P1 and SynVA-A1 "
                        "(syn + real) both succeeded")
            md += ["", head, "", "| Mean absolute difference | " + " | ".join(t.index) +
                   (" | paper A1 (N=100) | paper A1 (n=66) | paper A2 (n=66) |" if domain == "real" else " |"),
                   "|---|" + "---|" * (len(t) + (3 if domain == "real" else 0))]
            for k in [*SAC_PARAMETERS, "chamfer"]:
                lab = "Chamfer distance" if k == "chamfer" else k
                cells = [("–" if not np.isfinite(r[f"d_{k}_mean" if k != "chamfer" else "chamfer_mean"]) else
                          f"{r[f'd_{k}_mean' if k != 'chamfer' else 'chamfer_mean']:.4f} ± "
                          f"{r[f'd_{k}_std' if k != 'chamfer' else 'chamfer_std']:.4f}") for _, r in t.iterrows()]
                ref = [f"{x:.4f}" for x in PAPER[k]] if domain == "real" else []
                md.append(f"| {lab} | " + " | ".join(cells + ref) + " |")
            if subset == "all":
                md.append("| success rate | " + " | ".join(f"{100 * r.success_rate:.0f} % (n={int(r.n)})"
                                                          for _, r in t.iterrows())
                          + (" | – | – | 66 % |" if domain == "real" else " |"))
            else:
                md.append("| cases (all seeds) | " + " | ".join(str(int(r.n)) for _, r in t.iterrows())
                          + (" | 100 | 66 | 66 |" if domain == "real" else " |"))
    md += ["", "### The training runs", "",
           "| run | train / validation cases | best epoch | validation loss (nats per sac token) | minutes (training and evaluation) |",
           "|---|---|---|---|---|"]
    for r in runs:
        i = r["info"]
        if "val_loss" in i:
            md.append(f"| {i['name']} | {i['train_cases']} / {i['val_cases']} | {i['best_epoch'] + 1} | "
                      f"{i['val_loss']:.3f} | {i['seconds'] / 60:.1f} |")
        else:
            md.append(f"| {i['name']} | – | – | – | {i['seconds'] / 60:.1f} |")
    md.append(f"| all runs (one thread each) | | | | {sum(r['info']['seconds'] for r in runs) / 60:.1f} |")
    a2 = cases[cases.kind.str.startswith("a2") & ~cases.success]
    if len(a2):
        reasons = a2.error.str.replace(r"\d+(\.\d+)?", "N", regex=True).str.slice(0, 70).value_counts()
        md += ["", f"Why SynVA-A2's {len(a2)} failed sacs were rejected (numbers replaced by N):", ""]
        md += [f"- {n} x `{why}`" for why, n in reasons.items()]
    tables.mkdir(parents=True, exist_ok=True)
    (tables / "aneurysm.md").write_text("\n".join(md) + "\n")
    table.to_csv(tables / "aneurysm.csv", index=False, float_format="%.5f")
    cases.to_csv(tables / "aneurysm_cases.csv", index=False, float_format="%.5f")
    return tables / "aneurysm.md"


def prepare(work: Path, n_p1: int, n_p1_test: int, workers: int, real_src: str = "") -> dict:
    """The runs' data in ``work`` (made once, reused): the converted real IntrA cases and a split P1
    dataset; returns the context every run reads."""
    from data_fetch import convert
    from synva_lite import dataset as D

    real = work / "real"
    if not (real / "index_intra.parquet").is_file():
        convert("intra", real_src or real_data("intra"), real, progress=True)
    p1 = work / "p1"
    if not (p1 / "split.json").is_file():
        D.generate(p1, n_p1, seed=0, workers=workers, progress=True)
        D.split(p1, test=n_p1_test, seed=0)
    return {"work": str(work), "real": str(real), "p1": str(p1), "split": str(SPLIT), "n_p1_test": n_p1_test}


def main():
    a = parse(__doc__.splitlines()[0],
              **{"n-p1": (int, 220, "SynVA-P1 samples generated (train + test)"),
                 "n-p1-test": (int, 20, "held-out SynVA-P1 ostia"),
                 "seeds": (int, 2, "seeds of every trained method"),
                 "a2-checkpoint": (str, str(HERE.parent / "models" / "a2_p1.pt"),
                                   "the SynVA-A2 checkpoint trained on P1 sacs (figures.train_a2)"),
                 "a2-ft-epochs": (int, 20, "A2 real fine-tuning epochs"),
                 "a2-nopc-steps": (int, 1000, "steps of the A2 ablation without the point cloud (from scratch)"),
                 "a2-snap": (float, 0.0, "A2 decoding's vertex snapping radius in ostium diameters (0: off)"),
                 "a2-corpus": (str, str(HERE.parent / "out" / "a2_scaling" / "corpus"),
                               "figures.a2_scaling's P1 sac corpus (the ablation trains on it)"),
                 "workers": (int, 2, "runs side by side (one thread each)"),
                 "finished-only": (int, 0, "1: write the table from the runs finished so far, start none"),
                 "only": (str, "", "comma-separated kinds to run now (p1, a1_syn, a1_synreal, a2_syn, a2_synreal, "
                                   "a2_nopc); the table is written from every finished run"),
                 "work": (str, str(HERE.parent / "out" / "aneurysm"), "work folder (resumable)"),
                 "real": (str, "", "IntrA folder with annotated/obj and annotated/ad (default: the data root's, synva fetch intra)")})
    t0 = time.perf_counter()
    if not Path(a.a2_checkpoint).is_file():
        raise SystemExit(f"--a2-checkpoint {a.a2_checkpoint} is missing: python -m figures.train_a2 makes it")
    ctx = prepare(Path(a.work), a.n_p1, a.n_p1_test, a.workers, a.real)
    ctx.update(seeds=a.seeds, a2_checkpoint=a.a2_checkpoint, a2_ft_epochs=a.a2_ft_epochs,
               a2_nopc_steps=a.a2_nopc_steps, a2_snap=a.a2_snap, a2_corpus=a.a2_corpus)
    t_data = time.perf_counter() - t0
    t1 = time.perf_counter()
    if a.finished_only:
        runs_dir = Path(a.work) / "runs"
        results = [json.loads((runs_dir / f"{j['name']}.json").read_text()) for j in jobs(a.seeds)
                   if (runs_dir / f"{j['name']}.json").is_file()]
    else:
        results = run_all(ctx, a.workers, set(a.only.split(",")) if a.only else None)
    t_runs = time.perf_counter() - t1
    table, cases = summarise(results)
    from synva_lite.a2 import A2Generator

    if not Path(a.a2_checkpoint).is_file():
        raise SystemExit(f"--a2-checkpoint {a.a2_checkpoint} is missing: python -m figures.train_a2 makes it")
    ckpt = A2Generator.load(a.a2_checkpoint)
    p = ckpt.params
    info = {r["info"]["name"]: r["info"] for r in results}
    ft = info.get("a2_synreal_s0", {})
    nopc = info.get("a2_nopc_s0", {})
    cmd = (f"python -m figures.table_aneurysm --n-p1 {a.n_p1} --n-p1-test {a.n_p1_test} --seeds {a.seeds} "
           f"--a2-ft-epochs {a.a2_ft_epochs} --a2-nopc-steps {a.a2_nopc_steps} --a2-snap {a.a2_snap} "
           f"--workers {a.workers}")
    header = [
        "# SynVA-A1 against SynVA-A2 (and the SynVA-P1 sac generator) at CPU scale, on held-out ostia",
        "",
        f"- `{cmd}`: {(time.perf_counter() - t0) / 60:.1f} min on 2 cores (data {t_data / 60:.1f} min; "
        f"{len(results)} runs {t_runs / 60:.1f} min, {a.workers} side by side, one thread each). Finished runs "
        "are reused, so the minutes count only this call"
        + (f"; written from the {len(results)} of {len(jobs(a.seeds))} runs finished so far."
           if len(results) < len(jobs(a.seeds)) else "."),
        f"- Held out: {a.n_p1_test} SynVA-P1 ostia and the 20 real IntrA test ostia of "
        "`data_fetch/splits/intra_annotated.json` (paper: 100 real). Every method gets the true ostium and "
        "vessel; a success is a sac that stitches into a sample passing `validate()`, its rim within a quarter "
        "ostium diameter of the ring, without self-intersection.",
        f"- SynVA-A2 (syn only) is the committed checkpoint `models/a2_p1.pt` (SHA-256 "
        f"`{(ckpt.checkpoint_sha256 or '')[:12]}…`, `python -m figures.train_a2`; `models/README.md` gives its "
        f"command and minutes): OPT {p.layers} x {p.hidden} ({p.heads} heads) with a trainable point encoder "
        f"({p.cond_groups + 1} condition tokens; the paper's frozen ShapeVAE cannot be downloaded), AMT at "
        f"resolution {p.resolution}, sacs of {p.min_faces} to {p.max_faces} faces (paper: up to 1600), the "
        f"{p.prefix.replace('_', '-')} prefix, {p.steps} steps of batch {p.batch_size} on the SynVA-P1 sac corpus "
        "of `figures/tables/a2_scaling.md`. (syn + real): fine-tuned "
        f"{a.a2_ft_epochs} epochs at a tenth of the learning rate on {ft.get('train_cases', '?')} real sacs "
        f"(paper: 400 epochs of OPT-350M). (syn, no point cloud): the same recipe without the condition, "
        f"trained from scratch for only {nopc.get('steps', a.a2_nopc_steps)} steps (the table's budget), so it "
        "is not the checkpoint's equal. Decoding: one argmax decode per ostium, EOS suppressed for "
        f"{p.min_new_tokens} tokens" + (f", vertices snapped within {a.a2_snap} ostium diameters of the ring or of "
                                        "an earlier vertex." if a.a2_snap else "."),
        "- SynVA-A1: `A1Params.paper()` (vessel branch, interface losses, latent 108) with 96 graph-harmonic "
        "modes, fitted and trained on the same P1 sacs, fine-tuned on the real ones; conditioned on the "
        "true sac's nine descriptors (the paper's paired evaluation).",
        "- SynVA-P1: its own sac law at the true ostium (the opening capped, then edited with `generator='p1'`).",
        "- Mean ± standard deviation over the successes of every seed, in the normalised units of the sample "
        "format (the segment fills [-1, 1]); the paper's columns are its real-data values.",
    ]
    path = write(table, cases, Path(a.out) / "tables", header, results)
    print(path.read_text())


if __name__ == "__main__":
    main()
