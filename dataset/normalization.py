"""Robust feature statistics, fitted on the training split only: the second half of a run's
:class:`~mrtgn.dataset.pipeline.InputPipeline` (kept in its ``normalization.json``).

For every feature f: ``x' = clip((x - median_f) / scale_f, -clip, +clip)`` with
``scale_f = IQR_f / 1.349`` (the standard deviation of a normal distribution with that IQR).
Median and IQR ignore the heavy tails (turn-rate and acceleration spikes where the heading wraps
or an aircraft starts), and the clip bounds what is left of them. A feature whose IQR is
(near) zero -- e.g. turn rate when most aircraft fly straight -- uses the 1..99 % range
(``/ 4.653``) instead, and 1.0 if that is zero too. Feature sets with ``wide_scale``
(:mod:`mrtgn.dataset.inputs`) always take the wider of the two, so that little is clipped.

Statistics describe one feature set, computed from the stored features. They come from active
nodes and existing edges (i != j, both ends active) of the training scenarios; edges are
subsampled evenly (at most ``max_edges_per_scenario`` per scenario, a fixed stride, so the
result is deterministic).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Iterable

import numpy as np

from mrtgn.dataset.graphs import ScenarioGraph
from mrtgn.dataset.inputs import FeatureSet
from mrtgn.errors import MrtgnError

IQR_TO_STD = 1.349
Q01_Q99_TO_STD = 4.653
MIN_SCALE = 1e-6


@dataclass(frozen=True)
class NormalizationConfig:
    clip: float = 10.0
    """Bound on normalised values (in robust standard deviations)."""
    max_edges_per_scenario: int = 20_000


@dataclass(frozen=True, eq=False)
class Statistics:
    """Fitted centre and scale of one feature set's node and edge features."""

    node_center: np.ndarray  # (node_dim,) float64
    node_scale: np.ndarray  # (node_dim,) float64, > 0
    edge_center: np.ndarray  # (edge_dim,) float64
    edge_scale: np.ndarray  # (edge_dim,) float64, > 0
    clip: float
    train_scenarios: tuple[str, ...] = ()

    def nodes(self, x: np.ndarray) -> np.ndarray:
        """Normalise node features ``(..., node_dim)`` -> float32."""
        return _apply(x, *self._float32["nodes"], self.clip)

    def edges(self, e: np.ndarray) -> np.ndarray:
        """Normalise edge features ``(..., edge_dim)`` -> float32."""
        return _apply(e, *self._float32["edges"], self.clip)

    @functools.cached_property
    def _float32(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Center and scale in the stored precision, converted once (the Predictor normalises
        every sample)."""
        return {"nodes": (self.node_center.astype(np.float32), self.node_scale.astype(np.float32)),
                "edges": (self.edge_center.astype(np.float32), self.edge_scale.astype(np.float32))}

    @classmethod
    def identity(cls, node_dim: int, edge_dim: int, clip: float = np.inf) -> "Statistics":
        return cls(np.zeros(node_dim), np.ones(node_dim), np.zeros(edge_dim), np.ones(edge_dim), clip)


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


def fit_statistics(train: Iterable[ScenarioGraph], fs: FeatureSet,
                   config: NormalizationConfig = NormalizationConfig()) -> Statistics:
    """Robust statistics of feature set ``fs`` over the given (training) scenarios."""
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
    return Statistics(node_center, node_scale, edge_center, edge_scale, config.clip, tuple(sorted(ids)))
