"""The package's module edges, read from the source (AST): no import cycles, no import a
module's layer does not allow, pybullet only in ``sim``.

An edge is an import statement, absolute or relative, at module level or inside a
function, or a string constant that names a package module or entry point
(``"ado_gym.policies.ado:ADOSelector"``): what ``importlib`` will load later is as much
a dependency as what is imported now. ``ROWS`` is the layer table of
docs/architecture.md (a test compares the two): a module may import its own unit (the
same top-level module or subpackage) and the units of the layers its row allows,
nothing else. The one exception is the root package's registration, which names the env
classes by entry point so that ``import ado_gym`` loads none of them (``REGISTRATION``).
Cycles are looked for among the imports alone: a string is resolved when it is used.
"""

import ast
import pathlib
import re

import ado_gym

ROOT = pathlib.Path(ado_gym.__file__).parent
DOCS = ROOT.parent / "docs" / "architecture.md"

#: (layer, units, layers whose units it may import), bottom to top. A unit is
#: ``ado_gym`` (the package's __init__), a top-level module or a subpackage.
FOUNDATION = (
    "ado_gym",
    "errors",
    "config",
    "io",
    "numerics",
    "artifacts",
    "workers",
    "backends",
    "entry_points",
)
ROWS = (
    (0, FOUNDATION, frozenset({0})),
    (1, ("terrain",), frozenset({0})),
    (2, ("sim",), frozenset(range(2))),
    (3, ("dynamics",), frozenset(range(2))),
    (3, ("perception",), frozenset(range(3))),
    (4, ("planning",), frozenset(range(4))),
    (5, ("orchestration",), frozenset(range(5))),
    (6, ("envs",), frozenset(range(6))),
    (7, ("policies",), frozenset(range(7))),
    (8, ("training",), frozenset(range(8))),
    (9, ("eval",), frozenset(range(9))),
    (10, ("cli",), frozenset(range(11))),
)
LAYER_OF = {unit: layer for layer, units, _ in ROWS for unit in units}
MAY_IMPORT = {unit: allowed for _, units, allowed in ROWS for unit in units}
#: Edges allowed whatever the layers: the root package registers the envs by entry point.
REGISTRATION = {("ado_gym", "ado_gym.envs.ado_offroad"), ("ado_gym", "ado_gym.envs.replay")}
#: Modules that touch the physics engine: only ``sim`` may import them.
PHYSICS = ("pybullet", "pybullet_data", "pybullet_utils")

_NAMED = re.compile(r"ado_gym(\.[A-Za-z_]\w*)*(:[A-Za-z_][\w.]*)?")


