"""The package's layers point one way: no module imports from a layer above its own, and no
import cycle. Read from the source with ``ast`` (imports inside functions count too), so the
test needs nothing imported. The layers are drawn in docs/design.md."""

import ast
from pathlib import Path

TWIN = Path(__file__).resolve().parents[1] / "twin"

LAYERS = [
    {"cli", "__main__"},
    {"report"},
    {"live"},
    {"bench", "experiments"},
    {"dqn", "env"},
    {"render", "validate", "line", "control"},
    {"robot"},
    {"human"},
    {"config"},
    {"motion"},
    {"cell"},
    {"io", "parallel", "progress", "errors", "schema", "tensorboard", "plotting", "streams", "stats", "__init__"},
]
"""Top to bottom: a module may import from its own layer and the layers below it."""


def _modules() -> dict[str, Path]:
    out = {}
    for path in TWIN.rglob("*.py"):
        parts = path.relative_to(TWIN.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = path
    return out


def _imports(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            targets = [f"{module}.{a.name}" if f"{module}.{a.name}" in modules else module for a in node.names]
        else:
            continue
        found.update(t for t in targets if t in modules and t != name)
    return found


def _layer(module: str) -> int:
    top = module.split(".")[1] if "." in module else "__init__"
    for k, layer in enumerate(LAYERS):
        if top in layer:
            return k
    raise AssertionError(f"{module} belongs to no layer; add its package to LAYERS and to docs/design.md")


def _graph() -> dict[str, set[str]]:
    modules = _modules()
    return {name: _imports(name, path, modules) for name, path in modules.items()}


def test_no_module_imports_from_a_layer_above_its_own():
    upward = sorted(f"{a} -> {b}" for a, targets in _graph().items() for b in targets if _layer(b) < _layer(a))
    assert upward == []


def test_no_import_cycles():
    graph = _graph()
    index, low, stack, on_stack, cycles = {}, {}, [], set(), []

    def visit(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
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
                cycles.append(sorted(component))

    for v in graph:
        if v not in index:
            visit(v)
    assert cycles == []  # the robot's physics and its listeners meet through listeners.CellView
