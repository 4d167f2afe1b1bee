"""The ``mrtgn`` command line: thin typer commands, one library call each.

Library errors (:class:`mrtgn.errors.MrtgnError`) become one line on stderr and exit code 2;
progress bars are drawn here with rich, fed through :class:`mrtgn.progress.Progress`.
"""

from __future__ import annotations

import functools
import sys
from pathlib import Path
from typing import Annotated, Any, Callable, Optional

import typer
from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress as RichProgress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from mrtgn import __version__
from mrtgn.errors import MrtgnError

app = typer.Typer(
    name="mrtgn",
    help="Team-level intent prediction: simulate phased air-combat missions, build temporal "
    "interaction graphs, train MR-TGN and baselines, evaluate accuracy and earliness.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
console = Console(stderr=True)


class RichBar:
    """:class:`mrtgn.progress.Progress` drawn as a rich progress bar on stderr."""

    def __init__(self, bar: RichProgress):
        self._bar = bar
        self._task: Any = None

    def start(self, total: int, description: str) -> None:
        if self._task is not None:
            self._bar.update(self._task, visible=False)
        self._task = self._bar.add_task(description, total=total, info="")

    def advance(self, n: int = 1, **info: Any) -> None:
        text = "  ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in info.items())
        self._bar.update(self._task, advance=n, info=text)

    def log(self, message: str) -> None:
        self._bar.console.print(message)


def progress_bar() -> RichProgress:
    return RichProgress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        TextColumn("{task.fields[info]}"),
        console=console,
    )


def cli_errors(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Turn project errors into one line on stderr and exit code 2."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except MrtgnError as err:
            console.print(f"[red]error:[/red] {err}", highlight=False, soft_wrap=True)
            raise typer.Exit(code=2) from None

    return wrapper


def _version(value: bool) -> None:
    if value:
        typer.echo(f"mrtgn {__version__}")
        raise typer.Exit()


@app.callback()
def main(
    version: Annotated[
        Optional[bool],
        typer.Option("--version", callback=_version, is_eager=True, help="Print the version and exit."),
    ] = None,
) -> None:
    """mrtgn: team-level intent prediction in multi-agent systems."""


# --- sim stage: simulate, plot-scenario, export-acmi ------------------------------------------

# --- dataset stage: build-graphs ---------------------------------------------------------------

# --- model stage: train --------------------------------------------------------------------------

# --- eval stage: evaluate, experiment --------------------------------------------------------------

# --- pipeline: the README's main job -------------------------------------------------------------


if __name__ == "__main__":  # pragma: no cover
    sys.exit(app())
