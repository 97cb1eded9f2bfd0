"""Typed reading of JSON artifacts a person may have edited: a missing or mistyped key is an
`ArtifactError` that names the file, the key and what was expected, never a traceback."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

from uwmarl_cli.errors import ArtifactError

_MISSING: Any = object()


def is_number(value: object) -> bool:
    """Whether `value` is a finite JSON number (not a boolean)."""
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _is_text_list(value: object) -> bool:
    return isinstance(value, list) and all(isinstance(v, str) for v in value)


def _show(value: object) -> str:
    """A value as it appears in the JSON file, cut short."""
    text = json.dumps(value)
    return text if len(text) <= 40 else text[:37] + "..."


class Fields:
    """One JSON object of `source` at key path `where`; its getters check each key's type."""

    def __init__(self, value: object, source: Path | str, hint: str, where: str = "") -> None:
        self.source = source
        self.hint = hint  # what the user can do, e.g. "rerun `uwmarl grid`"
        self.where = where
        if not isinstance(value, dict):
            raise self.error(where or "the top level", value, "an object")
        self.value: dict[str, Any] = value

    def error(self, key_path: str, value: object, expected: str) -> ArtifactError:
        """The error for `key_path` holding `value` where `expected` was wanted."""
        got = "is missing" if value is _MISSING else f"is {_show(value)}"
        return ArtifactError(f"{self.source}: {key_path} {got}; expected {expected}; {self.hint}")

    def _path(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def _check(self, key: str, ok: Callable[[Any], bool], expected: str, default: Any = _MISSING) -> Any:
        value = self.value.get(key, _MISSING)
        if value is _MISSING and default is not _MISSING:
            return default
        if value is _MISSING or not ok(value):
            raise self.error(self._path(key), value, expected)
        return value

    def obj(self, key: str) -> Fields:
        """The object at `key`."""
        value = self._check(key, lambda v: isinstance(v, dict), "an object")
        return Fields(value, self.source, self.hint, self._path(key))

    def objs(self, key: str, required: bool = True) -> list[Fields]:
        """The list of objects at `key` (empty when absent and not `required`)."""
        items = self._check(key, lambda v: isinstance(v, list), "a list", _MISSING if required else [])
        return [Fields(v, self.source, self.hint, f"{self._path(key)}[{i}]") for i, v in enumerate(items)]

    def named(self, key: str) -> list[tuple[str, Fields]]:
        """The objects of the name → object mapping at `key`, in file order (empty when absent)."""
        mapping = self._check(key, lambda v: isinstance(v, dict), "an object", {})
        return [
            (name, Fields(v, self.source, self.hint, f"{self._path(key)}.{name}"))
            for name, v in mapping.items()
        ]

    def numbers(self, key: str) -> list[tuple[str, int | float]]:
        """The entries of the name → number mapping at `key`, in file order (empty when absent)."""

        def ok(v: object) -> bool:
            return isinstance(v, dict) and all(is_number(n) for n in v.values())

        return list(self._check(key, ok, "an object of numbers", {}).items())

    def text(self, key: str) -> str:
        """The string at `key`."""
        return str(self._check(key, lambda v: isinstance(v, str), "a string"))

    def texts(self, key: str) -> list[str]:
        """The list of strings at `key` (empty when absent)."""
        return list(self._check(key, _is_text_list, "a list of strings", []))

    def number(self, key: str) -> int | float:
        """The finite number at `key`."""
        value: int | float = self._check(key, is_number, "a finite number")
        return value

    def maybe_number(self, key: str) -> int | float | None:
        """The finite number at `key`, or None when it is absent or null."""
        value: int | float | None = self._check(
            key, lambda v: v is None or is_number(v), "a number or null", None
        )
        return value

    def whole(self, key: str, minimum: int = 0) -> int:
        """The whole number at `key`, at least `minimum`."""

        def ok(v: object) -> bool:
            return isinstance(v, int) and not isinstance(v, bool) and v >= minimum

        return int(self._check(key, ok, f"a whole number of at least {minimum}"))

    def raw(self, key: str, ok: Callable[[Any], bool], expected: str) -> Any:
        """The value at `key` when `ok` accepts it."""
        return self._check(key, ok, expected)


def read_fields(path: Path, hint: str) -> Fields:
    """Read the JSON object in `path`, or raise `ArtifactError` saying why it cannot be read."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ArtifactError(f"{path}: not found; {hint}") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ArtifactError(f"{path}: unreadable ({exc}); {hint}") from None
    return Fields(data, path, hint)
