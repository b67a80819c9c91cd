import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _name(req: str) -> str:
    return re.split(r"[<>=!\[ ;]", req.strip(), maxsplit=1)[0].lower().replace("_", "-")


def test_environment_yml_lists_the_same_packages_as_pyproject():
    py = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    names = {_name(r) for r in py["dependencies"]}
    for reqs in py["optional-dependencies"].values():
        names |= {_name(r) for r in reqs}
    env = (ROOT / "environment.yml").read_text()
    pip_section = env.split("- pip:", 1)[1]
    env_names = {_name(line.strip()[2:]) for line in pip_section.splitlines() if line.strip().startswith("- ")}
    assert names == env_names, (names ^ env_names)


def test_readme_shows_the_two_commands_first():
    text = (ROOT / "README.md").read_text()
    first_block = text.split("```", 2)[1]
    assert "make demo" in first_block and "make test" in first_block
    assert "make test" in (ROOT / ".ci" / "run").read_text()


def test_readme_is_a_front_page_and_every_guide_page_is_in_the_guide():
    """The README stays short (details live in docs/guide/), the pictures and files it names exist,
    and every page under docs/guide/ is reachable from the guide's table of contents."""
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 150
    for path in re.findall(r"\]\(([^)#]+)\)", text):
        assert (ROOT / path).exists(), path
    toc = (ROOT / "docs" / "guide" / "index.md").read_text()
    pages = sorted(p.stem for p in (ROOT / "docs" / "guide").glob("*.md") if p.stem != "index")
    assert pages and all(f"\n{p}\n" in toc for p in pages), pages


def test_missing_extra_names_the_fix(monkeypatch):
    import synva_lite._optional as opt

    def fake(name, *a, **k):
        raise ImportError(name)

    monkeypatch.setattr(opt.importlib, "import_module", fake)
    with pytest.raises(ImportError, match=r"pip install .*synva_lite\[cfd\]"):
        opt.require("pytetwild")
    with pytest.raises(ImportError, match=r"torch==2.13.0"):
        opt.require("torch")


def test_cli_sample_and_vessel(tmp_path):
    out = subprocess.run([sys.executable, "-m", "synva_lite.cli", "sample", "--seed", "1", "--out",
                          str(tmp_path / "s")], capture_output=True, text=True, check=True)
    assert "wrote" in out.stdout
    from synva_lite import load_sample
    assert load_sample(tmp_path / "s").has_aneurysm
    r = subprocess.run([sys.executable, "-m", "synva_lite.cli", "sample", "--seed", "-1", "--out",
                        str(tmp_path / "t")], capture_output=True, text=True)
    assert r.returncode == 2 and "seed" in r.stderr


def test_every_checkpoint_is_listed_with_its_digest_and_models_stays_small():
    """models/README.md names every checkpoint under models/ with the SHA-256 of the committed file
    (a retrained checkpoint must update its entry), and all of models/ stays under 20 MB."""
    import hashlib

    models = ROOT / "models"
    listed = dict(re.findall(r"^- `([^`]+)`.*SHA-256 `([0-9a-f]{64})`", (models / "README.md").read_text(), re.M))
    files = sorted(p for p in models.iterdir() if p.suffix == ".pt")
    assert sorted(listed) == [p.name for p in files]
    for p in files:
        assert hashlib.sha256(p.read_bytes()).hexdigest() == listed[p.name], p.name
    assert sum(p.stat().st_size for p in models.rglob("*") if p.is_file()) < 20e6


def test_every_benchmark_has_a_committed_output_that_the_guide_includes():
    """make bench (benchmarks/run_all.py) runs every benchmarks/bench_*.py; each has its output under
    benchmarks/results/ with the command and machine in its header, and the guide includes it."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("run_all", ROOT / "benchmarks" / "run_all.py")
    run_all = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(run_all)
    scripts = {p.stem for p in (ROOT / "benchmarks").glob("bench_*.py")}
    assert set(run_all.RUNS) == scripts
    page = (ROOT / "docs" / "guide" / "benchmarks.md").read_text()
    for name, args in run_all.RUNS.items():
        out = ROOT / "benchmarks" / "results" / f"{name}.txt"
        assert out.is_file(), f"run `python benchmarks/run_all.py {name}` and commit {out.name}"
        head = out.read_text().splitlines()[:2]
        assert head[0] == "# " + " ".join(["python", f"benchmarks/{name}.py", *args]), head
        assert " s wall; " in head[1] and "cores" in head[1]
        assert f"benchmarks/results/{name}.txt" in page
