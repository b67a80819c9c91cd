"""SynVA-A2's training corpus, the shorter ostium prefix and training at a fixed number of steps."""

import numpy as np
import pytest

from synva_lite import generate_sample
from synva_lite.a2 import corpus as C
from synva_lite.a2 import data as D
from synva_lite.a2 import model as M
from synva_lite.a2 import train as TR
from synva_lite.errors import SynVAInputError
from synva_lite.geometry.topology import boundary_loops

TINY = dict(hidden=32, layers=1, heads=2, ffn=64, cond_groups=4, group_size=8, batch_size=2, lr=3e-3,
            warmup_steps=2, noise_amplitude=0.0, min_new_tokens=0, max_new_tokens=50, max_faces=60,
            min_faces=20, n_points=64, threads=1)


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    root = tmp_path_factory.mktemp("a2corpus")
    info = C.build_corpus(root, 2, sacs_per_vessel=2, first_seed=7, progress=False)
    return root, info


def _edges(ring):
    return {frozenset((int(a), int(b))) for a, b in zip(ring, np.roll(ring, -1))}


def test_ring_edge_prefix_holds_one_face_per_ring_edge_and_every_ring_edge():
    s = generate_sample(seed=1)
    full = D.case_from_sample(s, params=M.A2Params(max_faces=100))
    short = D.case_from_sample(s, params=M.A2Params(max_faces=100, prefix="ring_edges"))
    k = len(short.ring)
    assert len(short.prefix_faces) == k  # a ring edge has one vessel face (its other face is the sac's)
    have = {frozenset(map(int, (t[i], t[(i + 1) % 3]))) for t in short.prefix_faces for i in range(3)}
    assert _edges(short.ring) <= have
    # the same ring, the same frame, a subset of the paper's prefix
    assert np.allclose(short.prefix_vertices[short.ring], full.prefix_vertices[full.ring])
    from synva_lite.a2.tokenizer import face_set

    assert face_set(short.prefix_vertices, short.prefix_faces) <= face_set(full.prefix_vertices, full.prefix_faces)
    assert len(full.prefix_faces) > 1.5 * k
    assert len(D.sequence(short)[0]) < len(D.sequence(full)[0])


def test_ring_edge_prefix_refuses_a_ring_that_is_not_a_vessel_loop():
    s = generate_sample(seed=1)
    case = D.case_from_sample(s, params=M.A2Params(max_faces=100))
    v, f = case.prefix_vertices, case.prefix_faces
    with pytest.raises(SynVAInputError, match="edges are not vessel edges"):
        D.prefix_mesh(v, f, case.ring[::2], "ring_edges")
    with pytest.raises(SynVAInputError, match="kind must be one of"):
        D.prefix_mesh(v, f, case.ring, "ring")
    with pytest.raises(SynVAInputError, match="prefix must be one of"):
        M.A2Params(prefix="ring")


def test_corpus_cases_close_on_their_ring_and_the_build_resumes(corpus):
    root, info = corpus
    files = C.corpus_files(root)
    assert info["sacs"] == len(files) >= 3 and info["vessels"] == 2
    assert info["seconds_per_sac"] > 0
    # vessel seeds 7 and 8; sample seeds vessel * 2 + k
    seeds = sorted(int(np.load(f)["seed"]) for f in files)
    assert set(seeds) <= {14, 15, 16, 17}
    for p in (M.A2Params(max_faces=60, min_faces=20), M.A2Params(max_faces=60, min_faces=20, prefix="ring_edges")):
        cases, dropped = C.load_cases(root, p)
        assert len(cases) + len(dropped) == len(files)
        for c in cases:
            loops = boundary_loops(c.sac_faces)
            assert len(loops) == 1 and len(loops[0]) == len(c.ring)
            # the sac's open boundary is the prefix's ring, vertex for vertex
            ring = c.prefix_vertices[c.ring]
            d = np.linalg.norm(c.sac_vertices[loops[0]][:, None] - ring[None], axis=2).min(axis=1)
            assert d.max() < 1e-5
            assert len(c.sac_faces) <= max(60, len(c.ring))  # a ring of k vertices leaves k faces at least
    # the stored crop keeps every vessel face the cloud and the prefix use: the same case as from the sample
    s = generate_sample_on_seed(root, files[0])
    direct = D.case_from_sample(s, params=M.A2Params(max_faces=60, min_faces=20), rng=int(np.load(files[0])["seed"]))
    stored = C.load_cases(root, M.A2Params(max_faces=60, min_faces=20), limit=1)[0][0]
    assert np.allclose(direct.prefix_vertices, stored.prefix_vertices, atol=1e-5)
    assert len(direct.prefix_faces) == len(stored.prefix_faces)
    assert np.allclose(direct.cloud, stored.cloud, atol=1e-4)
    before = {f: f.stat().st_mtime_ns for f in files}
    again = C.build_corpus(root, 2, sacs_per_vessel=2, first_seed=7, progress=False)
    assert again["sacs"] == info["sacs"] and {f: f.stat().st_mtime_ns for f in files} == before
    with pytest.raises(SynVAInputError, match="sacs_per_vessel"):
        C.build_corpus(root, 2, sacs_per_vessel=3, first_seed=7, progress=False)
    with pytest.raises(SynVAInputError, match="n_max"):
        C.load_cases(root, M.A2Params(n_max=0.3))
    odd = C.load_cases(root, M.A2Params(max_faces=60, min_faces=20), vessel_seeds=(8, 9))[0]
    assert odd and all(c.case_id.startswith("v00000008_") for c in odd)


