"""Checkpoint files: everything needed to resume a run exactly, or to rebuild its model.

One ``torch.save`` dict (format tag ``CHECKPOINT_FORMAT``) with the model name and resolved
configs, the model and optimiser state, every RNG state, the number of completed epochs, the best
validation figure so far and the metrics rows up to this epoch. It holds only tensors and plain
containers, so it is read back with ``torch.load(weights_only=True)`` (no pickled code runs).
Writes are atomic: a killed job leaves the previous checkpoint intact.
"""

from __future__ import annotations

import dataclasses
import pickle
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from mrtgn.errors import MrtgnError
from mrtgn.io import atomic_path
from mrtgn.model.storedconfig import stored_model_table, stored_train_table

CHECKPOINT_FORMAT = "mrtgn-checkpoint/1"


@dataclass
class Checkpoint:
    """The contents of ``checkpoints/{best,last}.pt``.

    ``epoch`` counts completed epochs (a run resumed from it starts at epoch index ``epoch``);
    ``metrics`` are the metrics.csv rows of those epochs; ``best_value`` / ``best_epoch`` track
    ``train_config["best_metric"]`` (higher is better).
    """

    model_name: str
    model_config: dict[str, Any]
    train_config: dict[str, Any]
    fingerprint: dict[str, Any]
    epoch: int
    model_state: dict[str, torch.Tensor]
    optimizer_state: dict[str, Any] | None = None
    rng_state: dict[str, Any] | None = None
    best_value: float = float("-inf")
    best_epoch: int = -1
    metrics: list[dict[str, float]] = field(default_factory=list)
    raw_model_state: dict[str, torch.Tensor] | None = None
    """The weights training continues from when ``model_state`` holds their moving average
    (``TrainConfig.ema_decay`` > 0); None otherwise (``model_state`` is then both)."""


def save_checkpoint(path: str | Path, ckpt: Checkpoint) -> None:
    """Write ``ckpt`` to ``path`` atomically."""
    payload = {"format": CHECKPOINT_FORMAT, **dataclasses.asdict(ckpt)}
    with atomic_path(path) as tmp:
        torch.save(payload, tmp)


def load_checkpoint(path: str | Path, *, model_name: str | None = None) -> Checkpoint:
    """Read a checkpoint; a missing, foreign or other-model file raises MrtgnError naming it."""
    path = Path(path)
    if not path.is_file():
        raise MrtgnError("checkpoint not found", path=path)
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except (pickle.UnpicklingError, RuntimeError, EOFError, OSError, ValueError) as err:
        raise MrtgnError(f"not a readable mrtgn checkpoint ({type(err).__name__})", path=path) from None
    if not isinstance(payload, dict) or payload.get("format") != CHECKPOINT_FORMAT:
        raise MrtgnError(f"not an mrtgn checkpoint (expected format {CHECKPOINT_FORMAT!r})", path=path, field="format")
    names = {f.name for f in dataclasses.fields(Checkpoint)}
    missing = [n for n in names if n not in payload and n not in _OPTIONAL]
    if missing:
        raise MrtgnError(f"checkpoint lacks {', '.join(sorted(missing))}", path=path)
    ckpt = Checkpoint(**{k: v for k, v in payload.items() if k in names})
    # as today's configs read them: added fields, retired ones (``storedconfig``)
    ckpt.model_config = stored_model_table(ckpt.model_config, path)
    ckpt.train_config = stored_train_table(ckpt.train_config, path)
    if model_name is not None and ckpt.model_name != model_name:
        raise MrtgnError(f"checkpoint is from model {ckpt.model_name!r}, not {model_name!r}", path=path, field="model_name")
    return ckpt


_OPTIONAL = {"optimizer_state", "rng_state", "best_value", "best_epoch", "metrics", "raw_model_state"}
