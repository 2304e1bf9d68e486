"""The package's import graph, read with ast: no import circles between modules, and every
package-internal import at module top (only heavy optional packages such as meshcat, faster_whisper
or IPython are imported inside functions, and those are not package-internal)."""
from __future__ import annotations

import ast
from pathlib import Path

import t2f_lite

ROOT = Path(t2f_lite.__file__).resolve().parent


def _modules() -> dict[str, Path]:
    mods = {}
    for p in ROOT.rglob("*.py"):
        parts = ["t2f_lite", *p.relative_to(ROOT).with_suffix("").parts]
        if parts[-1] == "__init__":
            parts = parts[:-1]
        mods[".".join(parts)] = p
    return mods


def _targets(node: ast.AST, name: str, is_pkg: bool, mods: dict) -> list[str]:
    """The package modules an import statement imports (a name imported from a package counts as
    its module when it is one, else as the package)."""
    if isinstance(node, ast.ImportFrom):
        if node.level:
            base = name.split(".") if is_pkg else name.split(".")[:-1]
            base = base[:len(base) - (node.level - 1)]
            module = ".".join(base + ([node.module] if node.module else []))
        else:
            module = node.module or ""
        if not module.startswith("t2f_lite"):
            return []
        return [f"{module}.{a.name}" if f"{module}.{a.name}" in mods else module for a in node.names]
    if isinstance(node, ast.Import):
        return [a.name for a in node.names if a.name.startswith("t2f_lite")]
    return []


def import_graph() -> tuple[dict[str, set[str]], list[str]]:
    """(module -> the package modules it imports, ["file:line" of every package-internal import
    inside a function])."""
    mods = _modules()
    graph: dict[str, set[str]] = {m: set() for m in mods}
    inner = []
    for name, path in mods.items():
        tree = ast.parse(path.read_text(), str(path))
        in_function = {id(n) for f in ast.walk(tree) if isinstance(f, (ast.FunctionDef, ast.AsyncFunctionDef))
                       for n in ast.walk(f) if n is not f}
        for node in ast.walk(tree):
            targets = [t for t in _targets(node, name, path.name == "__init__.py", mods)
                       if t in mods and t != name]
            if not targets:
                continue
            if id(node) in in_function:
                inner.append(f"{path.relative_to(ROOT.parent)}:{node.lineno}")
            if name != "t2f_lite":           # the package's __init__ lists lazy exports only
                graph[name].update(t for t in targets if t != "t2f_lite")
    return graph, inner


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan's algorithm)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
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

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_circles():
    graph, _ = import_graph()
    assert len(graph) > 40          # the walk found the package's modules
    assert circles(graph) == []


def test_package_internal_imports_are_at_module_top():
    _, inner = import_graph()
    assert inner == []


def test_the_graph_sees_circles_and_inner_imports():
    # the checker itself: a two-module circle and a self-loop-free chain
    assert circles({"a": {"b"}, "b": {"a"}, "c": {"a"}}) == [["a", "b"]]
    assert circles({"a": {"b"}, "b": set()}) == []
    graph, _ = import_graph()
    assert "t2f_lite.sim.cloth" in graph["t2f_lite.sim.rendering"]


def test_the_library_does_not_import_its_command_line():
    graph, _ = import_graph()
    for name, targets in graph.items():
        if name.startswith(("t2f_lite.commands", "t2f_lite.bench", "t2f_lite.experiments")) \
                or name == "t2f_lite.__main__":
            continue
        assert not any(t.startswith("t2f_lite.commands") for t in targets), name
        # benches and experiments are entry points too: nothing of the library imports them
        assert not any(t.startswith(("t2f_lite.bench", "t2f_lite.experiments")) for t in targets), name
