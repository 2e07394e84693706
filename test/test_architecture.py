"""The import rules of docs/ARCHITECTURE.md, checked on the installed packages.

- no import cycle between modules, and none between packages (each module belongs to the package
  that holds it; nested packages count on their own);
- the layers: what each top-level package (and each pure ``core``) may import;
- one source of names: no topic name or list of the graph's nodes written outside the contract.
Every import counts, at module level or inside a function.
"""
from __future__ import annotations

import ast
import importlib.util
from pathlib import Path

import pytest

from aphi_msgs_doc.contract import NODES

PACKAGES = ("aphi", "aphi_base", "aphi_faults", "aphi_ros", "aphi_control", "aphi_sim", "aphi_msgs_doc")
ALLOWED = {
    "aphi_msgs_doc": set(),
    "aphi_base": set(),
    "aphi_faults": {"aphi_base"},
    "aphi_ros": {"aphi_base", "aphi_msgs_doc"},
    "aphi_control": {"aphi_base", "aphi_faults", "aphi_ros", "aphi_msgs_doc"},
    "aphi_sim": {"aphi_base", "aphi_faults", "aphi_ros", "aphi_msgs_doc"},
    "aphi": {"aphi_base", "aphi_faults", "aphi_ros", "aphi_control", "aphi_sim", "aphi_msgs_doc"},
}
"""Top-level package -> the other top-level packages it may import."""
PURE = {"aphi_control.core": {"aphi_base"}, "aphi_sim.core": {"aphi_base"}, "aphi_base": set(),
        "aphi_faults": {"aphi_base"}}
"""Pure packages (no rclpy, no messages: test_packaging) -> the other packages they may import."""


def _modules() -> dict[str, Path]:
    """{dotted module name: file} of every module of the installed packages."""
    out = {}
    for pkg in PACKAGES:
        spec = importlib.util.find_spec(pkg)
        assert spec is not None and spec.submodule_search_locations, f"package {pkg} is not installed"
        root = Path(list(spec.submodule_search_locations)[0])
        for path in root.rglob("*.py"):
            rel = path.relative_to(root.parent).with_suffix("")
            name = ".".join(rel.parts)
            out[name.removesuffix(".__init__")] = path
    return out


MODULES = _modules()


def _is_package(name: str) -> bool:
    return MODULES[name].name == "__init__.py"


def _package_of(name: str) -> str:
    return name if _is_package(name) else name.rsplit(".", 1)[0]


def _imports(name: str) -> set[str]:
    """The project modules ``name`` imports (``from p import m`` names module p.m when it is one)."""
    tree = ast.parse(MODULES[name].read_text(), filename=str(MODULES[name]))
    here = _package_of(name)
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parent = here.split(".")[: len(here.split(".")) - node.level + 1]
                base = ".".join(parent + ([node.module] if node.module else []))
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in MODULES else base for a in node.names]
        else:
            continue
        for t in targets:
            while t and t not in MODULES:  # a.b.C (a class) -> a.b
                t = t.rpartition(".")[0]
            if t and t != name:
                found.add(t)
    return found


EDGES = {m: _imports(m) for m in MODULES}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one node (Tarjan)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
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


def test_the_walk_sees_the_packages():
    assert len(MODULES) > 80 and "aphi_control.core.controllers" in MODULES
    assert "aphi_base.params" in EDGES["aphi_control.core.controllers"]  # from-imports resolve to modules


def test_no_import_cycle_between_modules():
    assert _cycles(EDGES) == []


def test_no_import_cycle_between_packages():
    graph: dict[str, set[str]] = {}
    for m, targets in EDGES.items():
        src = _package_of(m)
        graph.setdefault(src, set()).update(_package_of(t) for t in targets if _package_of(t) != src)
    assert _cycles(graph) == []


@pytest.mark.parametrize("top", sorted(ALLOWED))
def test_each_package_imports_only_its_lower_layers(top):
    bad = sorted(f"{m} -> {t}" for m, ts in EDGES.items() if m.split(".")[0] == top
                 for t in ts if t.split(".")[0] != top and t.split(".")[0] not in ALLOWED[top])
    assert not bad, f"{top} may import only {sorted(ALLOWED[top])}: {bad}"


@pytest.mark.parametrize("pure", sorted(PURE))
def test_pure_packages_import_only_the_base(pure):
    bad = sorted(f"{m} -> {t}" for m, ts in EDGES.items() if m == pure or m.startswith(pure + ".")
                 for t in ts if not t.startswith(pure) and t.split(".")[0] in PACKAGES
                 and not any(t == a or t.startswith(a + ".") for a in PURE[pure]))
    assert not bad, f"{pure} may import only {sorted(PURE[pure])} (and itself): {bad}"


def _string_literals(path: Path) -> list[tuple[int, str]]:
    return [(n.lineno, n.value) for n in ast.walk(ast.parse(path.read_text()))
            if isinstance(n, ast.Constant) and isinstance(n.value, str)]


def test_topic_and_node_names_are_written_once():
    """Topic names live in aphi_msgs_doc/topics.yaml and the nodes in its ``nodes`` map; the code
    derives them (aphi_msgs_doc.contract.TOPICS / NODES).  A literal topic name or a second list of
    the nodes anywhere in the package fails here."""
    topics, lists = [], []
    for name, path in MODULES.items():
        if name.startswith("aphi_msgs_doc"):
            continue
        for line, text in _string_literals(path):
            if text.startswith("/aphi/") or text in ("/clock", "/diagnostics"):
                topics.append(f"{path.name}:{line} {text!r}")
        for n in ast.walk(ast.parse(path.read_text())):
            if isinstance(n, (ast.List, ast.Tuple, ast.Set)):
                names = {e.value for e in n.elts if isinstance(e, ast.Constant) and isinstance(e.value, str)}
                if len(names & set(NODES)) >= 3:
                    lists.append(f"{path.name}:{n.lineno}")
    assert not topics, f"topic names outside the contract: {topics}"
    assert not lists, f"lists of the graph's nodes outside the contract: {lists}"
