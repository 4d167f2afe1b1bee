"""Atomic file writes, content hashes and stored paths shared by every stage.

Every output file is written to a temporary file in the same folder and moved into place with
``os.replace``, so a killed job never leaves a half-written file under the final name. A path
that a file stores is relative to the file's folder (:func:`relative_path`, read back with
:func:`resolve_stored`), so no file names the disk of the machine that wrote it.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import tempfile
from pathlib import Path
from typing import Any, Iterator


_UMASK = os.umask(0)
os.umask(_UMASK)


@contextlib.contextmanager
def atomic_path(path: str | Path, suffix: str = ".tmp") -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success move it onto ``path``, else delete it.

    ``suffix`` ends the temporary name: writers that pick a format from the file name (Pillow,
    ffmpeg) need e.g. ``".tmp.gif"``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; give the usual file mode
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def atomic_write_text(path: str | Path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: str | Path, obj: Any) -> None:
    atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=True, default=_json_default) + "\n")


def _json_default(obj: Any) -> Any:
    if hasattr(obj, "tolist"):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def spec_hash(obj: Any) -> str:
    """Stable short hash of a JSON-serialisable object (keys sorted)."""
    blob = json.dumps(obj, sort_keys=True, separators=(",", ":"), default=_json_default)
    return hashlib.sha256(blob.encode("utf-8")).hexdigest()[:16]


def file_hash(path: str | Path) -> str:
    """Short sha256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()[:16]


def relative_path(target: str | Path, root: str | Path) -> str:
    """``target`` as a file in folder ``root`` stores it: relative to ``root`` (posix), so the
    file names the same folder wherever the two lie at the same place relative to each other
    (an executor's task on another machine, a study folder moved with its data)."""
    return Path(os.path.relpath(target, root)).as_posix()


def resolve_stored(root: str | Path, stored: str | Path) -> Path:
    """A path stored by a file in folder ``root`` (:func:`relative_path`; an absolute path,
    written by an older version, stands as it is)."""
    return Path(os.path.normpath(Path(root) / stored))
