"""Training runs: :func:`train`, the epoch loop behind ``mrtgn train`` (the settings are
:class:`~mrtgn.model.trainconfig.TrainConfig`).

The run's inputs are :class:`~mrtgn.model.trainingdata.TrainingData`: its input pipeline fitted
on the training split and every train/val scenario's inputs computed once. Per epoch a
:class:`~mrtgn.dataset.loader.WindowLoader` over the training split groups ``batch_size``
scenarios (padded + masked) and walks them window by window (``ModelConfig.window`` samples,
paper 20); model state is reset at each group's first window and carried *detached* across the
others (TBPTT, :mod:`mrtgn.model.windows`). Adam or AdamW, gradient-norm clipping. After each
epoch the validation split is scored (:mod:`mrtgn.model.validation`), the ``last`` checkpoint
is written (and ``best`` when ``best_metric`` improved), then metrics.csv and train.log. With
``ema_decay`` > 0 the validation and the checkpoints' weights are the moving average of the
trained ones (:func:`make_weight_average`).

Reproducibility: one :func:`~mrtgn.model.seeding.seed_everything` call; epoch ``e`` shuffles with
``default_rng([seed, e])`` (the loader's rule); the checkpoint holds every RNG state, so ``resume=True``
continues a killed run to the same weights as an uninterrupted one.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import torch
from torch.optim.swa_utils import AveragedModel, get_ema_multi_avg_fn

from mrtgn.dataset.loader import WindowLoader
from mrtgn.errors import MrtgnError
from mrtgn.io import atomic_write_json, file_hash, relative_path
from mrtgn.model.calibration import calibrate_team_decoder
from mrtgn.model.checkpoint import Checkpoint, load_checkpoint, save_checkpoint
from mrtgn.model.config import ModelConfig
from mrtgn.model.device import resolve_device, torch_threads
from mrtgn.model.registry import build_model
from mrtgn.model.runfolder import RunPaths, append_log, prepare_run_folder, record_config, write_metrics_csv
from mrtgn.model.seeding import restore_rng_state, rng_state, seed_everything
from mrtgn.model.validation import metric_name, validate
from mrtgn.model.trainconfig import TrainConfig
from mrtgn.model.trainingdata import load_training_data
from mrtgn.model.windows import carried_windows
from mrtgn.progress import NullProgress, Progress

@dataclass(frozen=True)
class TrainResult:
    """What a finished :func:`train` call leaves behind."""

    run_dir: Path
    epochs_run: int
    """Epochs run by this call (0 when a resumed run was already complete)."""
    best_epoch: int
    """1-based epoch of ``checkpoints/best.pt``."""
    best_value: float
    """``best_metric`` at ``best_epoch``."""
    best_metric: str
    metrics: list[dict[str, float]]
    """Every epoch's metrics row (also in metrics.csv)."""


def train(
    graph_dir: str | Path,
    out_dir: str | Path,
    *,
    model_name: str,
    model_config: ModelConfig = ModelConfig(),
    train_config: TrainConfig = TrainConfig(),
    resume: bool = False,
    progress: Progress = NullProgress(),
) -> TrainResult:
    """Train ``model_name`` on the graph folder ``graph_dir`` into the run folder ``out_dir``.

    A new run needs an absent or empty ``out_dir``. ``resume=True`` needs the run folder of the
    same model and configuration (``epochs`` may be raised) and continues from
    ``checkpoints/last.pt`` (or from scratch when the run was killed in its first epoch).
    """
    with torch_threads(train_config.num_threads):
        return _train(graph_dir, out_dir, model_name, model_config, train_config, resume, progress)


