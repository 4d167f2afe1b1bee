"""Run folders: creating one for training, and :func:`load_run` for prediction.

A :class:`Run` is a trained model with everything needed to feed it: its resolved configs, the
training split's normalisation (copied into the run folder) and the dataset fingerprint it was
trained on. ``Run.predict_scenario`` runs a whole scenario window by window (state carried, as
in training) and returns numpy arrays over the scenario's (T, N); ``Run.predictor()`` gives the
streaming :class:`~mrtgn.model.predictor.Predictor`, which returns the same outputs one sample
at a time.
"""

from __future__ import annotations

import datetime as _dt
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from mrtgn.dataset.features import EDGE_FEATURE_NAMES, NODE_FEATURE_NAMES
from mrtgn.dataset.folder import GraphDataset, load_graphs
from mrtgn.dataset.graphs import ScenarioGraph
from mrtgn.dataset.loader import WindowLoader
from mrtgn.dataset.normalization import Normalization, read_normalization, write_normalization
from mrtgn.dataset.protocols import observation_mask
from mrtgn.errors import MrtgnError
from mrtgn.io import atomic_write_json, atomic_write_text, spec_hash
from mrtgn.labels import INTENT_NAMES
from mrtgn.model.checkpoint import load_checkpoint
from mrtgn.model.config import ModelConfig
from mrtgn.model.predictor import Predictor
from mrtgn.model.registry import MODELS, build_model
from mrtgn.model.runfolder import RUN_FORMAT, RunPaths, code_version, read_run_json
from mrtgn.model.tomlconfig import (
    config_sections,
    dataclass_from_table,
    dataclass_to_table,
    dump_toml,
    read_toml,
)
from mrtgn.model.trainconfig import TrainConfig
from mrtgn.model.windows import carried_windows


@dataclass(frozen=True)
class RunConfig:
    """The resolved configuration of a run (``config.toml``)."""

    model: ModelConfig
    train: TrainConfig


@dataclass(frozen=True)
class TrainingData:
    """A loaded graph folder, split for training, with its fingerprint."""

    dataset: GraphDataset
    train: list[ScenarioGraph]
    val: list[ScenarioGraph]
    normalization: Normalization
    fingerprint: dict[str, Any]


def dataset_fingerprint(normalization: Normalization) -> dict[str, Any]:
    """What a trained model depends on in its input: feature names and dims, intent names and
    the normalisation statistics (hashed). Two graph folders with the same fingerprint feed a
    model identically."""
    return {
        "node_features": list(NODE_FEATURE_NAMES),
        "edge_features": list(EDGE_FEATURE_NAMES),
        "node_dim": len(NODE_FEATURE_NAMES),
        "edge_dim": len(EDGE_FEATURE_NAMES),
        "intent_names": list(INTENT_NAMES),
        "normalization_hash": spec_hash(normalization.to_json()),
    }


def load_training_data(graph_dir: str | Path, observe: str) -> TrainingData:
    """Load a graph folder for training; empty splits or foreign feature sets raise MrtgnError."""
    graph_dir = Path(graph_dir)
    if not graph_dir.is_dir():
        raise MrtgnError("graph folder not found", path=graph_dir)
    dataset = load_graphs(graph_dir)
    for sc in dataset:
        if tuple(sc.node_feature_names) != NODE_FEATURE_NAMES:
            raise MrtgnError(f"node features {list(sc.node_feature_names)} differ from {list(NODE_FEATURE_NAMES)}",
                             path=sc.path, field="node_feature_names")
        if tuple(sc.edge_feature_names) != EDGE_FEATURE_NAMES:
            raise MrtgnError(f"edge features {list(sc.edge_feature_names)} differ from {list(EDGE_FEATURE_NAMES)}",
                             path=sc.path, field="edge_feature_names")
    train, val = dataset.split("train"), dataset.split("val")
    for name, split in (("train", train), ("val", val)):
        if not split:
            raise MrtgnError(f"the {name} split has no built scenario", path=graph_dir / "splits.json", field=name)
    if observe != "full":
        for sc in train + val:
            observation_mask(sc, observe)  # raises for a source the protocol does not apply to
    return TrainingData(dataset, train, val, dataset.normalization, dataset_fingerprint(dataset.normalization))


