"""``make tables``: the paper's Table "Full ablation of all 14 TreeFlowNet-family variants" at CPU scale.

Run: python -m figures.table_v1_ablation [--seeds 2] [--flow-epochs 80] [--source procedural]
[--only-seed S] [--mesh-trees 6]

The same data, split, model size and training as ``figures/table_v1.py`` (TreeFlowNet width 48,
4 blocks, 80 epochs; rings in centerline frames, steps in parent frames), each row one knob of the
paper's ablation on top of Base, Depth or Align (``FlowParams``: ``time_sampling``,
``focal_lambda``, ``bifurcation_ring_weight``, ``curl_weight``, ``physio_weight`` with
``physio_angle``, ``backbone``; the formulas of the auxiliary terms, which the paper names but does
not write down, are in :mod:`synva_lite.v1.losses`). Sampled on the held-out ground-truth
topologies. One row of the paper is missing: "aligned-45", a tighter ring-tilt threshold for the
re-rotation of rings; here every ring is rotated to the common start in its node frame, so there is
no threshold to tighten. One row is added: the physiological family with its target angle set to
the training trees' median bifurcation angle instead of the paper's 50 or 120 degrees.

Columns: MMD and 1-NNA on the 13 tree features, BifAngle (mean angle between the daughters, the
ground truth's value in the last row), Murray (mean deviation from Murray's law, feature 7; not in
the paper) and Chamfer (mesh): for the first ``--mesh-trees`` held-out topologies the generated
tree is turned and moved onto the ground-truth tree of the same topology (Kabsch on the
corresponding nodes: the generator's orientation is arbitrary), both are meshed with
``trees.to_mesh``, and the symmetric Chamfer distance of 2,000 surface samples each is divided by
the ground truth's mean node radius. The paper's Chamfer is on unaligned meshes in its own units.

Each seed writes its rows to ``figures/tables/v1_ablation_<source>_seed<S>.json`` (``--only-seed``
runs one, so that ``make tables`` can run two side by side); the table is rebuilt from every such
file present: ``figures/tables/v1_ablation.md`` and ``.csv``.
"""

from __future__ import annotations

import time
import warnings
from pathlib import Path

import numpy as np

from figures._common import HERE, parse
from figures._common import real_data
from figures.table_v1 import extraction_digest, procedural_trees, real_trees

DATA_ANGLE = "data"  # physio_angle placeholder: the training trees' median bifurcation angle
# (row, FlowParams settings); the paper's order, its physiological block on top of Depth
ROWS = (
    ("Base", {"variant": "base"}),
    ("Depth", {"variant": "depth"}),
    ("logit-time", {"variant": "depth", "time_sampling": "logit-normal"}),
    ("focal-pos λ=2", {"variant": "depth", "focal_lambda": 2.0}),
    ("focal-pos λ=4", {"variant": "depth", "focal_lambda": 4.0}),
    ("focal-pos + cp-bif", {"variant": "depth", "focal_lambda": 2.0, "bifurcation_ring_weight": 3.0}),
    ("Align", {"variant": "align"}),
    ("anti-curl-back (on Align)", {"variant": "align", "curl_weight": 1.0}),
    ("physio-wide (θ*=120°)", {"variant": "depth", "physio_weight": 1.0, "physio_angle": 120.0}),
    ("physio-wide, no-warp (θ*=120°)", {"variant": "base", "physio_weight": 1.0, "physio_angle": 120.0}),
    ("Phys (θ*=50°)", {"variant": "depth", "physio_weight": 1.0, "physio_angle": 50.0}),
    ("Combined (Phys + focal λ=4 + anti-curl-back)", {"variant": "depth", "physio_weight": 1.0, "physio_angle": 50.0,
                                                      "focal_lambda": 4.0, "curl_weight": 1.0}),
    ("PhysTx (flat Transformer, θ*=50°)", {"variant": "depth", "physio_weight": 1.0, "physio_angle": 50.0,
                                           "backbone": "transformer"}),
    ("Phys at the data's angle (not in the paper)", {"variant": "depth", "physio_weight": 1.0,
                                                     "physio_angle": DATA_ANGLE}),
)
COLS = ("MMD", "1-NNA", "BifAngle", "Murray", "Chamfer", "meshed")


def _angle_murray(trees):
    from synva_lite.trees import tree_features
    from synva_lite.trees.representation.features import FEATURE_NAMES

    F = np.array([tree_features(t) for t in trees])
    ia, im = FEATURE_NAMES.index("bifurcation_angle"), FEATURE_NAMES.index("murray_deviation")
    has = F[:, ia] > 0
    return F, float(np.mean(F[has, ia])) if has.any() else float("nan"), float(np.mean(F[has, im]))


