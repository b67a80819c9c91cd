"""The committed SynVA-A2 checkpoint (``models/a2_p1.pt``): trained on a corpus of SynVA-P1 sacs.

    python -m figures.train_a2 [--steps 8000] [--threads 2] [--checkpoint models/a2_p1.pt] [--work out/a2_scaling]

The configuration the scaling study chose (``figures/tables/a2_scaling.md``; :data:`CONFIG`), trained
on the study's corpus of SynVA-P1 sacs (:mod:`synva_lite.a2.corpus`; the first 30 vessels' sacs held
out for the validation loss, the checkpoint with the lowest one kept), with two threads. It is then
decoded once by argmax on ``figures.table_aneurysm``'s 20 held-out P1 ostia and 20 real IntrA test
ostia; the counts go into ``models/README.md`` with the command, the minutes and the SHA-256.
``figures.table_aneurysm`` evaluates this checkpoint as "SynVA-A2 (syn only)" and fine-tunes it on
the real training sacs for "SynVA-A2 (syn + real)".
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from figures._common import HERE, parse, record_checkpoint

#: the scaling study's choice (figures/tables/a2_scaling.md says why)
CONFIG = {"max_faces": 80, "min_faces": 80, "prefix": "ring_edges", "layers": 3, "hidden": 128, "heads": 4,
          "ffn": 512, "resolution": 128, "role_embedding": True, "min_new_tokens": 150}


def params(steps: int, *, threads: int = 2, seed: int = 0, **over):
    from synva_lite.a2 import A2Params

    return A2Params(**{**CONFIG, **over}, steps=steps, eval_every=max(1, steps // 20), threads=threads, seed=seed)


class Snapshots(list):
    """Every validation measurement's weights written to ``folder/step_N.pt`` as the training goes (to
    decode along the curve, and so that an interrupted training leaves its checkpoints)."""

    def __init__(self, folder: Path, params):
        super().__init__()
        self.folder, self.params = Path(folder), params

    def append(self, item):
        from synva_lite.checkpoint import save_checkpoint

        step, state = item
        save_checkpoint(self.folder / f"step_{step:06d}.pt", {"state_dict": state, "params": self.params.to_dict()},
                        format="synva-a2-1")
        super().append(step)


def first_valid(case, gen, k: int) -> dict:
    """The first of ``k`` nucleus-sampled decodes (seeds 0 to k - 1) that succeeds, or the last failure."""
    from synva_lite.evaluation import sacs as E

    for j in range(k):
        r = E.evaluate_case(case, E.a2_method(gen, sample=True), name="a2", rng=j)
        if r["success"]:
            break
    return {**r, "tries": j + 1}


def main():
    a = parse(__doc__.splitlines()[0],
              steps=(int, 8000, "optimizer steps (batch 4)"),
              threads=(int, 2, "torch threads"),
              snap=(float, 0.0, "decoding's vertex snapping radius in ostium diameters for the held-out check"),
              k=(int, 8, "sampled decodes per ostium for the first-valid-of-k check"),
              **{"evaluate-only": (int, 0, "1: only the held-out checks and the models/README.md entry of the "
                                           "checkpoint trained before (its curve and minutes from the work folder)")},
              vessels=(int, 800, "P1 vessels of the corpus (four sacs each)"),
              checkpoint=(str, str(HERE.parent / "models" / "a2_p1.pt"), "where the checkpoint goes"),
              work=(str, str(HERE.parent / "out" / "a2_scaling"), "work folder, shared with figures.a2_scaling"),
              corpus=(str, "", "the P1 sac corpus folder (default: <work>/corpus)"),
              **{"aneurysm-work": (str, str(HERE.parent / "out" / "aneurysm"),
                                   "figures.table_aneurysm's work folder (its held-out ostia)")})
    from figures import a2_scaling as S
    from figures.table_aneurysm import prepare
    from synva_lite.a2 import train_a2
    from synva_lite.a2.corpus import build_corpus
    from synva_lite.evaluation import sacs as E
    from synva_lite.io import json_bytes, write_bytes_atomic
    from synva_lite.sample import load_sample

    t0 = time.perf_counter()
    work = Path(a.work)
    corpus = Path(a.corpus) if a.corpus else work / "corpus"
    info = build_corpus(corpus, a.vessels, workers=2, progress=True)
    actx = prepare(Path(a.aneurysm_work), 220, 20, 2)
    ctx = {"work": str(work), "corpus": str(corpus), "first_seed": info["first_seed"]}
    p = params(a.steps, threads=a.threads)
    tr = S._cases(ctx, p)
    out = Path(a.checkpoint)
    if a.evaluate_only:  # the held-out checks of a checkpoint this command trained before
        from synva_lite.a2 import A2Generator

        gen = A2Generator.load(out)
        old = json.loads((work / "train_a2.json").read_text())
        p = gen.params
        hist = {"curve": old["curve"], "best_epoch": old["best_epoch"], "seconds": old["train_seconds"]}
        t0 -= 60 * old["minutes"]  # the minutes recorded are the training's
    else:
        va = S._cases(ctx, p, val=True)
        snaps = Snapshots(work / "train_a2_snapshots", p)
        gen, hist = train_a2(tr, p, val=va, progress=True, snapshots=snaps)
        gen.save(out)
    held = {}
    rows = []
    for domain, root, key in (("p1", actx["p1"], None), ("real", actx["real"], "test")):
        if domain == "p1":
            ids = json.loads((Path(root) / "split.json").read_text())["test"][:20]
        else:
            ids = json.loads(Path(actx["split"]).read_text())[key]
        cases = [E.HeldOutCase.from_sample(load_sample(Path(root) / "samples" / i), i) for i in ids]
        g = gen.with_params(snap=a.snap)
        got = [E.evaluate_case(c, E.a2_method(g), name="a2", rng=0) for c in cases]
        rows += [{**r, "domain": domain, "decoding": "argmax"} for r in got]
        held[domain] = f"{sum(r['success'] for r in got)}/{len(got)}"
        first = [first_valid(c, g, a.k) for c in cases]
        rows += [{**r, "domain": domain, "decoding": f"first valid of {a.k} sampled"} for r in first]
        held[f"{domain}_k"] = f"{sum(r['success'] for r in first)}/{len(first)}"
        print(f"{domain}: {held[domain]} valid sacs by one argmax decode per held-out ostium, "
              f"{held[f'{domain}_k']} by the first valid of {a.k} sampled (top-p 0.95)")
    minutes = (time.perf_counter() - t0) / 60
    write_bytes_atomic(work / "train_a2.json", json_bytes({"params": p.to_dict(), "curve": hist["curve"],
                                                           "best_epoch": hist["best_epoch"], "held_out": held,
                                                           "rows": rows, "minutes": minutes,
                                                           "train_seconds": hist["seconds"]}))
    cmd = f"python -m figures.train_a2 --steps {p.steps} --threads {p.threads} --snap {a.snap}"
    digest = record_checkpoint(out, f"SynVA-A2 (OPT {p.layers} x {p.hidden}, AMT resolution {p.resolution}, sacs of "
                                    f"{p.max_faces} faces, the {p.prefix.replace('_', '-')} prefix, the role embedding) trained {p.steps} "
                                    f"steps on {len(tr)} SynVA-P1 corpus sacs, for `figures.table_aneurysm` and "
                                    f"notebook 15; valid sacs on `figures.table_aneurysm`'s held-out ostia, one argmax decode: "
                                    f"{held['p1']} P1, {held['real']} real; the first valid of {a.k} sampled: "
                                    f"{held['p1_k']} P1, {held['real_k']} real. Made by `{cmd}` ({minutes:.0f} min with "
                                    f"{p.threads} thread(s), data and checks included; validation loss {min(c['val_loss'] for c in hist['curve']):.3f}).")
    print(f"{out}: SHA-256 {digest}")


if __name__ == "__main__":
    main()
