"""Training windows (docs/architecture.md section 3): the only dataset module that imports torch.

:class:`WindowLoader` groups ``batch_size`` scenarios (padded to the group's largest N and T) and
yields their consecutive windows ``[0, L), [L, 2L), ...`` for truncated back-propagation through
time, ``reset=True`` on the first window of each group. :func:`stream` yields one sample at a
time (B = 1, L = 1). Both build every batch with the same function (:func:`_window`), so a
scenario's samples are identical in both views.

What the model sees comes from the run's :class:`~mrtgn.dataset.pipeline.InputPipeline` (the
feature set, normalised with statistics fitted on the training split, the same for every split),
zeroed where the entry is not observed: a node not observed under the protocol, an edge with an
unobserved end, a self-edge, and all padding. Labels are -1 there. A loader takes each
scenario's inputs computed once (:class:`~mrtgn.dataset.pipeline.ScenarioInputs`, e.g. a training
run's), or computes them per group of scenarios as it reaches it; windows are slices of them.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Iterator, Sequence

import numpy as np
import torch

from mrtgn.dataset.graphs import ScenarioGraph
from mrtgn.dataset.pipeline import InputPipeline, ScenarioInputs, scenario_inputs
from mrtgn.dataset.protocols import observation_mask

LABELS: tuple[str, ...] = ("team", "intent", "phase", "role")


@dataclass
class WindowBatch:
    """B scenarios x L samples x N agents (padded); see docs/architecture.md section 3."""

    node_features: torch.Tensor  # (B, L, N, 10) float32, normalised, 0 where not observed
    edge_features: torch.Tensor  # (B, L, N, N, 11) float32, normalised, 0 where an end is not observed
    observed: torch.Tensor  # (B, L, N) bool: active and visible under the protocol
    team: torch.Tensor  # (B, L, N) int64, -1 where not observed
    intent: torch.Tensor  # (B, L, N) int64
    phase: torch.Tensor  # (B, L, N) int64
    role: torch.Tensor  # (B, L, N) int64
    valid_time: torch.Tensor  # (B, L) bool: False past a scenario's end
    reset: torch.Tensor  # (B,) bool: first window of a scenario group
    time_index: torch.Tensor  # (B, L) int64: sample index t, -1 for time padding
    agent_ids: torch.Tensor  # (B, N) int64, -1 for padding agents
    scenario_ids: list[str]
    track_start: torch.Tensor | None = None
    """(B, L, N) bool: a new track starts in the agent slot at that sample (its memory is reset
    there); None when no scenario of the batch has track starts (graph ``track_start``)."""

    def to(self, device: torch.device | str) -> "WindowBatch":
        moved = {f.name: getattr(self, f.name) for f in fields(self)}
        for name, value in moved.items():
            if isinstance(value, torch.Tensor):
                moved[name] = value.to(device)
        return WindowBatch(**moved)


def _window(group: Sequence[ScenarioInputs], t0: int, length: int, n_max: int, reset: bool) -> WindowBatch:
    """Samples ``[t0, t0 + length)`` of every scenario of ``group``, padded to (length, n_max)."""
    b = len(group)
    fs = group[0].pipeline.feature_set
    nodes = np.zeros((b, length, n_max, fs.node_dim), dtype=np.float32)
    edges = np.zeros((b, length, n_max, n_max, fs.edge_dim), dtype=np.float32)
    observed = np.zeros((b, length, n_max), dtype=bool)
    labels = {name: np.full((b, length, n_max), -1, dtype=np.int64) for name in LABELS}
    valid_time = np.zeros((b, length), dtype=bool)
    time_index = np.full((b, length), -1, dtype=np.int64)
    agent_ids = np.full((b, n_max), -1, dtype=np.int64)
    starts = (np.zeros((b, length, n_max), dtype=bool)
              if any(inputs.scenario.track_start is not None for inputs in group) else None)
    for k, inputs in enumerate(group):
        sc = inputs.scenario
        n = sc.num_agents
        agent_ids[k, :n] = sc.agent_ids
        t1 = min(t0 + length, sc.num_samples)
        if t1 <= t0:
            continue
        span = t1 - t0
        obs = inputs.observed[t0:t1]  # (span, n)
        nodes[k, :span, :n] = inputs.nodes[t0:t1]
        edges[k, :span, :n, :n] = inputs.edges[t0:t1]
        observed[k, :span, :n] = obs
        for name in LABELS:
            labels[name][k, :span, :n] = np.where(obs, getattr(sc, name)[t0:t1], -1)
        valid_time[k, :span] = True
        if starts is not None and sc.track_start is not None:
            starts[k, :span, :n] = sc.track_start[t0:t1]
        time_index[k, :span] = np.arange(t0, t1)
    return WindowBatch(
        node_features=torch.from_numpy(nodes), edge_features=torch.from_numpy(edges),
        observed=torch.from_numpy(observed), **{name: torch.from_numpy(v) for name, v in labels.items()},
        valid_time=torch.from_numpy(valid_time), reset=torch.full((b,), reset, dtype=torch.bool),
        time_index=torch.from_numpy(time_index), agent_ids=torch.from_numpy(agent_ids),
        scenario_ids=[inputs.scenario.scenario_id for inputs in group],
        track_start=torch.from_numpy(starts) if starts is not None else None,
    )


class WindowLoader:
    """Windows of ``window`` samples over groups of ``batch_size`` scenarios.

    Each pass (``iter``) is one epoch. With ``shuffle`` the scenario order of epoch e is the
    permutation of ``default_rng([seed, e])``, so the same seed gives the same sequence of
    epochs; without it, the given order. Groups are consecutive chunks of that order (the last
    may be smaller); within a group the windows come in time order. ``scenarios`` may be
    :class:`ScenarioInputs` of ``pipeline`` and ``observe`` (computed once by their owner) or
    graphs (their inputs are computed when their group comes, and dropped after it).
    """

    def __init__(self, scenarios: Sequence[ScenarioGraph | ScenarioInputs], pipeline: InputPipeline,
                 window: int = 20, batch_size: int = 16, observe: str = "full", shuffle: bool = True, seed: int = 0):
        if window < 1 or batch_size < 1:
            raise ValueError(f"window and batch_size must be >= 1, got {window}, {batch_size}")
        for item in scenarios:
            if isinstance(item, ScenarioInputs):
                if item.pipeline is not pipeline or item.observe != observe:
                    raise ValueError(f"inputs of {item.scenario.scenario_id} were computed with another "
                                     "pipeline or observation protocol")
            else:
                observation_mask(item, observe)  # raises for an unknown protocol or one the source lacks
        self.window = window
        self.batch_size = batch_size
        self.shuffle = shuffle
        self.seed = seed
        self.pipeline = pipeline
        self.observe = observe
        self.epoch = 0
        self._items = list(scenarios)

    def _groups(self, epoch: int) -> list[list[ScenarioGraph | ScenarioInputs]]:
        order = np.arange(len(self._items))
        if self.shuffle:
            order = np.random.default_rng([self.seed, epoch]).permutation(len(self._items))
        items = [self._items[i] for i in order]
        return [items[i:i + self.batch_size] for i in range(0, len(items), self.batch_size)]

    def __len__(self) -> int:
        """Batches in the next epoch."""
        return sum(-(-max(_graph(p).num_samples for p in g) // self.window) for g in self._groups(self.epoch))

    def __iter__(self) -> Iterator[WindowBatch]:
        groups = self._groups(self.epoch)
        self.epoch += 1
        for items in groups:
            group = [p if isinstance(p, ScenarioInputs) else scenario_inputs(p, self.pipeline, self.observe)
                     for p in items]
            t_max = max(p.scenario.num_samples for p in group)
            n_max = max(p.scenario.num_agents for p in group)
            for t0 in range(0, t_max, self.window):
                yield _window(group, t0, self.window, n_max, reset=t0 == 0)


def _graph(item: ScenarioGraph | ScenarioInputs) -> ScenarioGraph:
    return item.scenario if isinstance(item, ScenarioInputs) else item


def stream(scenario: ScenarioGraph, pipeline: InputPipeline, observe: str = "full") -> Iterator[WindowBatch]:
    """One scenario sample by sample: WindowBatch with B = 1, L = 1, ``reset`` on the first."""
    inputs = scenario_inputs(scenario, pipeline, observe)
    for t in range(scenario.num_samples):
        yield _window([inputs], t, 1, scenario.num_agents, reset=t == 0)
