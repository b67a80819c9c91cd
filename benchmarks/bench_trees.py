"""Vessel trees: extraction accuracy and speed against ground truth, reconstruction round trips,
real IntrA conversion rate, and the exact column-parity voxeliser against a point-by-point inside test
(and embree's rays).

    python benchmarks/bench_trees.py [--p1 50] [--trees 20] [--intra [--intra-mesh [--cases FILE]]]
        [--whole [--whole-mesh]] [--per-case] [--junction-point curves|skeleton|axis]

``--whole`` converts every vessel piece (``trees.vessel_pieces``) of IntrA's six complete models,
``--whole-mesh`` also reconstructs each (about 3 minutes).

``--cases FILE`` writes each IntrA segment's reconstruction (status, octree depth, iterations of the
union's remeshing, retries, seconds, per-stage timings and a SHA-256 of the surface's vertex and face
bytes) as JSON, so that two versions of the code can be compared case by case.

Accuracy is in local radii: per extracted node, the distance to the nearest true centerline over
that centerline's radius, leaving out nodes within one radius of an open end; "outside junctions"
also leaves out nodes within 1.5 radii of a bifurcation point (where a centerline is ill-defined).
The bifurcation points' error is split along the daughters' mean direction and across it.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial import cKDTree

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from synva_lite import data  # noqa: E402
from synva_lite import SynVAError, generate_vessel  # noqa: E402
from synva_lite.geometry.proximity import closest_faces  # noqa: E402
from synva_lite.geometry.skeleton import inside_voxels, points_inside  # noqa: E402
from synva_lite.procedural.tree import generate_tree  # noqa: E402
from synva_lite.trees import ExtractParams, branch_contacts, from_mesh, to_mesh, vessel_pieces  # noqa: E402
from synva_lite.trees.extraction.junctions import JUNCTION_POINTS  # noqa: E402



def truth_of_vessel(v):
    cl = v.centerlines
    pts, rad = [], []
    for p, r in zip(cl.points, cl.radii):
        s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))]
        q = np.arange(0.0, s[-1], 0.02)
        pts.append(np.stack([np.interp(q, s, p[:, d]) for d in range(3)], axis=1))
        rad.append(np.full(len(q), r))
    ends = [(p[-1], r) for p, r in zip(cl.points, cl.radii)]
    return np.concatenate(pts), np.concatenate(rad), ends, np.asarray([cl.junction])


def truth_of_tree(t):
    P, R = t.true_centerline(0.02)
    return P, R, [(e[0], e[2]) for e in t.ends()], t.junctions


def junction_truth(obj):
    """Per true bifurcation: its point, the daughters' mean unit direction (downstream) and the
    thinnest daughter's radius (a procedural tree's branches: their mean radius), from the P1
    centerlines or each of a procedural tree's views (``ProceduralTree.view``)."""
    views = [obj.view(k) for k in range(obj.n_bifurcations)] if hasattr(obj, "view") else [obj.centerlines]
    rows = []
    for cl in views:
        d = [p[min(3, len(p) - 1)] - p[0] for p in cl.points[1:3]]
        down = np.mean([x / np.linalg.norm(x) for x in d], axis=0)
        rows.append((cl.junction, down / np.linalg.norm(down), float(min(cl.radii[1:3]))))
    return rows


def junction_errors(tree, obj):
    """Per true bifurcation: the distance from the nearest extracted bifurcation point, and its
    components along the daughters' mean direction (positive: downstream) and across it, all in
    thinnest daughter radii."""
    b = tree.position[tree.bifurcating]  # not the root in the middle of a vessel
    out = []
    for j, down, r in junction_truth(obj):
        e = b[np.argmin(np.linalg.norm(b - j, axis=1))] - j
        along = float(e @ down)
        out.append((np.linalg.norm(e) / r, along / r, np.linalg.norm(e - along * down) / r))
    return out


def node_errors(tree, P, R, ends, junctions):
    d, i = cKDTree(P).query(tree.position)
    r = R[i]
    far_end = np.min([np.linalg.norm(tree.position - e, axis=1) / re for e, re in ends], axis=0) > 1.0
    far_j = np.min(np.linalg.norm(tree.position[:, None] - junctions[None], axis=2), axis=1) / r > 1.5
    return d / r, np.abs(tree.radii - r) / r, far_end, far_end & far_j


