"""The project's exception tree: everything a user can cause is a `UwmarlError`."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Mapping, Sequence
from enum import StrEnum
from pathlib import Path
from typing import Any, TypeVar


class UwmarlError(Exception):
    """Root of every error a user's input or environment can cause; the CLI prints it on one line."""


class InputError(UwmarlError):
    """An input file or folder is missing, unreadable or not what it claims to be."""

    def __init__(self, path: str | Path, problem: str) -> None:
        self.path = Path(path)
        self.problem = problem
        super().__init__(f"{path}: {problem}")

    def __reduce__(self) -> tuple[Any, ...]:
        # Exception pickles as cls(*args) with args = (message,); a process pool must rebuild
        # the error from the arguments it was made with instead.
        return type(self), (self.path, self.problem)


class LogFormatError(InputError):
    """A log file cannot be decoded at all (as opposed to damage that is skipped and counted)."""

    def __init__(self, path: str | Path, problem: str, offset: int | None = None) -> None:
        self.offset = offset
        self.what = problem
        where = f" (at byte {offset})" if offset is not None else ""
        super().__init__(path, f"{problem}{where}")

    def __reduce__(self) -> tuple[Any, ...]:
        return type(self), (self.path, self.what, self.offset)


class NoDataError(InputError):
    """A log decodes but holds no position or no variable the tool can use."""


class ConfigError(UwmarlError):
    """A campaign, fleet or command-line parameter is invalid."""


class OptionError(ConfigError):
    """One option refused: `field` as the library's caller named it (`water`, `timeout_s`), the
    `value` as the raiser rendered it (`'salty'`, `0.5,2`) and the `problem`.

    It reads `water = 'salty': expected one of fresh, sea`; a front end that calls the field
    otherwise says it in its own words with `named` (the command line: `--water 'salty': …`).
    """

    def __init__(self, field: str, value: str, problem: str) -> None:
        self.field = field
        self.value = value
        self.problem = problem
        super().__init__(f"{field} = {value}: {problem}")

    def named(self, name: str) -> str:
        """The message with the field called `name`, the front end's name for it (`--water`)."""
        return f"{name} {self.value}: {self.problem}"

    def __reduce__(self) -> tuple[Any, ...]:
        return type(self), (self.field, self.value, self.problem)


class OutputError(UwmarlError):
    """An output location cannot be written without losing something the user already has."""


class ArtifactError(UwmarlError):
    """A stage's input artifact is missing or was not written by this tool."""


class MissionError(UwmarlError):
    """A mission violates the vehicle's rules or cannot be written."""


class UploadError(UwmarlError):
    """A mission upload to a vehicle failed or could not be verified."""


@contextlib.contextmanager
def reading(path: str | Path) -> Iterator[None]:
    """Turn the operating system's errors on opening or reading `path` into `InputError`s naming it."""
    try:
        yield
    except FileNotFoundError:
        raise InputError(path, "no such file") from None
    except IsADirectoryError:
        raise InputError(path, "is a folder") from None
    except UnicodeDecodeError as exc:
        raise InputError(path, f"not UTF-8 text (byte {exc.start})") from None
    except OSError as exc:
        raise InputError(path, f"cannot read ({exc.strerror or exc})") from None


def read_toml(path: Path, what: str) -> dict[str, Any]:
    """Read the TOML file `path` (a `what`, e.g. "fleet file"); any failure is an `InputError` naming it."""
    import tomllib

    try:
        with reading(path):
            text = path.read_text(encoding="utf-8")
    except InputError as exc:
        if exc.problem == "no such file":
            raise InputError(path, f"no such {what}") from None
        raise
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(path, f"not valid TOML ({exc})") from None


class Choice(StrEnum):
    """A fixed choice of an option (`CommsMode`, `PlannerName`, …): a member is its text in every
    file and message, and its repr is the text's, as a message quotes a value."""

    def __repr__(self) -> str:
        return repr(self.value)


C = TypeVar("C", bound=str)


def check_choice(field: str, value: object, allowed: Sequence[C]) -> C:
    """Return the one of `allowed` that `value` (a member or its text) equals, so typed as they are;
    refuse it for the option `field` otherwise."""
    for choice in allowed:
        if value == choice:
            return choice
    raise OptionError(field, repr(value), f"expected one of {', '.join(allowed)}")


def parse_choices(record: Any, choices: Mapping[str, Sequence[str]]) -> None:
    """Set each field of the frozen dataclass `record` named in `choices` to the member of its
    choices it names (a caller may give the text, `"surface"`); refuse any other value by field."""
    for field, allowed in choices.items():
        object.__setattr__(record, field, check_choice(field, getattr(record, field), allowed))