def moved_onto(tree, ref):
    """``tree`` turned and moved onto ``ref`` (same topology) by Kabsch on the node positions."""
    from dataclasses import replace

    from scipy.spatial.transform import Rotation

    from synva_lite.v1.flow import rotated

    a, b = tree.position.mean(axis=0), ref.position.mean(axis=0)
    R = Rotation.align_vectors(ref.position - b, tree.position - a)[0].as_matrix()
    t = rotated(replace(tree, position=tree.position - a), R)
    return replace(t, position=t.position + b)


def mesh_chamfer(gen, ref, ref_meshes: dict, k: int) -> float:
    """The Chamfer distance of column ``Chamfer`` for pair ``k`` (NaN where a tree does not mesh)."""
    from synva_lite import SynVAError
    from synva_lite.evaluation.sacs import chamfer
    from synva_lite.trees import to_mesh

    try:
        if k not in ref_meshes:
            ref_meshes[k] = to_mesh(ref)
        m = to_mesh(moved_onto(gen, ref))
    except SynVAError:
        return float("nan")
    r = ref_meshes[k]
    return chamfer(m.vertices, m.faces, r.vertices, r.faces, rng=k) / float(np.mean(ref.radii))


def run_seed(train, test, seed, flow_epochs, mesh_trees, log) -> dict:
    from synva_lite import metrics
    from synva_lite.trees import branch_contacts
    from synva_lite.v1 import FlowParams, sample_geometry, train_flow

    train = [t for t in train if not len(branch_contacts(t))]  # as table_v1: kissing vessels left out
    F_ref, gt_angle, gt_murray = _angle_murray(test)
    F_train, train_angle, train_murray = _angle_murray(train)
    data_angle = float(np.median(F_train[F_train[:, 6] > 0, 6]))
    ref_meshes: dict = {}
    rows = {}
    gt = [t.parent for t in test]
    for row, knobs in ROWS:
        t0 = time.perf_counter()
        knobs = dict(knobs)
        if knobs.get("physio_angle") == DATA_ANGLE:
            knobs["physio_angle"] = data_angle
        fp = FlowParams(width=48, layers=4, epochs=flow_epochs, seed=seed, lr=1e-3, warmup_steps=50, batch_trees=4,
                        group_size=4, **knobs)
        flow, stats, fh = train_flow(train, fp, progress=False)
        t1 = time.perf_counter()
        gen = sample_geometry(flow, stats, gt, fp, seed=seed)
        F, angle, murray = _angle_murray(gen)
        fm = metrics.feature_metrics(F[np.all(np.isfinite(F), axis=1)], F_ref)
        ch = [mesh_chamfer(gen[k], test[k], ref_meshes, k) for k in range(min(mesh_trees, len(test)))]
        rows[row] = {"MMD": fm["MMD"], "1-NNA": fm["1-NNA"], "BifAngle": angle, "Murray": murray,
                     "Chamfer": float(np.nanmean(ch)) if np.isfinite(ch).any() else float("nan"),
                     "meshed": float(np.isfinite(ch).sum())}
        extra = f", θ*={knobs['physio_angle']:.1f}" if "physio_angle" in knobs else ""
        log(f"[seed {seed}] {row}{extra}: FM loss {fh['fm'][0]:.2f} -> {fh['fm'][-1]:.2f}, train {t1 - t0:.0f} s, "
            f"sample + mesh {time.perf_counter() - t1:.0f} s")
    fm = metrics.feature_metrics(F_train, F_ref)
    rows["training set (memorisation bound)"] = {"MMD": fm["MMD"], "1-NNA": fm["1-NNA"], "BifAngle": train_angle,
                                                 "Murray": train_murray, "Chamfer": float("nan"),
                                                 "meshed": 0.0}
    rows["GT (held-out)"] = {"MMD": 0.0, "1-NNA": 0.5, "BifAngle": gt_angle, "Murray": gt_murray, "Chamfer": 0.0,
                             "meshed": float(len(ref_meshes))}
    return rows