def _train(graph_dir: str | Path, out_dir: str | Path, model_name: str, model_config: ModelConfig,
           train_config: TrainConfig, resume: bool, progress: Progress) -> TrainResult:
    paths = RunPaths(Path(out_dir))
    device = resolve_device(train_config.device, field="train.device")  # before anything is read or written
    data = load_training_data(graph_dir, train_config.observe, model_config.input_features)
    seed_everything(train_config.seed)
    model = build_model(model_name, model_config).to(device)
    model_config = model.config  # resolved: the registry forces switches a baseline lacks
    if train_config.best_metric == "val/ta_accuracy" and not model_config.use_team_head:
        raise MrtgnError(f"model {model_name!r} has no team head: select the best epoch by val/ip_accuracy",
                         field="train.best_metric")
    optimizer = make_optimizer(model, train_config)
    prepare_run_folder(paths, model_name=model_name, model_config=model_config,
                       train_config=train_config, data=data, resume=resume)

    ckpt = Checkpoint(model_name=model_name, model_config=model_config.to_dict(),
                      train_config=train_config.to_dict(), fingerprint=data.fingerprint,
                      epoch=0, model_state={})
    if resume and paths.last.is_file():
        ckpt = load_checkpoint(paths.last, model_name=model_name)
        _check_resumable(paths.last, ckpt, model_config, train_config, data.fingerprint)
        if ckpt.epoch > train_config.epochs:
            raise MrtgnError(f"run already trained {ckpt.epoch} epochs, more than the {train_config.epochs} asked for",
                             path=paths.last, field="epoch")
        model.load_state_dict(ckpt.raw_model_state if ckpt.raw_model_state is not None else ckpt.model_state)
        optimizer.load_state_dict(ckpt.optimizer_state)
        restore_rng_state(ckpt.rng_state)
        ckpt.train_config = train_config.to_dict()
        progress.log(f"resuming {paths.root} after epoch {ckpt.epoch}")
        append_log(paths.log, f"resume after epoch {ckpt.epoch}")
    if resume:
        record_config(paths, model_config, train_config)

    average = make_weight_average(model, train_config, ckpt)
    scored = average.module if average is not None else model  # the weights validation and checkpoints see
    loader = WindowLoader(data.train_inputs, data.pipeline, window=train_config.tbptt_window or model_config.window,
                          batch_size=train_config.batch_size, observe=train_config.observe,
                          shuffle=True, seed=train_config.seed)
    start_epoch = ckpt.epoch
    if start_epoch == 0:
        graphs = relative_path(data.dataset.root, paths.root)  # as run.json stores it
        append_log(paths.log, f"train {model_name} on {graphs}: {len(data.train)} train / "
                              f"{len(data.val)} val scenarios, {len(loader)} steps per epoch, seed {train_config.seed}")
    last_val = _bar_values(ckpt.metrics[-1]) if ckpt.metrics else {}
    for epoch in range(start_epoch, train_config.epochs):
        t0 = time.perf_counter()
        set_learning_rate(optimizer, train_config, epoch)
        row: dict[str, float] = {"epoch": epoch + 1}  # written as an integer in metrics.csv
        row.update(_train_epoch(model, optimizer, loader, train_config, epoch, progress, last_val, average))
        row.update(validate(scored, data.val_inputs, data.pipeline, model_config=model_config,
                            batch_size=train_config.batch_size, observe=train_config.observe,
                            device=device))
        row["time/epoch_s"] = time.perf_counter() - t0
        ckpt.metrics.append(row)
        ckpt.epoch = epoch + 1
        ckpt.model_state = {k: v.detach().clone() for k, v in scored.state_dict().items()}
        if average is not None:
            ckpt.raw_model_state = {k: v.detach().clone() for k, v in model.state_dict().items()}
        ckpt.optimizer_state = optimizer.state_dict()
        ckpt.rng_state = rng_state()
        value = row[train_config.best_metric]
        value = -math.inf if math.isnan(value) else value
        improved = value > ckpt.best_value or ckpt.best_epoch < 0
        if improved:
            ckpt.best_value, ckpt.best_epoch = value, epoch + 1
            save_checkpoint(paths.best, ckpt)
        # last.pt after best.pt: a run killed in between resumes from the previous epoch and
        # redoes this one identically (the metrics rows live in the checkpoint, not the CSV).
        save_checkpoint(paths.last, ckpt)
        write_metrics_csv(paths.metrics, ckpt.metrics)
        mark = "  *best*" if improved else ""
        append_log(paths.log, _summary(row) + mark)
        progress.log(_summary(row, SHORT_SUMMARY) + mark)
        last_val = _bar_values(row)
        epoch_losses = {short: row[metric_name("train", name)] for short, name in BAR_LOSSES
                        if metric_name("train", name) in row}
        progress.advance(0, **epoch_losses, **last_val)
    if train_config.calibrate_team_decoder and model_config.use_team_head:
        _calibrate(model, paths, data, model_name, model_config, train_config, device, progress)
    return TrainResult(paths.root, max(0, train_config.epochs - start_epoch), ckpt.best_epoch, ckpt.best_value,
                       train_config.best_metric, list(ckpt.metrics))


