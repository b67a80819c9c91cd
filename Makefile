# synva_lite: `make demo` (main job) and `make test` (all tests); each sets up .venv/ when missing.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.synva-installed
export VTK_DEFAULT_OPENGL_WINDOW := vtkEGLRenderWindow
export PYVISTA_OFF_SCREEN := true
export OMP_NUM_THREADS ?= 1

.PHONY: demo test test-unit test-notebooks test-emulated-cpu notebooks figures tables tables-long docs bench venv clean

venv: $(STAMP)

$(STAMP): pyproject.toml constraints.txt
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	# torch first: the CPU build on disk; a bare `torch` would pull several GB of CUDA wheels
	$(PY) -m pip install -q torch==2.13.0
	# the tested versions (constraints.txt): a new release of a geometry library changes results
	$(PY) -m pip install -q -c constraints.txt -e ".[all]"
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/synva demo --n 4 --out out/demo --seed 0 --overwrite

NBVAL := --nbval-lax notebooks --nbval-sanitize-with notebooks/sanitize.cfg

# the unit tests and nbval on the default CPU (two pytest-xdist workers, one file each at a time), and
# beside them nbval on the notebooks whose stored outputs can depend on the processor: under an
# emulated CPU without AVX-512 (tools/cross_cpu.py) and with each other torch kernel set the CPU runs.
# CPU_NOTEBOOKS train or sample torch models (11, 12, 14, 15) or print counts of floating-point
# geometry that moved between CPUs (08: the KD-tree/Hungarian agreement, 12: self-intersections).
# Strict nbval (every cell) of the others under the emulated CPU fails on the same three cells as on
# the default CPU, which change from run to run anyway (a timing in 02, fTetWild's tet counts in 09),
# and on none of 13's 14 cells (13 printed a 1-NNA that moved with the CPU; it now prints that value's
# robust comparisons); tests/test_reproducibility.py compares P1's samples across the two CPUs
CPU_NOTEBOOKS := $(addprefix notebooks/,08_editing.ipynb 11_segmentation.ipynb 12_a1_ghd_vae.ipynb \
  14_v1_topology_flow.ipynb 15_a2_mesh_tokens.ipynb)
TORCH_NOTEBOOKS := $(addprefix notebooks/,11_segmentation.ipynb 12_a1_ghd_vae.ipynb 14_v1_topology_flow.ipynb \
  15_a2_mesh_tokens.ipynb)
NBVAL_OPTS := --nbval-lax --nbval-sanitize-with notebooks/sanitize.cfg -p no:cacheprovider

