"""``TrainConfig``: the optimisation settings of a training run (``[train]`` in config.toml).

Kept apart from :mod:`mrtgn.model.train` so that run folders (:mod:`mrtgn.model.run`) and
experiment specs can read and validate it without importing the training loop.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import torch

from mrtgn.dataset.protocols import PROTOCOLS
from mrtgn.errors import MrtgnError
from mrtgn.model.validation import VALIDATION_METRICS

LR_SCHEDULES = ("constant", "cosine")


@dataclass(frozen=True)
class TrainConfig:
    """Optimisation settings of a run (model hyper-parameters live in ModelConfig).

    The TBPTT window is ``ModelConfig.window`` (one source of truth for the 20-sample window the
    windowed baselines also use); the loss weights are ModelConfig fields too.
    """

    epochs: int = 100
    """Passes over the training split (paper: 100)."""
    lr: float = 0.003
    """Peak Adam learning rate (paper: 0.001). The models are optimisation-limited at CPU budgets,
    and 0.003 won on validation: docs/results/levers/README.md, "What each lever bought"."""
    lr_schedule: str = "cosine"
    """``cosine`` (default) or ``constant`` (the paper's): with ``cosine`` the rate decays from
    ``lr`` to 0 along a half cosine over the ``epochs`` asked for (set once per epoch), which
    steadies the last epochs (docs/results/levers/README.md, "What each lever bought").
    Resuming with more ``epochs`` than the run was started with stretches the remaining
    schedule."""
    weight_decay: float = 0.0
    """Decoupled weight decay (AdamW; 0 = plain Adam, the paper's optimiser)."""
    tbptt_window: int = 0
    """Samples per truncated-BPTT window while training (0 = ``ModelConfig.window``, the
    paper's 20). Longer windows let gradients span more of the memory's history. Validation and
    prediction are unaffected (the models are causal; state carries across windows)."""
    ema_decay: float = 0.99
    """Exponential moving average of the weights, updated after every optimiser step with this
    decay (0 = off, the paper's; ``torch.optim.swa_utils.AveragedModel``, whose first update
    copies the weights). When on, validation, the best-epoch choice, the calibration and the
    ``model_state`` of both checkpoints (so every evaluation) use the averaged weights; the raw
    weights that training continues from are kept beside them (``Checkpoint.raw_model_state``)
    for resuming. 0.99 averages over ~100 optimiser steps.

    Why: at the default rate the raw weights swing between epochs, and the best epoch chosen on
    the small validation split was often an early, under-trained one; averaged, the validation
    curve rises every epoch. Chosen on a second validation set: docs/results/levers/README.md,
    "a moving average of the weights"."""
    calibrate_team_decoder: bool = True
    """After training, choose each team decoder's same-team threshold on the validation split
    (best pair F1; :mod:`mrtgn.model.calibration`) and keep it in ``calibration.json``, which
    ``load_run`` applies. False keeps ``ModelConfig.team_threshold``."""
    batch_size: int = 8
    """Scenarios per batch (the default dataset's 52 training scenarios x 500 samples: 7 groups x
    25 windows = 175 optimiser steps per epoch)."""
    seed: int = 0
    """Seeds parameter init, dropout and the per-epoch scenario shuffle."""
    grad_clip_norm: float = 1.0
    """Clip the global gradient norm to this (0 disables clipping)."""
    observe: str = "full"
    """Observation protocol of the training and validation windows (``full`` | ``from-phase-2``)."""
    best_metric: str = "val/ip_accuracy"
    """Validation figure (higher is better) that selects ``checkpoints/best.pt``."""
    device: str = "cpu"
    """torch device; results are bit-reproducible on CPU."""
    num_threads: int = 1
    """torch intra-op threads while training (0 keeps torch's default, one per core). The models
    run many small per-sample ops: intra-op parallelism does not pay for them, and on shared
    cores it collapses (bench/README.md, Training), so the default is 1 and parallelism comes
    from running several runs at once. Results may differ in
    the last bits between thread counts, so it is part of the resolved config."""

    def __post_init__(self) -> None:
        for name in ("epochs", "batch_size"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise MrtgnError(f"must be a positive integer, got {value!r}", field=name)
        if isinstance(self.num_threads, bool) or not isinstance(self.num_threads, int) or self.num_threads < 0:
            raise MrtgnError(f"must be an integer >= 0, got {self.num_threads!r}", field="num_threads")
        if not self.lr > 0.0:
            raise MrtgnError(f"must be > 0, got {self.lr!r}", field="lr")
        if self.lr_schedule not in LR_SCHEDULES:
            raise MrtgnError(f"unknown schedule {self.lr_schedule!r} (allowed: {', '.join(LR_SCHEDULES)})",
                             field="lr_schedule")
        if not self.weight_decay >= 0.0:
            raise MrtgnError(f"must be >= 0, got {self.weight_decay!r}", field="weight_decay")
        if not 0.0 <= self.ema_decay < 1.0:
            raise MrtgnError(f"must be in [0, 1), got {self.ema_decay!r}", field="ema_decay")
        if isinstance(self.tbptt_window, bool) or not isinstance(self.tbptt_window, int) or self.tbptt_window < 0:
            raise MrtgnError(f"must be an integer >= 0, got {self.tbptt_window!r}", field="tbptt_window")
        if not self.grad_clip_norm >= 0.0:
            raise MrtgnError(f"must be >= 0, got {self.grad_clip_norm!r}", field="grad_clip_norm")
        if self.observe not in PROTOCOLS:
            raise MrtgnError(f"unknown protocol {self.observe!r} (allowed: {', '.join(PROTOCOLS)})", field="observe")
        if self.best_metric not in VALIDATION_METRICS:
            raise MrtgnError(f"unknown metric {self.best_metric!r} (allowed: {', '.join(VALIDATION_METRICS)})", field="best_metric")
        try:
            torch.device(self.device)
        except (RuntimeError, TypeError):
            raise MrtgnError(f"not a torch device: {self.device!r}", field="device") from None

    def replace(self, **changes: Any) -> "TrainConfig":
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)