def generate_sample_on_seed(root, file):
    """The sample a stored sac came from, rebuilt from its vessel seed and sample seed."""
    from synva_lite.procedural.assemble import generate_sample_on
    from synva_lite.procedural.vessel import generate_vessel

    z = np.load(file)
    return generate_sample_on(generate_vessel(int(file.stem[1:9])), seed=int(z["seed"]), morphology=False)


def test_training_by_steps_takes_exactly_that_many_steps_and_records_the_curve(corpus):
    root, _ = corpus
    p = M.A2Params(**TINY, steps=7, eval_every=3)
    cases, _ = C.load_cases(root, p)
    snaps = []
    gen, hist = TR.train_a2(cases[:3], p, val=cases[-1:], progress=False, snapshots=snaps)
    assert hist["steps"] == 7
    # 4 epochs of 2 batches: measured every 3 steps and at every epoch's end, each step once
    steps = [c["step"] for c in hist["curve"]]
    assert steps == sorted(set(steps)) and {3, 4, 6, 7} <= set(steps)  # every 3 steps and every epoch end
    assert [s for s, _ in snaps] == steps
    best = min(c["val_loss"] for c in hist["curve"])
    from synva_lite.a2 import A2Model

    m = A2Model(p)
    m.load_state_dict(dict(snaps[[c["val_loss"] for c in hist["curve"]].index(best)][1]))
    assert TR.evaluate_loss(m, cases[-1:], p) == pytest.approx(best, rel=1e-6)
    assert TR.evaluate_loss(gen.model, cases[-1:], p) == pytest.approx(best, rel=1e-6)  # the kept weights
    with pytest.raises(SynVAInputError, match="steps"):
        M.A2Params(steps=-1)


def test_paper_configuration_has_opt_350m_size_and_the_same_code_path_runs_shrunk(corpus):
    p = M.A2Params.paper()
    assert (p.layers, p.hidden, p.heads, p.ffn, p.max_faces, p.resolution, p.cond_groups + 1) == \
        (24, 1024, 16, 4096, 1600, 256, 257)
    import torch

    with torch.device("meta"):  # sizes only, no memory
        n = sum(t.numel() for t in M.A2Model(p).opt.parameters())
    assert 300e6 < n < 320e6  # OPT-350M is 331 M with its 512-wide embeddings and projections
    with pytest.raises(SynVAInputError, match="device must be"):
        M.A2Params(device="tpu")
    if not torch.cuda.is_available():
        with pytest.raises(SynVAInputError, match="no CUDA GPU"):
            M.A2Params(device="cuda").torch_device()
    # the paper's configuration shrunk to CPU size: train, save, load and decode through the device path
    small = M.A2Params.paper(hidden=32, layers=1, heads=2, ffn=64, cond_groups=4, group_size=8, n_points=64,
                             max_faces=60, min_faces=20, steps=2, epochs=1, warmup_steps=1, max_new_tokens=30,
                             min_new_tokens=0, threads=1, device="cuda" if torch.cuda.is_available() else "cpu")
    cases, _ = C.load_cases(corpus[0], small, limit=2)
    gen, hist = TR.train_a2(cases, small, progress=False)
    assert hist["steps"] == 2
    from synva_lite.a2 import A2Generator
    from synva_lite.a2.decoding import decode

    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as d:
        gen.save(Path(d) / "m.pt")
        back = A2Generator.load(Path(d) / "m.pt")
    assert back.params.device == "cpu"
    a = decode(gen.model, cases[0], max_new_tokens=30)["tokens"]
    b = decode(back.model, cases[0], max_new_tokens=30)["tokens"]
    assert len(a) == 30 and np.array_equal(a, b)


