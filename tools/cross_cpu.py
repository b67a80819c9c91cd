"""Same samples on another CPU: generate under the default and an emulated CPU, compare.

numpy and OpenBLAS choose SIMD kernels at run time, so another processor rounds differently in the
last bits. This script emulates a CPU without AVX-512 on any x86-64 machine (the variables in
``EMULATED``, set before Python starts) and checks what synva_lite promises across machines:
identical vertex and face counts, faces, labels, strategy, bleb, attempts and openings, and
vertices (normalised units) within ``--atol``.

    python tools/cross_cpu.py compare --seeds 0:200            # generate_sample(seed) for 200 seeds
    python tools/cross_cpu.py compare --dataset 0 --n 32       # the seeds of generate(root, 32, seed=0)
    python tools/cross_cpu.py run -- pytest notebooks --nbval-lax   # any command under the emulated CPU
    python tools/cross_cpu.py torch-kernels     # torch kernel sets besides its own pick (avx2 on AVX-512)

Exit status 1 when a discrete difference or a vertex difference above ``--atol`` is found.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

#: A CPU without AVX-512 (numpy's dispatch, OpenBLAS's kernels, numba's code generation), and
#: torch's portable kernels instead of its vectorised ones (``ATEN_CPU_CAPABILITY``: torch picks
#: AVX-512, AVX2 or none at start; a learned model's results differ in the last bits between them,
#: and a small training can turn that into a different model: notebook 11's fine-tuned aneurysm
#: IoU is 15.2 with AVX2 and 35.0 with the portable kernels).
EMULATED = {
    "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512F AVX512CD AVX512_SKX AVX512_CLX AVX512_CNL AVX512_ICL AVX512_SPR",
    "OPENBLAS_CORETYPE": "Haswell",
    "NUMBA_CPU_NAME": "haswell",
    "ATEN_CPU_CAPABILITY": "default",
}

DISCRETE = ("faces", "labels", "ring", "attempts", "openings", "strategy", "bleb", "healthy")


def torch_capability(env=None) -> str:
    """The kernel set torch picks (``"AVX512"``, ``"AVX2"``, ``"DEFAULT"``...) under ``env``, read in a
    fresh interpreter (torch reads ``ATEN_CPU_CAPABILITY`` once, at import)."""
    code = "import torch; print(torch.backends.cpu.get_cpu_capability())"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return out.stdout.strip().upper()


def other_torch_kernels() -> list[str]:
    """torch's vectorised kernel sets (``avx512``, ``avx2``) that this CPU runs besides the one torch
    picks by itself: on an AVX-512 machine ``["avx2"]``, on an AVX2 machine none (``default``, the
    portable set, is what :data:`EMULATED` asks for). A notebook trained on one of them stores
    outputs that the others must reproduce: notebook 15 stored the outcome of an unprefixed A2
    decode made with AVX2 kernels, which AVX-512 kernels changed (CI failed on such a machine)."""
    env = {k: v for k, v in os.environ.items() if k != "ATEN_CPU_CAPABILITY"}
    own = torch_capability(env)
    return [k for k in ("avx512", "avx2")
            if k.upper() != own and torch_capability({**env, "ATEN_CPU_CAPABILITY": k}) == k.upper()]


def emulated_env(base=None) -> dict:
    env = dict(os.environ if base is None else base)
    env.update(EMULATED)
    env.setdefault("OMP_NUM_THREADS", "1")
    return env


def _seeds(args) -> list[tuple[int, bool]]:
    if args.dataset is not None:
        sys.path.insert(0, str(ROOT))
        from synva_lite.dataset.writer import sample_plan

        plans = [sample_plan(args.dataset, i, args.healthy_fraction) for i in range(args.n)]
        return [(p["seed"], p["healthy"]) for p in plans]
    a, b = (int(x) for x in args.seeds.split(":"))
    return [(s, False) for s in range(a, b)]


def dump(seeds, out: Path) -> None:
    """Generate each ``(seed, healthy)`` and store its arrays and discrete content in ``out`` (npz)."""
    sys.path.insert(0, str(ROOT))
    from synva_lite import generate_sample
    from synva_lite.geometry.topology import boundary_loops

    arrays = {}
    for k, (seed, healthy) in enumerate(seeds):
        s = generate_sample(seed=seed, aneurysm=not healthy)
        a = s.meta["attempts"]
        arrays.update({
            f"{k}/vertices": s.vertices, f"{k}/faces": s.faces, f"{k}/labels": s.labels,
            f"{k}/ring": np.asarray(s.ostium.get("ring", []), np.int64),
            f"{k}/attempts": np.array([a["total"], a["vessel"], a["aneurysm"]]),
            f"{k}/openings": np.array([len(boundary_loops(s.faces))]),
            f"{k}/strategy": np.array([str(s.meta["strategy"])]), f"{k}/bleb": np.array([s.meta["bleb"]]),
            f"{k}/healthy": np.array([healthy]), f"{k}/seed": np.array([seed], np.uint64),
            f"{k}/centerlines": np.concatenate(s.centerlines),
            f"{k}/morphology": np.array([s.morphology.get(m, np.nan) for m in sorted(s.morphology)
                                         if isinstance(s.morphology.get(m), float)]),
        })
    tmp = out.with_suffix(".tmp.npz")
    np.savez(tmp, **arrays)
    os.replace(tmp, out)


def compare_dumps(a_path: Path, b_path: Path, *, atol: float) -> tuple[list[str], dict]:
    """Differences between two dumps: a list of problems and summary numbers."""
    a, b = np.load(a_path), np.load(b_path)
    n = len({k.split("/")[0] for k in a.files})
    problems, max_v, max_m, identical = [], 0.0, 0.0, 0
    for k in range(n):
        seed = int(a[f"{k}/seed"][0])
        bad = [f for f in DISCRETE + ("vertices",) if a[f"{k}/{f}"].shape != b[f"{k}/{f}"].shape
               or (f != "vertices" and not np.array_equal(a[f"{k}/{f}"], b[f"{k}/{f}"]))]
        if bad:
            problems.append(f"seed {seed}: differs in {', '.join(bad)}")
            continue
        dv = float(np.abs(a[f"{k}/vertices"] - b[f"{k}/vertices"]).max())
        max_v = max(max_v, dv)
        ma, mb = a[f"{k}/morphology"], b[f"{k}/morphology"]
        if ma.size:
            with np.errstate(invalid="ignore"):
                rel = np.abs(ma - mb) / np.maximum(np.abs(ma), 1e-12)
            max_m = max(max_m, float(np.nanmax(rel)))
        if dv > atol:
            problems.append(f"seed {seed}: vertices differ by {dv:.2e} > {atol:g}")
        identical += all(np.array_equal(a[x], b[x]) for x in a.files if x.startswith(f"{k}/"))
    return problems, dict(samples=n, bit_identical=identical, max_vertex_difference=max_v,
                          max_morphology_relative_difference=max_m)


def _run_dump(seeds_arg: list[str], out: Path, env: dict) -> float:
    t = time.perf_counter()
    subprocess.run([sys.executable, __file__, "dump", str(out), *seeds_arg], check=True, env=env, cwd=ROOT)
    return time.perf_counter() - t


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    for name in ("dump", "compare"):
        p = sub.add_parser(name)
        if name == "dump":
            p.add_argument("out", type=Path)
        p.add_argument("--seeds", default="0:20", help="A:B, generate_sample(seed) for A <= seed < B")
        p.add_argument("--dataset", type=int, default=None, help="master seed: use the dataset's sample seeds")
        p.add_argument("--n", type=int, default=32)
        p.add_argument("--healthy-fraction", type=float, default=0.125)
        if name == "compare":
            p.add_argument("--atol", type=float, default=1e-9)
    r = sub.add_parser("run", help="run a command under the emulated CPU")
    r.add_argument("command", nargs=argparse.REMAINDER)
    sub.add_parser("torch-kernels", help="print torch's vectorised kernel sets this CPU runs besides its own pick")
    args = ap.parse_args(argv)
    if args.cmd == "torch-kernels":
        print(" ".join(other_torch_kernels()))
        return 0
    if args.cmd == "run":
        cmd = args.command[1:] if args.command[:1] == ["--"] else args.command
        return subprocess.call(cmd, env=emulated_env())
    if args.cmd == "dump":
        dump(_seeds(args), args.out)
        return 0
    seeds_arg = (["--dataset", str(args.dataset), "--n", str(args.n), "--healthy-fraction",
                  str(args.healthy_fraction)] if args.dataset is not None else ["--seeds", args.seeds])
    base = dict(os.environ)
    base.setdefault("OMP_NUM_THREADS", "1")
    with tempfile.TemporaryDirectory() as td:
        d, e = Path(td) / "default.npz", Path(td) / "emulated.npz"
        with ThreadPoolExecutor(2) as ex:
            fd = ex.submit(_run_dump, seeds_arg, d, base)
            fe = ex.submit(_run_dump, seeds_arg, e, emulated_env(base))
            td_, te_ = fd.result(), fe.result()
        problems, summary = compare_dumps(d, e, atol=args.atol)
    print(f"samples {summary['samples']}: bit-identical {summary['bit_identical']}, "
          f"discrete or tolerance differences {len(problems)}")
    print(f"max vertex difference {summary['max_vertex_difference']:.2e} (normalised units), "
          f"max relative morphology difference {summary['max_morphology_relative_difference']:.2e}")
    print(f"seconds: default {td_:.0f}, emulated {te_:.0f}")
    for p in problems:
        print("  " + p)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
