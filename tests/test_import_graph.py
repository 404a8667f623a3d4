"""No import circles inside actimap/, and no test leaning on the benchmarks.

A circle means neither module can be understood, tested or moved alone, and which one
finishes loading first depends on who imported whom (issue 14, item 7).  The graph is read
from the source with ``ast`` — every ``import`` anywhere in a module, including those inside
functions, which hide a circle from Python's loader but not from a reader — so it needs no
imports of its own and sees optional dependencies too.
"""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "actimap"
TESTS = ROOT / "tests"
#: Tests that may import a benchmark, and why: the benchmark is what they test.
BENCH_SUBJECTS = {
    "test_protocol_bench.py": "tests actimap.tools.bench.protocol.measure itself",
}


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imported(tree: ast.AST, module: str, is_package: bool,
              modules: frozenset = frozenset()) -> set[str]:
    """Every module name ``tree`` imports (absolute, relative resolved).  ``from X import y``
    names ``X.y`` when that is one of ``modules`` (a submodule: ``from pkg import mod`` needs
    ``pkg`` loaded, as ``import pkg.mod`` does, which is no edge a reader has to follow),
    else ``X``."""
    names = set()
    package = module if is_package else module.rpartition(".")[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                base = f"{base}.{node.module}" if node.module else base
            else:
                base = node.module
            for alias in node.names:
                names.add(f"{base}.{alias.name}" if f"{base}.{alias.name}" in modules else base)
    return names


def import_graph() -> dict[str, set[str]]:
    """Module -> the actimap modules it imports (only edges to modules that exist)."""
    sources = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    graph = {}
    for module, path in sources.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        targets = _imported(tree, module, path.name == "__init__.py", frozenset(sources))
        graph[module] = {t for t in targets if t in sources and t != module}
    return graph


def find_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), each as one
    loop through it, so the failure names a path to cut."""
    index, low, stack, on_stack, components = {}, {}, [], set(), []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                components.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return [_loop(graph, set(c), c[0]) for c in components]


def _loop(graph: dict[str, set[str]], component: set[str], start: str) -> list[str]:
    """A shortest loop start -> ... -> start inside one component (breadth first)."""
    parent = {start: None}
    frontier = [start]
    while frontier:
        following = []
        for v in frontier:
            for w in sorted(graph[v] & component):
                if w == start:
                    path = [v]
                    while parent[path[-1]] is not None:
                        path.append(parent[path[-1]])
                    return path[::-1] + [start]
                if w not in parent:
                    parent[w] = v
                    following.append(w)
        frontier = following
    raise AssertionError(f"{start} is in a component but on no loop")


def test_no_import_cycles():
    cycles = find_cycles(import_graph())
    assert not cycles, "import cycles:\n" + "\n".join(" -> ".join(c) for c in cycles)


def test_cycle_finder_sees_function_level_and_relative_imports():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert find_cycles(graph) == [["a", "b", "c", "a"]]
    tree = ast.parse("def f():\n    from . import motion\n    import actimap.host.geometry\n"
                     "from actimap.vocabulary import LOCATIONS\n")
    modules = frozenset({"actimap.protocol.motion"})
    assert _imported(tree, "actimap.protocol.xbee", False, modules) == {
        "actimap.protocol.motion", "actimap.host.geometry", "actimap.vocabulary"}


def test_micropython_rooms_import_only_the_codecs():
    # protocol/ and firmware/ run on MicroPython: actimap.vocabulary and the rest of the
    # host take names from them, never the other way round.
    for module, targets in import_graph().items():
        if module.startswith(("actimap.protocol", "actimap.firmware")):
            assert all(t.startswith("actimap.protocol") for t in targets), (module, targets)


def test_no_test_imports_the_benchmarks():
    offenders = []
    for path in sorted(TESTS.rglob("*.py")):
        if path.name in BENCH_SUBJECTS:
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        names = _imported(tree, "tests." + path.stem, False)
        if any(n == "actimap.tools.bench" or n.startswith("actimap.tools.bench.") for n in names):
            offenders.append(path.name)
    assert not offenders, f"tests importing actimap.tools.bench: {offenders}"
