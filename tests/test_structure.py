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
    graph = {
        m: {d for d in _imports(p, modules) if not modules[d].name == "__init__.py"}
        for m, p in modules.items()
        if p.name != "__init__.py"
    }
    state: dict[str, int] = {}
    path: list[str] = []

    def visit(m):
        state[m] = 1
        path.append(m)
        for d in sorted(graph.get(m, ())):
            if state.get(d) == 1:
                raise AssertionError("import cycle: " + " -> ".join(path[path.index(d) :] + [d]))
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
    offenders = [
        f"{p.relative_to(PACKAGE.parent)}:{i}"
        for p in PACKAGE.rglob("*.py")
        for i, line in enumerate(p.read_text().splitlines(), 1)
        if pattern.search(line)
    ]
    assert not offenders, offenders


#: The layers, lowest first: a module may import its own layer and the layers below it, never one above.
#: - "base": the package's top-level helpers (errors, interp, io, limits, reader, trust);
#: - physics (the arm, planner, simulator) and data (teaching trajectories) know nothing of learning;
#: - analysis reads movements (speed minima, profiles) and is used by learning's trial scoring;
#: - media draws and renders movements and records it is handed (the Gymnasium env renders through it);
#: - learning (trial environment, agents, learner, greedy extraction);
#: - experiments (configurations, run folders, sweeps, the suite, reports) compose learning;
#: - "top": the command line and the package's re-exports.
LAYERS = [{"base"}, {"physics", "data"}, {"analysis"}, {"media"}, {"learning"}, {"experiments"}, {"top"}]
BASE = {"errors", "interp", "io", "limits", "reader", "trust"}


def _layer_of(module: str) -> str:
    """viapoint.physics.arm -> physics; viapoint.io -> base; viapoint.cli and viapoint -> top."""
    parts = module.split(".")
    if len(parts) == 1 or parts[1] in ("cli", "__main__"):
        return "top"
    if parts[1] in BASE:
        return "base"
    return parts[1]


def _layer_graph() -> dict[str, dict[str, set[str]]]:
    """layer -> imported layer -> the files that import it (function-level imports included)."""
    modules = _modules()
    graph: dict[str, dict[str, set[str]]] = {}
    for m, p in modules.items():
        # `from viapoint import io` counts as viapoint.io (which _imports also finds); the bare package
        # name is left out: a function-level `import viapoint` (for viapoint.__file__) is no layer's import.
        for d in _imports(p, modules) - {"viapoint"}:
            a, b = _layer_of(m), _layer_of(d)
            if a != b:
                graph.setdefault(a, {}).setdefault(b, set()).add(str(p.relative_to(PACKAGE.parent)))
    return graph


def test_every_subpackage_has_a_layer():
    known = set().union(*LAYERS)
    layers = {_layer_of(m) for m in _modules()}
    assert layers <= known, f"put {sorted(layers - known)} into LAYERS"
    assert {"physics", "data", "analysis", "media", "learning", "experiments"} <= layers


def test_subpackages_import_only_their_own_layer_or_lower_ones():
    rank = {name: i for i, layer in enumerate(LAYERS) for name in layer}
    upward = [
        f"{a} -> {b} ({', '.join(sorted(files))})"
        for a, targets in _layer_graph().items()
        for b, files in targets.items()
        if rank[b] >= rank[a]
    ]
    assert not upward, "imports that point up or sideways: " + "; ".join(upward)


def test_the_subpackage_dependency_graph_has_no_cycles():
    # Implied by the ordering above; checked on its own so that a cycle is named even if LAYERS is edited.
    graph = {a: set(targets) for a, targets in _layer_graph().items()}
    state: dict[str, int] = {}

    def visit(m, path):
        state[m] = 1
        for d in sorted(graph.get(m, ())):
            if state.get(d) == 1:
                raise AssertionError("subpackage import cycle: " + " -> ".join(path[path.index(d) :] + [m, d]))
            if d not in state:
                visit(d, path + [m])
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [])
