"""Robust feature normalisation, estimated on the training split only (``normalization.json``).

For every feature f: ``x' = clip((x - median_f) / scale_f, -clip, +clip)`` with
``scale_f = IQR_f / 1.349`` (the standard deviation of a normal distribution with that IQR).
Median and IQR ignore the heavy tails (turn-rate and acceleration spikes where the heading wraps
or an aircraft starts), and the clip bounds what is left of them. A feature whose IQR is
(near) zero -- e.g. turn rate when most aircraft fly straight -- uses the 1..99 % range
(``/ 4.653``) instead, and 1.0 if that is zero too. Feature sets with ``wide_scale``
(:mod:`mrtgn.dataset.inputs`) always take the wider of the two, so that little is clipped.

Statistics describe one feature set (``features``: ``paper``, the stored features, is what
``mrtgn build-graphs`` writes; a run trained on another set fits and keeps its own).
:meth:`Normalization.apply` computes the feature set from the stored features and normalises it.

Statistics come from active nodes and existing edges (i != j, both ends active) of the
training scenarios; edges are subsampled evenly (at most ``max_edges_per_scenario`` per
scenario, a fixed stride, so the result is deterministic). The loader applies the same
:class:`Normalization` at train and evaluation time.
"""

from __future__ import annotations

import functools
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

import numpy as np

from mrtgn.dataset.graphs import ScenarioGraph
from mrtgn.dataset.inputs import FEATURE_SETS, FeatureSet, feature_set
from mrtgn.errors import MrtgnError
from mrtgn.io import atomic_write_json

IQR_TO_STD = 1.349
Q01_Q99_TO_STD = 4.653
MIN_SCALE = 1e-6


@dataclass(frozen=True)
class NormalizationConfig:
    clip: float = 10.0
    """Bound on normalised values (in robust standard deviations)."""
    max_edges_per_scenario: int = 20_000


