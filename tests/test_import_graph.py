"""No import circle in the host package, between modules or between packages.

import-linter's contracts (pyproject.toml, run by tests/run) hold the layers; this test holds
what they cannot say in general: that no chain of imports, however long, comes back to where it
started. grimp is the graph builder import-linter itself uses.
"""

from collections import defaultdict

import grimp
import pytest


def _cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one node (Tarjan's, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    for root in list(edges):
        if root in index:
            continue
        work = [(root, iter(sorted(edges[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(edges[child]))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    found.append(sorted(component))
    return found


@pytest.fixture(scope="module")
def graph() -> grimp.ImportGraph:
    return grimp.build_graph("stiffgrip")


def test_the_cycle_finder_finds_a_circle_and_only_a_circle() -> None:
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_module_imports_itself_back(graph: grimp.ImportGraph) -> None:
    edges = defaultdict(set)
    for module in graph.modules:
        edges[module] |= graph.find_modules_directly_imported_by(module)
        for imported in edges[module]:
            edges.setdefault(imported, set())
    assert _cycles(edges) == []


def test_no_package_imports_itself_back(graph: grimp.ImportGraph) -> None:
    """Packages at every depth (stiffgrip.session, stiffgrip.session.rigs, ...), each
    standing for all the modules inside it: an import from a.b.x to a.c.y is an edge a.b -> a.c
    between the siblings that hold its two ends."""
    edges: dict[str, set[str]] = defaultdict(set)
    for module in graph.modules:
        for imported in graph.find_modules_directly_imported_by(module):
            source, target = module.split("."), imported.split(".")
            depth = 0
            while depth < min(len(source), len(target)) and source[depth] == target[depth]:
                depth += 1
            if depth < len(source) and depth < len(target):
                holder, held = ".".join(source[: depth + 1]), ".".join(target[: depth + 1])
                edges[holder].add(held)
                edges.setdefault(held, set())
    assert _cycles(edges) == []