def _calibrate(model, paths: RunPaths, data, model_name: str, model_config: ModelConfig,
               train_config: TrainConfig, device: torch.device, progress: Progress) -> None:
    """Write ``calibration.json`` for ``checkpoints/best.pt`` (skipped when it is up to date)."""
    best_hash = file_hash(paths.best)
    if paths.calibration.is_file():
        try:
            if json.loads(paths.calibration.read_text()).get("checkpoint_hash") == best_hash:
                return
        except (OSError, ValueError):
            pass
    best = load_checkpoint(paths.best, model_name=model_name)
    model.load_state_dict(best.model_state)
    result = calibrate_team_decoder(model, data.val_inputs, data.pipeline, window=model_config.window,
                                    batch_size=train_config.batch_size, observe=train_config.observe, device=device)
    result.update(checkpoint="best", checkpoint_hash=best_hash, epoch=best.epoch)
    atomic_write_json(paths.calibration, result)
    chosen = ", ".join(f"{d} {t:g}" for d, t in result["thresholds"].items())
    append_log(paths.log, f"team decoder calibrated on val (best {result['objective']}): {chosen}")
    progress.log(f"team thresholds from validation: {chosen}")


def make_weight_average(model: torch.nn.Module, train_config: TrainConfig,
                        ckpt: Checkpoint) -> AveragedModel | None:
    """The moving average of the weights (``TrainConfig.ema_decay``), or None when it is off.

    theta_avg <- decay theta_avg + (1 - decay) theta after every optimiser step; the first
    update copies theta. A resumed run restores the average from ``ckpt.model_state``.
    """
    if train_config.ema_decay == 0.0:
        return None
    average = AveragedModel(model, multi_avg_fn=get_ema_multi_avg_fn(train_config.ema_decay))
    if ckpt.raw_model_state is not None:  # resuming after at least one epoch
        average.module.load_state_dict(ckpt.model_state)
        average.n_averaged.fill_(ckpt.epoch)  # > 0: the next update averages instead of copying
    return average


def weight_average_step(average: AveragedModel, model: torch.nn.Module, decay: float) -> Callable[[], None]:
    """``average.update_parameters(model)`` for the EMA of :func:`make_weight_average`: after the
    first update, the same ``torch._foreach_lerp_(theta_avg, theta, 1 - decay)`` as
    ``get_ema_multi_avg_fn``'s, on parameter lists built once instead of at every step (bit
    for bit the same weights: bench/README.md, training epoch against a revision)."""
    averaged = [p.detach() for p in average.module.parameters()]
    current = [p.detach() for p in model.parameters()]
    buffers = [(b_avg.detach(), b.detach()) for b_avg, b in zip(average.module.buffers(), model.buffers())]
    same = (len(averaged) == len(current) and all(torch.is_floating_point(p) for p in averaged)
            and all(a.device == c.device and a.dtype == c.dtype for a, c in zip(averaged, current)))

    @torch.no_grad()
    def step() -> None:
        if not same or bool(average.n_averaged == 0):  # the first update copies theta
            average.update_parameters(model)
            return
        torch._foreach_lerp_(averaged, current, 1 - decay)
        for b_avg, b in buffers:
            b_avg.copy_(b)
        average.n_averaged += 1

    return step


def make_optimizer(model: torch.nn.Module, train_config: TrainConfig) -> torch.optim.Optimizer:
    """Adam (the paper's), or AdamW when ``weight_decay`` > 0 (decoupled decay). ``foreach``: one
    call per step for all parameters instead of a Python loop over them, the same arithmetic per
    tensor (CPU's default is the loop; bit-equal weights: bench/README.md)."""
    if train_config.weight_decay > 0.0:
        return torch.optim.AdamW(model.parameters(), lr=train_config.lr, weight_decay=train_config.weight_decay,
                                 foreach=True)
    return torch.optim.Adam(model.parameters(), lr=train_config.lr, foreach=True)


