"""The package's module edges, read from the source (AST): no import cycles, no upward imports.

``LAYERS`` is the order of docs/architecture.md: a module may import its own unit (the
same top-level module or subpackage) and any lower layer, never a higher one; units of
one layer do not import each other, except in the foundation layer. Function-local
imports count as much as module-level ones.
"""

import ast
import pathlib

import ado_gym

ROOT = pathlib.Path(ado_gym.__file__).parent

#: Bottom to top. A unit is ``ado_gym`` (the package's __init__), a top-level module or a
#: subpackage.
LAYERS = (
    (
        "ado_gym",
        "errors",
        "config",
        "io",
        "numerics",
        "artifacts",
        "workers",
        "backends",
        "entry_points",
    ),
    ("terrain",),
    ("sim",),
    ("dynamics", "perception"),
    ("planning",),
    ("orchestration",),
    ("envs",),
    ("policies",),
    ("training",),
    ("eval",),
    ("cli",),
)
LAYER_OF = {unit: i for i, units in enumerate(LAYERS) for unit in units}


def module_name(path: pathlib.Path) -> str:
    parts = path.relative_to(ROOT.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def unit_of(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "ado_gym"


def imports() -> dict[str, set[str]]:
    """{module: the package modules it imports} (``from pkg import mod`` names mod)."""
    modules = {module_name(p): p for p in ROOT.rglob("*.py")}
    graph = {}
    for name, path in modules.items():
        targets = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                found = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                found = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            else:
                continue
            for target in found:
                while target and target not in modules:
                    target = target.rpartition(".")[0]
                if target and target.startswith("ado_gym") and target != name:
                    targets.add(target)
        graph[name] = targets
    return graph


def test_every_unit_has_a_layer():
    assert set(map(unit_of, imports())) <= set(LAYER_OF)


def violations(graph: dict[str, set[str]]) -> list[str]:
    """The edges of ``graph`` that go up the layers or sideways between units."""
    bad = []
    for module, targets in graph.items():
        unit = unit_of(module)
        for target in targets:
            other = unit_of(target)
            if other == unit or target == "ado_gym":
                continue  # its own unit; the root package only registers the envs
            if LAYER_OF[other] > LAYER_OF[unit] or (
                LAYER_OF[other] == LAYER_OF[unit] and LAYER_OF[unit] > 0
            ):
                bad.append(f"{module} -> {target}")
    return sorted(bad)


def test_no_module_imports_a_higher_layer_or_a_sibling_unit():
    bad = violations(imports())
    assert not bad, "upward or sideways imports: " + ", ".join(bad)


def test_no_import_cycles():
    graph = imports()
    # a package's __init__ that re-exports its modules is not a cycle with them
    edges = {
        m: {t for t in ts if not (graph.get(t) is not None and m.startswith(t + "."))}
        for m, ts in graph.items()
    }
    index, low, stack, on, cycles = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for v in edges:
        if v not in index:
            visit(v)
    assert not cycles, f"import cycles: {cycles}"


def test_the_layer_check_reports_an_upward_and_a_sideways_edge():
    graph = imports()
    graph["ado_gym.policies.ado"] = graph["ado_gym.policies.ado"] | {"ado_gym.eval.sweep.front"}
    graph["ado_gym.dynamics.base"] = graph["ado_gym.dynamics.base"] | {
        "ado_gym.perception.pipeline"
    }
    assert violations(graph) == [
        "ado_gym.dynamics.base -> ado_gym.perception.pipeline",
        "ado_gym.policies.ado -> ado_gym.eval.sweep.front",
    ]
