"""Robust feature normalisation, estimated on the training split only (``normalization.json``).

For every feature f: ``x' = clip((x - median_f) / scale_f, -clip, +clip)`` with
``scale_f = IQR_f / 1.349`` (the standard deviation of a normal distribution with that IQR).
Median and IQR ignore the heavy tails (turn-rate and acceleration spikes where the heading wraps
or an aircraft starts), and the clip bounds what is left of them. A feature whose IQR is
(near) zero -- e.g. turn rate when most aircraft fly straight -- uses the 1..99 % range
(``/ 4.653``) instead, and 1.0 if that is zero too.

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

from mrtgn.dataset.features import EDGE_FEATURE_NAMES, NODE_FEATURE_NAMES
from mrtgn.dataset.graphs import ScenarioGraph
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
    def identity(cls, clip: float = np.inf) -> "Normalization":
        return cls(np.zeros(len(NODE_FEATURE_NAMES)), np.ones(len(NODE_FEATURE_NAMES)),
                   np.zeros(len(EDGE_FEATURE_NAMES)), np.ones(len(EDGE_FEATURE_NAMES)), clip)

    def to_json(self) -> dict:
        return {
            "method": "median/IQR, clipped",
            "clip": self.clip,
            "train_scenarios": list(self.train_scenarios),
            "node": {"names": list(NODE_FEATURE_NAMES), "center": self.node_center.tolist(), "scale": self.node_scale.tolist()},
            "edge": {"names": list(EDGE_FEATURE_NAMES), "center": self.edge_center.tolist(), "scale": self.edge_scale.tolist()},
        }

    @classmethod
    def from_json(cls, obj: dict) -> "Normalization":
        for part, names in (("node", NODE_FEATURE_NAMES), ("edge", EDGE_FEATURE_NAMES)):
            if tuple(obj[part]["names"]) != names:
                raise ValueError(f"{part} feature names {obj[part]['names']} differ from {list(names)}")
        return cls(
            node_center=np.asarray(obj["node"]["center"], dtype=np.float64),
            node_scale=np.asarray(obj["node"]["scale"], dtype=np.float64),
            edge_center=np.asarray(obj["edge"]["center"], dtype=np.float64),
            edge_scale=np.asarray(obj["edge"]["scale"], dtype=np.float64),
            clip=float(obj["clip"]),
            train_scenarios=tuple(obj.get("train_scenarios", ())),
        )


def _apply(x: np.ndarray, center: np.ndarray, scale: np.ndarray, clip: float) -> np.ndarray:
    """``clip((x - center) / scale)`` in float32 (the stored precision; halves the loader's traffic)."""
    out = np.subtract(x, center, dtype=np.float32)
    out /= scale
    return np.clip(out, -clip, clip, out=out)


def robust_center_scale(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Median and robust scale per column of ``values (M, F)`` (see the module docstring)."""
    if values.shape[0] == 0:
        return np.zeros(values.shape[1]), np.ones(values.shape[1])
    q01, q25, q50, q75, q99 = np.quantile(values, [0.01, 0.25, 0.5, 0.75, 0.99], axis=0)
    scale = (q75 - q25) / IQR_TO_STD
    wide = (q99 - q01) / Q01_Q99_TO_STD
    scale = np.where(scale > MIN_SCALE, scale, np.where(wide > MIN_SCALE, wide, 1.0))
    return q50.astype(np.float64), scale.astype(np.float64)


def fit_normalization(
    train: Iterable[ScenarioGraph], config: NormalizationConfig = NormalizationConfig()
) -> Normalization:
    """Robust statistics over the given (training) scenarios."""
    nodes, edges, ids = [], [], []
    for sc in train:
        ids.append(sc.scenario_id)
        nodes.append(sc.node_features[sc.active].astype(np.float64))
        e = sc.edge_features[sc.edge_mask()]  # (M, 11)
        stride = max(1, -(-e.shape[0] // config.max_edges_per_scenario))
        edges.append(e[::stride].astype(np.float64))
    if not ids:
        raise MrtgnError("no training scenarios to estimate normalisation from", field="train")
    node_center, node_scale = robust_center_scale(np.concatenate(nodes))
    edge_center, edge_scale = robust_center_scale(np.concatenate(edges))
    return Normalization(node_center, node_scale, edge_center, edge_scale, config.clip, tuple(sorted(ids)))


def write_normalization(path: str | Path, norm: Normalization) -> None:
    atomic_write_json(path, norm.to_json())


def read_normalization(path: str | Path) -> Normalization:
    path = Path(path)
    try:
        return Normalization.from_json(json.loads(path.read_text()))
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise MrtgnError(f"not a readable normalisation file ({err})", path=path) from None
