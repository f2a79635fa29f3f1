"""The package's structure: its import graph, read from the source (imports in functions too)."""

import ast
import os

import pytest

pytestmark = pytest.mark.unit

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PACKAGE = 'furuta_ros'


def _modules():
    """Return {dotted module name: path} of every module of the package."""
    found = {}
    for directory, _, files in os.walk(os.path.join(ROOT, PACKAGE)):
        for name in files:
            if name.endswith('.py'):
                path = os.path.join(directory, name)
                parts = os.path.relpath(path, ROOT)[:-3].split(os.sep)
                if parts[-1] == '__init__':
                    parts = parts[:-1]
                found['.'.join(parts)] = path
    return found


def _imported(module, path, modules):
    """Return the package's modules that ``module`` imports, anywhere in its source."""
    depth = len(module.split('.')) + path.endswith('__init__.py')
    targets = set()
    for node in ast.walk(ast.parse(open(path, encoding='utf-8').read())):
        if isinstance(node, ast.Import):
            targets.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = module.split('.')[:depth - node.level] if node.level else []
            source = '.'.join(base + ([node.module] if node.module else []))
            # ``from x import y``: the module x.y if there is one, else x.
            targets.update(f'{source}.{alias.name}' if f'{source}.{alias.name}' in modules
                           else source for alias in node.names)
    return {target for target in targets if target in modules and target != module}


def import_graph():
    """Return {module: set of the package's modules it imports}."""
    modules = _modules()
    return {module: _imported(module, path, modules) for module, path in modules.items()}


def cycles(graph):
    """Return the strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(node):
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for successor in graph.get(node, ()):
            if successor not in index:
                visit(successor)
                low[node] = min(low[node], low[successor])
            elif successor in on_stack:
                low[node] = min(low[node], index[successor])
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

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return found


def test_the_import_graph_has_no_cycle():
    graph = import_graph()
    assert len(graph) > 50 and graph['furuta_ros.analysis.paper']
    assert cycles(graph) == []


def test_the_cycle_finder_finds_one():
    assert cycles({'a': {'b'}, 'b': {'c'}, 'c': {'a'}, 'd': {'a'}}) == [['a', 'b', 'c']]
    assert cycles({'a': {'b'}, 'b': set()}) == []


def test_core_and_bag_import_nothing_above_them():
    """The numerical core and the bag codec are the bottom layers (docs/architecture.md)."""
    for module, imports in import_graph().items():
        for layer, allowed in (('furuta_ros.core', ('furuta_ros.core',)),
                               ('furuta_ros.bag', ('furuta_ros.bag', 'furuta_ros.core'))):
            if module.startswith(layer):
                assert all(i.startswith(allowed) for i in imports), (module, imports)
