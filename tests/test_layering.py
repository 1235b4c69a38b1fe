"""Import structure of the packages (docs/architecture.md, "Layering"): parsed from the source, not imported.

- no import cycles between project modules;
- no function-local (or class-local) imports of project modules;
- no import against the documented layering: a module imports only from its own layer or lower ones.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("preprocessing", "sim", "analysis")

# Layers, lowest first. A module's layer is the longest prefix listed here; it may import from its own layer
# and from every lower one. Folders of one layer may import each other sideways as long as no cycle results.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("preprocessing.core",),
    ("preprocessing.acquisition", "preprocessing.passive", "preprocessing.muscles", "preprocessing.mocap",
     "preprocessing.spinebench"),
    ("preprocessing.registration",),
    ("preprocessing.muscle_model",),
    ("sim.fe",),
    ("sim.bodies", "sim.forces"),
    ("sim.muscles",),
    ("sim.model",),
    ("sim.solver",),
    ("sim.control",),
    ("sim.studies",),
    ("sim.benchmarks",),
    ("analysis.figures",),
    ("analysis",),
    ("analysis.stages",),
)


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    mods = {}
    for pkg in PACKAGES:
        for p in sorted((ROOT / pkg).rglob("*.py")):
            mods[_module_name(p)] = p
    return mods


MODULES = _modules()


def _resolve(name: str) -> str | None:
    """The project module an import names (a package's __init__ or a module), or None for third party."""
    if name.split(".")[0] not in PACKAGES:
        return None
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def _imports(path: Path, module: str) -> list[tuple[str, int, bool]]:
    """(imported project module, line, at module level) for every import statement of a file."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    is_pkg = path.name == "__init__.py"
    found: list[tuple[str, int, bool]] = []

    def visit(node: ast.AST, top: bool) -> None:
        for child in ast.iter_child_nodes(node):
            nested = top and not isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef,
                                                     ast.Lambda))
            if isinstance(child, ast.Import):
                for alias in child.names:
                    target = _resolve(alias.name)
                    if target:
                        found.append((target, child.lineno, top))
            elif isinstance(child, ast.ImportFrom):
                base = child.module or ""
                if child.level:
                    anchor = module if is_pkg else module.rpartition(".")[0]
                    for _ in range(child.level - 1):
                        anchor = anchor.rpartition(".")[0]
                    base = f"{anchor}.{base}" if base else anchor
                for alias in child.names:
                    full = f"{base}.{alias.name}"
                    target = full if full in MODULES else _resolve(base)
                    if target:
                        found.append((target, child.lineno, top))
            visit(child, nested)

    visit(tree, True)
    return found


GRAPH = {m: _imports(p, m) for m, p in MODULES.items()}


def _layer(module: str) -> int:
    best, rank = -1, -1
    for i, names in enumerate(LAYERS):
        for prefix in names:
            if (module == prefix or module.startswith(prefix + ".")) and len(prefix) > best:
                best, rank = len(prefix), i
    return rank


def test_every_project_module_is_parsed_and_has_a_layer():
    assert len(MODULES) > 50
    unplaced = [m for m in MODULES if _layer(m) < 0 and m not in PACKAGES]
    assert unplaced == [], f"modules outside every documented layer: {unplaced}"


def test_no_function_local_imports_of_project_modules():
    local = sorted({f"{MODULES[m].relative_to(ROOT)}:{line} imports {t}"
             for m, edges in GRAPH.items() for t, line, top in edges if not top})
    assert local == [], "function-local imports of project modules:\n" + "\n".join(local)


def test_no_import_against_the_layering():
    bad = []
    for m, edges in GRAPH.items():
        for t, line, _ in edges:
            if t in PACKAGES or m in PACKAGES:
                continue
            if _layer(t) > _layer(m):
                bad.append(f"{MODULES[m].relative_to(ROOT)}:{line}: {m} (layer {_layer(m)}) imports {t} "
                           f"(layer {_layer(t)})")
    assert bad == [], "imports against the layering:\n" + "\n".join(bad)


def test_no_import_cycles():
    graph = {m: sorted({t for t, _, _ in edges if t != m}) for m, edges in GRAPH.items()}
    # Tarjan's strongly connected components
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles: list[list[str]] = []
    counter = [0]

    def strong(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            strong(v)
    assert cycles == [], f"import cycles: {cycles}"


@pytest.mark.parametrize("source, expected", [
    ("def f():\n    from sim.fe import assembly\n", [("sim.fe.assembly", 2, False)]),
    ("class A:\n    import sim.fe.assembly\n", [("sim.fe.assembly", 2, False)]),
    ("from sim import fe\nimport numpy\n", [("sim.fe", 1, True)]),
    ("from .springs import lengths\n", [("sim.forces.springs", 1, True)]),
])
def test_parser_sees_local_relative_and_top_level_imports(tmp_path, source, expected):
    # the checks above are only as good as the parser: it must see every kind of import
    probe = tmp_path / "probe.py"
    probe.write_text(source)
    assert _imports(probe, "sim.forces.probe") == expected
