"""From decoded tokens to a sac that stitches: the paper's post-processing, and the success test.

Post-processing (Appendix "SynVA-A2", Architecture): detokenise; drop faces that repeat the prefix
(prefix-only artifacts), degenerate triangles (normalised area under ``1e-2 / r^2`` of the
generation cube) and overlong ones (an edge over 1.5 ostium diameters); remove duplicates and
non-manifold edges and vertices; keep the connected piece that holds the ostium; make the winding
consistent; fill holes of up to 20 edges; then at least 30 faces and exactly one open boundary,
the ostium, must remain, its vertices on average within a quarter of the ostium diameter of the
ring ("at the ostium" means within a tenth of the diameter when pieces and loops are chosen). The sac is mapped back out of the A2 frame and stitched onto the vessel
with the KD-tree + Hungarian matching of :func:`synva_lite.editing.stitch`.
"""

from __future__ import annotations

import numpy as np

from ..errors import SynVAGenerationError, SynVAInputError
from ..geometry.topology import boundary_loops
from . import tokenizer as T


def _fan_fill(v, f, loop):
    """Close a boundary loop with a fan around its centroid, wound against the existing faces."""
    edges = {(int(a), int(b)) for a, b in np.vstack([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])}
    lp = [int(x) for x in loop]
    if (lp[0], lp[1]) in edges:
        lp = lp[::-1]
    c = len(v)
    v = np.vstack([v, v[lp].mean(axis=0)])
    new = np.array([(lp[i], lp[(i + 1) % len(lp)], c) for i in range(len(lp))], np.int64)
    return v, np.vstack([f, new])


def postprocess(vertices, faces, case, params, *, min_faces: int = 30, max_hole: int = 20):
    """Clean a decoded sac (A2 frame), the paper's post-processing.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
        The detokenised sac.
    case : A2Case
        Its prefix and ring.
    params : A2Params
    min_faces : int
        Fewer faces left is a failure (30).
    max_hole : int
        Holes of at most this many edges are filled (20).

    Returns
    -------
    vertices, faces
        The cleaned sac, open at the ostium.
    report : dict
        Face counts after each step.

    Raises
    ------
    SynVAGenerationError
        Naming the check that failed.
    """
    import trimesh

    from ..geometry.surface import largest_piece, merge_duplicates, repair_manifold

    r = params.resolution
    v = np.asarray(vertices, float)
    f = np.asarray(faces, np.int64)
    rep = {"decoded_faces": int(len(f))}
    if len(f) == 0:
        raise SynVAGenerationError("no face was decoded")
    prefix = T.face_set(case.prefix_vertices, case.prefix_faces, r)
    q = T.quantize(np.clip(v, -0.5, 0.5), r)
    f = f[[frozenset(map(tuple, q[t])) not in prefix for t in f]]
    rep["prefix_repeats"] = rep["decoded_faces"] - int(len(f))
    if len(f) == 0:
        raise SynVAGenerationError("only prefix faces were decoded")
    tri = v[f]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    longest = np.max(np.linalg.norm(tri - tri[:, [1, 2, 0]], axis=2), axis=1)
    ok = (area > 1e-2 / r ** 2) & (longest < 1.5 * params.n_max)
    rep["degenerate_or_long"] = int((~ok).sum())
    f = f[ok]
    if len(f) < min_faces:
        raise SynVAGenerationError(f"{len(f)} faces after cleaning (< {min_faces})")
    v, f, _ = merge_duplicates(v, f)
    try:
        v, f, removed = repair_manifold(v, f)
    except SynVAInputError as exc:
        raise SynVAGenerationError(f"non-manifold repair failed: {exc}") from None
    rep["non_manifold_removed"] = int(removed)
    # the piece that holds the ostium: most vertices near the ring
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    from ..geometry.topology import vertex_adjacency

    ring = case.prefix_vertices[case.ring]
    tol = max(1.5 / r, 0.1 * params.n_max)  # "at the ostium": within a tenth of its diameter
    near = cKDTree(ring).query(v)[0] < tol
    k, comp = connected_components(vertex_adjacency(f, len(v)), directed=False)
    if not near.any():
        raise SynVAGenerationError("the decoded surface does not reach the ostium")
    best = int(np.bincount(comp[near], minlength=k).argmax())
    keep = comp[f[:, 0]] == best
    if keep.sum() < min_faces:
        raise SynVAGenerationError(f"the piece at the ostium has {int(keep.sum())} faces (< {min_faces})")
    v, f = largest_piece(v, f[keep])
    m = trimesh.Trimesh(v, f, process=False)
    trimesh.repair.fix_winding(m)
    v, f = np.asarray(m.vertices, float), np.asarray(m.faces, np.int64)
    try:
        loops = boundary_loops(f, pinched=True)  # a loop through one vertex twice is split in two
    except SynVAInputError as exc:
        raise SynVAGenerationError(f"the sac's boundary is not a set of loops: {exc}") from None
    if not loops:
        raise SynVAGenerationError("the decoded sac is closed (no ostium opening)")
    tree = cKDTree(ring)
    share = [float((tree.query(v[lp])[0] < tol).mean()) for lp in loops]
    main = int(np.argmax(share))
    gap = float(tree.query(v[loops[main]])[0].mean())
    if gap > 0.25 * params.n_max:
        raise SynVAGenerationError(f"the sac's opening lies {gap / params.n_max:.2f} ostium diameters from the ostium "
                                   "on average (> 0.25)")
    filled = 0
    for i, lp in enumerate(loops):
        if i == main:
            continue
        if len(lp) > max_hole:
            raise SynVAGenerationError(f"a hole of {len(lp)} edges (> {max_hole}) besides the ostium")
        v, f = _fan_fill(v, f, lp)
        filled += 1
    rep["holes_filled"] = filled
    if len(f) < min_faces:
        raise SynVAGenerationError(f"{len(f)} faces after repair (< {min_faces})")
    rep["faces"] = int(len(f))
    rep["ostium_share"] = round(share[main], 4)
    rep["ostium_gap"] = round(gap / params.n_max, 4)
    return v, f, rep


def generate_case(generator, case, *, rng=0, sample: bool = False):
    """Decode, detokenise and post-process one case.

    Parameters
    ----------
    generator : A2Generator
    case : A2Case
    rng : int or numpy.random.Generator
        Seeds sampling (argmax ignores it).
    sample : bool
        Nucleus sampling instead of argmax.

    Returns
    -------
    vertices, faces
        The sac in the A2 frame.
    report : dict

    Raises
    ------
    SynVAGenerationError
    """
    from .decoding import decode

    p = generator.params
    out = decode(generator.model, case, sample=sample, rng=rng)
    v, f = T.detokenize(out["tokens"], p.resolution)
    sv, sf, rep = postprocess(v, f, case, p)
    rep.update(tokens=int(len(out["tokens"])), eos=out["eos"], decode_seconds=round(out["seconds"], 3),
               snapped_to_ring=int(out["snapped"][0]), snapped_to_earlier=int(out["snapped"][1]))
    return sv, sf, rep


__all__ = ["postprocess", "generate_case"]
