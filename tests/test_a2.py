"""SynVA-A2: Adjacent Mesh Tokenization, pre-processing, the masked OPT, decoding and stitching."""

import numpy as np
import pytest
import torch
import trimesh

from synva_lite import generate_sample
from synva_lite.a2 import data as D
from synva_lite.a2 import decoding as DEC
from synva_lite.a2 import model as M
from synva_lite.a2 import tokenizer as T
from synva_lite.a2 import train as TR
from synva_lite.errors import SynVAGenerationError, SynVAInputError
from synva_lite.geometry.topology import boundary_loops

TINY = dict(hidden=64, layers=2, heads=2, ffn=128, cond_groups=8, group_size=16, batch_size=1, lr=3e-3,
            warmup_steps=10, noise_amplitude=0.0, rotate=False, min_new_tokens=0, max_new_tokens=800,
            max_faces=100, min_faces=20, n_points=256, threads=1)


def brute_force_strips(faces):
    """MeshAnything V2's search written literally: common neighbours of the last two vertices in
    ascending order, a linear scan of all faces for the unvisited one they form."""
    f = [tuple(int(x) for x in t) for t in np.asarray(faces)]
    nb = {}
    for a, b, c in f:
        for x, y in ((a, b), (b, c), (a, c)):
            nb.setdefault(x, set()).add(y)
            nb.setdefault(y, set()).add(x)
    unvisited = list(f)
    seq = []
    while unvisited:
        if not seq or seq[-1] == -1:
            seq.extend(unvisited.pop(0))
            continue
        a, b = seq[-2:]
        for c in sorted(nb[a] & nb[b]):
            face = tuple(sorted((a, b, c)))
            if face in unvisited:
                unvisited.remove(face)
                seq.append(c)
                break
        else:
            seq.append(-1)
    return seq


@pytest.fixture(scope="module")
def p1_samples():
    return [generate_sample(seed=s) for s in range(3)]


@pytest.fixture(scope="module")
def real_cases(realdata):
    from data_fetch.convert import intra_cases

    return [c.load()[:3] for c in intra_cases(realdata / "intra")]


def _sac(v, f, lab):
    from synva_lite.labeled import extract_submesh, submeshes

    sv, sf, _ = extract_submesh(v, f, submeshes(f, lab)[1])
    return sv, sf


# ---- tokenizer ---------------------------------------------------------------------------------

def test_quantize_rule_and_exact_inverse():
    x = np.array([[-0.5, 0.0, 0.5], [0.1, -0.2, 0.49]])
    q = T.quantize(x, 128)
    assert q.tolist() == [[0, 64, 127], [76, 38, 126]]  # clip(round((x + 0.5) * 128 - 0.5), 0, 127)
    levels = np.random.default_rng(0).integers(0, 256, (50, 3))
    assert np.array_equal(T.quantize(T.dequantize(levels, 256), 256), levels)
    with pytest.raises(SynVAInputError, match=r"\[-0.5, 0.5\]"):
        T.quantize(x * 2, 128)


def test_sort_mesh_orders_vertices_by_z_y_x_and_faces_lexicographically():
    m = trimesh.creation.icosphere(2)
    lv, f = T.sort_mesh(m.vertices * 0.45, m.faces, 64)
    keys = lv[:, 2] * 64 * 64 + lv[:, 1] * 64 + lv[:, 0]
    assert np.all(np.diff(keys) > 0)  # strictly increasing: sorted and merged
    assert np.all(f[:, 0] < f[:, 1]) and np.all(f[:, 1] < f[:, 2])
    assert [tuple(r) for r in f] == sorted(tuple(r) for r in f)


