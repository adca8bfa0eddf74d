"""No import cycles anywhere in ``activegrasp_env``, ``policies`` and ``benchmarks`` (static, over the whole tree).

The graph has one node per module of those packages (a package is its ``__init__.py``) and an edge for every
import statement in a module's source, at top level or inside a function or class (an import inside a function
still runs, only later, so it cannot dodge a cycle). Relative imports are resolved. ``from P import N`` is an edge
to the module ``P.N`` if the tree has one, else to ``P``. Not counted: imports of other packages; the implicit
import of the parent packages that ``import a.b.c`` also runs (else any package that imports its own submodules
would be a cycle); imports under ``if TYPE_CHECKING:``, which never run.
"""
from __future__ import annotations

import ast
from collections import deque
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("activegrasp_env", "policies", "benchmarks", "experiments", "assets")


def _modules(root: Path, packages: tuple[str, ...]) -> dict[str, Path]:
    """Dotted module name -> source file, for every ``.py`` file under the packages."""
    mods = {}
    for pkg in packages:
        for f in sorted((root / pkg).rglob("*.py")):
            parts = f.relative_to(root).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            mods[".".join(parts)] = f
    return mods


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _import_statements(tree: ast.AST):
    """Every Import / ImportFrom node that can run: at any depth, but not in the body of ``if TYPE_CHECKING:``."""
    stack = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        elif isinstance(node, ast.If) and _is_type_checking(node.test):
            stack.extend(node.orelse)
        else:
            stack.extend(ast.iter_child_nodes(node))


def _in_tree(name: str, mods: dict[str, Path]) -> str | None:
    """The longest prefix of the dotted ``name`` that is a module of the tree (None: not ours)."""
    parts = name.split(".")
    while parts:
        cand = ".".join(parts)
        if cand in mods:
            return cand
        parts.pop()
    return None


def _targets(node: ast.Import | ast.ImportFrom, module: str, mods: dict[str, Path]) -> list[str]:
    if isinstance(node, ast.Import):
        return [t for a in node.names if (t := _in_tree(a.name, mods))]
    if node.level:
        package = module.split(".")
        if mods[module].name != "__init__.py":
            package = package[:-1]  # a plain module's relative imports start from its package
        package = package[: len(package) - (node.level - 1)] if node.level > 1 else package
        base = ".".join(package + ([node.module] if node.module else []))
    else:
        base = node.module or ""
    out = []
    for a in node.names:
        sub = f"{base}.{a.name}"
        t = sub if sub in mods else _in_tree(base, mods)
        if t:
            out.append(t)
    return out


def import_graph(root: Path = ROOT, packages: tuple[str, ...] = PACKAGES) -> dict[str, dict[str, str]]:
    """module -> {imported module: "file:line" of the first statement that imports it} (no self-edges)."""
    mods = _modules(root, packages)
    graph: dict[str, dict[str, str]] = {}
    for module, path in mods.items():
        edges = graph.setdefault(module, {})
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in sorted(_import_statements(tree), key=lambda n: n.lineno):
            for t in _targets(node, module, mods):
                if t != module:
                    edges.setdefault(t, f"{path.relative_to(root)}:{node.lineno}")
    return graph


def _strongly_connected(graph: dict[str, dict[str, str]]) -> list[list[str]]:
    """Tarjan's strongly connected components (iterative), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    out = []
    for start in sorted(graph):
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            v, children = work[-1]
            w = next(children, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph.get(w, {})))))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                out.append(sorted(comp))
    return out


def _shortest_cycle(graph: dict[str, dict[str, str]], comp: list[str]) -> list[str]:
    """A shortest cycle through the first module of a strongly connected component, as [m0, m1, ..., m0]."""
    members, start = set(comp), comp[0]
    prev: dict[str, str] = {}
    queue = deque([start])
    while queue:
        v = queue.popleft()
        for w in sorted(graph[v]):
            if w == start:
                path = [v]
                while path[-1] != start:
                    path.append(prev[path[-1]])
                return [start, *reversed(path[:-1]), start]
            if w in members and w not in prev:
                prev[w] = v
                queue.append(w)
    raise AssertionError(f"no cycle through {start} in {comp}")


def import_cycles(graph: dict[str, dict[str, str]]) -> list[str]:
    """One line per cycle (one per strongly connected component of more than one module), with each edge's source."""
    lines = []
    for comp in _strongly_connected(graph):
        if len(comp) < 2:
            continue
        cyc = _shortest_cycle(graph, comp)
        hops = " -> ".join(f"{a} ({graph[a][b]})" for a, b in zip(cyc, cyc[1:]))
        extra = f"; the component also holds {', '.join(m for m in comp if m not in cyc)}" if len(comp) > len(cyc) - 1 else ""
        lines.append(f"{hops} -> {cyc[-1]}{extra}")
    return lines


def test_no_import_cycles():
    cycles = import_cycles(import_graph())
    assert not cycles, "import cycles (module (file:line of the import) -> ...):\n" + "\n".join(cycles)


def test_the_graph_sees_function_level_and_relative_imports():
    g = import_graph()
    gm = "policies.perception.gaussian_map"
    assert f"{gm}.backend" in g[f"{gm}.train"]  # top level, relative
    assert f"{gm}.raster_numba" in g[f"{gm}.train"]  # inside GaussianMapper.__init__
    assert f"{gm}.points" in g[f"{gm}.fidelity"]  # inside functions
    assert f"{gm}.train" in g["benchmarks.speed.map"]  # absolute, inside a function


def test_a_cycle_is_found_and_printed(tmp_path):
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("from . import a\n")
    (pkg / "a.py").write_text("from .sub import b\n")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "sub" / "b.py").write_text("def f():\n    from ..a import x\n")
    (pkg / "c.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from pkg import d\n")
    (pkg / "d.py").write_text("import pkg.c\n")
    g = import_graph(tmp_path, ("pkg",))
    assert g["pkg"] == {"pkg.a": "pkg/__init__.py:1"} and "pkg.d" not in g["pkg.c"]
    assert import_cycles(g) == ["pkg.a (pkg/a.py:1) -> pkg.sub.b (pkg/sub/b.py:2) -> pkg.a"]
