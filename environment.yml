# conda env create -f environment.yml && conda activate synva_lite && pip install -e . --no-deps
# Keep in sync with pyproject.toml (tests/test_packaging.py checks that both list the same packages).
name: synva_lite
channels:
  - conda-forge
dependencies:
  - python=3.11
  - pip
  - pip:
      - torch==2.13.0
      - transformers>=4.40
      - POT>=0.9
      - numpy>=1.24
      - scipy>=1.10
      - trimesh>=4.0
      - embreex>=2.17
      - shapely>=2.0
      - rtree>=1.0
      - pymeshlab>=2023.12
      - scikit-image>=0.21
      - manifold3d>=2.4,<4
      - opensimplex>=0.4.5
      - numba>=0.58
      - pyvista>=0.43
      - meshio>=5.3
      - pandas>=2.0
      - pyarrow>=14
      - tqdm>=4.66
      - platformdirs>=3.0
      - pytetwild>=0.1
      - jupyterlab>=4.0
      - ipywidgets>=8.0
      - ipykernel>=6.0
      - matplotlib>=3.7
      - dask[distributed]>=2023.1
      - trame>=3.6
      - trame-vtk>=2.8
      - trame-vuetify>=2.7
      - trame-pyvista>=0.2
      - pytest>=7.4
      - pytest-xdist>=3.5
      - hypothesis>=6.80
      - nbval>=0.11
      - sphinx>=7.0
      - numpydoc>=1.6
      - myst-parser>=3.0
      - selenium>=4.20