def module_name(path: pathlib.Path) -> str:
    parts = path.relative_to(ROOT.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def unit_of(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "ado_gym"


def _absolute(node: ast.ImportFrom, name: str, is_package: bool) -> str:
    """The absolute module of a (possibly relative) ``from ... import``."""
    if node.level == 0:
        return node.module or ""
    package = name if is_package else name.rpartition(".")[0]
    base = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
    return f"{base}.{node.module}" if node.module else base


def named_modules(path: pathlib.Path, name: str, strings: bool = True) -> tuple[set[str], set[str]]:
    """(dotted names ``path`` imports, or names in strings unless ``strings`` is False;
    top-level names it imports)."""
    found, top = set(), set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            module = _absolute(node, name, path.name == "__init__.py")
            names = [module] + [f"{module}.{a.name}" for a in node.names]
        elif strings and isinstance(node, ast.Constant) and isinstance(node.value, str):
            names = [node.value.partition(":")[0]] if _NAMED.fullmatch(node.value) else []
        else:
            continue
        found.update(names)
        if not isinstance(node, ast.Constant):
            top.update(n.partition(".")[0] for n in names)
    return found, top


def imports(strings: bool = True) -> dict[str, set[str]]:
    """{module: the package modules it imports, or names in strings unless ``strings`` is
    False} (``from pkg import mod`` names mod)."""
    paths = {module_name(p): p for p in ROOT.rglob("*.py")}
    graph = {}
    for name, path in paths.items():
        targets = set()
        for target in named_modules(path, name, strings)[0]:
            while target and target not in paths:
                target = target.rpartition(".")[0]
            if target and target.startswith("ado_gym") and target != name:
                targets.add(target)
        graph[name] = targets
    return graph


def test_every_unit_has_a_layer():
    assert set(map(unit_of, imports())) <= set(LAYER_OF)


def violations(graph: dict[str, set[str]]) -> list[str]:
    """The edges of ``graph`` that ``ROWS`` does not allow."""
    bad = []
    for module, targets in graph.items():
        unit = unit_of(module)
        for target in targets:
            other = unit_of(target)
            if other == unit or (module, target) in REGISTRATION:
                continue
            if LAYER_OF[other] not in MAY_IMPORT[unit]:
                bad.append(f"{module} -> {target}")
    return sorted(bad)


def test_no_module_imports_what_its_layer_does_not_allow():
    bad = violations(imports())
    assert not bad, "imports the layer table does not allow: " + ", ".join(bad)


def test_pybullet_is_imported_only_in_sim():
    outside = sorted(
        name
        for path in ROOT.rglob("*.py")
        if unit_of(name := module_name(path)) != "sim"
        and named_modules(path, name)[1] & set(PHYSICS)
    )
    assert not outside, f"pybullet imported outside ado_gym.sim: {outside}"
    # the check sees the imports it looks for (sim's are function-local)
    assert "pybullet" in named_modules(ROOT / "sim" / "world.py", "ado_gym.sim.world")[1]


def docs_rows() -> tuple:
    """The layer table of docs/architecture.md as ``ROWS``: (layer, units, allowed)."""
    rows = []
    for line in DOCS.read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) != 4 or not cells[0].isdigit():
            continue
        layer, units, allowed = int(cells[0]), tuple(re.findall(r"`(\w+)`", cells[1])), cells[3]
        if allowed == "each other":
            layers = {layer}
        elif allowed == "everything":
            layers = set(range(layer + 1))
        else:
            lo, _, hi = allowed.partition("-")
            layers = set(range(int(lo), int(hi or lo) + 1))
        rows.append((layer, units, frozenset(layers)))
    return tuple(rows)


def test_the_layer_table_is_the_one_in_the_docs():
    assert docs_rows() == ROWS


def test_no_import_cycles():
    # imports only: an entry-point string is resolved when used, so a registry may name a
    # module that imports the registry (policies.base and its selectors)
    graph = imports(strings=False)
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


def test_the_layer_check_reports_upward_sideways_and_skipped_edges():
    graph = imports()
    added = {
        "ado_gym.policies.ado": "ado_gym.eval.sweep.front",  # upward
        "ado_gym.dynamics.base": "ado_gym.perception.pipeline",  # sideways
        "ado_gym.dynamics.terrain_map": "ado_gym.sim.world",  # down, but skipping a row
    }
    for module, target in added.items():
        graph[module] = graph[module] | {target}
    assert violations(graph) == sorted(f"{m} -> {t}" for m, t in added.items())


def test_relative_imports_and_entry_point_strings_are_edges(tmp_path):
    package = tmp_path / "ado_gym" / "planning"
    package.mkdir(parents=True)
    source = package / "probe.py"
    source.write_text(
        "from . import costs\nfrom ..eval import report\n"
        "def f():\n    from .mppi import MPPI\n    return 'ado_gym.policies.ado:ADOSelector'\n"
    )
    found, top = named_modules(source, "ado_gym.planning.probe")
    assert {
        "ado_gym.planning.costs",
        "ado_gym.eval.report",
        "ado_gym.planning.mppi.MPPI",
        "ado_gym.policies.ado",
    } <= found
    assert top == {"ado_gym"}
    init = package / "__init__.py"
    init.write_text("from .closed_loop import ClosedLoop\n")
    assert "ado_gym.planning.closed_loop" in named_modules(init, "ado_gym.planning")[0]
