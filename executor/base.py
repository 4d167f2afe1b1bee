"""Executors: where the independent tasks of a stage run (simulate's scenarios, build-graphs'
sources, a study's trainings and evaluations).

Two implementations behind one interface, picked in one place, :func:`open_executor`, from an
:class:`ExecutorConfig` (the CLI's ``--executor local|ray [--address ADDR] [--workers W]``):

- ``local`` (the default): this machine. One worker runs every task in this process, one after
  another; more run them in a process pool (``spawn``: the driver may hold threads and torch).
- ``ray``: tasks on a Ray cluster (an optional extra: ``pip install -e '.[ray]'``), each with its
  :class:`Resources` request (a training on ``cuda`` asks for one GPU). ``ray`` is imported here
  only, and only when a Ray executor is opened.

Files. Tasks never assume that they see the driver's disk. A task reads and writes folders
through two handles that the stage asks the executor for:

- ``executor.send(folder, names)`` -> a :class:`FolderRef`: read-only input files;
- ``executor.receive(folder)`` -> an :class:`OutputRef`: the folder the task writes.

Inside the task ``ref.path()`` is a local folder. On the local executor both are the driver's
own folders: nothing is copied. On Ray, inputs travel through Ray's object store (``cache=True``
inputs, such as a study's graph folder, are unpacked once per node into a content-addressed
folder under the node's temp dir) and a task writes into a scratch folder on its worker whose new
or changed files come back with its result through the object store. The driver then writes them
into the real folder, each atomically, in the order the task last modified them, so a driver
killed half-way through leaves what a kill of a local run could have left. Paths in the task's
result, in its error and in its text files (``.json .toml .md .log .csv .txt``) name the
driver's folders, as if the task had run there. Only the driver writes the output folders, their
manifest and journal: resuming, atomic writes and failure records work as locally.

Task errors. An ``Exception`` raised by a task is carried back and raised by
:meth:`Task.result` on the driver, exactly as a local pool does; Ray retries a task whose worker
died (``max_retries``), and a task that still cannot finish becomes an :class:`MrtgnError`.
"""

from __future__ import annotations

import contextlib
import copy
import hashlib
import logging
import os
import pickle
import shutil
import socket
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Sequence

from mrtgn.errors import MrtgnError
from mrtgn.io import atomic_write_bytes

EXECUTOR_KINDS: tuple[str, ...] = ("local", "ray")

RAY_INSTALL = "pip install -e '.[ray]'"
"""How to get the optional Ray extra (from a source checkout)."""

TEXT_SUFFIXES = (".json", ".toml", ".md", ".log", ".csv", ".txt")
"""Output files whose worker paths are rewritten to the driver's (see the module docstring)."""

RAY_MAX_RETRIES = 3
"""Ray re-runs a task whose worker process died this many times before giving up on it."""

CACHE_DIR = "mrtgn-ray-cache"
"""Shared inputs (``send(cache=True)``) live in ``$TMPDIR/mrtgn-ray-cache/<content hash>/<name>/`` on each node."""

CONNECT_TIMEOUT_S = 3.0
"""How long ``--address`` may take to accept a TCP connection before it counts as unreachable."""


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
    ``address``: Ray only, ``HOST:PORT`` of a cluster's head (:func:`resolve_address`: ``None``
    starts a private Ray on this machine for the command unless ``$RAY_ADDRESS`` names one;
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


@contextlib.contextmanager
def open_executor(config: "ExecutorConfig | Executor | None" = None) -> Iterator[Executor]:
    """The one place that picks an executor: ``config.kind`` -> its class, opened (a Ray
    connection, checked) and closed on exit. An executor that is already open is used as it is
    and left open (a study hands its own to its stages)."""
    if isinstance(config, Executor):
        yield config
        return
    config = config or ExecutorConfig()
    executor = EXECUTORS[config.kind](config)
    try:
        yield executor
    finally:
        executor.close()


# ----------------------------------------------------------------------------------------------
# local: this process, or a process pool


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


# ----------------------------------------------------------------------------------------------
# Ray


