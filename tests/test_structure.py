"""The package's shape: no import cycles, docstrings that stand on their own."""

import ast
import re
from pathlib import Path

import viapoint

PACKAGE = Path(viapoint.__file__).parent


def _modules() -> dict[str, Path]:
    out = {}
    for path in PACKAGE.rglob("*.py"):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


def _imports(path: Path, modules: dict[str, Path]) -> set[str]:
    """viapoint modules imported anywhere in a file (function-level imports too)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        else:
            continue
        found |= {n for n in names if n in modules and n.startswith("viapoint")}
    return found


def test_the_module_dependency_graph_has_no_cycles():
    modules = _modules()
    # Package __init__ files only re-export; the graph is between modules.
    graph = {m: {d for d in _imports(p, modules) if not modules[d].name == "__init__.py"}
             for m, p in modules.items() if p.name != "__init__.py"}
    state: dict[str, int] = {}
    path: list[str] = []

    def visit(m):
        state[m] = 1
        path.append(m)
        for d in sorted(graph.get(m, ())):
            if state.get(d) == 1:
                raise AssertionError("import cycle: " + " -> ".join(path[path.index(d):] + [d]))
            if d not in state:
                visit(d)
        path.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)
    assert len(graph) > 20


def test_no_module_refers_to_files_outside_the_repository_or_to_issue_numbers():
    pattern = re.compile(r"MODEL\.md|FACTS\.md|ARCHITECTURE\.md|\.\./shared|\bissue \d|#\d+\b")
    offenders = [f"{p.relative_to(PACKAGE.parent)}:{i}" for p in PACKAGE.rglob("*.py")
                 for i, line in enumerate(p.read_text().splitlines(), 1) if pattern.search(line)]
    assert not offenders, offenders
