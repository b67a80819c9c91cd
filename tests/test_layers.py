"""The import graph the code keeps: layers imported only downwards, no cycle between modules and no
private name taken from another module, read from the source with ``ast`` (function-local imports
included, since they hide the real graph)."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: Cycles not broken yet, each named with why; a cycle that disappears must leave this list too.
KNOWN_CYCLES = {
    # A2Params lives in model.py and the model decodes and post-processes its own samples
    frozenset({"synva_lite.a2.data", "synva_lite.a2.decoding", "synva_lite.a2.generate", "synva_lite.a2.model"}),
}


#: The layers, lowest first (ARCHITECTURE.md, "Layers"). A module belongs to the layer of its longest
#: listed prefix (relative to ``synva_lite``; ``""`` is the package's ``__init__``) and may import only
#: from its own layer or a lower one.
LAYERS = [
    ("base", ["errors", "version", "_optional", "_rng", "_moved", "params", "palette", "metrics", "torch_state",
              "data"]),
    ("arrays and files", ["geometry", "filecheck", "io", "output", "checkpoint"]),
    ("representations", ["labeled", "morphology", "trees.representation"]),
    ("samples, pictures, tree conversions", ["sample", "render", "trees", "trees.extraction",
                                             "trees.reconstruction"]),
    ("SynVA-P1", ["procedural"]),
    ("applications", ["editing", "dataset", "cfd", "trees.batch"]),
    ("learned models", ["v1", "a1", "a2", "segmentation"]),
    ("evaluation", ["evaluation"]),
    ("entry points", ["cli", "cli_commands", ""]),
]


def layer_of(module: str) -> int | None:
    """Index in :data:`LAYERS` of ``module`` (a full ``synva_lite.`` name), or None if unlisted."""
    rel = module.split(".", 1)[1] if "." in module else ""
    best, rank = -1, None
    for i, (_, prefixes) in enumerate(LAYERS):
        for pre in prefixes:
            hit = rel == pre or (pre and rel.startswith(pre + ".")) or (pre == "" and rel == "")
            if hit and len(pre) > best:
                best, rank = len(pre), i
    return rank


def _modules(pkg: str = "synva_lite") -> dict:
    out = {}
    for p in (ROOT / pkg).rglob("*.py"):
        parts = p.relative_to(ROOT).with_suffix("").parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = p
    return out


def import_graph(pkg: str = "synva_lite"):
    """(edges: module -> imported modules of ``pkg``, private: (module, source, name) triples)."""
    mods = _modules(pkg)
    edges, private = {m: set() for m in mods}, []
    for m, p in mods.items():
        here = m.split(".") if p.name == "__init__.py" else m.split(".")[:-1]
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, ast.Import):
                targets = [(a.name, None) for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = here[:len(here) - node.level + 1] if node.level else []
                src = ".".join(base + ([node.module] if node.module else []))
                targets = [((f"{src}.{a.name}" if f"{src}.{a.name}" in mods else src), a.name) for a in node.names]
            else:
                continue
            for tgt, name in targets:
                if tgt in mods and tgt != m:
                    edges[m].add(tgt)
                    if name and name.startswith("_") and not name.startswith("__") and f"{tgt}.{name}" not in mods:
                        private.append((m, tgt, name))
    return edges, private


def cycles(edges) -> list:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]
    for start in edges:
        if start in index:
            continue
        work = [(start, iter(sorted(edges[start])))]
        index[start] = low[start] = counter[0]
        counter[0] += 1
        stack.append(start)
        on.add(start)
        while work:
            v, it = work[-1]
            for w in it:
                if w not in index:
                    index[w] = low[w] = counter[0]
                    counter[0] += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(edges[w]))))
                    break
                if w in on:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = set()
                    while True:
                        w = stack.pop()
                        on.discard(w)
                        comp.add(w)
                        if w == v:
                            break
                    if len(comp) > 1:
                        out.append(frozenset(comp))
    return out


def test_the_cycle_finder_finds_a_known_cycle_and_no_false_one():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [frozenset("abc")]
    assert cycles({"a": {"b"}, "b": set(), "c": {"a", "b"}}) == []


def test_no_import_cycle_between_modules():
    found = set(cycles(import_graph()[0]))
    assert found - KNOWN_CYCLES == set(), sorted(sorted(c) for c in found - KNOWN_CYCLES)
    assert KNOWN_CYCLES - found == set(), "a known cycle is gone: remove it from KNOWN_CYCLES"


def test_no_private_name_is_taken_from_another_module():
    private = import_graph()[1]
    assert not private, private


def upward_imports(edges) -> list:
    """(module, imported module) pairs where the import goes to a higher layer."""
    return sorted((m, t) for m, ts in edges.items() for t in ts if layer_of(t) > layer_of(m))


def test_the_layer_rule_flags_an_upward_import_and_passes_a_downward_one():
    down = {"synva_lite.procedural.vessel": {"synva_lite.geometry.sdf"}}
    up = {"synva_lite.geometry.sdf": {"synva_lite.procedural.vessel"}, "synva_lite.trees.representation.tree":
          {"synva_lite.trees.extraction.build"}}
    assert upward_imports(down) == []
    assert upward_imports(up) == sorted(up_pair for m, ts in up.items() for up_pair in [(m, t) for t in ts])
    assert layer_of("synva_lite") == len(LAYERS) - 1 and layer_of("synva_lite.trees.batch") == 5


def test_every_module_has_a_layer():
    unplaced = sorted(m for m in import_graph()[0] if layer_of(m) is None)
    assert not unplaced, f"place these modules in LAYERS: {unplaced}"


def test_no_module_imports_a_higher_layer():
    up = upward_imports(import_graph()[0])
    assert not up, "\n".join(f"{m} ({LAYERS[layer_of(m)][0]}) imports {t} ({LAYERS[layer_of(t)][0]})" for m, t in up)


def test_old_import_paths_forward_to_the_moved_modules_with_a_warning():
    import importlib
    import subprocess
    import sys

    from synva_lite._moved import MOVED

    for old, new in MOVED.items():
        assert new in _modules() and old not in _modules(), (old, new)
        importlib.import_module(new)
    # a fresh interpreter, so the warning is raised by the first import of the old paths
    code = ("import warnings; warnings.simplefilter('error', DeprecationWarning)\n"
            "try:\n    import synva_lite.trees.extract\nexcept DeprecationWarning as w:\n    print('warned', w)\n"
            "warnings.simplefilter('ignore')\n"
            "from synva_lite.trees.extract import from_mesh\nfrom synva_lite.shapes import analytic_sac\n"
            "import synva_lite.trees.extraction.extract as e, synva_lite.geometry.analytic_sacs as a\n"
            "print(from_mesh is e.from_mesh, analytic_sac is a.analytic_sac)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert "warned synva_lite.trees.extract moved to synva_lite.trees.extraction.extract" in out
    assert out.strip().endswith("True True")


def test_renamed_ostium_fields_keep_their_old_names_with_a_warning():
    import numpy as np
    import pytest

    from synva_lite.procedural.ostium import Ostium

    with pytest.warns(DeprecationWarning, match="vessel_radius"):
        o = Ostium(point=np.zeros(3), normal=[0, 0, 2.0], radius=1.5)
    assert o.vessel_radius == 1.5 and np.allclose(o.normal, [0, 0, 1])
    with pytest.warns(DeprecationWarning, match=r"Ostium\.radius is now \.vessel_radius"):
        assert o.radius == 1.5
    with pytest.raises(TypeError, match="not both"):
        Ostium(point=np.zeros(3), normal=[0, 0, 1.0], radius=1.0, vessel_radius=2.0)