def surface_errors(a_mesh, b_mesh, P, R, ends, n=20000):
    a = trimesh.sample.sample_surface(a_mesh, n, seed=0)[0]
    b = trimesh.sample.sample_surface(b_mesh, n, seed=0)[0]
    out = []
    for x, y in ((a, b_mesh), (b, a_mesh)):  # point to surface (exact), both ways
        d = closest_faces(x, y.vertices, y.faces)[1] / R[cKDTree(P).query(x)[1]]
        keep = np.min([np.linalg.norm(x - e, axis=1) / re for e, re in ends], axis=0) > 1.5
        out.append(d[keep])
    e = np.concatenate(out)
    return float(e.mean()), float(e.max())


def real_round_trip(path, tree, surface):
    """(mean, Hausdorff) of the distances between a real segment's scan (the piece the tree came
    from) and the tree's reconstruction, both ways, in the nearest tree node's radius; points within
    1.5 radii of a tree end or of a scan opening are left out (the reconstruction closes its ends
    with caps where the scan is cut open)."""
    from synva_lite.geometry.surface import ranked_piece
    from synva_lite.geometry.topology import boundary_loops
    from synva_lite.trees.extraction.pieces import prepared_surface

    v, f, _, name = prepared_surface(path)
    v, f, _ = ranked_piece(v, f, int(tree.meta.get("piece", 0)), arg="piece", name=name)
    scan = trimesh.Trimesh(v, f, process=False)
    cc = tree.child_count
    end = np.flatnonzero(cc == 0).tolist() + ([0] if cc[0] == 1 else [])
    ends = [(tree.position[i], tree.radii[i]) for i in end]
    for loop in boundary_loops(f, pinched=True):  # a scan's openings can share a vertex
        c = v[loop].mean(axis=0)
        ends.append((c, float(np.linalg.norm(v[loop] - c, axis=1).mean())))
    return surface_errors(scan, surface, tree.position, tree.radii, ends)


def run_set(name, items, truth, params=None, per_case: bool = False):
    print(f"\n== {name}: {len(items)} surfaces ==")
    stats = {k: [] for k in ("mean", "max", "max_out", "rad", "bif_ok", "ext_s", "rt_mean", "rt_haus", "rec_s")}
    jerr = []
    stages: dict = {}
    rstages: dict = {}
    failures: list = []
    fillers = 0
    for obj in items:
        P, R, ends, junc = truth(obj)
        t0 = time.perf_counter()
        tree = from_mesh(obj.mesh, params)
        stats["ext_s"].append(time.perf_counter() - t0)
        for k, x in tree.meta["timings"].items():
            stages.setdefault(k, []).append(x)
        e, rad, far, far_out = node_errors(tree, P, R, ends, junc)
        stats["mean"].append(e[far].mean())
        stats["max"].append(e[far].max())
        stats["max_out"].append(e[far_out].max() if far_out.any() else 0.0)
        stats["rad"].append(np.median(rad[far]))
        stats["bif_ok"].append(tree.meta["bifurcations"] == len(junc))
        je = junction_errors(tree, obj)
        jerr += je
        rep: dict = {}
        t0 = time.perf_counter()
        try:
            m = to_mesh(tree, report=rep)
        except SynVAError as exc:
            failures.append(f"{type(exc).__name__}: {exc}")
            continue
        fillers += bool(rep.get("junction_fillers"))
        stats["rec_s"].append(time.perf_counter() - t0)
        for k, x in rep["timings"].items():
            rstages.setdefault(k, []).append(x)
        mu, h = surface_errors(obj.mesh, m, P, R, ends)
        stats["rt_mean"].append(mu)
        stats["rt_haus"].append(h)
        if per_case:
            print(f"  case {len(stats['ext_s']) - 1:2d}: {len(tree)} nodes, centerline mean "
                  f"{stats['mean'][-1]:.3f} max {stats['max'][-1]:.3f}, worst bifurcation point "
                  f"{max((x[0] for x in je), default=0.0):.3f}, round trip {mu:.3f} / {h:.3f}, "
                  f"{stats['ext_s'][-1]:.1f} s + {stats['rec_s'][-1]:.1f} s", flush=True)
    s = {k: np.asarray(v, float) for k, v in stats.items()}
    print(f"reconstruction: {len(items) - len(failures)}/{len(items)} closed genus-0 surfaces "
          f"({fillers} needed junction fillers)" + "".join(f"\n  failed: {f}" for f in failures))
    print(f"centerline error / local radius: mean {s['mean'].mean():.3f} (worst case {s['mean'].max():.3f}); "
          f"max {np.median(s['max']):.3f} median, {s['max'].max():.3f} worst; cases with max <= 0.3: "
          f"{int((s['max'] <= 0.3).sum())}/{len(items)}")
    print(f"  outside 1.5 r of bifurcations: max {np.median(s['max_out']):.3f} median, {s['max_out'].max():.3f} worst; "
          f"cases <= 0.3: {int((s['max_out'] <= 0.3).sum())}/{len(items)}")
    print(f"radius error: median {np.median(s['rad']):.3f} (worst case median {s['rad'].max():.3f})")
    print(f"bifurcation count exact: {int(s['bif_ok'].sum())}/{len(items)}")
    je = np.asarray(jerr)
    print(f"bifurcation points ({len(je)}), off the true ones in thinnest daughter radii: median "
          f"{np.median(je[:, 0]):.3f}, 90th percentile {np.percentile(je[:, 0], 90):.3f}; along the daughters' "
          f"mean direction median {np.median(je[:, 1]):+.3f} (+: downstream), "
          f"across it {np.median(je[:, 2]):.3f}")
    print(f"round trip surface distance / local radius: mean {s['rt_mean'].mean():.3f} "
          f"(worst {s['rt_mean'].max():.3f}); "
          f"Hausdorff median {np.median(s['rt_haus']):.3f}, worst {s['rt_haus'].max():.3f}; "
          f"cases with Hausdorff <= 0.3: {int((s['rt_haus'] <= 0.3).sum())}/{len(items)}")
    print("extraction stages (s): " + ", ".join(f"{k} {np.mean(v):.3f}" for k, v in stages.items()))
    print(f"  extraction wall: mean {s['ext_s'].mean():.2f} s, max {s['ext_s'].max():.2f} s")
    print("reconstruction stages (s): " + ", ".join(f"{k} {np.mean(v):.3f}" for k, v in rstages.items()))
    print(f"  reconstruction wall: mean {s['rec_s'].mean():.2f} s, max {s['rec_s'].max():.2f} s")