# The side passes start first, in the background, so that they fill the cores whenever the default
# pass leaves one idle (its last files, the tests that wait on a browser or a server); their output
# follows the default pass's. OMP_WAIT_POLICY=PASSIVE: torch's threads sleep instead of spinning
# when a core is taken (the results do not depend on it).
test: $(STAMP)
	@OMP_WAIT_POLICY=PASSIVE $(MAKE) --no-print-directory test-emulated-cpu > .side-passes.log 2>&1 & side=$$!; \
	OMP_WAIT_POLICY=PASSIVE $(PY) -m pytest -q -n 2 --dist loadfile tests $(if $(wildcard notebooks/*.ipynb),$(NBVAL),) \
	  -p no:cacheprovider --durations=15; rd=$$?; \
	wait $$side; rs=$$?; echo "== the side passes (emulated CPU, other torch kernels) =="; cat .side-passes.log; \
	rm -f .side-passes.log; [ $$rd -eq 0 ] && [ $$rs -eq 0 ]

test-emulated-cpu: $(STAMP)
	@# torch's own kernel sets besides the one it picks here (avx2 on an AVX-512 machine, none on an
	@# AVX2 one): a small training on each gives another model, and the stored outputs must hold on all
	@# each pass runs on its own copy of the notebooks (tools/nb_sandbox.py), so that a pass never
	@# clears or overwrites another's working files; the passes run one after the other: beside the
	@# default pass's two workers a third process fills the cores, a fourth only adds switching
	ks=$$($(PY) tools/cross_cpu.py torch-kernels) || exit 1; \
	em=$$($(PY) tools/nb_sandbox.py .nbsandbox/emulated) || exit 1; \
	echo "nbval under the emulated CPU"; \
	$(PY) tools/cross_cpu.py run -- $(PY) -m pytest -q $(NBVAL_OPTS) $(addprefix $$em/,$(notdir $(CPU_NOTEBOOKS))); re=$$?; \
	rk=0; for k in $$ks; do echo "nbval with torch's $$k kernels"; \
	  tk=$$($(PY) tools/nb_sandbox.py .nbsandbox/$$k) || exit 1; \
	  ATEN_CPU_CAPABILITY=$$k $(PY) -m pytest -q $(NBVAL_OPTS) $(addprefix $$tk/,$(notdir $(TORCH_NOTEBOOKS))) || rk=1; done; \
	rm -rf .nbsandbox; [ $$re -eq 0 ] && [ $$rk -eq 0 ]

test-unit: $(STAMP)
	$(PY) -m pytest -q tests -p no:cacheprovider

# rebuild every notebook from its script in notebooks/build/ and execute it in place
notebooks: $(STAMP)
	cd notebooks && for f in build/[0-9]*.py; do \
	  n=$$(basename $$f .py); ../$(PY) $$f && ../$(VENV)/bin/jupyter nbconvert --to notebook --execute --inplace \
	    $$n.ipynb || exit 1; done
	$(PY) tools/strip_widget_state.py notebooks/*.ipynb

figures: $(STAMP)
	$(PY) -m figures.make_all

# the API reference (autodoc + numpydoc; warnings, an undocumented public object included, are errors)
docs: $(STAMP)
	$(PY) -m sphinx -W --keep-going -q -b html docs docs/_build/html

# the tables behind the paper's statements (outputs committed under figures/tables/ with their command);
# the V1 table's two halves run side by side, one core each (about 24 min; one after the other: 37)
tables: $(STAMP)
	@# the real rows need IntrA in the data root: stop here, with the fetch command, if it is missing
	$(PY) -c 'from figures._common import real_data; real_data("intra")'
	$(PY) -m figures.fig_morphology_boxplot --n 200
	OMP_NUM_THREADS=1 $(PY) -m figures.table_v1 --seeds 2 --topo-epochs 40 --flow-epochs 80 --source procedural & pid=$$!; \
	OMP_NUM_THREADS=1 $(PY) -m figures.table_v1 --seeds 2 --topo-epochs 40 --flow-epochs 80 --source real; rb=$$?; \
	wait $$pid; ra=$$?; [ $$ra -eq 0 ] && [ $$rb -eq 0 ]
	OMP_NUM_THREADS=1 $(PY) -m figures.table_v1_ablation --source procedural --only-seed 0 & pid=$$!; \
	OMP_NUM_THREADS=1 $(PY) -m figures.table_v1_ablation --source procedural --only-seed 1; rb=$$?; \
	wait $$pid; ra=$$?; [ $$ra -eq 0 ] && [ $$rb -eq 0 ]
	$(PY) -m figures.table_downstream --n-synthetic 400 --n-trees 150 --n-sources 150 --seeds 3 --real-epochs 20 --pretrain-epochs 6 --backbone pointnet2 --n-points 2048
	$(PY) -m figures.a2_scaling --vessels 800 --steps 450 --workers 2 --decode-cases 20
	$(PY) -m figures.table_aneurysm --n-p1 220 --n-p1-test 20 --seeds 2 --a2-ft-epochs 20 --a2-nopc-steps 1000

# longer studies beside the tables: the segmentation's synthetic-data scaling curve (3,016 P1 samples,
# 12 runs of one seed; estimated from the runs' measured costs at about 40 min on 2 cores, 13 of them for the data;
# --seeds 2 adds 12 runs, about 20 min)
tables-long: $(STAMP)
	$(PY) -c 'from figures._common import real_data; real_data("intra")'
	$(PY) -m figures.table_downstream_scaling --sizes 100 320 1000 3000 --seeds 1 --steps 480 --real-epochs 40 --n-points 2048

bench: $(STAMP)
	$(PY) benchmarks/run_all.py

clean:
	rm -rf out .pytest_cache
