"""No import circle in the host package, between modules or between packages.

import-linter's contracts (pyproject.toml, run by tests/run) hold the layers; this test holds
what they cannot say in general: that no chain of imports, however long, comes back to where it
started. grimp is the graph builder import-linter itself uses; scipy finds the circles
(strongly connected components).
"""

from collections import defaultdict

import grimp
import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components


def _cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one node: each is an import circle."""
    names = sorted(set(edges) | {target for targets in edges.values() for target in targets})
    number = {name: index for index, name in enumerate(names)}
    pairs = [(number[source], number[target])
             for source, targets in edges.items() for target in targets]
    rows, columns = zip(*pairs, strict=True) if pairs else ((), ())
    matrix = csr_matrix((np.ones(len(pairs)), (rows, columns)), shape=(len(names),) * 2)
    _, labels = connected_components(matrix, directed=True, connection="strong")
    members = defaultdict(list)
    for name, label in zip(names, labels, strict=True):
        members[label].append(name)
    return sorted(group for group in members.values() if len(group) > 1)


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
