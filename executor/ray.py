"""The Ray executor (``--executor ray``): tasks on a Ray cluster, each with its
:class:`~mrtgn.executor.base.Resources` request (a training on ``cuda`` asks for one GPU). Ray is
an optional extra (``pip install -e '.[ray]'``), imported only when a Ray executor is opened.

Folders. Inputs travel through Ray's object store: ``cache=True`` inputs (a study's graph folder)
are unpacked once per node into a content-addressed folder under the node's temp dir, the others
into the task's scratch folder. Each folder of a task sits at the driver's path below that
scratch folder (a cached one as a link to the node's copy), so paths between a task's folders are
the driver's, and the relative paths a task returns and stores mean the same on the driver. The
new or changed files of a task's output folders come back with its result, byte for byte; the
driver writes each atomically, in the order the task last modified them, so a driver killed
half-way through leaves what a kill of a local run could have left. Only the driver writes the
output folders, their manifest and journal.

Errors. An ``Exception`` raised by a task is carried back and raised on the driver (an
:class:`MrtgnError` naming a file of the task's folders names the driver's file); Ray retries a
task whose worker died (``max_retries``), and a task that still cannot finish becomes an
:class:`MrtgnError`.
"""

from __future__ import annotations

import contextlib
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
from typing import Any, Callable, Sequence

from mrtgn.errors import MrtgnError
from mrtgn.executor.base import Executor, ExecutorConfig, FolderRef, OutputRef, Resources, Task, relocate_error
from mrtgn.io import atomic_write_bytes

RAY_INSTALL = "pip install -e '.[ray]'"
"""How to get the optional Ray extra (from a source checkout)."""

RAY_MAX_RETRIES = 3
"""Ray re-runs a task whose worker process died this many times before giving up on it."""

CACHE_DIR = "mrtgn-ray-cache"
"""Shared inputs (``send(cache=True)``) live in ``$TMPDIR/mrtgn-ray-cache/<content hash>/<name>/`` on each node."""

SCRATCH_PREFIX = "mrtgn-task-"
"""A task's scratch folder on its worker: ``$TMPDIR/mrtgn-task-XXXX/`` (removed when it ends)."""