def import_ray() -> Any:
    """``import ray``, or an MrtgnError saying how to install it."""
    try:
        import ray
    except ImportError:
        raise MrtgnError(f"Ray is not installed: install the optional extra with `{RAY_INSTALL}`",
                         field="--executor") from None
    return ray


def resolve_address(address: str | None) -> str:
    """What ``--address`` means: none -> ``$RAY_ADDRESS`` if set (itself resolved, so ``auto``
    works there too), else ``local`` (a private Ray
    started for this command); ``auto`` -> the cluster ``ray start`` runs on this machine (from
    Ray's ``$TMPDIR/ray/ray_current_cluster``); anything else as given."""
    if address is None:
        address = os.environ.get("RAY_ADDRESS") or "local"
    if address == "auto":
        # where `ray start` records it (Ray's own rule for its temp dir)
        base = os.environ.get("RAY_TMPDIR") or os.environ.get("TMPDIR") or "/tmp"
        current = Path(base) / "ray" / "ray_current_cluster"
        try:
            return current.read_text().strip().splitlines()[0]
        except (OSError, IndexError):
            raise MrtgnError("no Ray cluster started on this machine (`ray start --head` starts one)",
                             field="--address") from None
    return address


def check_reachable(address: str, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """Fail fast on an address nothing answers at (``ray.init`` may otherwise retry for ever)."""
    if address == "local":
        return
    target = address.split("://", 1)[-1].rstrip("/")
    host, sep, port = target.rpartition(":")
    if not sep or not port.isdigit() or not host:
        raise MrtgnError(f"expected HOST:PORT (e.g. 10.0.0.5:6379, what `ray start --head` prints), got {address!r}",
                         field="--address")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s):
            pass
    except OSError as err:
        reason = err.strerror or type(err).__name__
        raise MrtgnError(f"no Ray cluster answers at {address} ({reason}): start one with `ray start --head` "
                         f"or fix the address", field="--address") from None


def _first_line(err: BaseException) -> str:
    text = str(err).strip()
    return text.splitlines()[0] if text else type(err).__name__


@dataclass
class _RayFolder(FolderRef):
    folder: Path
    ref: Any  # ObjectRef of [(relative path, bytes)]
    key: str | None  # content hash: unpacked once per node when set
    local: Path | None = field(default=None, compare=False)

    def path(self) -> Path:
        if self.local is not None:
            return self.local
        if self.key is None:
            raise RuntimeError("input folder used outside of its task")
        # shared input: unpacked once per node, atomically (concurrent tasks may race; one wins),
        # under the driver folder's own name (it shows in logs and reports)
        target = Path(tempfile.gettempdir()) / CACHE_DIR / self.key / _name(self.folder)
        if not target.is_dir():
            target.parent.mkdir(parents=True, exist_ok=True)
            tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=target.parent))
            _unpack(_ray_get(self.ref), tmp)
            try:
                os.rename(tmp, target)
            except OSError:
                shutil.rmtree(tmp, ignore_errors=True)  # another task unpacked it first
        self.local = target
        return target

    def bind(self, scratch: Path) -> None:
        if self.key is None:
            scratch.mkdir(parents=True, exist_ok=True)
            _unpack(_ray_get(self.ref), scratch)
            self.local = scratch


@dataclass
class _RayOutput(OutputRef):
    folder: Path
    seed: Any = None  # ObjectRef of the folder's files when the task continues them
    local: Path | None = field(default=None, compare=False)
    seeded: dict[str, tuple[int, int]] = field(default_factory=dict, compare=False)

    def path(self) -> Path:
        if self.local is None:
            raise RuntimeError("output folder used outside of its task")
        return self.local

    def bind(self, scratch: Path) -> None:
        scratch.mkdir(parents=True, exist_ok=True)
        if self.seed is not None:
            _unpack(_ray_get(self.seed), scratch)
            self.seeded = {rel: _stamp(scratch / rel) for rel in _files(scratch)}
        self.local = scratch


def _name(folder: Path) -> str:
    """The name a task's copy of ``folder`` gets: the driver folder's own (it shows in reports)."""
    return folder.name or "root"


