"""Trained runs: :func:`load_run` and :class:`Run`, batch and streaming prediction.

A :class:`Run` is a trained model with everything needed to feed it: its resolved configs, the
training split's normalisation (copied into the run folder) and the dataset fingerprint it was
trained on. ``Run.predict_scenario`` runs a whole scenario window by window (state carried, as
in training) and returns numpy arrays over the scenario's (T, N); ``Run.predictor()`` gives the
streaming :class:`~mrtgn.model.predictor.Predictor`, which returns the same outputs one sample
at a time. The folder's layout and metadata files are :mod:`mrtgn.model.runfolder`. A run
with a ``calibration.json`` (:mod:`mrtgn.model.calibration`) decodes teams at the thresholds
chosen on its validation split.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from mrtgn.dataset.graphs import ScenarioGraph
from mrtgn.dataset.loader import WindowLoader
from mrtgn.dataset.pipeline import InputPipeline, read_pipeline
from mrtgn.errors import MrtgnError
from mrtgn.io import file_hash
from mrtgn.model.checkpoint import load_checkpoint
from mrtgn.model.device import resolve_device
from mrtgn.model.predictor import Predictor
from mrtgn.model.registry import MODELS, build_model
from mrtgn.model.runfolder import RunConfig, RunPaths, load_run_config, read_run_json
from mrtgn.model.trainingdata import dataset_fingerprint
from mrtgn.model.windows import carried_windows

__all__ = ["Run", "RunConfig", "ScenarioPredictions", "default_run", "load_run"]

DEFAULT_RUN = Path(__file__).resolve().parent.parent / "models" / "mr-tgn-default"
"""The bundled default model, a run folder shipped inside the package (``models/``)."""


def default_run() -> Path:
    """The folder of the bundled default model (``mrtgn predict`` without ``--run``): load it with
    ``load_run(default_run())``; its ``MODEL_CARD.md`` says what it was trained on."""
    if not (DEFAULT_RUN / "run.json").is_file():
        raise MrtgnError("the bundled model is missing from this installation (give --run RUN_DIR)",
                         path=DEFAULT_RUN, field="run.json")
    return DEFAULT_RUN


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
    normalization: InputPipeline
    info: dict[str, Any]
    """run.json."""
    epoch: int
    """Completed training epochs of the loaded checkpoint."""
    team_thresholds: dict[str, float] = field(default_factory=dict)
    """Same-team thresholds chosen on the validation split per team decoder (``calibration.json``;
    empty when the run has none, or for the ``last`` checkpoint, which was not calibrated)."""

    def use_team_decoder(self, decoder: str | None = None) -> str:
        """Decode teams with ``decoder`` (None: the run's own) at its calibrated threshold when
        the run has one, else at the configured ``team_threshold``; returns the decoder."""
        config = self.model.config
        decoder = decoder or config.team_decoder
        threshold = self.team_thresholds.get(decoder, self.config.model.team_threshold)
        self.model.config = config.replace(team_decoder=decoder, team_threshold=threshold)
        return decoder
    device: torch.device = torch.device("cpu")
    """Where the model lives and predicts (``load_run(device=...)``)."""

    @torch.no_grad()
    def predict_scenario(self, scenario: ScenarioGraph, observe: str = "full") -> ScenarioPredictions:
        """Run the model over ``scenario`` window by window with carried state (eval mode)."""
        self.model.eval()
        loader = WindowLoader([scenario], self.normalization, window=self.config.model.window,
                              batch_size=1, observe=observe, shuffle=False)
        t_count, n = scenario.num_samples, scenario.num_agents
        parts: dict[str, list[np.ndarray]] = {"team": [], "intent": [], "prob": [], "role": [], "obs": []}
        for batch, out in carried_windows(self.model, loader, self.device):
            if not np.array_equal(_numpy(batch.agent_ids[0, :n]), scenario.agent_ids):
                raise RuntimeError("loader reordered the scenario's agents")
            team_pred, intent_pred, intent_prob = self.model.decode(out, batch.observed)
            keep = batch.valid_time[0]  # (L,) drop time padding past the scenario's end
            parts["team"].append(_numpy(team_pred[0, keep, :n]))
            parts["intent"].append(_numpy(intent_pred[0, keep, :n]))
            parts["prob"].append(_numpy(intent_prob[0, keep, :n]))
            parts["obs"].append(_numpy(batch.observed[0, keep, :n]))
            if out.role_probs is not None:
                parts["role"].append(_numpy(out.role_probs[0, keep, :n]))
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

    def predictor(self, max_absence_samples: int | None = None, engine: str = "auto") -> Predictor:
        """A streaming :class:`~mrtgn.model.predictor.Predictor` over this run's model, on the
        run's device (see there for ``max_absence_samples``, whose default keeps every agent's
        memory like batch, and ``engine``)."""
        return Predictor(self.model, self.normalization, device=self.device,
                         max_absence_samples=max_absence_samples, engine=engine)


def _numpy(t: torch.Tensor) -> np.ndarray:
    return t.cpu().numpy()  # a no-op on CPU tensors


def load_run(run_dir: str | Path, checkpoint: str = "best", device: str | torch.device = "cpu") -> Run:
    """Load the run folder ``run_dir`` with its ``best`` (default) or ``last`` checkpoint onto
    ``device`` (a run trained on a GPU loads on a CPU-only machine)."""
    paths = RunPaths(Path(run_dir))
    if checkpoint not in ("best", "last"):
        raise MrtgnError(f"unknown checkpoint {checkpoint!r} (best or last)", field="checkpoint")
    target = resolve_device(device)
    info = read_run_json(paths)
    model_name = info["model"]
    if model_name not in MODELS:
        raise MrtgnError(f"unknown model {model_name!r} (known: {', '.join(MODELS)})", path=paths.run_json, field="model")
    config = load_run_config(paths.config, stored=True)
    normalization = read_pipeline(paths.normalization)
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
    model.to(target).eval()
    run = Run(paths.root, model_name, model, config, normalization, info, ckpt.epoch,
              team_thresholds=_calibrated_thresholds(paths) if checkpoint == "best" else {}, device=target)
    run.use_team_decoder()
    return run


def _calibrated_thresholds(paths: RunPaths) -> dict[str, float]:
    """``calibration.json``'s thresholds when it was made for the current ``best.pt``."""
    if not paths.calibration.is_file():
        return {}
    try:
        data = json.loads(paths.calibration.read_text(encoding="utf-8"))
        thresholds = {str(k): float(v) for k, v in data["thresholds"].items()}
        made_for = data["checkpoint_hash"]
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as err:
        raise MrtgnError(f"not a readable calibration file ({type(err).__name__})", path=paths.calibration) from None
    if made_for != file_hash(paths.best):
        raise MrtgnError("calibration.json was made for another checkpoints/best.pt (retrain or delete it)",
                         path=paths.calibration, field="checkpoint_hash")
    return thresholds
