"""Exceptions the library raises for bad input; only ``cli.py`` turns them into an exit code."""

from __future__ import annotations

from pathlib import Path


class UsdanimError(Exception):
    """Base class of every user-facing error: the message is one line naming the file and the problem."""


class InputError(UsdanimError, ValueError):
    """An input file or folder is missing or malformed.

    ``path`` names the offending file (or folder); ``str(err)`` is ``"<path>: <what is wrong>"``.
    """

    def __init__(self, path: str | Path | None, message: str) -> None:
        self.path = None if path is None else Path(path)
        message = " ".join(part.strip() for part in message.splitlines() if part.strip())  # always one line
        self.message = message
        super().__init__(message if path is None else f"{path}: {message}")

    def __reduce__(self):  # picklable across worker processes
        return (type(self), (self.path, self.message))