def test_snapper_moves_a_vertex_to_the_nearest_ring_vertex_first_then_to_an_earlier_one():
    from synva_lite.a2.decoding import Snapper

    ring = np.array([[10, 10, 10], [20, 10, 10]])
    s = Snapper(ring, 2.5)
    assert s([11, 11, 10]).tolist() == [10, 10, 10]  # 1.41 levels from the ring
    assert s([50, 50, 50]).tolist() == [50, 50, 50]  # nothing near: kept, and remembered
    assert s([51, 50, 51]).tolist() == [50, 50, 50]  # onto the earlier vertex
    assert s([20, 10, 10]).tolist() == [20, 10, 10]  # exactly a ring vertex
    assert s([13, 10, 10]).tolist() == [13, 10, 10]  # 3 levels: outside the radius
    assert s.counts == [1, 1]
    # brute force over random vertices: the output is within the radius of the input, and either
    # the input itself or a ring / earlier vertex
    rng = np.random.default_rng(0)
    s = Snapper(ring, 3.0)
    seen = [tuple(r) for r in ring]
    for v in rng.integers(5, 25, (300, 3)):
        w = s(v)
        assert np.linalg.norm(w - v) <= 3.0
        assert (w == v).all() or tuple(w) in seen
        seen.append(tuple(w))


