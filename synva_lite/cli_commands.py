"""What each ``synva`` command does: a thin wrapper over one library function each.

:mod:`synva_lite.cli` holds the parser and the exit-status convention; each ``cmd_*`` here takes
the parsed arguments, checks its outputs against the output rule (:mod:`synva_lite.output`)
before any work, calls the library and prints one summary line. A ``cmd_*`` returns the exit
status (0 all done, 1 some items failed) or raises a :class:`~synva_lite.errors.SynVAError`.
"""

from __future__ import annotations

from pathlib import Path


def cmd_vessel(args):
    from . import generate_vessel
    from .io import SURFACE_SUFFIXES, write_surface
    from .output import check_output_file

    out = check_output_file(args.out, arg="--out", overwrite=args.overwrite, suffixes=SURFACE_SUFFIXES)
    v = generate_vessel(seed=args.seed)
    write_surface(out, v.mesh.vertices, v.mesh.faces, normals=v.mesh.vertex_normals)
    print(f"wrote {out} ({len(v.mesh.vertices)} vertices, {v.timings['total']:.2f} s)")


def cmd_sample(args):
    from . import generate_sample
    from .sample import check_sample_folder

    out = check_sample_folder(args.out, arg="--out", overwrite=args.overwrite)
    s = generate_sample(seed=args.seed, aneurysm=not args.healthy)
    s.save(out)
    print(f"wrote {args.out}: {len(s.vertices)} vertices, strategy={s.meta.get('strategy')}, "
          f"attempts={s.meta.get('attempts')}")


