"""The local executor (``--executor local``, the default): this machine. One worker runs every
task in this process, one after another; more run them in a ``spawn`` process pool (the driver
may hold threads and torch). Tasks see the driver's own folders: nothing is copied."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Sequence

from mrtgn.executor.base import Executor, ExecutorConfig, FolderRef, OutputRef, Resources, Task


@dataclass
class LocalFolder(FolderRef):
    folder: Path

    def path(self) -> Path:
        return self.folder


@dataclass
class LocalOutput(OutputRef):
    folder: Path

    def path(self) -> Path:
        self.folder.mkdir(parents=True, exist_ok=True)
        return self.folder


@dataclass(eq=False)
class _DoneTask(Task):
    """A task run in this process when it was submitted."""

    value: Any = None
    error: BaseException | None = None

    def done(self) -> bool:
        return True

    def result(self) -> Any:
        if self.error is not None:
            raise self.error
        return self.value


@dataclass(eq=False)
class _PoolTask(Task):
    future: Any  # concurrent.futures.Future

    def done(self) -> bool:
        return self.future.done()

    def result(self) -> Any:
        return self.future.result()


class LocalExecutor(Executor):
    """This machine: ``workers`` = 1 runs each task in this process when it is submitted; more
    run them in a ``spawn`` process pool of that size, started on the first submission."""

    kind = "local"

    def __init__(self, config: ExecutorConfig = ExecutorConfig()):
        self.slots = config.workers or 1
        self.in_process = self.slots == 1
        self._pool: Any = None
        self._pool_size = self.slots

    def send(self, folder: str | Path, names: Sequence[str] | None = None, *, cache: bool = False) -> FolderRef:
        return LocalFolder(Path(folder))

    def receive(self, folder: str | Path, *, keep: bool = False) -> OutputRef:
        return LocalOutput(Path(folder))

    def submit(self, fn: Callable[..., Any], *args: Any, resources: Resources = Resources()) -> Task:
        if self.in_process:
            try:
                return _DoneTask(value=fn(*args))
            except Exception as err:  # noqa: BLE001 - raised again by result(), like a pool's future
                return _DoneTask(error=err)
        if self._pool is None:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor

            self._pool = ProcessPoolExecutor(max_workers=self._pool_size, mp_context=multiprocessing.get_context("spawn"))
        return _PoolTask(self._pool.submit(fn, *args))

    def wait(self, tasks: Sequence[Task]) -> list[Task]:
        if self.in_process or all(t.done() for t in tasks):
            return [t for t in tasks if t.done()]
        import concurrent.futures

        futures = {t.future: t for t in tasks}  # type: ignore[attr-defined]
        done, _ = concurrent.futures.wait(futures, return_when=concurrent.futures.FIRST_COMPLETED)
        return [futures[f] for f in done]

    def cancel(self, tasks: Sequence[Task]) -> None:
        for t in tasks:
            if isinstance(t, _PoolTask):
                t.future.cancel()

    def threads(self, resources: Resources) -> int | None:
        # share the cores between the workers: torch's default (a thread per core in every
        # process) oversubscribes them and makes each job many times slower
        return None if self.in_process else max(1, (os.cpu_count() or 1) // self.slots)

    def sized(self, workers: int) -> "Executor | ExecutorConfig":
        return ExecutorConfig("local", workers=workers)

    def map_unordered(self, fn: Callable[..., Any], args: Iterable[tuple[Any, ...]], *,
                      resources: Resources = Resources(), count: int | None = None) -> Iterator[Any]:
        if count is not None and count <= 1 and not self.in_process and self._pool is None:
            # a single task is not worth starting a pool for
            yield from LocalExecutor().map_unordered(fn, args, resources=resources, count=count)
            return
        if count is not None and self._pool is None:
            self._pool_size = max(1, min(self.slots, count))
        yield from super().map_unordered(fn, args, resources=resources, count=count)

    def close(self) -> None:
        if self._pool is not None:
            # on an interrupt, queued tasks do not start; running ones finish their atomic writes
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