def config_toml(model_config: ModelConfig, train_config: TrainConfig) -> str:
    return dump_toml({"model": dataclass_to_table(model_config), "train": dataclass_to_table(train_config)})


def load_run_config(path: Path) -> RunConfig:
    """Parse a config file into a RunConfig (unknown keys / wrong types -> MrtgnError)."""
    sections = config_sections(read_toml(path), path)
    return RunConfig(
        model=dataclass_from_table(ModelConfig, sections["model"], path=path, section="model"),
        train=dataclass_from_table(TrainConfig, sections["train"], path=path, section="train"),
    )


def prepare_run_folder(paths: RunPaths, *, model_name: str, model_config: ModelConfig, train_config: TrainConfig,
                       data: TrainingData, resume: bool) -> None:
    """Create a new run folder, or check (writing nothing) that an existing one matches before
    resuming: resuming may raise ``train.epochs``; every other difference from the stored config
    or dataset is an error."""
    if not resume:
        if paths.root.exists() and any(paths.root.iterdir()):
            raise MrtgnError("run folder is not empty: pass --resume to continue it, or choose another --out",
                             path=paths.root)
        paths.root.mkdir(parents=True, exist_ok=True)
        write_normalization(paths.normalization, data.normalization)
        atomic_write_json(paths.run_json, {
            "format": RUN_FORMAT,
            "model": model_name,
            "seed": train_config.seed,
            "code_version": code_version(),
            "torch_version": torch.__version__,
            "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            "graph_dir": str(data.dataset.root),
            "dataset": data.fingerprint,
        })
        atomic_write_text(paths.config, config_toml(model_config, train_config))
        return
    info = read_run_json(paths)
    if info["model"] != model_name:
        raise MrtgnError(f"run folder holds model {info['model']!r}, not {model_name!r}", path=paths.run_json, field="model")
    if info["dataset"] != data.fingerprint:
        raise MrtgnError("run was trained on a graph folder with other features or normalisation",
                         path=paths.run_json, field="dataset")
    stored = load_run_config(paths.config)
    if stored.model != model_config:
        diff = sorted(k for k, v in model_config.to_dict().items() if stored.model.to_dict()[k] != v)
        raise MrtgnError(f"model options differ from the run's ({', '.join(diff)})", path=paths.config, field="model")
    if stored.train.replace(epochs=train_config.epochs) != train_config:
        diff = sorted(k for k, v in train_config.to_dict().items() if stored.train.to_dict()[k] != v and k != "epochs")
        raise MrtgnError(f"train options differ from the run's ({', '.join(diff)})", path=paths.config, field="train")


def record_config(paths: RunPaths, model_config: ModelConfig, train_config: TrainConfig) -> None:
    """Rewrite the resolved ``config.toml`` (a resumed run may have raised ``train.epochs``)."""
    atomic_write_text(paths.config, config_toml(model_config, train_config))


@dataclass(frozen=True)
class ScenarioPredictions:
    """A model's outputs over one scenario, numpy, indexed like the ScenarioGraph (T, N)."""

    scenario_id: str
    team_pred: np.ndarray  # (T, N) int64: team label 0..M_t-1 per sample, -1 unobserved / no team head
    intent_pred: np.ndarray  # (T, N) int64: index into INTENT_NAMES, -1 unobserved
    intent_prob: np.ndarray  # (T, N, 5) float32
    role_probs: np.ndarray | None  # (T, N, K) float32, None for models without the role module
    observed: np.ndarray  # (T, N) bool


