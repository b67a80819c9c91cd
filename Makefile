# synva_lite: `make demo` (main job) and `make test` (all tests); each sets up .venv/ when missing.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.synva-installed
export VTK_DEFAULT_OPENGL_WINDOW := vtkEGLRenderWindow
export PYVISTA_OFF_SCREEN := true
export OMP_NUM_THREADS ?= 1

.PHONY: demo test test-unit test-notebooks figures bench venv clean

venv: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	# torch first: the CPU build on disk; a bare `torch` would pull several GB of CUDA wheels
	$(PY) -m pip install -q torch==2.13.0
	$(PY) -m pip install -q -e ".[all]"
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/synva demo --n 4 --out out/demo --seed 0

test: $(STAMP)
	$(PY) -m pytest -q tests $(if $(wildcard notebooks/*.ipynb),--nbval-lax notebooks --nbval-sanitize-with notebooks/sanitize.cfg,) -p no:cacheprovider

test-unit: $(STAMP)
	$(PY) -m pytest -q tests -p no:cacheprovider

figures: $(STAMP)
	$(PY) -m figures.make_all

bench: $(STAMP)
	for f in benchmarks/bench_*.py; do $(PY) $$f || exit 1; done

clean:
	rm -rf out .pytest_cache
