"""Typed reading of JSON artifacts a person may have edited: a missing or mistyped key is an
`ArtifactError` that names the file, the key and what was expected, never a traceback."""

from __future__ import annotations

import dataclasses
import json
import math
import types
import typing
from collections.abc import Callable
from functools import cache
from pathlib import Path
from typing import Any, TypeVar, Union

from uwmarl_cli.errors import ArtifactError

_MISSING: Any = object()
R = TypeVar("R")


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


def decode_record(kind: type[R], data: object, source: Path | str, hint: str) -> R:
    """Build the record `kind` (a dataclass) from JSON `data` read from `source`, checking every key.

    A missing or mistyped key is an `ArtifactError` naming `source`, the key path and what was
    expected, then `hint`; a key the file lacks takes the field's default when it has one
    (files written before a field existed).
    """
    return typing.cast(R, _decode(kind, data, Fields({"": data}, source, hint), ""))


#: Field metadata of a record's optional key: absent from the JSON when the value is None.
OMIT_NONE = {"omit_none": True}


def encode_record(value: Any) -> Any:
    """A record (a dataclass, with tuples, dicts and plain values inside) as JSON-ready values."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {
            f.name: encode_record(v)
            for f in dataclasses.fields(value)
            if (v := getattr(value, f.name)) is not None or not f.metadata.get("omit_none")
        }
    if isinstance(value, tuple | list):
        return [encode_record(v) for v in value]
    if isinstance(value, dict):
        return {k: encode_record(v) for k, v in value.items()}
    return value


@cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _decode(kind: Any, value: Any, fields: Fields, where: str) -> Any:
    """Check `value` against the type `kind` and build it; `where` is the key path for errors."""
    origin, args = typing.get_origin(kind), typing.get_args(kind)
    if origin in (Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        return _decode(next(a for a in args if a is not type(None)), value, fields, where)
    if dataclasses.is_dataclass(kind):
        if not isinstance(value, dict):
            raise fields.error(where or "the top level", value, "an object")
        out = {}
        hints = _hints(typing.cast(type, kind))
        for field in dataclasses.fields(kind):
            hint = hints[field.name]
            if field.name not in value:
                if field.default is not dataclasses.MISSING or field.default_factory is not dataclasses.MISSING:
                    # A key newer than the file: the field's default.
                    continue
                raise fields.error(f"{where}.{field.name}".lstrip("."), _MISSING, _expected(hint))
            out[field.name] = _decode(hint, value[field.name], fields, f"{where}.{field.name}".lstrip("."))
        return typing.cast(Any, kind)(**out)
    if origin is tuple:
        if not isinstance(value, list) or (args[-1] is not Ellipsis and len(value) != len(args)):
            raise fields.error(where, value, _expected(kind))
        each = [args[0]] * len(value) if args[-1] is Ellipsis else list(args)
        return tuple(
            _decode(a, v, fields, f"{where}[{i}]") for i, (a, v) in enumerate(zip(each, value, strict=True))
        )
    if origin is list:
        if not isinstance(value, list):
            raise fields.error(where, value, "a list")
        return [_decode(args[0], v, fields, f"{where}[{i}]") for i, v in enumerate(value)]
    if origin is dict:
        if not isinstance(value, dict):
            raise fields.error(where, value, "an object")
        return {k: _decode(args[1], v, fields, f"{where}.{k}") for k, v in value.items()}
    if kind is Any:
        return value
    ok = {
        bool: lambda v: isinstance(v, bool),
        int: lambda v: isinstance(v, int) and not isinstance(v, bool),
        float: is_number,
        str: lambda v: isinstance(v, str),
    }[kind]
    if not ok(value):
        raise fields.error(where, value, _expected(kind))
    return float(value) if kind is float else value


def _expected(kind: Any) -> str:
    names = {bool: "true or false", int: "a whole number", float: "a number", str: "a string"}
    if kind in names:
        return names[kind]
    origin = typing.get_origin(kind)
    if origin is tuple:
        args = typing.get_args(kind)
        return "a list" if args[-1] is Ellipsis else f"a list of {len(args)} values"
    if origin in (Union, types.UnionType):
        return " or ".join(_expected(a) if a is not type(None) else "null" for a in typing.get_args(kind))
    return "an object"
