"""The package's import graph: no module imports one that imports it back, and no stage imports a later one.

Function-local imports count: they keep start-up fast, but a circle hidden inside a function is
still a circle. Imports under `if TYPE_CHECKING:` never run and do not count, but in a package's
`__init__` they are its exports, each imported on first use (`uwmarl_cli/_lazy.py`), and count. The tests keep
what they share in `tests/common.py` (or a subpackage's own module), never in a test module.
"""

from __future__ import annotations

import ast
import importlib
import subprocess
import sys
from pathlib import Path

import pytest

from uwmarl_cli._lazy import export_table, exports

TESTS = Path(__file__).resolve().parent
PACKAGE = TESTS.parent / "uwmarl_cli"

#: Each top-level unit's rank in the pipeline: a unit may import only units of a lower rank.
LAYERS: dict[str, int] = {
    "<package>": 0,
    "_lazy": 0,
    "errors": 0,
    "layout": 0,
    "_atomic": 1,
    "_fields": 1,
    "units": 1,
    "manifest": 2,
    "figures": 2,
    "cluster": 2,
    "mission": 3,
    "mavlink": 4,
    "ingest": 5,
    "campaign": 6,
    "synth": 6,
    "accuracy": 6,
    "grid": 7,
    "marl": 8,
    "planners": 8,
    "plan": 9,
    "evaluate": 10,
    "precompile": 10,
    "report": 11,
    "run": 12,
    "cli": 13,
    "__main__": 14,
}


def _modules() -> dict[str, Path]:
    found = {}
    for path in PACKAGE.rglob("*.py"):
        parts = ("uwmarl_cli", *path.relative_to(PACKAGE).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        found[".".join(parts)] = path
    return found


MODULES = _modules()


def _owner(name: str) -> str | None:
    """The module `name` lives in: itself, or the nearest package above it."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def _runtime_nodes(tree: ast.AST, exports: bool) -> list[ast.AST]:
    """Every node of `tree` except what stands under `if TYPE_CHECKING:`, unless that is a package's `exports`."""
    nodes: list[ast.AST] = []
    todo = [tree]
    while todo:
        node = todo.pop()
        nodes.append(node)
        type_checking = isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING"
        if type_checking and not exports:
            todo.extend(node.orelse)
            continue
        todo.extend(ast.iter_child_nodes(node))
    return nodes


def _imports(module: str) -> set[str]:
    path = MODULES[module]
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found: set[str] = set()
    for node in _runtime_nodes(ast.parse(path.read_text(encoding="utf-8")), path.name == "__init__.py"):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join([*base, node.module] if node.module else base)
            else:
                target = node.module or ""
            if not target.startswith("uwmarl_cli"):
                continue
            for alias in node.names:
                owner = _owner(f"{target}.{alias.name}") if f"{target}.{alias.name}" in MODULES else _owner(target)
                if owner:
                    found.add(owner)
        elif isinstance(node, ast.Import):
            found |= {o for alias in node.names if alias.name.startswith("uwmarl_cli") and (o := _owner(alias.name))}
    found.discard(module)
    return found


GRAPH = {module: _imports(module) for module in MODULES}


def _unit(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "<package>"


def _circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    circles = []
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, successors = work[-1]
            for nxt in successors:
                if nxt not in index:
                    index[nxt] = low[nxt] = len(index)
                    stack.append(nxt)
                    on_stack.add(nxt)
                    work.append((nxt, iter(sorted(graph[nxt]))))
                    break
                if nxt in on_stack:
                    low[node] = min(low[node], index[nxt])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    component = []
                    while True:
                        member = stack.pop()
                        on_stack.discard(member)
                        component.append(member)
                        if member == node:
                            break
                    if len(component) > 1:
                        circles.append(sorted(component))
    return circles


def test_the_circle_finder_finds_a_circle_and_no_false_one() -> None:
    assert _circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _circles({"a": {"b"}, "b": set(), "c": {"a", "b"}}) == []


def test_no_module_imports_one_that_imports_it_back() -> None:
    assert _circles(GRAPH) == []


def test_every_unit_of_the_package_has_a_layer() -> None:
    assert {_unit(module) for module in MODULES} <= set(LAYERS)


@pytest.mark.parametrize("module", sorted(MODULES))
def test_a_module_imports_only_earlier_layers_or_its_own_unit(module: str) -> None:
    unit = _unit(module)
    upward = sorted(
        target
        for target in GRAPH[module]
        if _unit(target) != unit and LAYERS.get(_unit(target), 99) >= LAYERS.get(unit, -1)
    )
    assert upward == []


def test_no_test_module_imports_another() -> None:
    found = []
    for path in sorted(TESTS.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else []
            if isinstance(node, ast.ImportFrom):
                names = [node.module or "", *(a.name for a in node.names)] if node.level else [node.module or ""]
            found += [f"{path.relative_to(TESTS)}: {n}" for n in names if n.rpartition(".")[2].startswith("test_")]
    assert found == []


PACKAGES = sorted(m for m, p in MODULES.items() if p.name == "__init__.py" and "exports(__name__" in p.read_text())


@pytest.mark.parametrize("package", PACKAGES)
def test_a_package_exports_what_its_modules_define_and_lists_each_once(package: str) -> None:
    module = importlib.import_module(package)
    table = export_table(MODULES[package].read_text(encoding="utf-8"))
    assert sorted(module.__all__) == sorted(table)
    for name, (source, attribute) in table.items():
        assert getattr(module, name) is getattr(importlib.import_module(source), attribute)
    assert set(table) <= set(dir(module))
    with pytest.raises(AttributeError, match="has no attribute 'no_such_name'"):
        module.no_such_name  # noqa: B018


def test_an_export_named_like_a_submodule_is_refused(tmp_path: Path) -> None:
    (tmp_path / "stage.py").write_text("")
    init = tmp_path / "__init__.py"
    init.write_text("if TYPE_CHECKING:\n    from pkg.stage import stage\n    from pkg.other import fine\n")
    with pytest.raises(ImportError, match="pkg exports stage, the name of a submodule"):
        exports("pkg", str(init))


def test_importing_a_package_loads_none_of_its_modules() -> None:
    probe = (
        "import sys, uwmarl_cli.grid, uwmarl_cli.marl, uwmarl_cli.plan, uwmarl_cli.evaluate, uwmarl_cli.ingest\n"
        "heavy = ('pandas', 'scipy', 'pyproj', 'numpy', 'numba', 'pyarrow')\n"
        "print(','.join(m for m in heavy if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True).stdout
    assert out.strip() == ""
