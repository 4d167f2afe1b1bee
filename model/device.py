"""Which torch device a run trains or predicts on, checked before anything is written.

``cpu`` is the default and bit-reproducible. ``cuda`` (or ``cuda:N``) needs a CUDA build of
torch and a visible GPU; asking for it on a machine without one is a one-line
:class:`~mrtgn.errors.MrtgnError`, not a traceback from deep inside torch. Checkpoints load on
any machine (:func:`mrtgn.model.checkpoint.load_checkpoint` maps them to the CPU first).
"""

from __future__ import annotations

import contextlib
import os
from typing import Iterator

import torch

from mrtgn.errors import MrtgnError

CUBLAS_DETERMINISTIC = ":4096:8"
"""``CUBLAS_WORKSPACE_CONFIG`` that lets cuBLAS honour ``torch.use_deterministic_algorithms``."""


def resolve_device(name: str | torch.device, field: str = "device") -> torch.device:
    """``name`` as a torch device that this process can use, else MrtgnError naming ``field``."""
    try:
        device = torch.device(name)
    except (RuntimeError, TypeError):
        raise MrtgnError(f"not a torch device: {name!r}", field=field) from None
    if device.type == "cuda":
        if not torch.cuda.is_available():
            build = "a CPU-only build" if torch.version.cuda is None else f"CUDA {torch.version.cuda}"
            raise MrtgnError(f"{str(name)!r} asked for, but torch {torch.__version__} ({build}) sees no CUDA GPU "
                             f"here: use cpu, or run on a machine with one", field=field)
        if device.index is not None and device.index >= torch.cuda.device_count():
            raise MrtgnError(f"{str(name)!r} asked for, but only {torch.cuda.device_count()} GPU(s) are visible",
                             field=field)
        # before the first cuBLAS call: deterministic GEMMs (torch.use_deterministic_algorithms)
        os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", CUBLAS_DETERMINISTIC)
    return device


@contextlib.contextmanager
def torch_threads(threads: int) -> Iterator[None]:
    """torch's intra-op thread count set to ``threads`` inside the block and restored after it
    (0 leaves torch's setting alone)."""
    if not threads:
        yield
        return
    previous = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        yield
    finally:
        torch.set_num_threads(previous)