CONNECT_TIMEOUT_S = 3.0
"""How long ``--address`` may take to accept a TCP connection before it counts as unreachable."""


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
    works there too), else ``local`` (a private Ray started for this command); ``auto`` -> the
    cluster ``ray start`` runs on this machine (from Ray's ``$TMPDIR/ray/ray_current_cluster``);
    anything else as given."""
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


# ----------------------------------------------------------------------------------------------
# a task's folders on its worker


@dataclass
class _RayFolder(FolderRef):
    folder: Path  # the driver's folder, as the stage named it
    at: str  # its absolute path on the driver: where it sits below the task's scratch folder
    ref: Any  # ObjectRef of [(relative path, bytes)]
    key: str | None  # content hash: unpacked once per node when set
    local: Path | None = field(default=None, compare=False)
    linked: bool = field(default=False, compare=False)

    def path(self) -> Path:
        if self.local is None:
            raise RuntimeError("input folder used outside of its task")
        if self.key is not None and not self.linked:
            # shared input: unpacked once per node, atomically (concurrent tasks may race; one
            # wins), under the driver folder's own name; the task sees it through a link
            target = Path(tempfile.gettempdir()) / CACHE_DIR / self.key / _name(self.folder)
            if not target.is_dir():
                target.parent.mkdir(parents=True, exist_ok=True)
                tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=target.parent))
                _unpack(_ray_get(self.ref), tmp)
                try:
                    os.rename(tmp, target)
                except OSError:
                    shutil.rmtree(tmp, ignore_errors=True)  # another task unpacked it first
            self.local.parent.mkdir(parents=True, exist_ok=True)
            self.local.symlink_to(target, target_is_directory=True)
            self.linked = True
        return self.local

    def bind(self, local: Path) -> None:
        self.local = local
        if self.key is None:
            local.mkdir(parents=True, exist_ok=True)
            _unpack(_ray_get(self.ref), local)


@dataclass
class _RayOutput(OutputRef):
    folder: Path  # the driver's folder, as the stage named it
    at: str  # its absolute path on the driver
    seed: Any = None  # ObjectRef of the folder's files when the task continues them
    local: Path | None = field(default=None, compare=False)
    seeded: dict[str, tuple[int, int]] = field(default_factory=dict, compare=False)

    def path(self) -> Path:
        if self.local is None:
            raise RuntimeError("output folder used outside of its task")
        return self.local

    def bind(self, local: Path) -> None:
        local.mkdir(parents=True, exist_ok=True)
        if self.seed is not None:
            _unpack(_ray_get(self.seed), local)
        self.local = local

    def snapshot(self) -> None:
        """What the folder holds before the task runs (seeded files, inputs nested in it)."""
        assert self.local is not None
        self.seeded = {rel: _stamp(self.local / rel) for rel in _files(self.local)}


def _name(folder: Path) -> str:
    """The name of the node's copy of ``folder``: the driver folder's own (it shows in logs)."""
    return folder.name or "root"


def _below(scratch: Path, at: str) -> Path:
    """Where the driver's folder ``at`` (absolute) sits in a task's scratch folder."""
    return scratch.joinpath(*Path(at).parts[1:])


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


# ----------------------------------------------------------------------------------------------
# running a task


@dataclass
class _Returned:
    value: Any
    error: Exception | None
    outputs: list[tuple[str, list[tuple[str, bytes]]]]  # (driver folder, [(relative path, bytes)])
    seconds: float


def _ray_task(fn: Callable[..., Any], args: tuple[Any, ...]) -> _Returned:
    """What runs on a Ray worker: place the task's folders at the driver's paths below a scratch
    folder, run ``fn``, and return its value or error with the new and changed files of its
    output folders."""
    t0 = time.perf_counter()
    scratch = Path(tempfile.mkdtemp(prefix=SCRATCH_PREFIX))
    try:
        refs = sorted((a for a in args if isinstance(a, (_RayFolder, _RayOutput))), key=lambda r: len(Path(r.at).parts))
        for ref in refs:
            _check_not_in_cached(ref, refs)
            ref.bind(_below(scratch, ref.at))
        outputs = [r for r in refs if isinstance(r, _RayOutput)]
        for out in outputs:
            out.snapshot()
        value: Any = None
        error: Exception | None = None
        try:
            value = fn(*args)
        except Exception as err:  # noqa: BLE001 - carried back and raised on the driver
            error = _portable(err, refs)
        files = [(str(out.folder), _collect(out)) for out in outputs]
        return _Returned(value, error, files, time.perf_counter() - t0)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)  # a cached input's link goes, not the node's copy


def _check_not_in_cached(ref: Any, refs: Sequence[Any]) -> None:
    for other in refs:
        if isinstance(other, _RayFolder) and other.key is not None and other is not ref \
                and Path(other.at) in Path(ref.at).parents:
            raise RuntimeError(f"{ref.folder} lies inside the shared input {other.folder}")


def _portable(err: Exception, refs: Sequence[Any]) -> Exception:
    """The task's error as the driver raises it: naming the driver's file, and picklable."""
    for ref in refs:
        if ref.local is not None:
            err = relocate_error(err, ref.local, ref.folder)  # type: ignore[assignment]
    try:
        pickle.dumps(err)
        return err
    except Exception:  # noqa: BLE001 - an exception that cannot travel becomes one that can
        return RuntimeError(f"{type(err).__name__}: {err}")


def _collect(ref: _RayOutput) -> list[tuple[str, bytes]]:
    """New and changed files of an output folder, in the order they were last modified."""
    assert ref.local is not None
    changed = []
    for rel in _files(ref.local):
        stamp = _stamp(ref.local / rel)
        if ref.seeded.get(rel) != stamp:
            changed.append((stamp[1], rel))
    return [(rel, (ref.local / rel).read_bytes()) for _mtime, rel in sorted(changed)]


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
        return _RayFolder(Path(folder), os.path.abspath(folder), ray.put(blobs), key if cache else None)

    def receive(self, folder: str | Path, *, keep: bool = False) -> OutputRef:
        import ray

        folder = Path(folder)
        seed = ray.put(_pack(folder, None)[0]) if keep and folder.is_dir() else None
        return _RayOutput(folder, os.path.abspath(folder), seed)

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
