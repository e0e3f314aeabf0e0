"""The project's import graph: no cycle, and no module uses another module's underscore names.

Read from the source (the AST of every ``.py`` under gcode/, planner/, energy/ and bench/), so
imports inside functions count as much as those at the top: a lazy import hides a cycle from
Python's loader, not from a reader. An edge ``a -> b`` is ``import b`` / ``from b import x`` in
``a``; ``from pkg import mod`` is an edge to the module ``pkg.mod`` when that file exists.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("gcode", "planner", "energy", "bench")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _sources() -> "dict[str, Path]":
    out = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            out[_module_name(path)] = path
    return out


def _resolve(name: str, known: "dict[str, Path]") -> "str | None":
    """The project module ``name`` refers to (itself or its closest known parent), or None."""
    while name:
        if name in known:
            return name
        name = name.rpartition(".")[0]
    return None


def _scan(known: "dict[str, Path]"):
    """(edges {module: {module}}, private uses [(module, line, text)])."""
    edges: "dict[str, set[str]]" = {m: set() for m in known}
    private: "list[tuple[str, int, str]]" = []
    for mod, path in known.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        aliases: "dict[str, str]" = {}      # local name -> project module it stands for
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                for a in node.names:
                    target = _resolve(a.name, known)
                    if target:
                        edges[mod].add(target)
                        if a.asname:
                            aliases[a.asname] = target
                        else:
                            aliases[a.name.split(".")[0]] = _resolve(a.name.split(".")[0],
                                                                     known) or target
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                base = _resolve(node.module, known)
                if base is None:
                    continue
                for a in node.names:
                    sub = f"{node.module}.{a.name}"
                    if sub in known:
                        edges[mod].add(sub)
                        aliases[a.asname or a.name] = sub
                    else:
                        edges[mod].add(base)
                        if a.name.startswith("_") and not a.name.startswith("__"):
                            private.append((mod, node.lineno, f"from {node.module} import "
                                                              f"{a.name}"))
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                    and node.value.id in aliases and node.attr.startswith("_")
                    and not node.attr.startswith("__") and aliases[node.value.id] != mod):
                private.append((mod, node.lineno, f"{node.value.id}.{node.attr}"))
        edges[mod].discard(mod)
    return edges, private


def _cycles(edges: "dict[str, set[str]]") -> "list[list[str]]":
    """Strongly connected components with more than one module (Tarjan)."""
    index: "dict[str, int]" = {}
    low: "dict[str, int]" = {}
    stack: "list[str]" = []
    on: "set[str]" = set()
    out: "list[list[str]]" = []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(edges[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return out


def test_the_scanner_sees_cycles_and_private_names(tmp_path):
    # the checks below pass vacuously if the scanner is blind: show it on a made-up graph
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []
    known = _sources()
    edges, _ = _scan(known)
    assert "planner.machine" in edges["planner.rapid"]
    assert "gcode" in {m.split(".")[0] for m in edges["planner.classify"]}


def test_the_import_graph_has_no_cycle():
    edges, _ = _scan(_sources())
    assert _cycles(edges) == []


def test_no_module_uses_another_modules_underscore_names():
    _, private = _scan(_sources())
    assert [f"{m}:{line}: {text}" for m, line, text in private] == []
