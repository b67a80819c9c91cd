"""The committed SynVA-A1 checkpoint (``models/a1_p1_real.pt``): P1 pretraining, then IntrA fine-tuning.

    python -m figures.train_a1 [--checkpoint models/a1_p1_real.pt] [--work out/aneurysm]

The recipe and data of ``figures.table_aneurysm``'s "SynVA-A1 (syn + real)" column, seed 0, one
thread: ``A1Params.paper()`` with 96 graph-harmonic modes fitted on the P1 training sacs of a
220-sample P1 dataset and trained 600 epochs, then fine-tuned 300 epochs at a tenth of the learning
rate on the 60 real IntrA training sacs (``data_fetch/splits/intra_annotated.json``). The two runs
share ``figures.table_aneurysm``'s work folder (a finished run is reused) and evaluate on its
held-out ostia; the checkpoint is entered in ``models/README.md`` with its SHA-256. A dataset uses
it as ``synva generate --sac a1:models/a1_p1_real.pt``; its sacs' condition is drawn from the 60
real training sacs' descriptors.
"""

from __future__ import annotations

import shutil
import time
from pathlib import Path

from figures._common import HERE, parse, record_checkpoint


def main():
    a = parse(__doc__.splitlines()[0],
              checkpoint=(str, str(HERE.parent / "models" / "a1_p1_real.pt"), "where the checkpoint goes"),
              work=(str, str(HERE.parent / "out" / "aneurysm"), "work folder, shared with figures.table_aneurysm"))
    from figures import table_aneurysm as T
    from synva_lite.io import atomic_path

    t0 = time.perf_counter()
    ctx = T.prepare(Path(a.work), 220, 20, 2)
    ctx.update(seeds=1, a2_epochs=0, a2_ft_epochs=0)
    runs = {}
    for job in ({"name": "a1_syn_s0", "kind": "a1_syn", "seed": 0},
                {"name": "a1_synreal_s0", "kind": "a1_synreal", "seed": 0}):
        done = Path(a.work) / "runs" / f"{job['name']}.json"
        model = Path(a.work) / "models" / f"{job['name']}.pt"
        if done.is_file() and model.is_file():
            import json

            runs[job["name"]] = json.loads(done.read_text())
        else:
            runs[job["name"]] = T.run_job(job, ctx)
        rows = runs[job["name"]]["rows"]
        held = {}
        for domain in ("p1", "real"):
            mine = [r for r in rows if r["domain"] == domain]
            held[domain] = f"{sum(bool(r['success']) for r in mine)}/{len(mine)}"
            print(f"{job['name']}: {held[domain]} valid sacs on the held-out {domain} ostia "
                  f"({runs[job['name']]['info']['seconds'] / 60:.1f} min)")
    out = Path(a.checkpoint)
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out) as tmp:
        shutil.copyfile(Path(a.work) / "models" / "a1_synreal_s0.pt", tmp)
    minutes = (time.perf_counter() - t0) / 60
    digest = record_checkpoint(out, "SynVA-A1 (`A1Params.paper()`, 96 modes) pretrained on 200 SynVA-P1 sacs and "
                                    "fine-tuned on the 60 IntrA training sacs, seed 0, for `synva generate --sac "
                                    f"a1:...` and notebook 07; valid sacs on `figures.table_aneurysm`'s held-out ostia "
                                    f"(true descriptors): {held['p1']} P1, {held['real']} real. Made by `python -m "
                                    f"figures.train_a1` ({minutes:.0f} min on one core, data included).")
    print(f"{out}: SHA-256 {digest}")


if __name__ == "__main__":
    main()
