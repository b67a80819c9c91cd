"""The ``synva`` command line: each command is a thin wrapper over a library function."""

from __future__ import annotations

import argparse
import logging
import sys

from . import cli_commands as C


def _int_type(lo: int, what: str):
    """An argparse type: an integer >= ``lo`` (argparse then names the argument and exits with 2)."""
    def parse(text):
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if value < lo:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
        return value
    return parse


def _overwrite_flag(p):
    p.add_argument("--overwrite", action="store_true",
                   help="replace an existing output that synva wrote (never anything else)")


_SEED = _int_type(0, "a non-negative integer seed")
_COUNT = _int_type(1, "a positive integer")
_INDEX = _int_type(0, "a non-negative integer")

EXIT_CODES = """exit status: 0 all done; 1 some items failed (each is listed); 2 bad input (the message names
the argument, what came and what is allowed), a missing optional extra, or a file that cannot be
read or written; 130 interrupted.

output rule: synva never deletes, moves or overwrites what it did not write. An output folder
must be new, empty or one synva wrote (it carries .synva_lite.json, a sample's meta.json or a
dataset's dataset.json); --overwrite replaces such a folder, or an existing output file, and
resumable folders (generate, trees, convert, segment protocol) are continued in place."""


def build_parser() -> argparse.ArgumentParser:
    """The ``synva`` argument parser (every sub-command wraps one library function).

    Returns
    -------
    argparse.ArgumentParser
    """
    ap = argparse.ArgumentParser(prog="synva", description="synva_lite: synthetic vessels with aneurysms",
                                 epilog=EXIT_CODES, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("-v", "--verbose", action="store_true", help="log progress messages")
    sub = ap.add_subparsers(dest="command", required=True)

    p = sub.add_parser("demo", help="generate a few labeled samples and render a picture of them")
    p.add_argument("--n", type=_COUNT, default=4)
    p.add_argument("--out", default="out/demo")
    p.add_argument("--seed", type=_SEED, default=0)
    _overwrite_flag(p)
    p.set_defaults(func=C.cmd_demo)

    p = sub.add_parser("vessel", help="generate one healthy P1 vessel as a surface file (.ply, .stl, .obj, .vtp, .vtk)")
    p.add_argument("--seed", type=_SEED, default=0)
    p.add_argument("--out", required=True)
    _overwrite_flag(p)
    p.set_defaults(func=C.cmd_vessel)

    p = sub.add_parser("sample", help="generate one labeled P1 sample folder")
    p.add_argument("--seed", type=_SEED, default=0)
    p.add_argument("--out", required=True)
    p.add_argument("--healthy", action="store_true", help="no aneurysm")
    _overwrite_flag(p)
    p.set_defaults(func=C.cmd_sample)

    p = sub.add_parser("generate", help="generate (or resume) a dataset folder of labeled samples")
    p.add_argument("--n", type=_COUNT, required=True, help="number of samples")
    p.add_argument("--out", required=True, help="dataset folder (rerun to resume)")
    p.add_argument("--seed", type=_SEED, default=0, help="master seed")
    p.add_argument("--workers", type=_COUNT, default=1, help="worker processes")
    p.add_argument("--scheduler", default=None,
                   help="Dask scheduler address, or 'local' for a LocalCluster (default: a local process pool)")
    p.add_argument("--healthy-fraction", type=float, default=0.0, help="fraction of samples without aneurysm")
    p.add_argument("--params", default=None, help="JSON file of SampleParams (as in a sample's meta.json)")
    p.add_argument("--verify", choices=("hash", "size"), default="hash",
                   help="how a rerun checks existing samples")
    p.add_argument("--max-new", type=_INDEX, default=None, help="stop after this many new samples")
    p.add_argument("--vessel", default="p1", metavar="SOURCE",
                   help="p1 (P1's single bifurcation), tree (multi-bifurcation procedural trees), "
                        "dir:FOLDER (healthy vessel surfaces, one drawn per sample) or v1:CHECKPOINT (SynVA-V1)")
    p.add_argument("--sac", default="p1", metavar="GENERATOR",
                   help="p1 (P1's sac law), a1:CHECKPOINT (SynVA-A1) or a2:CHECKPOINT (SynVA-A2)")
    p.set_defaults(func=C.cmd_generate)

    p = sub.add_parser("validate", help="check every sample of a dataset folder")
    p.add_argument("dir")
    p.add_argument("--quick", action="store_true", help="hashes and format only, skip the mesh checks")
    p.set_defaults(func=C.cmd_validate)

    p = sub.add_parser("compare", help="a dataset's morphology and strategy/bleb shares beside a P1 dataset's "
                                       "(DIR/comparison.md and .png)")
    p.add_argument("dir")
    p.add_argument("--reference", default=None,
                   help="the dataset to compare with (default: a P1 dataset of the same size, seed and parameters, "
                        "made in DIR/p1_reference)")
    p.add_argument("--workers", type=int, default=1, help="workers for the P1 reference")
    p.set_defaults(func=C.cmd_compare)

    p = sub.add_parser("split", help="write a deterministic train/test split (split.json)")
    p.add_argument("dir")
    p.add_argument("--test", default="0.2", help="test count (integer) or fraction (with a decimal point)")
    p.add_argument("--seed", type=_SEED, default=0)
    p.set_defaults(func=C.cmd_split)

    p = sub.add_parser("export", help="export a dataset for another framework")
    esub = p.add_subparsers(dest="format", required=True)
    e = esub.add_parser("pointcept", help="Pointcept DefaultDataset layout (coord/normal/segment.npy)")
    e.add_argument("dir", help="a dataset folder or converted real cases")
    e.add_argument("out")
    e.add_argument("--split", default=None, help="JSON file with train/val/test id lists (default: DIR/split.json)")
    e.set_defaults(func=C.cmd_export)

    p = sub.add_parser("export-tet", help="tetrahedral mesh for CFD with tagged inlet/outlets/walls (pytetwild)")
    p.add_argument("source", help="a sample folder, or a surface mesh file with open ends (.vtp, .stl, .ply, ...)")
    p.add_argument("--out", required=True, help="output file; .msh gets gmsh physical groups, .vtu a 'tag' array")
    p.add_argument("--edge-length", type=float, default=None,
                   help="tet edge length as a fraction of the inlet radius (default 0.35; 0.8 with --coarse)")
    p.add_argument("--flow-extensions", type=float, default=None, help="extension length in local diameters")
    p.add_argument("--remesh-surface", type=float, default=None,
                   help="remesh the closed surface to this fraction of the edge length first (faster)")
    p.add_argument("--inlet", type=_INDEX, default=None, help="index of the inlet loop (default: parent vessel end)")
    p.add_argument("--coarse", action="store_true", help="the quick, coarse setting")
    _overwrite_flag(p)
    p.set_defaults(func=C.cmd_export_tet)

    p = sub.add_parser("edit", help="grow an aneurysm on a vessel mesh: a window to pick the ostium, or --vertex/--point")
    p.add_argument("mesh", help="a vessel surface (.vtp, .stl, .ply, .obj ...) or a sample folder")
    p.add_argument("--vertex", type=_INDEX, default=None, help="ostium at this vertex id (no window)")
    p.add_argument("--point", type=float, nargs=3, default=None, metavar=("X", "Y", "Z"),
                   help="ostium at the surface point nearest this one (no window)")
    p.add_argument("--radius-factor", type=float, default=0.7, help="contour radius over the local vessel radius")
    p.add_argument("--seed", type=_SEED, default=0, help="seed of the aneurysm generator")
    p.add_argument("--out", default="edited_sample", help="output sample folder")
    p.add_argument("--png", default=None, help="also write a picture of the result")
    p.add_argument("--web", action="store_true", help="serve the picker as a web page (trame) instead of a window")
    p.add_argument("--host", default="127.0.0.1", help="with --web: the address to listen on")
    p.add_argument("--port", type=int, default=8080, help="with --web: the port (0 picks a free one)")
    p.add_argument("--open-browser", action="store_true", help="with --web: open the page in the default browser")
    _overwrite_flag(p)
    p.set_defaults(func=C.cmd_edit)

    p = sub.add_parser("fetch", help="put a public dataset into the data root: download it, or import a local copy",
                       description="Download a dataset (or import a local copy with --from) into the data root "
                                   "($SYNVA_DATA, else the per-user data folder; --dest overrides), verified "
                                   "against the registry's checksums.")
    p.add_argument("name", choices=("intra", "vmtk4aneurysms", "aneurisk", "aneux", "cmha"))
    p.add_argument("--dest", default=None, help="the data root to fill (default: $SYNVA_DATA or the per-user "
                                                "data folder); the dataset lands in DEST/NAME")
    p.add_argument("--from", "--archive", dest="archive", default=None, metavar="PATH",
                   help="a local archive or unpacked folder instead of downloading (checked against the layout)")
    p.add_argument("--mirror", default=None, help="base URL serving the registry's file names")
    p.add_argument("--allow-unpinned", action="store_true", help="accept files without a recorded checksum")
    p.set_defaults(func=C.cmd_fetch)

    p = sub.add_parser("convert", help="convert a fetched dataset into SynVA sample folders + an index")
    p.add_argument("name", choices=("aneux", "intra", "cmha"))
    p.add_argument("src", help="the dataset folder (as fetched or unpacked)")
    p.add_argument("out", help="output folder (samples/, index_NAME.parquet, convert_NAME.json)")
    p.add_argument("--generated", action="store_true", help="IntrA: also the automatically generated segments")
    p.add_argument("--exclude", nargs="*", default=None, help="AneuX: case ids to exclude")
    p.add_argument("--trees", action="store_true",
                   help="IntrA: spline trees of the healthy segments into OUT/trees/ instead of samples")
    p.set_defaults(func=C.cmd_convert)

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
    e.add_argument("--min-coverage", type=float, default=0.95,
                   help="a tree covering less of its surface (within 1.5 local radii) is reported partial "
                        "(default 0.95)")
    e.set_defaults(func=C.cmd_trees_extract)
    e = tsub.add_parser("mesh", help="reconstruct the surface of a tree file")
    e.add_argument("tree", help="a .npz tree")
    e.add_argument("--out", required=True, help="output PLY")
    e.add_argument("--cut-ends", action="store_true", help="cut the open ends flat (one opening per end)")
    _overwrite_flag(e)
    e.set_defaults(func=C.cmd_trees_mesh)
    e = tsub.add_parser("generate", help="procedural multi-bifurcation trees with ground truth")
    e.add_argument("--n", type=_COUNT, required=True)
    e.add_argument("--out", required=True)
    e.add_argument("--seed", type=_SEED, default=0)
    e.add_argument("--no-meshes", action="store_true", help="write the trees only, not their surfaces")
    e.set_defaults(func=C.cmd_trees_generate)

    p = sub.add_parser("segment", help="train, evaluate or apply the vertex-label segmentation (CPU)")
    ssub = p.add_subparsers(dest="action", required=True)
    e = ssub.add_parser("train", help="train on a dataset folder (its split.json train ids, or all)")
    e.add_argument("dir")
    e.add_argument("--out", required=True, help="checkpoint file")
    e.add_argument("--epochs", type=_COUNT, default=30)
    e.add_argument("--n-points", type=_COUNT, default=2048)
    e.add_argument("--backbone", choices=("pointnet2", "dgcnn", "edgeconv"), default="pointnet2",
                   help="PointNet++ (k 32, width 64), DGCNN (k 20, width 64) or the compact EdgeConv (k 16, width 32)")
    e.add_argument("--seed", type=_SEED, default=0)
    _overwrite_flag(e)
    e.set_defaults(func=C.cmd_segment_train)
    e = ssub.add_parser("eval", help="mIoU, mAcc, allAcc and per-class IoU on a split of a dataset or real cases")
    e.add_argument("model")
    e.add_argument("dir", help="a dataset folder or converted real cases")
    e.add_argument("--split", default="test", help="the part to evaluate")
    e.add_argument("--split-file", default=None, help="JSON with the id lists (default: DIR/split.json)")
    e.set_defaults(func=C.cmd_segment_eval)
    e = ssub.add_parser("predict", help="label every vertex of a surface file; write a coloured PLY and the labels")
    e.add_argument("mesh", help="a surface file (PLY, STL, OBJ, VTP, VTK), in any units")
    e.add_argument("--model", required=True,
                   help="a checkpoint of synva segment train (e.g. models/seg_p1_finetuned.pt)")
    e.add_argument("--out", required=True, help="the coloured PLY to write (vertex colours and a 'label' property)")
    e.add_argument("--labels", default=None, help="the labels as int8 .npy (default: OUT with _labels.npy)")
    e.add_argument("--seed", type=_SEED, default=0, help="seeds the grouping of the points")
    _overwrite_flag(e)
    e.set_defaults(func=C.cmd_segment_predict)
    e = ssub.add_parser("protocol", help="the paper's eleven training configurations on real test cases")
    e.add_argument("real", help="converted real cases (synva convert NAME SRC OUT)")
    e.add_argument("--synthetic", required=True, help="SynVA-P1 dataset folder (split 80/20 if it has none)")
    e.add_argument("--trees", default=None, help="optional dataset on procedural trees (synva generate --vessel tree)")
    e.add_argument("--split", default=None, help="JSON with train (ordered) and test ids; default: a stratified "
                   "split (test 25 %%, seed 0) written to OUT/split.json")
    e.add_argument("--test-fraction", type=float, default=0.25)
    e.add_argument("--out", required=True, help="work folder (resumable): runs/, models/, summary.csv")
    e.add_argument("--seeds", type=_COUNT, default=3)
    e.add_argument("--real-epochs", type=_COUNT, default=20)
    e.add_argument("--pretrain-epochs", type=_COUNT, default=6)
    e.add_argument("--workers", type=_COUNT, default=2)
    e.set_defaults(func=C.cmd_segment_protocol)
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
        The exit status: 0 all done, 1 some items failed (each listed), 2 bad input (a
        :class:`~synva_lite.errors.SynVAError`, a missing extra, a file that cannot be read or
        written; one line on stderr), 130 interrupted.
    """
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, format="%(levelname)s %(message)s")
    from .errors import SynVAError

    try:
        rc = args.func(args)
    except (SynVAError, ImportError) as exc:  # bad input, or a missing extra (its message names the pip install)
        print(f"synva {args.command}: error: {' '.join(str(exc).split())}", file=sys.stderr)  # one line
        return 2
    except OSError as exc:  # a file that cannot be read or written: the system's reason, in one line
        where = f" {exc.filename}" if getattr(exc, "filename", None) else ""
        print(f"synva {args.command}: error:{where}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"synva {args.command}: interrupted", file=sys.stderr)
        return 130
    return int(rc or 0)


if __name__ == "__main__":
    sys.exit(main())


__all__ = ["build_parser", "main"]