def cmd_demo(args):
    import re
    import shutil

    from . import generate_sample
    from .output import check_output_dir, mkdtemp, replace_dir, write_marker
    from .render import render_meshes

    out = check_output_dir(args.out, kind="demo", arg="--out", overwrite=args.overwrite,
                           owned=lambda p: p.name == "demo.png" or re.fullmatch(r"sample_\d+", p.name))
    tmp = mkdtemp(out)  # the whole demo folder is built beside and renamed: no stale samples of an earlier run
    try:
        items, titles = [], []
        for i in range(args.n):
            s = generate_sample(seed=args.seed + i)
            s.save(tmp / f"sample_{args.seed + i:05d}")
            items.append((s.mesh, s.labels))
            titles.append(f"seed {args.seed + i}: {s.meta['strategy']}{' + bleb' if s.meta['bleb'] else ''}")
            print(f"sample {i + 1}/{args.n}: seed {args.seed + i}, {len(s.vertices)} vertices, "
                  f"strategy {s.meta['strategy']}, bleb {s.meta['bleb']}")
        cols = min(args.n, 2)
        rows = (args.n + cols - 1) // cols
        render_meshes(items, tmp / "demo.png", shape=(rows, cols), window_size=(600 * cols, 480 * rows),
                      titles=titles)
        write_marker(tmp, "demo")
        replace_dir(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    print(f"wrote {args.n} samples and the picture {out / 'demo.png'}")


def split_file(path) -> Path:
    """A split file by path, or one shipped with the package (``data_fetch/splits/NAME.json``, also
    as plain ``NAME``) when no such file is here: the documented commands work from a wheel too."""
    p = Path(path)
    if p.is_file():
        return p
    import data_fetch

    shipped = Path(data_fetch.__file__).parent / "splits" / (p.name if p.suffix == ".json" else f"{p.name}.json")
    return shipped if shipped.is_file() else p


def read_json(path, arg: str):
    import json

    from .errors import SynVAInputError

    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:
        raise SynVAInputError(f"{arg}: cannot read {path} as JSON ({exc})") from None


def load_params(path):
    from .params import from_dict
    from .procedural.assemble import SampleParams

    return None if path is None else from_dict(SampleParams, read_json(path, "--params"))


def load_sac(spec: str):
    """``--sac``: ``"p1"``, or a learned sac generator loaded from ``a1:PATH`` or ``a2:PATH``."""
    from .errors import SynVAInputError

    kind, _, path = spec.partition(":")
    if spec == "p1":
        return "p1"
    if kind not in ("a1", "a2") or not path:
        raise SynVAInputError(f"--sac must be p1, a1:CHECKPOINT or a2:CHECKPOINT, got {spec!r}")
    if not Path(path).is_file():
        raise SynVAInputError(f"--sac: the checkpoint {path} does not exist")
    if kind == "a1":
        from .a1 import A1Generator

        return A1Generator.load(path)
    from .a2 import A2Generator

    return A2Generator.load(path)


def load_vessel(spec: str):
    """``--vessel``: a source name (``p1``, ``tree``, ``dir:FOLDER``), or SynVA-V1 loaded from ``v1:PATH``."""
    from .errors import SynVAInputError

    kind, _, path = spec.partition(":")
    if kind != "v1":
        return spec
    if not path or not Path(path).is_file():
        raise SynVAInputError(f"--vessel: v1:CHECKPOINT names no file ({path or 'empty'!s})")
    from .v1 import V1Generator

    return V1Generator.load(path)


def cmd_generate(args):
    from .dataset import generate

    card = generate(args.out, args.n, seed=args.seed, workers=args.workers, scheduler=args.scheduler,
                    healthy_fraction=args.healthy_fraction, params=load_params(args.params),
                    verify=args.verify, max_new=args.max_new, vessel=load_vessel(args.vessel),
                    sac=load_sac(args.sac))
    c = card["counts"]
    print(f"{args.out}: {c['ok']} ok ({c['aneurysm']} with aneurysm, {c['healthy']} healthy), {c['failed']} failed, "
          f"complete={card['complete']}")
    if c["failed"]:
        import pandas as pd

        idx = pd.read_parquet(Path(args.out) / "index.parquet")
        for _, row in idx[idx.status != "ok"].head(20).iterrows():
            print(f"  {row.id}: {row.error}")
        return 1
    return 0


def cmd_validate(args):
    from .dataset import validate_dataset

    rep = validate_dataset(args.dir, deep=not args.quick)
    for p in rep["problems"]:
        print(f"{p['id'] or args.dir}: {p['problem']}")
    print(f"{args.dir}: {rep['checked_ok']} samples ok, {rep['failed_generation']} failed generations, "
          f"{len(rep['problems'])} problems")
    return 0 if rep["ok"] else 1


def cmd_compare(args):
    from .dataset.compare import compare, reference_p1

    ref = args.reference or reference_p1(args.dir, workers=args.workers, progress=True)
    res = compare(args.dir, ref)
    a, b = res["this"], res["reference"]
    for k in ("bifurcation", "bleb"):
        print(f"{k}: {100 * a['shares'][k][0]:.1f} % here, {100 * b['shares'][k][0]:.1f} % in {ref}")
    print("wrote", ", ".join(str(p) for p in res["paths"].values()))
    return 0


def cmd_split(args):
    from .dataset import split

    try:
        test = float(args.test) if "." in args.test else int(args.test)
    except ValueError:
        from .errors import SynVAInputError

        raise SynVAInputError(f"--test: expected a count (an integer, e.g. 20) or a fraction with a decimal "
                              f"point (e.g. 0.2), got {args.test!r}") from None
    sp = split(args.dir, test=test, seed=args.seed)
    print(f"{args.dir}/split.json: {len(sp['train'])} train, {len(sp['test'])} test")


def cmd_export(args):
    from .dataset import export_pointcept

    split = read_json(split_file(args.split), "--split") if args.split else None
    s = export_pointcept(args.dir, args.out, split=split)
    print(f"{args.out}: {s['train']} train, {s['val']} val and {s['test']} test samples, {s['points']} points")


def cmd_export_tet(args):
    from dataclasses import replace

    from .cfd import COARSE, TetParams, export_tet
    from .cfd.tetmesh import TET_SUFFIXES
    from .output import check_output_file

    check_output_file(args.out, arg="--out", overwrite=args.overwrite, suffixes=TET_SUFFIXES)
    check_output_file(f"{args.out}.json", arg="--out", overwrite=args.overwrite)
    base = COARSE if args.coarse else TetParams()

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


def cmd_edit(args):
    from .editing.gui import OstiumEditor
    from .output import check_output_file
    from .sample import check_sample_folder

    check_sample_folder(args.out, arg="--out", overwrite=args.overwrite)
    if args.png:
        check_output_file(args.png, arg="--png", overwrite=args.overwrite, suffixes=(".png",))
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


def cmd_fetch(args):
    from data_fetch import fetch

    root = fetch(args.name, args.dest, archive=args.archive, mirror=args.mirror, allow_unpinned=args.allow_unpinned)
    print(f"{args.name}: ready in {root}")


def cmd_convert(args):
    from data_fetch import convert

    if args.trees:
        from data_fetch.convert import convert_trees

        r = convert_trees(args.name, args.src, Path(args.out) / "trees")
        print(f"{args.name}: {r['ok']} trees, {r['failed']} failed -> {r['index']}")
        return 1 if r["failed"] else 0
    s = convert(args.name, args.src, args.out, include_generated=args.generated, exclude=args.exclude or ())
    c = s["counts"]
    print(f"{args.name}: {c['ok']} converted, {c['excluded']} excluded, {c['failed']} failed -> {args.out}/{s['index']}")
    for cid, why in {**s["excluded"], **s["failed"]}.items():
        print(f"  {cid}: {why}")
    return 1 if c["failed"] else 0


def cmd_segment_train(args):
    from .output import check_output_file
    from .segmentation import TrainParams, save_model, train
    from .segmentation.backbones import BACKBONES

    check_output_file(args.out, arg="--out", overwrite=args.overwrite, suffixes=(".pt",))
    k, width = BACKBONES[args.backbone]
    model, hist = train(args.dir, TrainParams(epochs=args.epochs, n_points=args.n_points, seed=args.seed,
                                              backbone=args.backbone, k=k, width=width))
    save_model(model, args.out)
    print(f"wrote {args.out}: final loss {hist['loss'][-1]:.3f}, point accuracy {hist['accuracy'][-1]:.3f} "
          f"(best epoch {hist['best_epoch'] + 1} of {len(hist['loss'])})")


def cmd_segment_predict(args):
    import time

    import numpy as np

    from .io import npy_bytes, read_surface, write_bytes_atomic, write_ply_atomic
    from .output import check_output_file
    from .palette import label_rgb
    from .segmentation import load_model, predict_surface

    out = check_output_file(args.out, arg="--out", overwrite=args.overwrite, suffixes=(".ply",))
    lab_path = Path(args.labels) if args.labels else out.with_name(out.stem + "_labels.npy")
    check_output_file(lab_path, arg="--labels", overwrite=args.overwrite, suffixes=(".npy",))
    if lab_path.resolve() == out.resolve():
        from .errors import SynVAInputError

        raise SynVAInputError("--labels: must differ from --out")
    model = load_model(args.model)
    v, f = read_surface(args.mesh, name="mesh")
    t = time.perf_counter()
    lab = predict_surface(model, v, f, seed=args.seed)
    dt = time.perf_counter() - t
    write_bytes_atomic(lab_path, npy_bytes(lab.astype(np.int8)))
    write_ply_atomic(out, v, f, colors=label_rgb(lab), scalars={"label": lab.astype(np.int32)})
    counts = np.bincount(lab, minlength=3)
    print(f"{args.mesh}: {len(v)} vertices labeled in {dt:.2f} s: vessel {counts[0]}, aneurysm {counts[1]}, "
          f"ostium {counts[2]} -> {out}, {lab_path}")


def cmd_segment_eval(args):
    import json

    from .segmentation import evaluate, load_model

    if args.split_file:
        data = read_json(split_file(args.split_file), "--split-file")
        ids = data.get(args.split) if isinstance(data, dict) else None
        if ids is None:
            from .errors import SynVAInputError

            raise SynVAInputError(f"--split: {args.split_file} has no {args.split!r} list")
        rep = evaluate(load_model(args.model), args.dir, ids=ids, progress=True)
    else:
        rep = evaluate(load_model(args.model), args.dir, split=args.split, progress=True)
    print(json.dumps({k: rep[k] for k in ("miou", "macc", "allacc", "iou", "acc", "samples")}, indent=2))


def cmd_segment_protocol(args):
    from .dataset import split as make_split
    from .io import json_bytes, write_bytes_atomic
    from .segmentation import TrainParams, load_clouds, stratified_split
    from .segmentation import protocol as P

    out = Path(args.out)
    if args.split:
        split = read_json(split_file(args.split), "--split")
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


def cmd_trees_extract(args):
    from .trees.batch import extract_directory

    r = extract_directory(args.src, args.out, pieces=args.pieces, min_fraction=args.min_fraction,
                          min_coverage=args.min_coverage)
    print(f"trees: {r['ok']} converted, {r['partial']} partial (written, but covering less than "
          f"{args.min_coverage:.0%} of their surface), {r['failed']} failed -> {r['index']}")
    if r["several_pieces"] and args.pieces == "largest":
        names = r["several_pieces"]
        print(f"  {len(names)} {'file holds' if len(names) == 1 else 'files hold'} more than one vessel piece, "
              "of which only the largest was extracted "
              f"({', '.join(names[:5])}{', ...' if len(names) > 5 else ''}): --pieces all extracts each")
    if r["failed"] or r["partial"]:
        import pandas as pd

        idx = pd.read_parquet(r["index"])
        for _, row in idx[idx.status != "ok"].iterrows():
            print(f"  {row.case} ({row.status}): {row.reason}")
    return 1 if r["failed"] else 0


def cmd_trees_mesh(args):
    from .io import SURFACE_SUFFIXES, write_surface
    from .output import check_output_file
    from .trees import load_tree, to_mesh

    out = check_output_file(args.out, arg="--out", overwrite=args.overwrite, suffixes=SURFACE_SUFFIXES)
    rep: dict = {}
    m = to_mesh(load_tree(args.tree), cut_ends=args.cut_ends, report=rep)
    write_surface(out, m.vertices, m.faces)
    stages = ", ".join(f"{k} {v:.2f} s" for k, v in rep["timings"].items())
    how = f"Poisson depth {rep['poisson_depth']}" if rep["poisson"] else "the remeshed union"
    retries = rep.get("retries", [])
    how += f", after {len(retries)} failed {'try' if len(retries) == 1 else 'tries'}" if retries else ""
    print(f"wrote {args.out}: {len(m.vertices)} vertices, {len(m.faces)} faces; {how} ({stages})")


def cmd_trees_generate(args):
    from .trees.batch import generate_directory

    r = generate_directory(args.n, args.out, seed=args.seed, meshes=not args.no_meshes)
    print(f"trees: {r['ok']} generated, {r['failed']} failed -> {r['index']}")
    return 1 if r["failed"] else 0