def _chain_neighbours(tree):
    kids = [[] for _ in range(len(tree))]
    for c in range(1, len(tree)):
        kids[tree.parent[c]].append(c)
    return kids


def ring_spikes(tree, k=2):
    """(count, total): chain nodes (one child, whose parent has one) whose ring radius is more than
    twice or under half the median of up to ``k`` chain neighbours on either side (the regularity
    of the extracted radii: on the P1 vessels and procedural trees none is more than 1.19x off)."""
    r, cc, kids = tree.radii, tree.child_count, _chain_neighbours(tree)
    bad = total = 0
    for c in range(1, len(tree)):
        if cc[c] != 1 or cc[tree.parent[c]] != 1:
            continue
        nb, a = [], c
        for _ in range(k):
            a = tree.parent[a]
            if a < 0:
                break
            nb.append(r[a])
            if cc[a] != 1:
                break
        a = c
        for _ in range(k):
            if cc[a] != 1:
                break
            a = kids[a][0]
            nb.append(r[a])
        total += 1
        bad += abs(np.log(r[c] / np.median(nb))) > np.log(2.0)
    return int(bad), total


def wide_end_rings(tree):
    """(count, total) of leaves whose ring is more than 2.5x the thinnest of the up to 5 chain nodes
    before it (a thin skeleton spur joined to a wide opening)."""
    r, bad, total = tree.radii, 0, 0
    for i in np.flatnonzero(tree.child_count == 0):
        chain, a = [], int(i)
        for _ in range(5):
            a = tree.parent[a]
            if a < 0 or tree.child_count[a] != 1:
                break
            chain.append(r[a])
        total += 1
        bad += len(chain) > 1 and r[i] > 2.5 * min(chain)
    return int(bad), total


def naive_voxels(mesh, pitch):
    """The baseline: trimesh's point-by-point inside test over every voxel centre."""
    g = inside_voxels(mesh, pitch)  # for the same grid
    ijk = np.argwhere(np.ones(g.inside.shape, bool))
    return mesh.contains(g.centers(ijk)).reshape(g.inside.shape), g