def test_strips_match_the_literal_meshanything_search():
    rng = np.random.default_rng(0)
    for mesh in (trimesh.creation.icosphere(1), trimesh.creation.cylinder(0.3, 0.6, sections=12),
                 trimesh.creation.torus(0.3, 0.1, major_sections=10, minor_sections=6)):
        v = mesh.vertices @ trimesh.transformations.random_rotation_matrix(rng.random(3))[:3, :3].T
        v = v / (np.abs(v).max() * 2.1)
        _, f = T.sort_mesh(v, mesh.faces, 128)
        assert T.strips(f) == brute_force_strips(f)


def test_round_trip_is_exact_for_100_sacs_p1_and_real(p1_samples, real_cases):

    sacs = [_sac(*c) for c in real_cases]
    rng = np.random.default_rng(1)
    for s in p1_samples:
        sv, sf = _sac(s.vertices, s.faces, s.labels)
        for _ in range(7):  # rotated copies tokenise differently (new vertex order and strips)
            R = trimesh.transformations.random_rotation_matrix(rng.random(3))[:3, :3]
            sacs.append((sv @ R.T, sf))
    assert len(sacs) >= 100
    ratios = []
    for v, f in sacs:
        tk = T.tokenize(v, f, 256, normalize=True)
        dv, df = T.detokenize(tk.tokens, 256, strict=True)
        assert T.face_set(dv, df, 256) == T.face_set_levels(tk.levels, tk.faces)
        assert len(df) == len(tk.faces)
        ratios.append(tk.ratio_to_naive)
    # MeshAnything V2 reports about half the naive length; these smooth sacs strip better
    assert 0.3 < float(np.mean(ratios)) < 0.6


def test_detokenize_rejects_malformed_sequences_with_strict_and_stops_without():
    sep = T.separator(16)
    tri = [T.OFFSET + x for x in (0, 0, 0, 1, 0, 0, 0, 1, 0)]
    assert len(T.detokenize(tri, 16)[1]) == 1
    for bad in (tri[:4], [sep] + tri, tri[:6] + [sep] + tri, tri + [T.OFFSET]):
        with pytest.raises(SynVAInputError, match="malformed"):
            T.detokenize(bad, 16, strict=True)
    v, f = T.detokenize(tri + [T.OFFSET + 2, sep, T.OFFSET], 16)  # cut inside a vertex: decoding stops
    assert len(f) == 1


# ---- pre-processing ----------------------------------------------------------------------------

def test_frame_puts_the_ostium_at_the_origin_with_diameter_quarter(p1_samples):
    s = p1_samples[0]
    case = D.case_from_sample(s, params=M.A2Params(max_faces=200))
    ring = case.prefix_vertices[case.ring]
    c = ring.mean(axis=0)
    assert np.allclose(c, [0, 0, -0.3], atol=1e-9)
    from scipy.spatial.distance import pdist

    assert pdist(ring).max() == pytest.approx(0.25, rel=1e-9)
    # the sac grows towards +z, its boundary is the ring (kept through the simplification)
    assert case.sac_vertices[:, 2].mean() > c[2]
    loops = boundary_loops(case.sac_faces)
    assert len(loops) == 1 and len(loops[0]) == len(case.ring)
    assert len(case.sac_faces) <= 200
    back = case.frame.from_frame(case.frame.to_frame(s.vertices))
    assert np.allclose(back, s.vertices, atol=1e-12)
    assert np.abs(case.cloud).max() <= 1.0 + 1e-9 and len(case.cloud) == M.A2Params().n_points


def test_every_real_case_preprocesses_with_its_ring_kept(real_cases):
    p = M.A2Params()
    for v, f, lab in real_cases:
        case = D.case_from_labeled(v, f, lab, params=p)
        loops = boundary_loops(case.sac_faces)
        assert len(loops) == 1 and len(loops[0]) == len(case.ring)
        assert len(case.sac_faces) <= p.max_faces
        assert np.hypot(case.sac_vertices[:, 0], case.sac_vertices[:, 1]).max() <= 0.5


def test_small_sacs_are_dropped_with_a_reason(p1_samples):
    with pytest.raises(SynVAInputError, match="min_faces"):
        D.case_from_sample(p1_samples[0], params=M.A2Params(min_faces=10**6, max_faces=10**6))


