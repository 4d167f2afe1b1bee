"""From ``mrtgn train`` options to a training call: config file, then command-line overrides.

Precedence (lowest first): the dataclass defaults (the paper's table); the run's own
``config.toml`` when resuming without ``--config``; the ``--config`` file; ``--epochs``,
``--seed``, ``--device``, ``--k`` and the ablation switches. The resolved configs are what the run folder
records.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from mrtgn.model.config import ModelConfig
from mrtgn.model.registry import resolve_config
from mrtgn.model.runfolder import RunConfig, RunPaths, load_run_config
from mrtgn.model.train import TrainResult, train
from mrtgn.model.trainconfig import TrainConfig
from mrtgn.progress import NullProgress, Progress

ABLATIONS: dict[str, str] = {
    "no_role_memory": "use_role_memory",
    "no_node_memory": "use_node_memory",
    "no_attention": "use_attention",
    "no_team_head": "use_team_head",
}
"""Ablation option -> the ModelConfig switch it turns off (paper: MR-TGN w/o ...)."""


@dataclass(frozen=True)
class TrainOptions:
    """Everything ``mrtgn train`` accepts."""

    graph_dir: Path
    model: str
    out: Path
    config_file: Path | None = None
    epochs: int | None = None
    seed: int | None = None
    resume: bool = False
    device: str | None = None
    """``--device``: the torch device to train on (``[train] device``)."""
    num_prototypes: int | None = None
    """``--k``: K, the number of global role prototypes."""
    ablations: frozenset[str] = frozenset()
    """Keys of :data:`ABLATIONS` to apply."""


def resolve_options(options: TrainOptions) -> RunConfig:
    """The ModelConfig and TrainConfig a ``train`` call runs with (unknown model -> MrtgnError)."""
    resolve_config(options.model)  # fail on an unknown model before reading any file
    stored = RunPaths(options.out).config
    if options.config_file is not None:
        base = load_run_config(options.config_file)
    elif options.resume and stored.is_file():
        base = load_run_config(stored, stored=True)
    else:
        base = RunConfig(ModelConfig(), TrainConfig())
    model_changes: dict[str, object] = {ABLATIONS[name]: False for name in sorted(options.ablations)}
    if options.num_prototypes is not None:
        model_changes["num_prototypes"] = options.num_prototypes
    train_changes = {k: v for k, v in (("epochs", options.epochs), ("seed", options.seed), ("device", options.device))
                     if v is not None}
    return RunConfig(base.model.replace(**model_changes), base.train.replace(**train_changes))


def train_from_options(options: TrainOptions, progress: Progress = NullProgress()) -> TrainResult:
    """Resolve the options and train (the library call behind ``mrtgn train``)."""
    config = resolve_options(options)
    return train(options.graph_dir, options.out, model_name=options.model, model_config=config.model,
                 train_config=config.train, resume=options.resume, progress=progress)