def write(tables: Path) -> Path:
    import json

    from synva_lite.io import write_bytes_atomic

    parts = sorted(tables.glob("v1_ablation_*_seed*.json"))
    if not parts:
        raise SystemExit(f"no v1_ablation_*_seed*.json under {tables}")
    runs = [json.loads(p.read_text()) for p in parts]
    md = ["# TreeFlowNet ablation at CPU scale (the paper's Table \"Full ablation\"; see figures/table_v1_ablation.py)",
          "", "MMD lower is better, 1-NNA best at 0.5, BifAngle and Murray best at the GT row's value, Chamfer (mesh; "
          "after Kabsch alignment to the GT tree of the same topology, in GT mean radii; `meshed`: how many of the "
          "first trees meshed, mean over the seeds) lower is better. Mean ± spread over the seeds.", ""]
    for r in runs:
        m = r["meta"]
        md.append(f"- `{m['command']}` (seed {m['seed']}): {m['minutes']:.1f} min, one core; {m['data']}"
                  + (f" ({m['note']})" if m.get("note") else ""))
    csv = ["source,row,seeds," + ",".join(f"{c}_mean,{c}_std" for c in COLS)]
    for src in sorted({r["meta"]["source"] for r in runs}):
        rs = [r for r in runs if r["meta"]["source"] == src]
        md += ["", f"## {src}", "", "| row | seeds | " + " | ".join(COLS) + " |", "|" + "---|" * (len(COLS) + 2)]
        for row in rs[0]["rows"]:
            a = np.array([[r["rows"][row][c] for c in COLS] for r in rs if row in r["rows"]], float)
            with warnings.catch_warnings():  # a column without values (no mesh) stays empty
                warnings.simplefilter("ignore", RuntimeWarning)
                mu, sd = np.nanmean(a, axis=0), np.nanstd(a, axis=0)
            fmt = ["{:.3f}", "{:.3f}", "{:.1f}", "{:.3f}", "{:.3f}", "{:.1f}"]  # meshed: a mean over seeds
            cell = [(f.format(m) + (f" ± {f.format(s)}" if len(a) > 1 and c != "meshed" else "")) if np.isfinite(m)
                    else "" for f, m, s, c in zip(fmt, mu, sd, COLS)]
            md.append(f"| {row} | {len(a)} | " + " | ".join(cell) + " |")
            csv.append(f"{src},{row},{len(a)}," + ",".join(f"{m:.5f},{s:.5f}" for m, s in zip(mu, sd)))
    write_bytes_atomic(tables / "v1_ablation.md", ("\n".join(md) + "\n").encode())
    write_bytes_atomic(tables / "v1_ablation.csv", ("\n".join(csv) + "\n").encode())
    return tables / "v1_ablation.md"


def main():
    import json

    from synva_lite.io import write_bytes_atomic

    a = parse(__doc__.splitlines()[0], seeds=(int, 2, "training seeds"), **{
        "flow-epochs": (int, 80, "TreeFlowNet epochs"), "source": (str, "procedural", "procedural or real"),
        "only-seed": (int, -1, "run this seed only (-1: all)"), "mesh-trees": (int, 6, "topologies meshed for Chamfer"),
        "n-procedural": (int, 64, "procedural trees")})
    if a.source not in ("procedural", "real"):
        raise SystemExit(f"--source must be procedural or real, got {a.source!r}")
    tables = Path(a.out) / "tables"
    tables.mkdir(parents=True, exist_ok=True)
    t_data = time.perf_counter()
    if a.source == "procedural":
        train, test = procedural_trees(a.n_procedural)
        name = "procedural"
    else:
        real_data("intra")  # stops here, with the fetch command, when IntrA is not in the data root
        train, test = real_trees(HERE.parent / "out" / f"v1_real_trees_{extraction_digest()}")
        name = "IntrA"
    data = f"{name}: {len(train)} train, {len(test)} test trees ({time.perf_counter() - t_data:.0f} s)"
    print(data, flush=True)
    for seed in (range(a.seeds) if a.only_seed < 0 else [a.only_seed]):
        t0 = time.perf_counter()
        lines: list = []

        def log(s):
            print(s, flush=True)
            lines.append(s)

        rows = run_seed(train, test, seed, a.flow_epochs, a.mesh_trees, log)
        cmd = (f"python -m figures.table_v1_ablation --source {a.source} --only-seed {seed} --flow-epochs "
               f"{a.flow_epochs} --mesh-trees {a.mesh_trees}")
        meta = {"command": cmd, "seed": seed, "source": name, "minutes": (time.perf_counter() - t0) / 60,
                "data": data, "log": lines}
        write_bytes_atomic(tables / f"v1_ablation_{name}_seed{seed}.json",
                           json.dumps({"meta": meta, "rows": rows}, indent=1).encode())
    print(write(tables))


if __name__ == "__main__":
    main()
