"""The layer picture of docs/architecture.md, checked on the source.

Every ``import`` of a drillid module, at module level or inside a function, is an edge. An edge
from a package to one it may not use is a module reaching up (or sideways) in the data flow:
data -> model -> simulate -> identify / synth -> diagnose -> sweep -> design, with cli, reports,
plots and bench on top. The module graph must also be free of cycles.
"""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "drillid"

# Modules at the bottom that any layer may use: exceptions, parameter records, serialisation,
# the compiler toolchain, shipped resources, the channels a record implies (the bit's angle) and
# the version in drillid/__init__.py.
BASE = {"drillid", "errors", "parameters", "serialize", "toolchain", "resources", "channels"}
LIBRARY = ["data", "model", "simulate", "identify", "synth", "diagnose", "sweep", "design"]
ALLOWED: dict[str, set[str]] = {
    "errors": set(),
    "toolchain": {"errors"},
    "parameters": {"errors"},
    "serialize": {"errors"},
    "resources": {"errors"},
    "channels": {"errors"},
    "drillid": set(),
    "data": BASE,
    "model": BASE | {"data"},
    "simulate": BASE | {"data", "model"},
    "identify": BASE | {"data", "model", "simulate"},
    "synth": BASE | {"data", "model", "simulate"},
    "diagnose": BASE | {"data", "model", "simulate", "identify"},
    "sweep": BASE | {"data", "model", "simulate", "identify", "diagnose"},
    "design": BASE | {"data", "model", "simulate", "identify", "diagnose", "sweep"},
    "plots": BASE | set(LIBRARY),
    "reports": BASE | set(LIBRARY) | {"plots"},
    "bench": BASE | set(LIBRARY) | {"plots"},
    "cli": BASE | set(LIBRARY) | {"plots", "reports", "bench"},
}


def module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imports() -> dict[str, set[str]]:
    """Module -> the drillid modules it imports (anywhere in its body)."""
    edges: dict[str, set[str]] = defaultdict(set)
    for path in PACKAGE.rglob("*.py"):
        name = module_name(path)
        package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                edges[name].update(a.name for a in node.names if a.name.startswith("drillid"))
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package[: len(package) - node.level + 1]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                if target.startswith("drillid"):
                    # ``from drillid import synth`` imports a module, not a name of the root.
                    for alias in node.names:
                        candidate = f"{target}.{alias.name}"
                        known = (PACKAGE.parent / Path(*candidate.split("."))).with_suffix(".py")
                        edges[name].add(candidate if known.exists() else target)
    return edges


def layer(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "drillid"


def test_every_package_has_a_layer():
    layers = {layer(m) for m in imports()} | {layer(module_name(p)) for p in PACKAGE.rglob("*.py")}
    assert layers <= set(ALLOWED), f"packages without a layer: {sorted(layers - set(ALLOWED))}"


def test_no_module_reaches_up():
    wrong = sorted(
        f"{source} imports {target}"
        for source, targets in imports().items()
        for target in targets
        if layer(target) != layer(source) and layer(target) not in ALLOWED[layer(source)]
    )
    assert not wrong, "imports against the data flow:\n" + "\n".join(wrong)


def test_no_import_cycles():
    edges = imports()
    # Tarjan's strongly connected components: a component of more than one module is a cycle.
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for target in edges.get(node, ()):
            if target == node or target == "drillid":
                continue
            if target not in index:
                visit(target)
                low[node] = min(low[node], low[target])
            elif target in on_stack:
                low[node] = min(low[node], index[target])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for module in sorted(edges):
        if module not in index:
            visit(module)
    assert not cycles, f"import cycles: {cycles}"


def test_no_source_file_locates_data_by_its_own_path():
    # Shipped files are package resources; a path climbed from __file__ breaks after a plain
    # ``pip install .`` (the package then lives in site-packages, far from any clone).
    offenders = sorted(
        path.relative_to(PACKAGE.parent).as_posix()
        for path in PACKAGE.rglob("*.py")
        if "parents[" in path.read_text(encoding="utf-8")
    )
    assert not offenders, f"files located relative to the source's own path in {offenders}"
