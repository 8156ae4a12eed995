"""User-facing errors.

A :class:`FrontexError` is a mistake in what the user gave (a file, a key, a value), not a bug.
The CLI prints its message as one paragraph, without a traceback, and exits with status 2.
Messages name the file, the key or line, and say how to fix it.
"""

from __future__ import annotations


class FrontexError(Exception):
    """An error in the user's input; the message is shown as is."""


class InputFileError(FrontexError):
    """A file the user named is missing, unreadable or malformed."""

    def __init__(self, path, problem: str, fix: str | None = None, line: int | None = None):
        where = f"{path}" + (f", line {line}" if line is not None else "")
        msg = f"{where}: {problem}"
        if fix:
            msg += f" {fix}"
        super().__init__(msg)
        self.path = path
        self.line = line
