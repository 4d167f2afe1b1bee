"""The executor interface: what a stage asks of wherever its independent tasks run, and
:func:`open_executor`, the one place that picks an implementation from an :class:`ExecutorConfig`
(the CLI's ``--executor local|ray [--address ADDR] [--workers W]``).

Implementations: :mod:`mrtgn.executor.local` (this process or a process pool) and
:mod:`mrtgn.executor.ray` (a Ray cluster, an optional extra).

Files. Tasks never assume that they see the driver's disk. A task reads and writes folders
through two handles that the stage asks the executor for:

- ``executor.send(folder, names)`` -> a :class:`FolderRef`: read-only input files;
- ``executor.receive(folder)`` -> an :class:`OutputRef`: the folder the task writes.

Inside the task ``ref.path()`` is a local folder. A task's folders lie relative to each other as
the driver's do (on Ray they sit at the driver's paths below the task's scratch folder), so a
path from one to another is the same on every machine. A task therefore returns its outputs as
paths relative to its output folder, and the files it writes store the paths they name relative
to their own folder (:func:`mrtgn.io.relative_path`): nothing of a worker's disk reaches the
driver, and nobody rewrites a task's files.

Task errors. An ``Exception`` raised by a task is raised by :meth:`Task.result` on the driver;
an :class:`MrtgnError` naming a file of one of the task's folders names the driver's file
(:func:`relocate_error`).
"""

from __future__ import annotations

import contextlib
import importlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Sequence

from mrtgn.errors import MrtgnError

EXECUTORS: dict[str, str] = {"local": "mrtgn.executor.local:LocalExecutor", "ray": "mrtgn.executor.ray:RayExecutor"}
"""``--executor`` name -> its class (the only table of executors; imported when opened)."""

EXECUTOR_KINDS: tuple[str, ...] = tuple(EXECUTORS)


@dataclass(frozen=True)
class Resources:
    """What one task asks the executor for (the local executor schedules by worker count only)."""

    cpus: float = 1.0
    gpus: float = 0.0


@dataclass(frozen=True)
class ExecutorConfig:
    """``--executor``, ``--address`` and ``--workers``.

    ``workers``: local, the processes (``None`` = 1, in this process); Ray, the most tasks in
    flight at once (``None`` = the cluster's CPU count; Ray queues by each task's resources).
    ``address``: Ray only, ``HOST:PORT`` of a cluster's head (:func:`mrtgn.executor.ray.resolve_address`:
    ``None`` starts a private Ray on this machine for the command unless ``$RAY_ADDRESS`` names one;
    ``auto`` is the cluster ``ray start`` runs on this machine).
    """

    kind: str = "local"
    address: str | None = None
    workers: int | None = None

    def __post_init__(self) -> None:
        if self.kind not in EXECUTOR_KINDS:
            raise MrtgnError(f"unknown executor {self.kind!r} (known: {', '.join(EXECUTOR_KINDS)})", field="--executor")
        w = self.workers
        if w is not None and (isinstance(w, bool) or not isinstance(w, int) or w < 1):
            raise MrtgnError(f"must be >= 1, got {w!r}", field="--workers")
        if self.address is not None and self.kind != "ray":
            raise MrtgnError("only applies with --executor ray", field="--address")


# ----------------------------------------------------------------------------------------------
# folders seen by tasks


class FolderRef:
    """Read-only input files of a task; ``path()`` (inside the task) is a local folder holding them."""

    folder: Path  # the driver's folder

    def path(self) -> Path:
        raise NotImplementedError


class OutputRef:
    """The folder a task writes; ``path()`` (inside the task) is where to write."""

    folder: Path  # the driver's folder

    def path(self) -> Path:
        raise NotImplementedError


def folder_path(ref: FolderRef | OutputRef | str | Path) -> Path:
    """The local folder behind a ref, or a plain path as it is (tasks accept both)."""
    return ref.path() if isinstance(ref, (FolderRef, OutputRef)) else Path(ref)