def _stamp(path: Path) -> tuple[int, int]:
    st = path.stat()
    return st.st_size, st.st_mtime_ns


def _files(root: Path) -> list[str]:
    """Every regular file under ``root`` (relative posix paths), atomic-write leftovers excluded."""
    out = []
    for p in sorted(root.rglob("*")):
        if p.is_file() and not (p.name.startswith(".") and p.name.endswith(".tmp")):
            out.append(p.relative_to(root).as_posix())
    return out


def _pack(root: Path, names: Sequence[str] | None) -> tuple[list[tuple[str, bytes]], str]:
    names = _files(root) if names is None else [Path(n).as_posix() for n in names]
    blobs, h = [], hashlib.sha256()
    for rel in names:
        data = (root / rel).read_bytes()
        blobs.append((rel, data))
        h.update(rel.encode() + b"\0" + len(data).to_bytes(8, "little"))
        h.update(data)
    return blobs, h.hexdigest()[:20]


def _unpack(blobs: list[tuple[str, bytes]], root: Path) -> None:
    for rel, data in blobs:
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)


def _ray_get(ref: Any) -> Any:
    import ray

    return ray.get(ref)


class _PathMap:
    """Worker folders -> the driver's folders they stand for, longest first."""

    def __init__(self, pairs: list[tuple[str, str]]):
        self.pairs = sorted(((a, b) for a, b in pairs if a != b), key=lambda p: -len(p[0]))

    def text(self, s: str) -> str:
        for local, driver in self.pairs:
            s = s.replace(local, driver)
        return s

    def value(self, obj: Any) -> Any:
        if not self.pairs:
            return obj
        if isinstance(obj, str):
            return self.text(obj)
        if isinstance(obj, dict):
            return {self.value(k): self.value(v) for k, v in obj.items()}
        if isinstance(obj, (list, tuple)) and type(obj) in (list, tuple):
            return type(obj)(self.value(v) for v in obj)
        return obj

    def error(self, err: Exception) -> Exception:
        out = copy.copy(err)
        out.args = tuple(self.value(a) for a in err.args)
        for name in ("path", "message"):
            if isinstance(getattr(err, name, None), str):
                setattr(out, name, self.text(getattr(err, name)))
        try:
            pickle.dumps(out)
            return out
        except Exception:  # noqa: BLE001 - an exception that cannot travel becomes one that can
            return RuntimeError(f"{type(err).__name__}: {self.text(str(err))}")


@dataclass
class _Returned:
    value: Any
    error: Exception | None
    outputs: list[tuple[str, list[tuple[str, bytes]]]]  # (driver folder, [(relative path, bytes)])
    seconds: float


def _ray_task(fn: Callable[..., Any], args: tuple[Any, ...]) -> _Returned:
    """What runs on a Ray worker: bind the task's folders to a scratch folder, run ``fn``, and
    return its value or error with the new and changed files of its output folders."""
    t0 = time.perf_counter()
    scratch = Path(tempfile.mkdtemp(prefix="mrtgn-task-"))
    try:
        refs = [a for a in args if isinstance(a, (_RayFolder, _RayOutput))]
        for i, ref in enumerate(refs):
            ref.bind(scratch / f"arg{i}" / _name(ref.folder))
        value: Any = None
        error: Exception | None = None
        try:
            value = fn(*args)
        except Exception as err:  # noqa: BLE001 - carried back and raised on the driver
            error = err
        paths = _PathMap([(str(r.local), str(r.folder)) for r in refs if r.local is not None])
        outputs = []
        for ref in refs:
            if isinstance(ref, _RayOutput) and ref.local is not None:
                outputs.append((str(ref.folder), _collect(ref, paths)))
        return _Returned(paths.value(value), paths.error(error) if error is not None else None, outputs,
                         time.perf_counter() - t0)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def _collect(ref: _RayOutput, paths: _PathMap) -> list[tuple[str, bytes]]:
    """New and changed files of an output folder, in the order they were last modified."""
    assert ref.local is not None
    changed = []
    for rel in _files(ref.local):
        stamp = _stamp(ref.local / rel)
        if ref.seeded.get(rel) != stamp:
            changed.append((stamp[1], rel))
    out = []
    for _mtime, rel in sorted(changed):
        data = (ref.local / rel).read_bytes()
        if rel.endswith(TEXT_SUFFIXES) and paths.pairs:
            data = paths.text(data.decode("utf-8")).encode("utf-8")
        out.append((rel, data))
    return out


