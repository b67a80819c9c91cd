"""The ``synva`` command line: each command is a thin wrapper over a library function."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path


def _cmd_vessel(args):
    from . import generate_vessel
    from .io import write_ply_atomic

    v = generate_vessel(seed=args.seed)
    out = Path(args.out)
    write_ply_atomic(out, v.mesh.vertices, v.mesh.faces, normals=v.mesh.vertex_normals)
    print(f"wrote {out} ({len(v.mesh.vertices)} vertices, {v.timings['total']:.2f} s)")


def _cmd_sample(args):
    from . import generate_sample

    s = generate_sample(seed=args.seed, aneurysm=not args.healthy)
    s.save(args.out)
    print(f"wrote {args.out}: {len(s.vertices)} vertices, strategy={s.meta.get('strategy')}, "
          f"attempts={s.meta.get('attempts')}")


def _cmd_demo(args):
    from . import generate_sample
    from .render import render_meshes

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    items, titles = [], []
    for i in range(args.n):
        s = generate_sample(seed=args.seed + i)
        s.save(out / f"sample_{args.seed + i:05d}")
        items.append((s.mesh, s.labels))
        titles.append(f"seed {args.seed + i}: {s.meta['strategy']}{' + bleb' if s.meta['bleb'] else ''}")
        print(f"sample {i + 1}/{args.n}: seed {args.seed + i}, {len(s.vertices)} vertices, "
              f"strategy {s.meta['strategy']}, bleb {s.meta['bleb']}")
    cols = min(args.n, 2)
    rows = (args.n + cols - 1) // cols
    png = render_meshes(items, out / "demo.png", shape=(rows, cols), window_size=(600 * cols, 480 * rows),
                        titles=titles)
    print(f"wrote {args.n} samples and the picture {png}")


def _load_params(path):
    import json

    from .params import from_dict
    from .procedural.assemble import SampleParams

    if path is None:
        return None
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:
        from .errors import SynVAInputError

        raise SynVAInputError(f"--params: cannot read {path} as JSON ({exc})") from exc
    return from_dict(SampleParams, data)


def _cmd_generate(args):
    from .dataset import generate

    card = generate(args.out, args.n, seed=args.seed, workers=args.workers, scheduler=args.scheduler,
                    healthy_fraction=args.healthy_fraction, params=_load_params(args.params),
                    verify=args.verify, max_new=args.max_new, vessel=args.vessel)
    c = card["counts"]
    print(f"{args.out}: {c['ok']} ok ({c['aneurysm']} with aneurysm, {c['healthy']} healthy), {c['failed']} failed, "
          f"complete={card['complete']}")


def _cmd_validate(args):
    from .dataset import validate_dataset

    rep = validate_dataset(args.dir, deep=not args.quick)
    for p in rep["problems"]:
        print(f"{p['id']}: {p['problem']}")
    print(f"{args.dir}: {rep['checked_ok']} samples ok, {rep['failed_generation']} failed generations, "
          f"{len(rep['problems'])} problems")
    return 0 if rep["ok"] else 1


def _cmd_split(args):
    from .dataset import split

    test = float(args.test) if "." in args.test else int(args.test)
    sp = split(args.dir, test=test, seed=args.seed)
    print(f"{args.dir}/split.json: {len(sp['train'])} train, {len(sp['test'])} test")


def _cmd_export(args):
    from .dataset import export_pointcept

    split = None
    if args.split:
        import json

        split = json.loads(Path(args.split).read_text())
    s = export_pointcept(args.dir, args.out, split=split)
    print(f"{args.out}: {s['train']} train, {s['val']} val and {s['test']} test samples, {s['points']} points")


def _cmd_export_tet(args):
    from .cfd import COARSE, TetParams, export_tet

    base = COARSE if args.coarse else TetParams()
    from dataclasses import replace

    changes = {}
    if args.edge_length is not None:
        changes["edge_length"] = args.edge_length
    if args.flow_extensions is not None:
        changes["flow_extensions"] = args.flow_extensions
    if args.remesh_surface is not None:
        changes["remesh_surface"] = args.remesh_surface
    tm = export_tet(args.source, args.out, replace(base, **changes), inlet=args.inlet)
    r = tm.report
    print(f"wrote {args.out} and {args.out}.json: {r['quality']['tets']} tets, volume {r['volume']['tets']:.4g} "
          f"({100 * r['volume']['relative_difference']:+.2f} % vs the capped surface), min dihedral "
          f"{r['quality']['min_dihedral_deg']:.1f} deg, tags {', '.join(n for n in tm.tag_ids if n != 'fluid')}")


def _cmd_edit(args):
    from .gui import OstiumEditor

    ed = OstiumEditor(args.mesh, radius_factor=args.radius_factor, seed=args.seed)
    if args.web:
        if args.vertex is not None or args.point is not None:
            from .errors import SynVAInputError

            raise SynVAInputError("--web picks the ostium in the browser: drop --vertex/--point")
        ed.web(export_dir=args.out).serve(host=args.host, port=args.port, open_browser=args.open_browser)
        return 0
    if args.vertex is None and args.point is None:
        ed.show(export_dir=args.out)
        return 0
    if args.vertex is not None:
        ed.pick_vertex(args.vertex)
    else:
        ed.on_pick(args.point)
    s = ed.generate()
    out = ed.export(args.out)
    if args.png:
        ed.render(args.png)
    rep = s.meta["validation"]
    print(f"wrote {out}: {len(s.vertices)} vertices, {rep['label_counts']['1']} aneurysm, ostium ring "
          f"{rep.get('ostium_ring_vertices', 0)} vertices, valid {rep['ok']}")
    return 0 if rep["ok"] else 1


def _cmd_fetch(args):
    from data_fetch import fetch

    root = fetch(args.name, args.dest, archive=args.archive, mirror=args.mirror, allow_unpinned=args.allow_unpinned)
    print(f"{args.name}: ready in {root}")


def _cmd_convert(args):
    from data_fetch import convert

    if args.trees:
        from data_fetch.convert import convert_trees

        r = convert_trees(args.name, args.src, Path(args.out) / "trees")
        print(f"{args.name}: {r['ok']} trees, {r['failed']} failed -> {r['index']}")
        return 0 if r["ok"] else 1
    s = convert(args.name, args.src, args.out, include_generated=args.generated, exclude=args.exclude or ())
    c = s["counts"]
    print(f"{args.name}: {c['ok']} converted, {c['excluded']} excluded, {c['failed']} failed -> {args.out}/{s['index']}")
    for cid, why in {**s["excluded"], **s["failed"]}.items():
        print(f"  {cid}: {why}")
    return 0 if c["ok"] else 1


def _cmd_segment_train(args):
    from .segmentation import TrainParams, save_model, train

    model, hist = train(args.dir, TrainParams(epochs=args.epochs, n_points=args.n_points, seed=args.seed))
    save_model(model, args.out)
    print(f"wrote {args.out}: final loss {hist['loss'][-1]:.3f}, point accuracy {hist['accuracy'][-1]:.3f} "
          f"(best epoch {hist['best_epoch'] + 1} of {len(hist['loss'])})")


def _cmd_segment_eval(args):
    import json

    from .segmentation import evaluate, load_model

    if args.split_file:
        ids = json.loads(Path(args.split_file).read_text())[args.split]
        rep = evaluate(load_model(args.model), args.dir, ids=ids, progress=True)
    else:
        rep = evaluate(load_model(args.model), args.dir, split=args.split, progress=True)
    print(json.dumps({k: rep[k] for k in ("miou", "macc", "allacc", "iou", "acc", "samples")}, indent=2))


def _cmd_segment_protocol(args):
    import json

    from .dataset import split as make_split
    from .io import json_bytes, write_bytes_atomic
    from .segmentation import TrainParams, load_clouds, stratified_split
    from .segmentation import protocol as P

    out = Path(args.out)
    if args.split:
        split = json.loads(Path(args.split).read_text())
    else:
        split = stratified_split(load_clouds(args.real), test=args.test_fraction, seed=0)
        print(f"stratified split: {len(split['train'])} train, {len(split['test'])} test")
    synthetic = {"p1": args.synthetic, **({"tree": args.trees} if args.trees else {})}
    for root in synthetic.values():
        if not (Path(root) / "split.json").is_file():
            make_split(root, test=0.2, seed=0)
    pp = P.ProtocolParams(seeds=tuple(range(args.seeds)), real=TrainParams(epochs=args.real_epochs, threads=1),
                          pretrain=TrainParams(epochs=args.pretrain_epochs, threads=1), workers=args.workers)
    runs = P.run_protocol(args.real, split, synthetic, out, pp)
    table = P.summarise(runs)
    table.to_csv(out / "summary.csv", index=False, float_format="%.3f")
    runs.to_csv(out / "runs.csv", index=False, float_format="%.5f")
    write_bytes_atomic(out / "summary.json", json_bytes(table.to_dict(orient="records")))
    cols = list(P.METRICS)
    print("| config | " + " | ".join(cols) + " |")
    for _, r in table.iterrows():
        print(f"| {r.config} | " + " | ".join(f"{r[m]:.1f} ± {r[m + '_std']:.1f}" for m in cols) + " |")
    print(f"-> {out}/summary.csv, runs.csv")


def _cmd_trees_extract(args):
    from .trees.batch import extract_directory

    r = extract_directory(args.src, args.out, pieces=args.pieces, min_fraction=args.min_fraction)
    print(f"trees: {r['ok']} converted, {r['failed']} failed -> {r['index']}")
    if r["several_pieces"] and args.pieces == "largest":
        names = r["several_pieces"]
        print(f"  {len(names)} {'file holds' if len(names) == 1 else 'files hold'} more than one vessel piece, "
              "of which only the largest was extracted "
              f"({', '.join(names[:5])}{', ...' if len(names) > 5 else ''}): --pieces all extracts each")
    if r["failed"]:
        import pandas as pd

        idx = pd.read_parquet(r["index"])
        for _, row in idx[idx.status != "ok"].iterrows():
            print(f"  {row.case}: {row.reason}")
    return 0 if r["ok"] else 1


def _cmd_trees_mesh(args):
    from .io import write_ply_atomic
    from .trees import load_tree, to_mesh

    rep: dict = {}
    m = to_mesh(load_tree(args.tree), cut_ends=args.cut_ends, report=rep)
    write_ply_atomic(args.out, m.vertices, m.faces)
    stages = ", ".join(f"{k} {v:.2f} s" for k, v in rep["timings"].items())
    how = f"Poisson depth {rep['poisson_depth']}" if rep["poisson"] else "the remeshed union"
    retries = rep.get("retries", [])
    how += f", after {len(retries)} failed {'try' if len(retries) == 1 else 'tries'}" if retries else ""
    print(f"wrote {args.out}: {len(m.vertices)} vertices, {len(m.faces)} faces; {how} ({stages})")


def _cmd_trees_generate(args):
    from .trees.batch import generate_directory

    r = generate_directory(args.n, args.out, seed=args.seed, meshes=not args.no_meshes)
    print(f"trees: {r['ok']} generated, {r['failed']} failed -> {r['index']}")
    return 0 if r["ok"] else 1


def build_parser() -> argparse.ArgumentParser:
    """The ``synva`` argument parser (every sub-command wraps one library function).

    Returns
    -------
    argparse.ArgumentParser
    """
    ap = argparse.ArgumentParser(prog="synva", description="synva_lite: synthetic vessels with aneurysms")
    ap.add_argument("-v", "--verbose", action="store_true", help="log progress messages")
    sub = ap.add_subparsers(dest="command", required=True)

    p = sub.add_parser("demo", help="generate a few labeled samples and render a picture of them")
    p.add_argument("--n", type=int, default=4)
    p.add_argument("--out", default="out/demo")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=_cmd_demo)

    p = sub.add_parser("vessel", help="generate one healthy P1 vessel as a PLY file")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True)
    p.set_defaults(func=_cmd_vessel)

    p = sub.add_parser("sample", help="generate one labeled P1 sample folder")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True)
    p.add_argument("--healthy", action="store_true", help="no aneurysm")
    p.set_defaults(func=_cmd_sample)

    p = sub.add_parser("generate", help="generate (or resume) a dataset folder of labeled samples")
    p.add_argument("--n", type=int, required=True, help="number of samples")
    p.add_argument("--out", required=True, help="dataset folder (rerun to resume)")
    p.add_argument("--seed", type=int, default=0, help="master seed")
    p.add_argument("--workers", type=int, default=1, help="worker processes")
    p.add_argument("--scheduler", default=None,
                   help="Dask scheduler address, or 'local' for a LocalCluster (default: a local process pool)")
    p.add_argument("--healthy-fraction", type=float, default=0.0, help="fraction of samples without aneurysm")
    p.add_argument("--params", default=None, help="JSON file of SampleParams (as in a sample's meta.json)")
    p.add_argument("--verify", choices=("hash", "size"), default="hash",
                   help="how a rerun checks existing samples")
    p.add_argument("--max-new", type=int, default=None, help="stop after this many new samples")
    p.add_argument("--vessel", choices=("p1", "tree"), default="p1",
                   help="P1's single bifurcation or multi-bifurcation procedural trees")
    p.set_defaults(func=_cmd_generate)

    p = sub.add_parser("validate", help="check every sample of a dataset folder")
    p.add_argument("dir")
    p.add_argument("--quick", action="store_true", help="hashes and format only, skip the mesh checks")
    p.set_defaults(func=_cmd_validate)

    p = sub.add_parser("split", help="write a deterministic train/test split (split.json)")
    p.add_argument("dir")
    p.add_argument("--test", default="0.2", help="test count (integer) or fraction (with a decimal point)")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=_cmd_split)

    p = sub.add_parser("export", help="export a dataset for another framework")
    esub = p.add_subparsers(dest="format", required=True)
    e = esub.add_parser("pointcept", help="Pointcept DefaultDataset layout (coord/normal/segment.npy)")
    e.add_argument("dir", help="a dataset folder or converted real cases")
    e.add_argument("out")
    e.add_argument("--split", default=None, help="JSON file with train/val/test id lists (default: DIR/split.json)")
    e.set_defaults(func=_cmd_export)

    p = sub.add_parser("export-tet", help="tetrahedral mesh for CFD with tagged inlet/outlets/walls (pytetwild)")
    p.add_argument("source", help="a sample folder, or a surface mesh file with open ends (.vtp, .stl, .ply, ...)")
    p.add_argument("--out", required=True, help="output file; .msh gets gmsh physical groups, .vtu a 'tag' array")
    p.add_argument("--edge-length", type=float, default=None,
                   help="tet edge length as a fraction of the inlet radius (default 0.35; 0.8 with --coarse)")
    p.add_argument("--flow-extensions", type=float, default=None, help="extension length in local diameters")
    p.add_argument("--remesh-surface", type=float, default=None,
                   help="remesh the closed surface to this fraction of the edge length first (faster)")
    p.add_argument("--inlet", type=int, default=None, help="index of the inlet loop (default: parent vessel end)")
    p.add_argument("--coarse", action="store_true", help="the quick, coarse setting")
    p.set_defaults(func=_cmd_export_tet)

    p = sub.add_parser("edit", help="grow an aneurysm on a vessel mesh: a window to pick the ostium, or --vertex/--point")
    p.add_argument("mesh", help="a vessel surface (.vtp, .stl, .ply, .obj ...) or a sample folder")
    p.add_argument("--vertex", type=int, default=None, help="ostium at this vertex id (no window)")
    p.add_argument("--point", type=float, nargs=3, default=None, metavar=("X", "Y", "Z"),
                   help="ostium at the surface point nearest this one (no window)")
    p.add_argument("--radius-factor", type=float, default=0.7, help="contour radius over the local vessel radius")
    p.add_argument("--seed", type=int, default=0, help="seed of the aneurysm generator")
    p.add_argument("--out", default="edited_sample", help="output sample folder")
    p.add_argument("--png", default=None, help="also write a picture of the result")
    p.add_argument("--web", action="store_true", help="serve the picker as a web page (trame) instead of a window")
    p.add_argument("--host", default="127.0.0.1", help="with --web: the address to listen on")
    p.add_argument("--port", type=int, default=8080, help="with --web: the port (0 picks a free one)")
    p.add_argument("--open-browser", action="store_true", help="with --web: open the page in the default browser")
    p.set_defaults(func=_cmd_edit)

    p = sub.add_parser("fetch", help="download (or take a local archive of) aneux, intra or cmha")
    p.add_argument("name", choices=("aneux", "intra", "cmha"))
    p.add_argument("--dest", required=True, help="download folder; the dataset lands in DEST/NAME")
    p.add_argument("--archive", default=None, help="a local archive or unpacked folder instead of downloading")
    p.add_argument("--mirror", default=None, help="base URL serving the registry's file names")
    p.add_argument("--allow-unpinned", action="store_true", help="accept files without a recorded checksum")
    p.set_defaults(func=_cmd_fetch)

    p = sub.add_parser("convert", help="convert a fetched dataset into SynVA sample folders + an index")
    p.add_argument("name", choices=("aneux", "intra", "cmha"))
    p.add_argument("src", help="the dataset folder (as fetched or unpacked)")
    p.add_argument("out", help="output folder (samples/, index_NAME.parquet, convert_NAME.json)")
    p.add_argument("--generated", action="store_true", help="IntrA: also the automatically generated segments")
    p.add_argument("--exclude", nargs="*", default=None, help="AneuX: case ids to exclude")
    p.add_argument("--trees", action="store_true",
                   help="IntrA: spline trees of the healthy segments into OUT/trees/ instead of samples")
    p.set_defaults(func=_cmd_convert)

    p = sub.add_parser("trees", help="vessel trees: extract from meshes, mesh a tree, generate procedural trees")
    tsub = p.add_subparsers(dest="action", required=True)
    e = tsub.add_parser("extract", help="spline trees of a surface file or of every surface in a folder")
    e.add_argument("src", help="surface file or folder (.ply .stl .obj .vtp .vtk, searched recursively)")
    e.add_argument("--out", required=True, help="folder for <case>.npz and index.parquet (status, reason)")
    e.add_argument("--pieces", choices=("largest", "all"), default="largest",
                   help="one tree per file from its largest connected piece, or one per vessel piece "
                        "(<case>_piece<k>: whole vessel models come in several pieces)")
    e.add_argument("--min-fraction", type=float, default=0.05,
                   help="a vessel piece has at least this fraction of the largest piece's faces (default 0.05)")
    e.set_defaults(func=_cmd_trees_extract)
    e = tsub.add_parser("mesh", help="reconstruct the surface of a tree file")
    e.add_argument("tree", help="a .npz tree")
    e.add_argument("--out", required=True, help="output PLY")
    e.add_argument("--cut-ends", action="store_true", help="cut the open ends flat (one opening per end)")
    e.set_defaults(func=_cmd_trees_mesh)
    e = tsub.add_parser("generate", help="procedural multi-bifurcation trees with ground truth")
    e.add_argument("--n", type=int, required=True)
    e.add_argument("--out", required=True)
    e.add_argument("--seed", type=int, default=0)
    e.add_argument("--no-meshes", action="store_true", help="write the trees only, not their surfaces")
    e.set_defaults(func=_cmd_trees_generate)

    p = sub.add_parser("segment", help="train or evaluate the vertex-label segmentation (EdgeConv, CPU)")
    ssub = p.add_subparsers(dest="action", required=True)
    e = ssub.add_parser("train", help="train on a dataset folder (its split.json train ids, or all)")
    e.add_argument("dir")
    e.add_argument("--out", required=True, help="checkpoint file")
    e.add_argument("--epochs", type=int, default=30)
    e.add_argument("--n-points", type=int, default=1024)
    e.add_argument("--seed", type=int, default=0)
    e.set_defaults(func=_cmd_segment_train)
    e = ssub.add_parser("eval", help="mIoU, mAcc, allAcc and per-class IoU on a split of a dataset or real cases")
    e.add_argument("model")
    e.add_argument("dir", help="a dataset folder or converted real cases")
    e.add_argument("--split", default="test", help="the part to evaluate")
    e.add_argument("--split-file", default=None, help="JSON with the id lists (default: DIR/split.json)")
    e.set_defaults(func=_cmd_segment_eval)
    e = ssub.add_parser("protocol", help="the paper's eleven training configurations on real test cases")
    e.add_argument("real", help="converted real cases (synva convert NAME SRC OUT)")
    e.add_argument("--synthetic", required=True, help="SynVA-P1 dataset folder (split 80/20 if it has none)")
    e.add_argument("--trees", default=None, help="optional dataset on procedural trees (synva generate --vessel tree)")
    e.add_argument("--split", default=None, help="JSON with train (ordered) and test ids; default: a stratified "
                   "split (test 25 %%, seed 0) written to OUT/split.json")
    e.add_argument("--test-fraction", type=float, default=0.25)
    e.add_argument("--out", required=True, help="work folder (resumable): runs/, models/, summary.csv")
    e.add_argument("--seeds", type=int, default=3)
    e.add_argument("--real-epochs", type=int, default=20)
    e.add_argument("--pretrain-epochs", type=int, default=6)
    e.add_argument("--workers", type=int, default=2)
    e.set_defaults(func=_cmd_segment_protocol)
    return ap


def main(argv=None) -> int:
    """Entry point of the ``synva`` command.

    Parameters
    ----------
    argv : list of str, optional
        Default: ``sys.argv[1:]``.

    Returns
    -------
    int
        The exit status (2 for a :class:`~synva_lite.errors.SynVAError`).
    """
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, format="%(levelname)s %(message)s")
    from .errors import SynVAError

    try:
        rc = args.func(args)
    except SynVAError as exc:
        print(f"synva {args.command}: error: {exc}", file=sys.stderr)
        return 2
    return int(rc or 0)


if __name__ == "__main__":
    sys.exit(main())


__all__ = ["build_parser", "main"]
