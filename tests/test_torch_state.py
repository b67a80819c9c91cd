"""Torch's threads and random state are set only inside synva_lite.torch_state.torch_state."""

import ast
from pathlib import Path

import pytest

torch = pytest.importorskip("torch")

from synva_lite.errors import SynVAInputError  # noqa: E402
from synva_lite.torch_state import torch_state  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
GLOBAL_SETTERS = {"set_num_threads", "manual_seed", "seed", "set_rng_state", "fork_rng"}


def test_the_block_sees_its_settings_and_the_caller_gets_its_own_back():
    before_threads = torch.get_num_threads()
    torch.manual_seed(123)
    expected = torch.rand(3)  # what the caller's next draw is without the block
    torch.manual_seed(123)
    with torch_state(threads=1, seed=7):
        assert torch.get_num_threads() == 1
        inside = torch.rand(3)
    assert torch.get_num_threads() == before_threads
    assert torch.equal(torch.rand(3), expected)
    torch.manual_seed(7)
    assert torch.equal(torch.rand(3), inside)  # the block was seeded with 7


def test_state_is_restored_when_the_block_raises():
    before_threads = torch.get_num_threads()
    state = torch.get_rng_state()
    with pytest.raises(RuntimeError), torch_state(threads=1, seed=1):
        torch.rand(5)
        raise RuntimeError("boom")
    assert torch.get_num_threads() == before_threads and torch.equal(torch.get_rng_state(), state)


@pytest.mark.parametrize("kw", [dict(threads=0), dict(threads=1.5), dict(seed=-1), dict(seed=True)])
def test_bad_settings_name_the_argument(kw):
    with pytest.raises(SynVAInputError, match=next(iter(kw))), torch_state(**kw):
        pass


def test_no_other_module_sets_torch_global_state():
    """Only torch_state.py may call torch.set_num_threads / manual_seed / fork_rng on the torch
    module (a ``torch.Generator().manual_seed`` is a local generator and is fine)."""
    offenders = []
    for p in (ROOT / "synva_lite").rglob("*.py"):
        if p.name == "torch_state.py":
            continue
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr in GLOBAL_SETTERS:
                owner = node.func.value
                name = owner.id if isinstance(owner, ast.Name) else (
                    f"{owner.value.id}.{owner.attr}" if isinstance(owner, ast.Attribute) and isinstance(owner.value, ast.Name) else "")
                if name in ("torch", "torch.random", "torch.cuda"):
                    offenders.append(f"{p.relative_to(ROOT)}:{node.lineno} {name}.{node.func.attr}")
    assert not offenders, offenders


def test_training_leaves_the_callers_state_alone():
    """A real (tiny) GHD fit seeds torch inside; the caller's generator and threads are untouched."""
    from synva_lite.a1.ghd import align_sac, fit_ghd, hemisphere, laplacian_basis
    from synva_lite.geometry.analytic_sacs import analytic_sac

    v, f, _ = analytic_sac("hemi_ellipsoid", n_rings=10)
    cv, cf, rim = hemisphere(6, 16)
    basis = laplacian_basis(cv, cf, 10)
    before = torch.get_num_threads()
    torch.manual_seed(5)
    expected = torch.rand(2)
    torch.manual_seed(5)
    fit = fit_ghd(cv, basis, rim, align_sac(v, f), iterations=3, seed=0)
    assert torch.get_num_threads() == before and torch.equal(torch.rand(2), expected)
    assert fit["chamfer"] > 0