def relocate_error(err: BaseException, local: str | Path, driver: str | Path) -> BaseException:
    """``err`` naming the driver's file where it names one under ``local`` (a task's copy of the
    driver's folder ``driver``): an :class:`MrtgnError`'s ``path``, mapped by path, not by text.
    Any other error is returned as it is."""
    if not isinstance(err, MrtgnError) or err.path is None:
        return err
    try:
        rel = Path(err.path).relative_to(local)
    except ValueError:
        return err
    moved = type(err).__new__(type(err))
    moved.__dict__.update(err.__dict__)
    moved.path = str(Path(driver) / rel) if rel.parts else str(driver)
    moved.args = (moved.format(),)
    return moved


# ----------------------------------------------------------------------------------------------
# the interface


class Task:
    """A submitted task. ``result()`` waits for it, finishes it on the driver (its output files
    written) and returns its value, or raises its error."""

    def done(self) -> bool:
        raise NotImplementedError

    def result(self) -> Any:
        raise NotImplementedError


class Executor:
    """Runs tasks: ``submit`` / ``wait`` for a scheduler with dependencies (a study), or
    ``map_unordered`` for a batch of independent tasks (scenarios, graph files)."""

    kind: str = ""
    slots: int = 1
    """Tasks run at once."""
    in_process: bool = False
    """Tasks run in this process, one at a time, when submitted (progress may be handed to them)."""

    def send(self, folder: str | Path, names: Sequence[str] | None = None, *, cache: bool = False) -> FolderRef:
        """Input files for tasks: ``names`` (paths relative to ``folder``; None = every file under
        it). ``cache``: many tasks read them (sent once per node and kept there)."""
        raise NotImplementedError

    def receive(self, folder: str | Path, *, keep: bool = False) -> OutputRef:
        """An output folder for one task. ``keep``: the task continues the files already in it."""
        raise NotImplementedError

    def submit(self, fn: Callable[..., Any], *args: Any, resources: Resources = Resources()) -> Task:
        raise NotImplementedError

    def wait(self, tasks: Sequence[Task]) -> list[Task]:
        """Block until at least one of ``tasks`` is done; return the done ones."""
        raise NotImplementedError

    def cancel(self, tasks: Sequence[Task]) -> None:
        """Drop tasks that have not started; running ones are left to finish or die."""

    def threads(self, resources: Resources) -> int | None:
        """torch threads a task should use (None: leave the process's setting alone)."""
        return None

    def sized(self, workers: int) -> "Executor | ExecutorConfig":
        """The executor for a sub-stage whose own setting is ``workers`` local processes (a study's
        simulation): a config to open for the local executor, this executor itself for Ray."""
        return self

    def close(self) -> None:
        pass

    def __enter__(self) -> "Executor":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def map_unordered(self, fn: Callable[..., Any], args: Iterable[tuple[Any, ...]], *,
                      resources: Resources = Resources(), count: int | None = None) -> Iterator[Any]:
        """``fn(*a)`` for each ``a`` of ``args``, results in the order tasks finish. ``args`` is
        consumed lazily (at most ``2 * slots`` tasks submitted ahead), so inputs are sent only
        when their task is about to run. On an error or an interrupt, the tasks not yet started
        are dropped and the error propagates."""
        window = 1 if self.in_process else 2 * self.slots
        pending = iter(args)
        running: list[Task] = []
        exhausted = False
        try:
            while True:
                while not exhausted and len(running) < window:
                    try:
                        item = next(pending)
                    except StopIteration:
                        exhausted = True
                        break
                    running.append(self.submit(fn, *item, resources=resources))
                if not running:
                    return
                for task in self.wait(running):
                    running.remove(task)
                    yield task.result()
        finally:
            if running:
                self.cancel(running)


def executor_class(kind: str) -> Callable[[ExecutorConfig], Executor]:
    """The class :data:`EXECUTORS` names for ``kind`` (its module imported now)."""
    module, name = EXECUTORS[kind].split(":")
    return getattr(importlib.import_module(module), name)


@contextlib.contextmanager
def open_executor(config: "ExecutorConfig | Executor | None" = None) -> Iterator[Executor]:
    """The one place that picks an executor: ``config.kind`` -> its class, opened (a Ray
    connection, checked) and closed on exit. An executor that is already open is used as it is
    and left open (a study hands its own to its stages)."""
    if isinstance(config, Executor):
        yield config
        return
    config = config or ExecutorConfig()
    executor = executor_class(config.kind)(config)
    try:
        yield executor
    finally:
        executor.close()
