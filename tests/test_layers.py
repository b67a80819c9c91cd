"""The import graph the code keeps: no cycle between modules and no private name taken from another
module, read from the source with ``ast`` (function-local imports included, since they hide the
real graph)."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: Cycles not broken yet, each named with why; a cycle that disappears must leave this list too.
KNOWN_CYCLES = {
    # A2Params lives in model.py and the model decodes and post-processes its own samples
    frozenset({"synva_lite.a2.data", "synva_lite.a2.decoding", "synva_lite.a2.generate", "synva_lite.a2.model"}),
}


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
