"""The input pipeline of a run: a feature set (:mod:`mrtgn.dataset.inputs`) and its fitted
statistics (:mod:`mrtgn.dataset.normalization`), kept in the run folder as ``normalization.json``.

:meth:`InputPipeline.apply` turns stored features into what a model sees: the feature set,
normalised (float32). :func:`scenario_inputs` does it for a whole scenario under an observation
protocol, zeroing what is not observed; the loader slices its windows from that, so a training
run computes each scenario's inputs once (:class:`mrtgn.model.trainingdata.TrainingData`), and
recomputes one from its graph file when that changes (e.g. a new observation-noise draw).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

import numpy as np

from mrtgn.dataset.graphs import ScenarioGraph
from mrtgn.dataset.inputs import FEATURE_SETS, FeatureSet, feature_set
from mrtgn.dataset.normalization import NormalizationConfig, Statistics, fit_statistics
from mrtgn.dataset.protocols import observation_mask
from mrtgn.errors import MrtgnError
from mrtgn.io import atomic_write_json


@dataclass(frozen=True, eq=False)
class InputPipeline:
    """Feature set + the statistics that normalise it, fitted on a training split."""

    feature_set: FeatureSet
    statistics: Statistics

    @property
    def features(self) -> str:
        """The feature set's name (``ModelConfig.input_features``)."""
        return self.feature_set.name

    @property
    def clip(self) -> float:
        return self.statistics.clip

    def apply(self, nodes: np.ndarray, edges: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Stored features ``nodes (..., N, 10)``, ``edges (..., N, N, 11)`` -> the feature set,
        normalised (float32)."""
        fs, stats = self.feature_set, self.statistics
        if fs.identity:
            return stats.nodes(nodes), stats.edges(edges)
        return stats.nodes(fs.nodes(nodes)), stats.edges(fs.edges(nodes, edges))

    @classmethod
    def identity(cls, clip: float = np.inf, features: str = "paper") -> "InputPipeline":
        """Feature set ``features`` without normalisation (centre 0, scale 1)."""
        fs = FEATURE_SETS[features]
        return cls(fs, Statistics.identity(fs.node_dim, fs.edge_dim, clip))

    def to_json(self) -> dict:
        fs, stats = self.feature_set, self.statistics
        obj = {
            "method": "median/max(IQR, 1-99 % range), clipped" if fs.wide_scale else "median/IQR, clipped",
            "clip": stats.clip,
            "train_scenarios": list(stats.train_scenarios),
            "node": {"names": list(fs.node_names), "center": stats.node_center.tolist(), "scale": stats.node_scale.tolist()},
            "edge": {"names": list(fs.edge_names), "center": stats.edge_center.tolist(), "scale": stats.edge_scale.tolist()},
        }
        if not fs.identity:  # the paper's files stay as they were (same fingerprints)
            obj["features"] = fs.name
        return obj

    @classmethod
    def from_json(cls, obj: dict) -> "InputPipeline":
        fs = feature_set(obj.get("features", "paper"))
        for part, names in (("node", fs.node_names), ("edge", fs.edge_names)):
            if tuple(obj[part]["names"]) != names:
                raise ValueError(f"{part} feature names {obj[part]['names']} differ from {list(names)}")
        return cls(fs, Statistics(
            node_center=np.asarray(obj["node"]["center"], dtype=np.float64),
            node_scale=np.asarray(obj["node"]["scale"], dtype=np.float64),
            edge_center=np.asarray(obj["edge"]["center"], dtype=np.float64),
            edge_scale=np.asarray(obj["edge"]["scale"], dtype=np.float64),
            clip=float(obj["clip"]),
            train_scenarios=tuple(obj.get("train_scenarios", ())),
        ))


def fit_pipeline(train: Iterable[ScenarioGraph], features: str = "paper",
                 config: NormalizationConfig = NormalizationConfig()) -> InputPipeline:
    """The pipeline of feature set ``features``, its statistics fitted on ``train``."""
    fs = feature_set(features)
    return InputPipeline(fs, fit_statistics(train, fs, config))


def write_pipeline(path: str | Path, pipeline: InputPipeline) -> None:
    atomic_write_json(path, pipeline.to_json())


def read_pipeline(path: str | Path) -> InputPipeline:
    path = Path(path)
    try:
        return InputPipeline.from_json(json.loads(path.read_text()))
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise MrtgnError(f"not a readable normalisation file ({err})", path=path) from None


@dataclass(frozen=True, eq=False)
class ScenarioInputs:
    """What a model sees of one scenario under one observation protocol, for every sample."""

    scenario: ScenarioGraph
    pipeline: InputPipeline
    observe: str
    observed: np.ndarray  # (T, N) bool: active and visible under the protocol
    nodes: np.ndarray  # (T, N, node_dim) float32, normalised, 0 where not observed
    edges: np.ndarray  # (T, N, N, edge_dim) float32, normalised, 0 where an end is not observed or i == j


def scenario_inputs(scenario: ScenarioGraph, pipeline: InputPipeline, observe: str = "full") -> ScenarioInputs:
    """Compute ``scenario``'s model inputs from its stored features (every feature of sample t
    depends on sample t only, so any window is a slice of these)."""
    obs = observation_mask(scenario, observe)
    pair = obs[:, :, None] & obs[:, None, :] & ~np.eye(scenario.num_agents, dtype=bool)
    node_x, edge_x = pipeline.apply(scenario.node_features, scenario.edge_features)
    return ScenarioInputs(scenario, pipeline, observe, obs, node_x * obs[..., None], edge_x * pair[..., None])