@dataclass(frozen=True)
class Normalization:
    node_center: np.ndarray  # (10,) float64
    node_scale: np.ndarray  # (10,) float64, > 0
    edge_center: np.ndarray  # (11,) float64
    edge_scale: np.ndarray  # (11,) float64, > 0
    clip: float
    train_scenarios: tuple[str, ...] = ()
    features: str = "paper"
    """The feature set these statistics describe (:data:`mrtgn.dataset.inputs.FEATURE_SETS`)."""

    @property
    def feature_set(self) -> FeatureSet:
        return FEATURE_SETS[self.features]

    def apply(self, nodes: np.ndarray, edges: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Stored features ``nodes (..., N, 10)``, ``edges (..., N, N, 11)`` -> the feature set,
        normalised (float32)."""
        fs = self.feature_set
        if fs.identity:
            return self.apply_nodes(nodes), self.apply_edges(edges)
        return self.apply_nodes(fs.nodes(nodes)), self.apply_edges(fs.edges(nodes, edges))

    def apply_nodes(self, x: np.ndarray) -> np.ndarray:
        """Normalise node features ``(..., 10)`` -> float32."""
        return _apply(x, *self._float32["nodes"], self.clip)

    def apply_edges(self, e: np.ndarray) -> np.ndarray:
        """Normalise edge features ``(..., 11)`` -> float32."""
        return _apply(e, *self._float32["edges"], self.clip)

    @functools.cached_property
    def _float32(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Center and scale in the stored precision, converted once (the Predictor normalises
        every sample)."""
        return {"nodes": (self.node_center.astype(np.float32), self.node_scale.astype(np.float32)),
                "edges": (self.edge_center.astype(np.float32), self.edge_scale.astype(np.float32))}

    @classmethod
    def identity(cls, clip: float = np.inf, features: str = "paper") -> "Normalization":
        fs = FEATURE_SETS[features]
        return cls(np.zeros(fs.node_dim), np.ones(fs.node_dim), np.zeros(fs.edge_dim), np.ones(fs.edge_dim),
                   clip, features=features)

    def to_json(self) -> dict:
        fs = self.feature_set
        obj = {
            "method": "median/max(IQR, 1-99 % range), clipped" if fs.wide_scale else "median/IQR, clipped",
            "clip": self.clip,
            "train_scenarios": list(self.train_scenarios),
            "node": {"names": list(fs.node_names), "center": self.node_center.tolist(), "scale": self.node_scale.tolist()},
            "edge": {"names": list(fs.edge_names), "center": self.edge_center.tolist(), "scale": self.edge_scale.tolist()},
        }
        if self.features != "paper":  # the paper's files stay as they were (same fingerprints)
            obj["features"] = self.features
        return obj

    @classmethod
    def from_json(cls, obj: dict) -> "Normalization":
        features = obj.get("features", "paper")
        fs = feature_set(features)
        for part, names in (("node", fs.node_names), ("edge", fs.edge_names)):
            if tuple(obj[part]["names"]) != names:
                raise ValueError(f"{part} feature names {obj[part]['names']} differ from {list(names)}")
        return cls(
            node_center=np.asarray(obj["node"]["center"], dtype=np.float64),
            node_scale=np.asarray(obj["node"]["scale"], dtype=np.float64),
            edge_center=np.asarray(obj["edge"]["center"], dtype=np.float64),
            edge_scale=np.asarray(obj["edge"]["scale"], dtype=np.float64),
            clip=float(obj["clip"]),
            train_scenarios=tuple(obj.get("train_scenarios", ())),
            features=features,
        )


def _apply(x: np.ndarray, center: np.ndarray, scale: np.ndarray, clip: float) -> np.ndarray:
    """``clip((x - center) / scale)`` in float32 (the stored precision; halves the loader's traffic)."""
    out = np.subtract(x, center, dtype=np.float32)
    out /= scale
    return np.clip(out, -clip, clip, out=out)


def robust_center_scale(values: np.ndarray, wide: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Median and robust scale per column of ``values (M, F)`` (see the module docstring);
    ``wide``: the larger of the IQR and the 1-99 % range scale."""
    if values.shape[0] == 0:
        return np.zeros(values.shape[1]), np.ones(values.shape[1])
    q01, q25, q50, q75, q99 = np.quantile(values, [0.01, 0.25, 0.5, 0.75, 0.99], axis=0)
    scale = (q75 - q25) / IQR_TO_STD
    wide_scale = (q99 - q01) / Q01_Q99_TO_STD
    if wide:
        scale = np.maximum(scale, wide_scale)
    scale = np.where(scale > MIN_SCALE, scale, np.where(wide_scale > MIN_SCALE, wide_scale, 1.0))
    return q50.astype(np.float64), scale.astype(np.float64)


def fit_normalization(
    train: Iterable[ScenarioGraph], config: NormalizationConfig = NormalizationConfig(), features: str = "paper",
) -> Normalization:
    """Robust statistics of feature set ``features`` over the given (training) scenarios."""
    fs = feature_set(features)
    nodes, edges, ids = [], [], []
    for sc in train:
        ids.append(sc.scenario_id)
        node_x, edge_x = sc.node_features, sc.edge_features
        if not fs.identity:
            node_x, edge_x = fs.nodes(node_x), fs.edges(node_x, edge_x)
        nodes.append(node_x[sc.active].astype(np.float64))
        e = edge_x[sc.edge_mask()]  # (M, E)
        stride = max(1, -(-e.shape[0] // config.max_edges_per_scenario))
        edges.append(e[::stride].astype(np.float64))
    if not ids:
        raise MrtgnError("no training scenarios to estimate normalisation from", field="train")
    node_center, node_scale = robust_center_scale(np.concatenate(nodes), fs.wide_scale)
    edge_center, edge_scale = robust_center_scale(np.concatenate(edges), fs.wide_scale)
    return Normalization(node_center, node_scale, edge_center, edge_scale, config.clip, tuple(sorted(ids)),
                         features=features)


def write_normalization(path: str | Path, norm: Normalization) -> None:
    atomic_write_json(path, norm.to_json())


def read_normalization(path: str | Path) -> Normalization:
    path = Path(path)
    try:
        return Normalization.from_json(json.loads(path.read_text()))
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise MrtgnError(f"not a readable normalisation file ({err})", path=path) from None
