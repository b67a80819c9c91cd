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


def build_parser() -> argparse.ArgumentParser:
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
    return ap


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, format="%(levelname)s %(message)s")
    from .errors import SynVAError

    try:
        args.func(args)
    except SynVAError as exc:
        print(f"synva {args.command}: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