# ---- model -------------------------------------------------------------------------------------

def test_kv_decoder_matches_transformers_forward(p1_samples):
    case = D.case_from_sample(p1_samples[1], params=M.A2Params(**TINY))
    torch.manual_seed(0)
    model = M.A2Model(M.A2Params(**TINY)).eval()
    seq, _ = D.sequence(case, 256)
    tok = torch.from_numpy(seq[:120])[None]
    c, m = M.groups(case.cloud, 8, 16)
    cond = (torch.from_numpy(np.hstack([case.cloud, case.cloud_normals]).astype(np.float32))[None],
            torch.from_numpy(c)[None], torch.from_numpy(m)[None])
    with torch.no_grad():
        emb = model.embed(tok, cond)
        ref = model.opt(inputs_embeds=emb, use_cache=False).logits[0]
        kv = DEC.KVDecoder(model, emb.shape[1])
        errs = [float((kv.prime(emb[0, :80]) - ref[79]).abs().max())]
        errs += [float((kv._run(emb[0, i:i + 1]) - ref[i]).abs().max()) for i in range(80, emb.shape[1])]
    assert max(errs) < 1e-4


def test_grammar_mask_makes_every_sampled_sequence_decodable():
    """An untrained model sampled under the mask still yields well-formed AMT sequences."""
    p = M.A2Params(**{**TINY, "use_condition": False, "min_new_tokens": 5, "max_new_tokens": 150})
    torch.manual_seed(0)
    model = M.A2Model(p).eval()
    prefix = trimesh.creation.annulus(0.1, 0.14, 0.001, sections=8)
    pv = np.asarray(prefix.vertices) * [1, 1, 0] + [0, 0, -0.3]
    case = D.A2Case(np.zeros((0, 3)), np.zeros((0, 3), np.int64), pv, np.asarray(prefix.faces), np.arange(8),
                    np.zeros((0, 3)), np.zeros((0, 3)), None)
    for seed in range(10):
        out = DEC.decode(model, case, sample=True, rng=seed)
        assert DEC.grammar_mask(out["tokens"], 256)
        if out["eos"]:
            assert len(out["tokens"]) >= 5 and len(out["tokens"]) % 3 == 0
        T.detokenize(out["tokens"], 256, strict=out["eos"])


@pytest.fixture(scope="module")
def overfit(p1_samples):
    case = D.case_from_sample(p1_samples[2], params=M.A2Params(**TINY))
    gen, hist = TR.train_a2([case], M.A2Params(**{**TINY, "epochs": 120}), progress=False)
    return case, gen, hist


def test_masked_loss_falls_and_training_repeats_with_the_same_seed(overfit, p1_samples):
    case, gen, hist = overfit
    assert hist["loss"][-1] < 0.1 * hist["loss"][0]
    p = M.A2Params(**{**TINY, "epochs": 3, "rotate": True, "noise_amplitude": 0.004})
    a = TR.train_a2([case], p, progress=False)[1]["loss"]
    b = TR.train_a2([case], p, progress=False)[1]["loss"]
    assert a == b


def test_prefix_and_condition_are_masked_out_of_the_loss(overfit):
    case, _, _ = overfit
    p = M.A2Params(**TINY)
    it = TR.encode_case(case, p)
    tok, mask, _ = TR.collate([it], [M.groups(case.cloud, p.cond_groups, p.group_size)])
    assert int(mask.sum()) == len(it["tokens"]) - it["n_prefix"]  # the sac tokens and EOS only
    assert not mask[0, : it["n_prefix"] - 1].any()


