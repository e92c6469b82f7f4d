"""The package's layers: subpackages import downwards only, and no module imports in a circle.

Every ``import`` and ``from ... import`` is read with :mod:`ast` (those inside functions
too: a lazy import is still a dependency), so nothing is executed.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE_DIR = Path(__file__).resolve().parent.parent / "ngfmu"

# Rank of each layer: a module may import its own layer's modules and those of lower rank.
# Two layers of the same rank are independent of each other.
NGFMU_LAYERS: dict[str, int] = {
    "base": 0,      # ngfmu/__init__.py, ngfmu/units.py, ngfmu/errors.py
    "fmu": 1,       # the FMU toolchain
    "models": 1,    # the independent numpy/scipy models
    "plots": 2,     # figures (may name the FMUs' variables)
    "run": 3,       # driver, fmpy runs, scenarios, engines, Monte Carlo
    "reports": 4,   # paper, accuracy, benchmarks
    "cli": 5,       # the command line
}
NGFMU_ROOT_MODULES = {"__init__": "base", "units": "base", "errors": "base", "cli": "cli"}


def module_name(package_dir: Path, path: Path) -> str:
    """The dotted name of the module at ``path`` inside the package at ``package_dir``."""
    parts = [package_dir.name, *path.relative_to(package_dir).with_suffix("").parts]
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imported_modules(path: Path, name: str, is_package: bool, known: set[str]) -> set[str]:
    """The modules of ``known`` that the module ``name`` (file ``path``) imports."""
    package = name if is_package else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, *([base] if base else [])])
            # "from pkg import mod" imports the module pkg.mod when there is one.
            targets = [f"{base}.{alias.name}" if f"{base}.{alias.name}" in known else base
                       for alias in node.names]
        else:
            continue
        for target in targets:
            while target and target not in known:
                target = target.rpartition(".")[0]
            if target and target != name:
                found.add(target)
    return found


def import_graph(package_dir: Path) -> dict[str, set[str]]:
    """Module name -> the package's modules it imports, for every module of the package."""
    paths = {module_name(package_dir, p): p for p in sorted(package_dir.rglob("*.py"))}
    known = set(paths)
    return {name: imported_modules(path, name, path.name == "__init__.py", known)
            for name, path in paths.items()}


def layer_of(name: str, layers: dict[str, int], root_modules: dict[str, str]) -> str:
    """The layer of module ``name``: its subpackage, or the layer its root module is in."""
    parts = name.split(".")
    if len(parts) == 1:
        return root_modules["__init__"]
    if parts[1] in layers and parts[1] not in root_modules:
        return parts[1]
    if parts[1] in root_modules:
        return root_modules[parts[1]]
    raise AssertionError(f"{name} is in no layer; known: {sorted(layers)}")


def upward_imports(graph: dict[str, set[str]], layers: dict[str, int],
                   root_modules: dict[str, str]) -> list[str]:
    """Every import of a module of a higher or an independent layer, as 'a -> b'."""
    bad = []
    for name, targets in sorted(graph.items()):
        own = layer_of(name, layers, root_modules)
        for target in sorted(targets):
            theirs = layer_of(target, layers, root_modules)
            if theirs != own and layers[theirs] >= layers[own]:
                bad.append(f"{name} ({own}) -> {target} ({theirs})")
    return bad


def import_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The import cycles of ``graph``, each as the path that closes it."""
    cycles: list[list[str]] = []
    state: dict[str, int] = {}  # 1 on the current path, 2 finished

    def visit(node: str, path: list[str]) -> None:
        state[node] = 1
        for target in sorted(graph[node]):
            if state.get(target) == 1:
                cycles.append([*path[path.index(target):], node, target] if target in path
                              else [node, target])
            elif target not in state:
                visit(target, [*path, node])
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node, [])
    return cycles


def test_ngfmu_has_no_import_cycle() -> None:
    assert import_cycles(import_graph(PACKAGE_DIR)) == []


def test_ngfmu_imports_only_downwards() -> None:
    assert upward_imports(import_graph(PACKAGE_DIR), NGFMU_LAYERS, NGFMU_ROOT_MODULES) == []


def test_every_subpackage_is_a_layer_and_says_what_it_holds() -> None:
    subpackages = sorted(p.parent.name for p in PACKAGE_DIR.glob("*/__init__.py"))
    assert subpackages == sorted(set(NGFMU_LAYERS) - {"base", "cli"})
    for name in subpackages:
        doc = ast.get_docstring(ast.parse((PACKAGE_DIR / name / "__init__.py").read_text()))
        assert doc, f"ngfmu/{name}/__init__.py has no docstring"
        assert "Imports from ngfmu" in doc, f"ngfmu/{name}/__init__.py: no layer docstring"
    roots = sorted(p.stem for p in PACKAGE_DIR.glob("*.py"))
    assert roots == sorted(NGFMU_ROOT_MODULES)


def _write_package(root: Path, files: dict[str, str]) -> Path:
    for relative, text in files.items():
        path = root / "pkg" / relative
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return root / "pkg"


THROWAWAY_LAYERS = {"base": 0, "low": 1, "high": 2, "cli": 3}
THROWAWAY_ROOTS = {"__init__": "base", "cli": "cli"}


def test_the_checks_find_a_cycle_and_an_upward_import(tmp_path: Path) -> None:
    package = _write_package(tmp_path, {
        "__init__.py": "",
        "cli.py": "from pkg.high import report\n",
        "low/__init__.py": "",
        "low/a.py": "def f():\n    from pkg.high.report import g  # lazy, still upward\n",
        "low/b.py": "from . import c\n",
        "low/c.py": "from pkg.low import b\n",
        "high/__init__.py": "",
        "high/report.py": "import pkg.low.a\nfrom pkg.low import b as bee\n",
    })
    graph = import_graph(package)
    assert graph["pkg.low.b"] == {"pkg.low.c"}
    assert graph["pkg.high.report"] == {"pkg.low.a", "pkg.low.b"}
    cycles = import_cycles(graph)
    assert ["pkg.low.b", "pkg.low.c", "pkg.low.b"] in cycles
    assert any("pkg.high.report" in cycle and "pkg.low.a" in cycle for cycle in cycles)
    assert upward_imports(graph, THROWAWAY_LAYERS, THROWAWAY_ROOTS) == [
        "pkg.low.a (low) -> pkg.high.report (high)"]


def test_the_checks_pass_a_clean_package_and_refuse_peer_layers(tmp_path: Path) -> None:
    package = _write_package(tmp_path, {
        "__init__.py": "",
        "low/__init__.py": "",
        "low/a.py": "import json\nfrom pkg import units\n",
        "units.py": "",
        "high/__init__.py": "",
        "high/r.py": "from ..low import a\n",
    })
    graph = import_graph(package)
    roots = {**THROWAWAY_ROOTS, "units": "base"}
    assert import_cycles(graph) == []
    assert upward_imports(graph, THROWAWAY_LAYERS, roots) == []
    peers = {**THROWAWAY_LAYERS, "high": 1}
    assert upward_imports(graph, peers, roots) == ["pkg.high.r (high) -> pkg.low.a (low)"]


@pytest.mark.parametrize("missing", ["pkg.nowhere", "pkg.misc.x"])
def test_a_module_outside_every_layer_is_an_error(missing: str) -> None:
    with pytest.raises(AssertionError, match="in no layer"):
        layer_of(missing, THROWAWAY_LAYERS, THROWAWAY_ROOTS)