def test_snapped_decoding_puts_every_vertex_near_the_ring_on_it(corpus):
    import torch

    from synva_lite.a2 import A2Model
    from synva_lite.a2.decoding import decode
    from synva_lite.a2 import tokenizer as T

    p = M.A2Params(**{**TINY, "max_new_tokens": 240, "min_new_tokens": 240, "resolution": 64})
    case = C.load_cases(corpus[0], p, limit=1)[0][0]
    torch.manual_seed(0)
    model = A2Model(p).eval()
    radius = 0.2 * p.n_max * p.resolution  # in levels
    ring = T.quantize(case.prefix_vertices[case.ring], p.resolution)
    for seed in range(3):
        out = decode(model, case, sample=True, rng=seed, snap=0.2)
        c = out["tokens"][out["tokens"] != T.separator(p.resolution)] - T.OFFSET
        v = c[: len(c) // 3 * 3].reshape(-1, 3)  # the last vertex may be cut off by max_new_tokens
        d = np.linalg.norm(v[:, None] - ring[None], axis=2).min(axis=1)
        assert ((d == 0) | (d > radius)).all()
        plain = decode(model, case, sample=True, rng=seed, snap=0.0)
        assert plain["snapped"] == (0, 0)
    assert sum(out["snapped"]) > 0


def test_token_roles_follow_the_grammar_and_the_kv_decoder_adds_them_as_the_forward_pass_does(corpus):
    import torch

    from synva_lite.a2 import A2Model
    from synva_lite.a2 import decoding as DEC
    from synva_lite.a2 import tokenizer as T
    from synva_lite.a2.model import token_roles

    r = 16
    sep = T.separator(r)
    # BOS, a strip of 3 vertices, separator, a strip of 4 vertices (the sac from index 12), EOS
    seq = [T.BOS] + [5] * 9 + [sep] + [6] * 12 + [T.EOS]
    want = [0] + [1, 2, 3] * 3 + [0] + [1, 2, 3] * 4 + [0]
    got = token_roles(torch.tensor([seq]), r, torch.tensor([11]))[0].tolist()
    assert got == [w + 4 * (i >= 11) for i, w in enumerate(want)]
    assert token_roles(torch.tensor([seq]), r)[0].tolist() == want
    # a model with role embeddings: the cached decoder's logits are the forward pass's
    p = M.A2Params(**{**TINY, "role_embedding": True})
    case = C.load_cases(corpus[0], p, limit=1)[0][0]
    torch.manual_seed(0)
    model = A2Model(p).eval()
    with torch.no_grad():
        model.roles.weight.normal_(0, 1.0)  # large, so that a missing or misplaced role shows
    seq, n_prefix = D.sequence(case, p.resolution)
    tok = torch.from_numpy(seq[: n_prefix + 40])[None]
    c, m = M.groups(case.cloud, p.cond_groups, p.group_size)
    cond = (torch.from_numpy(np.hstack([case.cloud, case.cloud_normals]).astype(np.float32))[None],
            torch.from_numpy(c)[None], torch.from_numpy(m)[None])
    with torch.no_grad():
        ref = model(torch.cat([tok, tok[:, :1]], 1), cond, torch.tensor([n_prefix]))[0]  # logits after each token
        kv = DEC.KVDecoder(model, model.n_cond + tok.shape[1])
        out = kv.prime(model.embed(tok[:, :n_prefix], cond)[0])
        errs = [float((out - ref[n_prefix - 1]).abs().max())]
        st = DEC.GrammarState(p.resolution)
        for i in range(n_prefix, tok.shape[1]):
            t = int(tok[0, i])
            role = 4 + (1 + st.coords if t != st.sep else 0)
            st.push(t)
            errs.append(float((kv.step(t, role) - ref[i]).abs().max()))
    assert max(errs) < 1e-4


def test_the_grammar_forbids_a_vertex_equal_to_one_of_the_two_before_it_and_every_real_sequence_obeys_it(corpus):
    from synva_lite.a2 import decoding as DEC
    from synva_lite.a2 import tokenizer as T

    r = 16
    V = T.vocab_size(r)
    st = DEC.GrammarState(r)
    for t in (5, 6, 7, 5, 6, 8):  # two vertices of a strip
        st.push(t)
    st.push(5)
    st.push(6)  # the third vertex starts as (5, 6, ?): z 7 and 8 would repeat one of them
    ok = st.allowed(V, True)
    assert not ok[7] and not ok[8] and ok[9]
    st.push(9)
    for t in (5, 6):
        st.push(t)
    ok = st.allowed(V, True)
    assert not ok[8] and not ok[9] and ok[10]  # the last two; 7 is not theirs, but it would close the first face again
    assert not ok[7]
    st.push(T.separator(r))
    st.push(5)
    st.push(6)
    assert st.allowed(V, True)[9]  # a new strip forgets them
    # every corpus sac's true sequence obeys the whole grammar after its prefix, at both resolutions,
    # with either prefix (so the edge rule holds: ring edges take one sac face, other prefix edges none)
    for res in (128, 256):
        for kind in ("ostium_faces", "ring_edges"):
            for c in C.load_cases(corpus[0], M.A2Params(max_faces=60, min_faces=20, prefix=kind))[0]:
                tok = np.concatenate([T.tokenize(c.sac_vertices, c.sac_faces, res).tokens, [T.EOS]])
                assert DEC.grammar_mask(tok, res) and DEC.grammar_mask(tok, res, c)
                assert not DEC.grammar_mask(np.concatenate([tok[:-1], tok[:9], [T.EOS]]), res, c)  # a face again


def test_the_grammar_forbids_a_face_emitted_before_or_in_the_prefix():
    from synva_lite.a2 import decoding as DEC
    from synva_lite.a2 import tokenizer as T

    r = 16
    V = T.vocab_size(r)
    A, B, Cv, D4 = (5, 5, 5), (6, 5, 5), (5, 6, 5), (6, 6, 5)
    st = DEC.GrammarState(r)
    st.add_faces([(A, B, D4)])  # a prefix face
    for v in (A, B, Cv):  # the face A B C
        for t in v:
            st.push(t)
    for t in (5, 5):  # now B C (5, 5, ?): z 5 is A and would close A B C again
        st.push(t)
    assert not st.allowed(V, True)[5] and st.allowed(V, True)[6]
    st.push(6)
    st.push(T.separator(r))
    for v in (A, B):
        for t in v:
            st.push(t)
    st.push(6)
    st.push(6)  # A B (6, 6, ?): z 5 gives the prefix face A B D
    assert not st.allowed(V, True)[5]
    st.push(7)
    st.push(T.separator(r))
    for v in (B, Cv):
        for t in v:
            st.push(t)
    st.push(5)
    st.push(5)  # B C (5, 5, ?): z 5 closes A B C again, z 6 the face B C (5, 5, 6) of the first strip
    ok = st.allowed(V, True)
    assert not ok[5] and not ok[6] and ok[7]
    assert st.snap_ok(B) is False and st.snap_ok((9, 9, 9))  # B C B is degenerate


def test_a_sequence_longer_than_the_positional_table_is_refused_with_the_fix(corpus):
    p = M.A2Params(**{**TINY, "max_tokens": 50, "steps": 1})
    cases, _ = C.load_cases(corpus[0], p, limit=1)
    with pytest.raises(SynVAInputError, match="exceeds the model's max_tokens"):
        TR.train_a2(cases, p, progress=False)


def test_eos_waits_for_every_ring_edge_when_asked():
    from synva_lite.a2 import decoding as DEC
    from synva_lite.a2 import tokenizer as T

    r = 16
    V = T.vocab_size(r)
    ring = [(5, 5, 5), (9, 5, 5), (9, 9, 5), (5, 9, 5)]
    top = (7, 7, 9)
    prefix = [(ring[i], ring[(i + 1) % 4], (7, 7, 3)) for i in range(4)]  # one vessel face per ring edge
    for needs in (False, True):
        st = DEC.GrammarState(r)
        st.add_prefix(prefix, ring, eos_needs_ring=needs)
        for v in (ring[0], ring[1], top, ring[2]):  # faces on ring edges 0-1 and 1-2
            for t in v:
                st.push(t)
        assert st.open_ring_edges() == 2
        assert st.allowed(V, True)[T.EOS] == (not needs)
        st.push(T.separator(r))
        for v in (ring[2], ring[3], top, ring[0]):  # the other two
            for t in v:
                st.push(t)
        assert st.open_ring_edges() == 0 and st.allowed(V, True)[T.EOS]