def test_overfit_model_decodes_its_sac_which_stitches_into_a_valid_sample(overfit, p1_samples, tmp_path):
    from synva_lite.editing import stitch
    from synva_lite.labeled import extract_submesh, submeshes
    from synva_lite.sample import SynVASample

    case, gen, _ = overfit
    seq, n_prefix = D.sequence(case, 256)
    out = DEC.decode(gen.model, case)
    assert out["eos"] and np.array_equal(out["tokens"], seq[n_prefix:-1])  # argmax reproduces the sac
    sv, sf, rep = gen.generate(case)
    assert rep["faces"] >= 30 and len(boundary_loops(sf)) == 1
    s = p1_samples[2]
    vmask = submeshes(s.faces, s.labels)[0]
    vv, vf, vids = extract_submesh(s.vertices, s.faces, vmask)
    where = {int(g): i for i, g in enumerate(vids)}
    ring = np.array([where[int(r)] for r in s.ostium["ring"]])
    st = stitch(vv, vf, ring, case.frame.from_frame(sv), sf)
    sample = SynVASample.from_labeled_mesh(st["vertices"], st["faces"], st["labels"], generator="SynVA-A2",
                                           ring=st["ring"], expected_openings=3, morphology=False)
    assert sample.validate()["ok"], sample.validate()
    # saved and loaded with weights_only, the decoder gives the same tokens
    path = gen.save(tmp_path / "a2.pt")
    torch.load(path, weights_only=True)
    again = M.A2Generator.load(path)
    assert np.array_equal(DEC.decode(again.model, case)["tokens"], out["tokens"])


def test_postprocess_refuses_what_cannot_be_a_sac(overfit):
    from synva_lite.a2.generate import postprocess

    case, gen, _ = overfit
    with pytest.raises(SynVAGenerationError, match="no face"):
        postprocess(np.zeros((0, 3)), np.zeros((0, 3), np.int64), case, gen.params)
    with pytest.raises(SynVAGenerationError, match="prefix"):
        postprocess(case.prefix_vertices, case.prefix_faces, case, gen.params)


def test_params_and_inputs_are_checked():
    with pytest.raises(SynVAInputError, match="multiple of heads"):
        M.A2Params(hidden=100, heads=3)
    with pytest.raises(SynVAInputError, match="A2Case"):
        TR.train_a2([1, 2], M.A2Params(**TINY), progress=False)


def test_a2_generator_plugs_into_editing_on_a_healthy_vessel(overfit):
    """Through add_aneurysm the generator sees the opened vessel (prefix and condition) and returns a
    sac in vessel coordinates; the memorised sac, placed in the new ostium's frame, stitches."""
    from scipy.spatial import cKDTree

    from synva_lite import editing as E
    from synva_lite.geometry.topology import boundary_edges

    _, gen, _ = overfit
    h = generate_sample(seed=0, aneurysm=False)
    v, f = h.to_physical(h.vertices), h.faces
    b = np.unique(boundary_edges(f))
    vid = int(np.argsort(cKDTree(v[b]).query(v)[0])[-200])
    # the memorised sac fits only an opening close to its training prefix: the contour from the
    # inscribed ball (the default centerline radius is 12 % wider here; notebook 15 says the same)
    o = E.place_ostium((v, f), vid, centerline=None)
    s = E.add_aneurysm((v, f), o, sac=gen, rng=0, morphology=False)
    rep = s.validate()
    assert rep["ok"], rep
    assert s.meta["edit"]["sac"]["generator"] == "SynVA-A2" and gen.last_report["faces"] >= 30
    with pytest.raises(SynVAInputError, match="opened vessel"):
        gen(o, 0)


def test_farthest_point_sampling_against_brute_force():
    from synva_lite.geometry.sampling import farthest_points

    pts = np.random.default_rng(3).random((40, 3))
    idx = farthest_points(pts, 6)
    assert idx[0] == np.argmin(np.linalg.norm(pts, axis=1)) and len(set(idx)) == 6
    for i in range(1, 6):  # each pick maximises the distance to the picks before it
        d = np.min(np.linalg.norm(pts[:, None] - pts[idx[:i]][None], axis=2), axis=1)
        assert d[idx[i]] == pytest.approx(d.max())
