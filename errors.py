"""The one project exception type.

Library code raises :class:`MrtgnError` (or a subclass) for bad input, naming the file and the
field; the CLI turns it into one line on stderr and exit code 2.
"""

from __future__ import annotations

from pathlib import Path


class MrtgnError(Exception):
    """A user-facing error: bad input file, bad field, incompatible run, ..."""

    def __init__(self, message: str, *, path: str | Path | None = None, field: str | None = None):
        self.path = None if path is None else str(path)
        self.field = field
        self.message = message
        super().__init__(self.format())

    def format(self) -> str:
        where = ""
        if self.path is not None:
            where = self.path
            if self.field is not None:
                where += f": {self.field}"
            where += ": "
        elif self.field is not None:
            where = f"{self.field}: "
        return f"{where}{self.message}"
