"""Executors: where the independent tasks of a stage run (simulate's scenarios, build-graphs'
sources, a study's trainings and evaluations).

- :mod:`mrtgn.executor.base`: the interface (:class:`Executor`, :class:`Task`, the folder refs,
  :class:`Resources`) and :func:`open_executor`, the one place that picks an implementation from
  an :class:`ExecutorConfig` (the CLI's ``--executor local|ray [--address ADDR] [--workers W]``);
- :mod:`mrtgn.executor.local`: this process, or a process pool (the default);
- :mod:`mrtgn.executor.ray`: a Ray cluster (an optional extra; ``ray`` is imported only when a
  Ray executor is opened).

Tasks return paths relative to their folders and store relative paths in the files they write,
so no task's files are rewritten on the way back (:mod:`mrtgn.executor.base`).
"""

from mrtgn.executor.base import (EXECUTOR_KINDS, EXECUTORS, Executor, ExecutorConfig, FolderRef, OutputRef,
                                 Resources, Task, executor_class, folder_path, open_executor, relocate_error)
from mrtgn.executor.local import LocalExecutor, LocalFolder, LocalOutput
from mrtgn.executor.ray import (CACHE_DIR, RAY_INSTALL, RAY_MAX_RETRIES, RayExecutor, check_reachable, import_ray,
                                resolve_address)

__all__ = [
    "CACHE_DIR", "EXECUTOR_KINDS", "EXECUTORS", "Executor", "ExecutorConfig", "FolderRef", "LocalExecutor",
    "LocalFolder", "LocalOutput", "OutputRef", "RAY_INSTALL", "RAY_MAX_RETRIES", "RayExecutor", "Resources", "Task",
    "check_reachable", "executor_class", "folder_path", "import_ray", "open_executor", "relocate_error",
    "resolve_address",
]
