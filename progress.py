"""A tiny progress protocol: library jobs report, the CLI draws (rich lives in ``cli.py``)."""

from __future__ import annotations

from typing import Any, Protocol


class Progress(Protocol):
    """What long-running library functions report to.

    ``start`` is called once per stage with the number of steps; ``advance`` after each step,
    optionally with named values to show (``loss=0.31``). ``log`` writes a line of text.
    """

    def start(self, total: int, description: str) -> None: ...

    def advance(self, n: int = 1, **info: Any) -> None: ...

    def log(self, message: str) -> None: ...


class NullProgress:
    """Reports nowhere: the default for library calls and tests."""

    def start(self, total: int, description: str) -> None:
        pass

    def advance(self, n: int = 1, **info: Any) -> None:
        pass

    def log(self, message: str) -> None:
        pass
