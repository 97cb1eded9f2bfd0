"""A package's exports, each imported from its module when first used (Scientific Python's SPEC 1).

A package `__init__` lists its exports once, as the imports of an `if TYPE_CHECKING:` block
(what type checkers and readers see), and ends with

    else:
        __getattr__, __dir__ = exports(__name__, __file__)

so `from uwmarl_cli.grid import GridOptions` loads the module that defines it and nothing else:
the command line reads its options' defaults without numpy, pandas or numba loading.
"""

from __future__ import annotations

import ast
import importlib
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any


def export_table(source: str) -> dict[str, tuple[str, str]]:
    """Each name the `if TYPE_CHECKING:` block of `source` imports: (its module, its name there)."""
    table: dict[str, tuple[str, str]] = {}
    for node in ast.parse(source).body:
        if isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING":
            for statement in node.body:
                if isinstance(statement, ast.ImportFrom) and statement.module and not statement.level:
                    for alias in statement.names:
                        table[alias.asname or alias.name] = (statement.module, alias.name)
    return table


def exports(package: str, init_file: str) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """The `__getattr__` and `__dir__` of `package`, whose `__init__` is `init_file`."""
    folder = Path(init_file).parent
    table = export_table((folder / "__init__.py").read_text(encoding="utf-8"))
    # Importing a submodule sets the package's attribute of its name: an export of that name
    # would turn into the module the first time anything imported it.
    clash = sorted(n for n in table if (folder / f"{n}.py").exists() or (folder / n / "__init__.py").exists())
    if clash:
        raise ImportError(f"{package} exports {', '.join(clash)}, the name of a submodule")

    def __getattr__(name: str) -> Any:
        try:
            module, attribute = table[name]
        except KeyError:
            raise AttributeError(f"module {package!r} has no attribute {name!r}") from None
        value = getattr(importlib.import_module(module), attribute)
        setattr(sys.modules[package], name, value)  # the next use is a plain attribute
        return value

    def __dir__() -> list[str]:
        return sorted({*vars(sys.modules[package]), *table})

    return __getattr__, __dir__