def learning_rate(train_config: TrainConfig, epoch: int) -> float:
    """The rate of 0-based ``epoch``: ``lr`` (constant) or ``lr (1 + cos(pi e / E)) / 2`` (cosine)."""
    if train_config.lr_schedule == "cosine":
        return train_config.lr * 0.5 * (1.0 + math.cos(math.pi * epoch / train_config.epochs))
    return train_config.lr


def set_learning_rate(optimizer: torch.optim.Optimizer, train_config: TrainConfig, epoch: int) -> None:
    """A pure function of the epoch, so a resumed run steps exactly like an uninterrupted one."""
    for group in optimizer.param_groups:
        group["lr"] = learning_rate(train_config, epoch)


BAR_LOSSES = (("loss", "loss"), ("intent", "loss/intent"), ("team", "loss/team"))
"""Running epoch-mean losses shown on the progress bar: (label, name in the loss parts)."""


def _bar_values(row: dict[str, float]) -> dict[str, float]:
    """The validation figures shown on the progress bar next to the running loss."""
    return {short: row[name] for short, name in (("val_ip", "val/ip_accuracy"), ("val_ta", "val/ta_accuracy"))
            if not math.isnan(row.get(name, math.nan))}


def _train_epoch(model, optimizer, loader: WindowLoader, train_config: TrainConfig, epoch: int,
                 progress: Progress, shown: dict[str, float],
                 average: AveragedModel | None = None) -> dict[str, float]:
    """One pass over the training split; returns the epoch means ``train/<loss name>``.

    The bar shows the running mean loss and ``shown`` (the previous epoch's validation figures).
    """
    loader.epoch = epoch  # the shuffle of epoch e depends on (seed, e) only: resumable
    progress.start(len(loader), f"epoch {epoch + 1}/{train_config.epochs}")
    model.train()
    average_step = weight_average_step(average, model, train_config.ema_decay) if average is not None else None
    sums: dict[str, float] = {}
    steps = 0
    for batch, out in carried_windows(model, loader, train_config.device):
        loss, parts = model.loss(out, batch)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if train_config.grad_clip_norm > 0.0:
            torch.nn.utils.clip_grad_norm_(model.parameters(), train_config.grad_clip_norm)
        optimizer.step()
        if average_step is not None:
            average_step()
        steps += 1
        for name, value in {"loss": loss, **parts}.items():
            sums[name] = sums.get(name, 0.0) + float(value.detach())
        running = {short: sums[name] / steps for short, name in BAR_LOSSES if name in sums}
        progress.advance(1, **running, **shown)
    return {metric_name("train", name): total / max(steps, 1) for name, total in sums.items()}


def _check_resumable(path: Path, ckpt: Checkpoint, model_config: ModelConfig, train_config: TrainConfig,
                     fingerprint: dict[str, Any]) -> None:
    """A checkpoint can be resumed only with the same model config, dataset and optimisation."""
    if ckpt.model_config != model_config.to_dict():
        diff = sorted(k for k, v in model_config.to_dict().items() if ckpt.model_config.get(k) != v)
        raise MrtgnError(f"checkpoint was trained with another model config ({', '.join(diff)})", path=path, field="model_config")
    if ckpt.fingerprint != fingerprint:
        raise MrtgnError("checkpoint was trained on a dataset with other features or normalisation", path=path, field="fingerprint")
    stored = dict(ckpt.train_config)
    wanted = train_config.to_dict()
    stored.pop("epochs", None)
    wanted.pop("epochs", None)
    if stored != wanted:
        diff = sorted(k for k in wanted if stored.get(k) != wanted[k])
        raise MrtgnError(f"checkpoint was trained with another train config ({', '.join(diff)})", path=path, field="train_config")
    if ckpt.optimizer_state is None or ckpt.rng_state is None:
        raise MrtgnError("checkpoint lacks the optimiser or RNG state needed to resume", path=path)


SHORT_SUMMARY = ("train/loss", "val/loss", "val/ip_accuracy", "val/ta_accuracy", "val/role_perplexity", "time/epoch_s")
"""The figures of an epoch printed on the console (train.log gets all of them)."""


def _summary(row: dict[str, float], keys: tuple[str, ...] | None = None) -> str:
    parts = [f"epoch {int(row['epoch'])}"]
    parts += [f"{k}={v:.4f}" for k, v in row.items()
              if k != "epoch" and (keys is None or k in keys) and not math.isnan(v)]
    return "  ".join(parts)
