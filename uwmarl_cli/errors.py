"""The project's exception tree: everything a user can cause is a `UwmarlError`."""

from __future__ import annotations

from pathlib import Path
from typing import Any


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


class OutputError(UwmarlError):
    """An output location cannot be written without losing something the user already has."""


class ArtifactError(UwmarlError):
    """A stage's input artifact is missing or was not written by this tool."""


class MissionError(UwmarlError):
    """A mission violates the vehicle's rules or cannot be written."""


class UploadError(UwmarlError):
    """A mission upload to a vehicle failed or could not be verified."""
