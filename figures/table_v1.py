"""``make tables``: the paper's Table "SynVA-V1 vs published vessel-generation methods" at CPU scale.

Run: python -m figures.table_v1 [--seeds 2] [--topo-epochs 40] [--flow-epochs 80] [--source both]

Two training sources, each with a fixed held-out split (every fourth case, by seed or by sorted
file name): procedural multi-bifurcation trees (``generate_tree``, nodes every 1.0 length unit) and
the spline trees extracted from the 151 healthy IntrA segments of the data root (``synva fetch intra``;
without it the real source stops up front with that command). Rows: the three TreeFlowNet variants on the held-out ground-truth topologies (Base, Depth,
Align; rings learned in centerline frames, steps in parent frames), Align with the paper's world-axis
rings, Align with its world-axis steps, the full V1
(topologies sampled from the GPT, Align geometry), the same with the contact guidance of
``V1Generator.sample`` (``sample_geometry(contact_guidance=...)``), and two baselines the paper
does not have: P1 single-bifurcation trees (a model-free generator) and the training set itself
(the memorisation bound: what 1-NNA can reach). Columns: MMD, COV and 1-NNA on the 13 tree
features, cos_radius, KL_degree and Spec, and two the paper does not have: ring_cos and contacts.
Mean and spread over the seeds. Training trees whose vessel meets itself (``branch_contacts``:
kissing vessels in the scan, which a tree cannot hold and ``to_mesh`` cannot mesh) are left out of
training; one row keeps them. The extracted IntrA trees are cached under out/, in a folder keyed
by a digest of the extraction code, so that a change of the code re-extracts them.

Writes figures/tables/v1.md and v1.csv, and models/v1_real.pt (the seed-0 models trained on the real
trees, for notebook 14) with its command and SHA-256 in models/README.md.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from figures._common import HERE, parse, real_data, record_checkpoint

MODELS = HERE.parent / "models"
# (row, variant, ring frame, position frame): the paper's three variants with rings in centerline
# frames and steps in parent frames (the defaults, synva_lite.trees.representation.frames), and Align once more with
# the paper's world-axis rings, once more with its world-axis steps
VARIANTS = (("Base", "base", "centerline", "parent"), ("Depth", "depth", "centerline", "parent"),
            ("Align", "align", "centerline", "parent"), ("Align, world-axis rings (paper)", "align", "world", "parent"),
            ("Align, world-axis steps (paper)", "align", "centerline", "world"))


def drop_nodes(tree, drop):
    """The tree without the single-child nodes marked in ``drop``: each dropped node's child is
    re-attached to its nearest kept ancestor (pre-order kept)."""
    from synva_lite.trees.representation.tree import VesselTree

    par = tree.parent.copy()
    for k in range(1, len(tree)):
        while par[k] >= 0 and drop[par[k]]:
            par[k] = par[par[k]]
    keep = np.flatnonzero(~np.asarray(drop, bool))
    new = -np.ones(len(tree), int)
    new[keep] = np.arange(len(keep))
    return VesselTree(parent=np.array([new[par[k]] if par[k] >= 0 else -1 for k in keep]),
                      position=tree.position[keep], control=tree.control[keep], knots=tree.knots[keep],
                      meta=tree.meta)


def limit_chains(tree, max_run: int = 63):
    """The tree with every chain of more than ``max_run`` single-child nodes thinned (every other node
    dropped, its child re-attached to the dropped node's parent) until the grammar's 64 length tokens
    fit. In pre-order, a chain is a run of consecutive single-child nodes, each the parent of the next."""
    from synva_lite.v1.topology import child_counts_from_parent

    t = tree
    while True:
        cc = child_counts_from_parent(t.parent)
        drop = np.zeros(len(t), bool)
        i = 1
        while i < len(t):
            j = i
            while cc[i] == 1 and j + 1 < len(t) and cc[j + 1] == 1:
                j += 1
            if cc[i] == 1 and j - i + 1 > max_run:
                drop[i:j + 1:2] = True
            i = j + 1
        if not drop.any():
            return t
        t = drop_nodes(t, drop)


def thin(tree, every: int = 2):
    """Keep every ``every``-th node of each single-child chain (node spacing x ``every``): the
    extracted real trees have a node per local radius, twice what the small models need."""
    from synva_lite.v1.topology import child_counts_from_parent

    if every <= 1:
        return tree
    cc = child_counts_from_parent(tree.parent)
    drop = np.zeros(len(tree), bool)
    run = 0
    for i in range(1, len(tree)):
        run = run + 1 if (cc[i] == 1 and cc[tree.parent[i]] == 1) else 0
        drop[i] = cc[i] == 1 and run % every == 1
    return drop_nodes(tree, drop)


def procedural_trees(n: int):
    from synva_lite.procedural.tree import generate_tree

    trees = [limit_chains(generate_tree(seed=s).to_tree(spacing=1.0)) for s in range(n)]
    test = [t for s, t in enumerate(trees) if s % 4 == 3]
    train = [t for s, t in enumerate(trees) if s % 4 != 3]
    return train, test


def extraction_digest() -> str:
    """12 hex digits of SHA-256 over the code ``from_mesh`` runs (synva_lite/trees, synva_lite/geometry)."""
    import hashlib

    import synva_lite

    root = Path(synva_lite.__file__).resolve().parent
    h = hashlib.sha256()
    for f in sorted([*(root / "trees").glob("*.py"), *(root / "geometry").glob("*.py")]):
        h.update(f.relative_to(root).as_posix().encode() + b"\0" + f.read_bytes())
    return h.hexdigest()[:12]


def real_trees(cache: Path):
    from synva_lite import SynVAError
    from synva_lite.trees import from_mesh, load_tree

    files = sorted((real_data("intra") / "generated" / "vessel" / "obj").glob("*.obj"))
    train, test = [], []
    cache.mkdir(parents=True, exist_ok=True)
    for k, f in enumerate(files):
        c = cache / f"{f.stem}.npz"
        try:
            t = load_tree(c) if c.exists() else from_mesh(f)
            if not c.exists():
                t.save(c)
        except SynVAError:
            continue
        (test if k % 4 == 3 else train).append(limit_chains(thin(t)))
    return train, test


def evaluate(gen, ref) -> dict:
    from synva_lite import metrics
    from synva_lite.trees import branch_contacts, ring_alignment, tree_features

    Fg = np.array([tree_features(t) for t in gen])
    Fr = np.array([tree_features(t) for t in ref])
    ok = np.all(np.isfinite(Fg), axis=1)
    fm = metrics.feature_metrics(Fg[ok], Fr)
    deg = lambda ts: np.concatenate([t.child_count + (t.parent >= 0) for t in ts])  # noqa: E731
    return {"MMD": fm["MMD"], "COV": fm["COV"], "1-NNA": fm["1-NNA"],
            "cos_radius": metrics.histogram_cosine(np.concatenate([t.radii for t in gen]),
                                                   np.concatenate([t.radii for t in ref])),
            "KL_degree": metrics.kl_degree(deg(gen), deg(ref)),
            "Spec": metrics.spectrum_distance([(len(t), t.edges) for t in gen], [(len(t), t.edges) for t in ref]),
            "ring_cos": float(np.median(np.concatenate([ring_alignment(t) for t in gen]))),
            "contacts": float(np.mean([len(branch_contacts(t)) > 0 for t in gen]))}


def run_source(name, train, test, seeds, topo_epochs, flow_epochs, log):
    from synva_lite import generate_vessel
    from synva_lite.trees import from_centerlines
    from synva_lite.v1 import FlowParams, TopologyParams, V1Generator, sample_geometry, train_flow, train_topology
    from synva_lite.v1.flow import CONTACT_GUIDANCE, GUIDANCE_FROM
    from synva_lite.v1.topology import sample_topologies

    from synva_lite.trees import branch_contacts

    rows: dict = {}
    gt = [t.parent for t in test]
    saved = None
    # trees whose vessel meets itself (kissing vessels in the scan) cannot be meshed as one genus-0
    # surface; a generator that learns from them draws such trees too, so they are left out of the
    # training set (the held-out set keeps them); one extra row trains Align with them kept
    looping = [len(branch_contacts(t)) > 0 for t in train]
    with_loops, train = train, [t for t, bad in zip(train, looping) if not bad]
    log(f"{name}: {sum(looping)} of {len(with_loops)} training trees have branch contacts and are left out")
    variants = VARIANTS + ((("Align, looping training trees kept", "align", "centerline", "parent", True),)
                           if any(looping) else ())
    for seed in seeds:
        t0 = time.perf_counter()
        tp = TopologyParams(epochs=topo_epochs, seed=seed)
        topo, th = train_topology([t.parent for t in train], tp, progress=False)
        log(f"[{name} seed {seed}] topology: {topo_epochs} epochs, loss {th['loss'][0]:.2f} -> {th['loss'][-1]:.2f} "
            f"({time.perf_counter() - t0:.0f} s)")
        for row, variant, frame, steps, *keep in variants:
            t0 = time.perf_counter()
            fp = FlowParams(width=48, layers=4, epochs=flow_epochs, variant=variant, seed=seed, lr=1e-3,
                            warmup_steps=50, batch_trees=4, group_size=4, ring_frame=frame,
                            position_frame=steps)
            flow, stats, fh = train_flow(with_loops if keep else train, fp, progress=False)
            gen = sample_geometry(flow, stats, gt, fp, seed=seed)
            rows.setdefault(row, []).append(evaluate(gen, test))
            log(f"[{name} seed {seed}] {row}: FM loss {fh['fm'][0]:.2f} -> {fh['fm'][-1]:.2f} "
                f"({time.perf_counter() - t0:.0f} s)")
            if row == "Align":
                tops = [p for p in sample_topologies(topo, 4 * len(test), seed=seed, max_events=48) if len(p) >= 4]
                full = sample_geometry(flow, stats, tops[:len(test)], fp, seed=seed + 1)
                rows.setdefault("V1 (sampled topology + Align)", []).append(evaluate(full, test))
                guided = sample_geometry(flow, stats, tops[:len(test)], fp, seed=seed + 1,
                                         contact_guidance=CONTACT_GUIDANCE, guidance_from=GUIDANCE_FROM)
                rows.setdefault("V1 + contact guidance (not in the paper)", []).append(evaluate(guided, test))
                if seed == seeds[0]:
                    saved = V1Generator(topo, tp, flow, fp, stats, meta={"source": name, "train_trees": len(train)})
    p1 = [from_centerlines(generate_vessel(seed=1000 + s).centerlines, spacing=1.0) for s in range(len(test))]
    rows["P1 trees (model-free)"] = [evaluate(p1, test)]
    rows["training set (memorisation bound)"] = [evaluate(train, test)]
    return rows, saved


def save_rows(rows, out: Path, source: str, meta: dict):
    import json

    out.mkdir(parents=True, exist_ok=True)
    from synva_lite.io import write_bytes_atomic

    # atomic: `make tables` runs the two sources side by side, and each reads the other's rows
    write_bytes_atomic(out / f"v1_{source}.json", json.dumps({"meta": meta, "rows": rows}, indent=1).encode())


def load_rows(out: Path) -> tuple:
    import json

    rows, metas = {}, []
    for name in ("procedural", "IntrA"):
        f = out / f"v1_{name}.json"
        if f.exists():
            d = json.loads(f.read_text())
            rows[name] = d["rows"]
            metas.append(d["meta"])
    return rows, metas


def write(all_rows, out: Path, header: str):
    cols = ["MMD", "COV", "1-NNA", "cos_radius", "KL_degree", "Spec", "ring_cos", "contacts"]
    md = [header, "", "| source | row | seeds | " + " | ".join(cols) + " |", "|" + "---|" * (len(cols) + 3)]
    csv = ["source,row,seeds," + ",".join(f"{c}_mean,{c}_std" for c in cols)]
    for src, rows in all_rows.items():
        for row, vals in rows.items():
            a = np.array([[v.get(c, np.nan) for c in cols] for v in vals])
            mu, sd = a.mean(axis=0), a.std(axis=0)
            cell = [f"{m:.3f} ± {s:.3f}" if len(vals) > 1 else f"{m:.3f}" for m, s in zip(mu, sd)]
            md.append(f"| {src} | {row} | {len(vals)} | " + " | ".join(cell) + " |")
            csv.append(f"{src},{row},{len(vals)}," + ",".join(f"{m:.5f},{s:.5f}" for m, s in zip(mu, sd)))
    from synva_lite.io import write_bytes_atomic

    out.mkdir(parents=True, exist_ok=True)
    write_bytes_atomic(out / "v1.md", ("\n".join(md) + "\n").encode())
    write_bytes_atomic(out / "v1.csv", ("\n".join(csv) + "\n").encode())
    return out / "v1.md"


def main():
    a = parse(__doc__.splitlines()[0], seeds=(int, 2, "training seeds"), **{
        "topo-epochs": (int, 40, "topology GPT epochs"), "flow-epochs": (int, 80, "TreeFlowNet epochs"),
        "source": (str, "both", "procedural, real or both"), "n-procedural": (int, 64, "procedural trees")})
    if a.source in ("real", "both"):
        real_data("intra")  # stops here, with the fetch command, when IntrA is not in the data root
    lines: list = []

    def log(s):
        print(s, flush=True)
        lines.append(s)

    seeds = list(range(a.seeds))
    saved = None
    tables = Path(a.out) / "tables"
    for name in ("procedural", "IntrA"):
        if a.source not in (name.lower() if name == "procedural" else "real", "both"):
            continue
        t_src = time.perf_counter()
        lines.clear()
        if name == "procedural":
            train, test = procedural_trees(a.n_procedural)
        else:
            train, test = real_trees(HERE.parent / "out" / f"v1_real_trees_{extraction_digest()}")
        log(f"{name} trees: {len(train)} train, {len(test)} test, median {int(np.median([len(t) for t in train]))} "
            f"nodes ({time.perf_counter() - t_src:.0f} s)")
        rows, sv = run_source(name, train, test, seeds, a.topo_epochs, a.flow_epochs, log)
        saved = sv if name == "IntrA" else saved
        cmd = (f"python -m figures.table_v1 --seeds {a.seeds} --topo-epochs {a.topo_epochs} --flow-epochs "
               f"{a.flow_epochs} --source {'procedural' if name == 'procedural' else 'real'}"
               + (f" --n-procedural {a.n_procedural}" if name == "procedural" else ""))
        save_rows(rows, tables, name, {"command": cmd, "minutes": (time.perf_counter() - t_src) / 60,
                                       "log": list(lines)})
    all_rows, metas = load_rows(tables)
    header = ("# SynVA-V1 at CPU scale (small data, small models: see figures/table_v1.py)\n\n"
              "Lower is better for MMD, KL_degree and Spec; higher for COV and cos_radius; 1-NNA is best at 0.5 "
              "(the training-set row shows how low it gets with these set sizes). Every generated set has as "
              "many trees as its held-out set. `ring_cos` (not in the paper) is the median |cos| between a "
              "ring's plane normal and the edge into its node (1: rings sit squarely across the vessel, 0.5: "
              "random tilt); the 13 features do not see it. `contacts` (not in the paper) is the fraction of "
              "trees whose vessel meets itself away from a junction (`synva_lite.trees.branch_contacts`: branches "
              "that cross or loop back); such a tree does not mesh as one genus-0 surface.\n\n" + "\n".join(
                  f"- `{m['command']}`: {m['minutes']:.1f} min on 2 cores (one process per source)\n"
                  + "\n".join(f"    - {x}" for x in m["log"]) for m in metas))
    p = write(all_rows, tables, header)
    print(p)
    cmd = next((m["command"] for m in metas if "real" in m["command"]), "")
    if saved is not None:
        MODELS.mkdir(exist_ok=True)
        path = saved.save(MODELS / "v1_real.pt")
        record_checkpoint(path, "SynVA-V1 (topology GPT + TreeFlowNet Align) trained on the IntrA training trees, "
                          f"seed 0, for notebook 14. Made by `{cmd}`.")


if __name__ == "__main__":
    main()
