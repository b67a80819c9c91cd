#!/usr/bin/env bash
# Every synva command the README shows, run outside the repository (tiny sizes), e.g. with a synva
# installed from a fresh wheel:
#   python3 -m venv /tmp/wv && /tmp/wv/bin/pip install torch==2.13.0 && /tmp/wv/bin/pip wheel --no-deps -w /tmp/whl . \
#     && /tmp/wv/bin/pip install -c constraints.txt "$(ls /tmp/whl/*.whl)[all]"
#   tools/readme_commands.sh /tmp/wv/bin/synva FOLDER_WITH_intra
set -u
# usage: tools/readme_commands.sh SYNVA REALDATA WORKDIR  (e.g. a synva installed from a fresh wheel)
S=${1:?the synva executable}; REAL=${2:?the realdata folder (intra/ inside)}; W=${3:-/tmp/synva_readme}
REAL=$(cd "$REAL" && pwd)
rm -rf "$W" && mkdir -p "$W" && cd "$W"
fails=0
export VTK_DEFAULT_OPENGL_WINDOW=vtkEGLRenderWindow PYVISTA_OFF_SCREEN=true OMP_NUM_THREADS=1
run() { echo "== $*"; "$@" > log.txt 2>&1; rc=$?; tail -2 log.txt | cut -c1-200; echo "rc=$rc"; [ "$rc" -eq 0 ] || fails=$((fails + 1)); }
run $S --help
run $S demo --n 2 --out out/demo
run $S vessel --seed 0 --out vessel.ply
run $S vessel --seed 0 --out vessel.stl
run $S sample --seed 0 --out out/s0
run $S sample --seed 0 --out out/s1 --healthy
run $S generate --n 6 --out data/p1 --workers 2 --healthy-fraction 0.1
run $S validate data/p1
run $S split data/p1 --test 2
run $S export pointcept data/p1 data/p1_pointcept
run $S convert intra "$REAL/intra" data/intra
run $S export pointcept data/intra data/intra_pc --split data_fetch/splits/intra_annotated.json
run $S segment train data/p1 --out seg.pt --epochs 1 --n-points 256
run $S segment eval seg.pt data/intra --split-file data_fetch/splits/intra_annotated.json
run $S segment protocol data/intra --synthetic data/p1 --split data_fetch/splits/intra_annotated.json --out work/seg --seeds 1 --real-epochs 1 --pretrain-epochs 1
run $S export-tet out/demo/sample_00000 --out case.msh --coarse
run $S edit vessel.ply --vertex 100 --out edited --png edited.png
run $S trees extract vessel.ply --out trees
run $S trees mesh trees/vessel.npz --out m.stl
run $S trees generate --n 2 --out ptrees
(cd "$REAL" && zip -qr "$W/IntrA.zip" intra/annotated intra/generated/vessel/obj)
run $S fetch intra --dest dl --from IntrA.zip
echo "$fails commands failed"
[ "$fails" -eq 0 ]