@dataclass(eq=False)
class _RayTask(Task):
    ref: Any  # ObjectRef of a _Returned
    what: str

    def done(self) -> bool:
        import ray

        ready, _ = ray.wait([self.ref], timeout=0)
        return bool(ready)

    def result(self) -> Any:
        import ray

        try:
            returned: _Returned = ray.get(self.ref)
        except ray.exceptions.RayError as err:
            raise MrtgnError(f"Ray could not run {self.what} ({_first_line(err)})") from None
        for folder, files in returned.outputs:
            for rel, data in files:
                atomic_write_bytes(Path(folder) / rel, data)
        if returned.error is not None:
            raise returned.error
        return returned.value


class RayExecutor(Executor):
    """Tasks on a Ray cluster (see the module docstring for files, errors and retries)."""

    kind = "ray"

    def __init__(self, config: ExecutorConfig):
        ray = import_ray()
        self._owns = False
        address = resolve_address(config.address)
        check_reachable(address)  # even when this process is already connected: a bad address is an error
        if not ray.is_initialized():
            try:
                ray.init(address=address, include_dashboard=False, log_to_driver=False,
                         logging_level=logging.WARNING, configure_logging=True)
            except (ConnectionError, RuntimeError, ValueError, TimeoutError) as err:
                raise MrtgnError(f"cannot connect to a Ray cluster at {address} ({_first_line(err)})",
                                 field="--address") from None
            self._owns = True
        cpus = int(ray.cluster_resources().get("CPU", 1))
        self.slots = config.workers or max(1, cpus)
        self._remote = ray.remote(max_retries=RAY_MAX_RETRIES)(_ray_task)

    def send(self, folder: str | Path, names: Sequence[str] | None = None, *, cache: bool = False) -> FolderRef:
        import ray

        blobs, key = _pack(Path(folder), names)
        return _RayFolder(Path(folder), ray.put(blobs), key if cache else None)

    def receive(self, folder: str | Path, *, keep: bool = False) -> OutputRef:
        import ray

        folder = Path(folder)
        seed = ray.put(_pack(folder, None)[0]) if keep and folder.is_dir() else None
        return _RayOutput(folder, seed)

    def submit(self, fn: Callable[..., Any], *args: Any, resources: Resources = Resources()) -> Task:
        ref = self._remote.options(num_cpus=resources.cpus, num_gpus=resources.gpus).remote(fn, args)
        return _RayTask(ref, f"{getattr(fn, '__qualname__', fn)}")

    def wait(self, tasks: Sequence[Task]) -> list[Task]:
        import ray

        by_ref = {t.ref: t for t in tasks}  # type: ignore[attr-defined]
        ready, _ = ray.wait(list(by_ref), num_returns=1)
        more, _ = ray.wait([r for r in by_ref if r not in ready], num_returns=len(by_ref) - len(ready), timeout=0) \
            if len(by_ref) > len(ready) else ([], [])
        return [by_ref[r] for r in [*ready, *more]]

    def cancel(self, tasks: Sequence[Task]) -> None:
        import ray

        for t in tasks:
            with contextlib.suppress(Exception):
                ray.cancel(t.ref)  # type: ignore[attr-defined]

    def threads(self, resources: Resources) -> int | None:
        return max(1, int(resources.cpus))

    def close(self) -> None:
        if self._owns:
            import ray

            ray.shutdown()
            self._owns = False


EXECUTORS: dict[str, Callable[[ExecutorConfig], Executor]] = {"local": LocalExecutor, "ray": RayExecutor}
"""``--executor`` name -> executor class (the only table of executors)."""