def embree_columns_seconds(mesh, g):
    """The ray caster that ``inside_voxels`` used before: embree's multi-hit rays, one per grid column
    (the rays alone, without the parity bookkeeping; not deterministic where a ray meets an edge)."""
    nx, ny, _ = g.inside.shape
    ii, jj = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    start = np.column_stack([g.origin[0] + g.pitch * ii.ravel(), g.origin[1] + g.pitch * jj.ravel(),
                             np.full(ii.size, g.origin[2] - g.pitch)])
    t0 = time.perf_counter()
    mesh.ray.intersects_location(start, np.tile([0.0, 0.0, 1.0], (len(start), 1)), multiple_hits=True)
    return time.perf_counter() - t0


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--p1", type=int, default=50)
    ap.add_argument("--trees", type=int, default=20)
    ap.add_argument("--intra", action="store_true", help="also convert every real IntrA segment")
    ap.add_argument("--intra-mesh", action="store_true",
                    help="with --intra, also reconstruct every converted segment (about 12 minutes)")
    ap.add_argument("--cases", type=Path, help="with --intra-mesh, write each segment's reconstruction to this JSON")
    ap.add_argument("--whole", action="store_true", help="also convert every vessel piece of IntrA's complete models")
    ap.add_argument("--whole-mesh", action="store_true", help="with --whole, also reconstruct each piece")
    ap.add_argument("--per-case", action="store_true", help="also print each P1 vessel's and tree's numbers")
    ap.add_argument("--junction-point", choices=JUNCTION_POINTS, default=ExtractParams.junction_point,
                    help="ExtractParams.junction_point (default: %(default)s)")
    a = ap.parse_args()
    if a.cases and not (a.intra and a.intra_mesh):
        ap.error("--cases needs --intra --intra-mesh")
    if a.whole_mesh and not a.whole:
        ap.error("--whole-mesh needs --whole")
    params = ExtractParams(junction_point=a.junction_point)
    v = generate_vessel(seed=0)
    pitch = 0.1
    t0 = time.perf_counter()
    g = inside_voxels(v.mesh, pitch)
    fast = time.perf_counter() - t0
    t0 = time.perf_counter()
    ref, _ = naive_voxels(v.mesh, pitch)
    slow = time.perf_counter() - t0 - fast
    print(f"voxelise P1 seed 0 at pitch {pitch} ({g.inside.size} voxels): exact column parity {fast:.3f} s, "
          f"point-by-point contains {slow:.2f} s (x{slow / fast:.0f}); agreement {(ref == g.inside).mean():.5f}; "
          f"embree's column rays alone {embree_columns_seconds(v.mesh, g):.3f} s")
    q = np.random.default_rng(0).uniform(v.mesh.bounds[0] - 0.2, v.mesh.bounds[1] + 0.2, (20000, 3))
    t0 = time.perf_counter()
    ours = points_inside(q, v.mesh.vertices, v.mesh.faces)
    exact = time.perf_counter() - t0
    t0 = time.perf_counter()
    theirs = v.mesh.contains(q)
    ray = time.perf_counter() - t0
    print(f"inside test of 20000 random points around P1 seed 0: exact ray parity (points_inside) {exact:.3f} s, "
          f"embree's contains {ray:.3f} s; agreement {(ours == theirs).mean():.5f}")
    if a.p1:  # 0 skips the set
        run_set("P1 vessels (noise on)", [generate_vessel(seed=s) for s in range(a.p1)], truth_of_vessel, params,
                a.per_case)
    if a.trees:
        run_set("procedural trees (noise on)", [generate_tree(seed=s) for s in range(a.trees)], truth_of_tree, params,
                a.per_case)
    if a.intra:
        files = sorted((data.locate("intra") / "generated" / "vessel" / "obj").glob("*.obj"))
        ok, reasons, secs, bifs = 0, Counter(), [], Counter()
        meshed, unmeshed, rec_secs, rec_names, depths, union_its = 0, [], [], [], Counter(), Counter()
        spikes, wide_ends = [0, 0], [0, 0]
        cases, coverage, dropped, rt = {}, [], [], []
        for f in files:
            t0 = time.perf_counter()
            try:
                tr = from_mesh(f, params)
                ok += 1
                bifs[tr.meta["bifurcations"]] += 1
                coverage.append(tr.meta["coverage"])
                dropped.append(tr.meta["skeleton_pieces_dropped"])
                for acc, got in ((spikes, ring_spikes(tr)), (wide_ends, wide_end_rings(tr))):
                    acc[0] += got[0]
                    acc[1] += got[1]
            except Exception as exc:  # noqa: BLE001 - the benchmark reports every reason
                reasons[f"{type(exc).__name__}: {str(exc)[:100]}"] += 1
                tr = None
            secs.append(time.perf_counter() - t0)
            if a.intra_mesh and tr is not None:
                contact = len(branch_contacts(tr)) > 0
                t0 = time.perf_counter()
                rep = {}
                try:
                    m = to_mesh(tr, report=rep)
                    meshed += 1
                    depths[rep["poisson_depth"]] += 1
                    union_its[rep["union_remesh_iterations"]] += 1
                    case = {"status": "ok", "depth": rep["poisson_depth"], "iterations": rep["union_remesh_iterations"],
                            "digest": hashlib.sha256(np.ascontiguousarray(m.vertices).tobytes()
                                                     + np.ascontiguousarray(m.faces).tobytes()).hexdigest()}
                except SynVAError as exc:
                    unmeshed.append((f.stem, contact, str(exc)[:90]))
                    case = {"status": "failed", "error": str(exc), "contacts": contact}
                rec_secs.append(time.perf_counter() - t0)
                rec_names.append(f.stem)
                if case["status"] == "ok":  # timed apart from the reconstruction
                    case["rt_mean"], case["rt_hausdorff"] = (round(x, 4) for x in real_round_trip(f, tr, m))
                    rt.append((case["rt_mean"], case["rt_hausdorff"], contact))
                cases[f.stem] = {**case, "retries": rep.get("retries", []), "seconds": round(rec_secs[-1], 3),
                                 "timings": {k: round(v, 3) for k, v in rep.get("timings", {}).items()}}
        print(f"\n== real IntrA segments: {ok}/{len(files)} converted ({100 * ok / max(len(files), 1):.1f} %), "
              f"extraction mean {np.mean(secs):.2f} s, max {np.max(secs):.2f} s ==")
        print("bifurcations per converted segment: " + ", ".join(f"{k}: {c}" for k, c in sorted(bifs.items())))
        cv, dr = np.array(coverage), np.array(dropped)
        print("coverage (share of the surface within 1.5 local radii of the tree): quantiles 0/1/5/10/25/50 % "
              + " ".join(f"{q:.3f}" for q in np.quantile(cv, [0, .01, .05, .1, .25, .5]))
              + f"; below 0.95: {(cv < 0.95).sum()} ({((cv < 0.95) & (dr > 0)).sum()} with dropped skeleton pieces), "
              f"below 0.98: {(cv < 0.98).sum()} of {len(cv)}")
        for r, c in reasons.most_common():
            print(f"  {c} x {r}")
        print(f"chain rings more than 2x off the median of their 2 + 2 neighbours: {spikes[0]} of {spikes[1]}; "
              f"end rings more than 2.5x the thinnest of the 5 nodes before: {wide_ends[0]} of {wide_ends[1]}")
        if a.intra_mesh:
            bad = sum(c for _, c, _ in unmeshed)
            print(f"re-meshed as one closed genus-0 surface: {meshed}/{ok} "
                  f"(reconstruction mean {np.mean(rec_secs):.2f} s, max {np.max(rec_secs):.2f} s); of the "
                  f"{len(unmeshed)} others, {bad} have branch contacts (trees.branch_contacts: vessels that "
                  "touch in the scan)")
            if rt:
                e = np.array([(m_, h_) for m_, h_, _ in rt])
                print(f"  round trip scan -> tree -> surface, in local radii (both ways, 1.5 radii from the ends "
                      f"left out): mean distance median {np.median(e[:, 0]):.3f}, mean of means {e[:, 0].mean():.3f}; "
                      f"Hausdorff median {np.median(e[:, 1]):.3f}, 90th percentile {np.quantile(e[:, 1], 0.9):.3f}, "
                      f"worst {e[:, 1].max():.3f}; <= 0.5: {int((e[:, 1] <= 0.5).sum())}, <= 0.3: "
                      f"{int((e[:, 1] <= 0.3).sum())} of {len(e)}")
            print("  final Poisson octree depth (0: the remeshed union): "
                  + ", ".join(f"{d}: {c}" for d, c in sorted(depths.items(), reverse=True)))
            print("  iterations of the union's remeshing that gave the surface (MeshParams.retry_union_remesh): "
                  + ", ".join(f"{d}: {c}" for d, c in sorted(union_its.items())))
            slow = sorted(zip(rec_secs, rec_names), reverse=True)
            over = [(t, n) for t, n in slow if t > 10.0]
            print(f"  reconstructions over 10 s (the issue's budget): {len(over)} of {len(rec_secs)}"
                  + "".join(f"; {n} {t:.1f} s" for t, n in over) + "; the five slowest: "
                  + ", ".join(f"{n} {t:.1f} s" for t, n in slow[:5]))
            for name, contact, err in unmeshed:
                print(f"  {name}{' (contacts)' if contact else ''}: {err}")
            if a.cases:
                tmp = a.cases.with_name(a.cases.name + ".tmp")
                tmp.write_text(json.dumps(cases, indent=1))
                tmp.replace(a.cases)
                print(f"  per-case reconstructions written to {a.cases}")
    if a.whole:
        whole_models(params, a.whole_mesh)