@dataclass
class Run:
    """A trained model loaded from its run folder (:func:`load_run`)."""

    root: Path
    model_name: str
    model: nn.Module
    config: RunConfig
    normalization: Normalization
    info: dict[str, Any]
    """run.json."""
    epoch: int
    """Completed training epochs of the loaded checkpoint."""

    @torch.no_grad()
    def predict_scenario(self, scenario: ScenarioGraph, observe: str = "full") -> ScenarioPredictions:
        """Run the model over ``scenario`` window by window with carried state (eval mode)."""
        self.model.eval()
        loader = WindowLoader([scenario], self.normalization, window=self.config.model.window,
                              batch_size=1, observe=observe, shuffle=False)
        t_count, n = scenario.num_samples, scenario.num_agents
        parts: dict[str, list[np.ndarray]] = {"team": [], "intent": [], "prob": [], "role": [], "obs": []}
        for batch, out in carried_windows(self.model, loader):
            if not np.array_equal(batch.agent_ids[0, :n].numpy(), scenario.agent_ids):
                raise RuntimeError("loader reordered the scenario's agents")
            team_pred, intent_pred, intent_prob = self.model.decode(out, batch.observed)
            keep = batch.valid_time[0]  # (L,) drop time padding past the scenario's end
            parts["team"].append(team_pred[0, keep, :n].numpy())
            parts["intent"].append(intent_pred[0, keep, :n].numpy())
            parts["prob"].append(intent_prob[0, keep, :n].numpy())
            parts["obs"].append(batch.observed[0, keep, :n].numpy())
            if out.role_probs is not None:
                parts["role"].append(out.role_probs[0, keep, :n].numpy())
        observed = np.concatenate(parts["obs"])
        if observed.shape != (t_count, n):
            raise RuntimeError(f"prediction covers {observed.shape}, scenario is {(t_count, n)}")
        return ScenarioPredictions(
            scenario_id=scenario.scenario_id,
            team_pred=np.concatenate(parts["team"]).astype(np.int64),
            intent_pred=np.concatenate(parts["intent"]).astype(np.int64),
            intent_prob=np.concatenate(parts["prob"]).astype(np.float32),
            role_probs=np.concatenate(parts["role"]).astype(np.float32) if parts["role"] else None,
            observed=observed,
        )

    def predictor(self, max_absence_samples: int | None = None) -> Predictor:
        """A streaming :class:`~mrtgn.model.predictor.Predictor` over this run's model (see there
        for ``max_absence_samples``; the default keeps every agent's memory, like batch)."""
        return Predictor(self.model, self.normalization, max_absence_samples=max_absence_samples)


def load_run(run_dir: str | Path, checkpoint: str = "best") -> Run:
    """Load the run folder ``run_dir`` with its ``best`` (default) or ``last`` checkpoint."""
    paths = RunPaths(Path(run_dir))
    if checkpoint not in ("best", "last"):
        raise MrtgnError(f"unknown checkpoint {checkpoint!r} (best or last)", field="checkpoint")
    info = read_run_json(paths)
    model_name = info["model"]
    if model_name not in MODELS:
        raise MrtgnError(f"unknown model {model_name!r} (known: {', '.join(MODELS)})", path=paths.run_json, field="model")
    config = load_run_config(paths.config)
    normalization = read_normalization(paths.normalization)
    if dataset_fingerprint(normalization) != info["dataset"]:
        raise MrtgnError("normalization.json does not match the run's dataset fingerprint", path=paths.normalization)
    ckpt = load_checkpoint(paths.best if checkpoint == "best" else paths.last, model_name=model_name)
    model = build_model(model_name, config.model)
    if ckpt.model_config != model.config.to_dict():
        raise MrtgnError("checkpoint was trained with another model config than config.toml",
                         path=paths.best if checkpoint == "best" else paths.last, field="model_config")
    try:
        model.load_state_dict(ckpt.model_state)
    except RuntimeError as err:
        first = str(err).strip().splitlines()[0]
        raise MrtgnError(f"checkpoint does not fit model {model_name!r} ({first})",
                         path=paths.best if checkpoint == "best" else paths.last) from None
    model.eval()
    return Run(paths.root, model_name, model, config, normalization, info, ckpt.epoch)