def whole_models(params, mesh: bool):
    """Every vessel piece of IntrA's complete models: conversion, and with ``mesh`` reconstruction."""
    files = sorted((data.locate("intra") / "complete").glob("*.obj"))
    print(f"\n== IntrA complete models: {len(files)} ==")
    rows = []
    for f in files:
        sizes = vessel_pieces(f)
        for k in range(len(sizes)):
            row = {"case": f"{f.stem} piece {k}", "faces": int(sizes[k])}
            t0 = time.perf_counter()
            try:
                tr = from_mesh(f, params, piece=k)
            except SynVAError as exc:
                row.update(status=f"failed: {str(exc)[:90]}", ext=time.perf_counter() - t0)
                rows.append(row)
                continue
            row.update(status="ok", ext=time.perf_counter() - t0, nodes=len(tr), bifs=tr.meta["bifurcations"],
                       share=tr.meta["piece_share"], pieces=tr.meta["pieces"], contacts=len(branch_contacts(tr)),
                       coverage=float(tr.meta["coverage"]), dropped=int(tr.meta["skeleton_pieces_dropped"]))
            if mesh:
                rep: dict = {}
                t0 = time.perf_counter()
                try:
                    to_mesh(tr, report=rep)
                    row["mesh"] = f"depth {rep['poisson_depth']}" if rep["poisson"] else "remeshed union"
                except SynVAError:
                    row["mesh"] = "failed"
                row["rec"] = time.perf_counter() - t0
            rows.append(row)
            rec = f"; reconstruction {row['mesh']}, {row['rec']:.1f} s" if mesh else ""
            print(f"  {row['case']}: {row['faces']} faces ({row['share']:.2f} of {row['pieces']} pieces' faces), "
                  f"{row['nodes']} nodes, {row['bifs']} bifurcations, {row['contacts']} branch contacts, "
                  f"coverage {row['coverage']:.3f} ({row['dropped']} skeleton pieces dropped), "
                  f"extraction {row['ext']:.1f} s{rec}", flush=True)
    ok = [r for r in rows if r["status"] == "ok"]
    ext = np.array([r["ext"] for r in ok] or [np.nan])
    print(f"vessel pieces (at least 5 % of the largest one's faces): {len(rows)}, converted {len(ok)}; "
          f"extraction mean {ext.mean():.1f} s, max {ext.max():.1f} s; {sum(r['bifs'] for r in ok)} bifurcations")
    if ok:
        cov = np.array([r["coverage"] for r in ok])
        print(f"coverage: quantiles 0/25/50/75/100 % {' '.join(f'{q:.3f}' for q in np.quantile(cov, [0, .25, .5, .75, 1]))}; "
              f">= 0.98: {int((cov >= 0.98).sum())} of {len(cov)}")
    for r in rows:
        if r["status"] != "ok":
            print(f"  {r['case']}: {r['status']}")
    if mesh and ok:
        good = [r for r in ok if r["mesh"] != "failed"]
        kinds = sorted({r["mesh"] for r in good})
        failed = ", ".join(f"{r['case']} with {r['contacts']} branch contacts" for r in ok if r["mesh"] == "failed")
        rec = [r["rec"] for r in ok]
        print(f"re-meshed: {len(good)}/{len(ok)} (failed: {failed or 'none'}); reconstruction mean "
              f"{np.mean(rec):.1f} s, max {max(rec):.1f} s; surfaces: "
              + ", ".join(f"{m} {sum(r['mesh'] == m for r in good)}" for m in kinds))

if __name__ == "__main__":
    main()
