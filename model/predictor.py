"""The streaming :class:`Predictor`: one sample of agent states in, current teams and intents out.

This is how a live system uses a trained model. Each :meth:`Predictor.step` takes the time and
the raw states (x, y, z, vx, vy, vz[, yaw]; m, m/s, rad, ENU) of the agents present at that
sample. Agents may appear and disappear at any sample:

- every agent id gets a *slot* the first time it is seen and keeps it for the rest of the
  stream, so its memory survives a gap exactly as in batch evaluation (an absent agent is simply
  not observed at that sample); the model state grows by zero-initialised slots
  (``RecurrentState.pad_agents``) when a new agent appears. A long-running stream may bound
  its slots with ``max_absence_samples``: the slot (and memory) of an agent absent for more
  samples than that is released, and the agent starts afresh if it comes back (unobserved slots
  never influence the others, so this changes nothing for the agents present);
- features come from the dataset's :class:`~mrtgn.dataset.features.OnlineFeatures` (the same
  formulas as the graph builder) normalised with the run's statistics, and are zeroed outside the
  present agents as the loader does;
- the model runs one L = 1 window with the carried state, and ``model.decode`` turns its output
  into a partition and per-team intents.

Because the models are causal, padding-invariant and permutation-equivariant, the outputs equal
``Run.predict_scenario`` on the same scenario up to float rounding (tested), with team labels
equal up to renaming.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from mrtgn.dataset.features import OnlineFeatures
from mrtgn.dataset.loader import WindowBatch
from mrtgn.dataset.normalization import Normalization
from mrtgn.errors import MrtgnError
from mrtgn.labels import INTENT_NAMES


@dataclass(frozen=True)
class AgentIntent:
    """An agent's current intent: the most likely name and the distribution over INTENT_NAMES."""

    name: str
    probs: np.ndarray  # (5,) float32, in INTENT_NAMES order


@dataclass(frozen=True)
class PredictorOutput:
    """The model's view after one sample, for the agents present at that sample."""

    time_s: float
    agent_ids: np.ndarray  # (n,) int64, in the order given to ``step``
    team: np.ndarray  # (n,) int64: team label 0..M-1 (-1 for a model without team head)
    intent: np.ndarray  # (n,) int64: index into INTENT_NAMES
    intent_prob: np.ndarray  # (n, 5) float32
    role_probs: np.ndarray | None  # (n, K) float32, or None without a role module

    @property
    def teams(self) -> dict[int, int]:
        """agent id -> team label."""
        return {int(a): int(t) for a, t in zip(self.agent_ids, self.team)}

    @property
    def intents(self) -> dict[int, AgentIntent]:
        """agent id -> intent name and probabilities."""
        return {int(a): AgentIntent(INTENT_NAMES[int(k)], p)
                for a, k, p in zip(self.agent_ids, self.intent, self.intent_prob)}


class Predictor:
    """Stateful, sample-by-sample inference with a trained model (see the module docstring)."""

    def __init__(self, model: nn.Module, normalization: Normalization, device: torch.device | str = "cpu",
                 max_absence_samples: int | None = None):
        if max_absence_samples is not None and max_absence_samples < 0:
            raise MrtgnError(f"must be >= 0 or None, got {max_absence_samples}", field="max_absence_samples")
        self.model = model.eval()
        self.normalization = normalization
        self.device = torch.device(device)
        self.max_absence_samples = max_absence_samples
        self.reset()

    def reset(self) -> None:
        """Forget every agent and all memory (a new scenario starts)."""
        self._features = OnlineFeatures()
        self._slots: dict[int, int] = {}
        self._slot_ids: list[int] = []
        self._last_seen: list[int] = []  # sample index at which each slot's agent was last present
        self._state = self.model.initial_state(1, 0, self.device)
        self._samples = 0

    @property
    def num_slots(self) -> int:
        """Distinct agents seen since the last reset."""
        return len(self._slot_ids)

    @torch.inference_mode()
    def step(self, time_s: float, agent_ids, states) -> PredictorOutput:
        """Feed the sample at ``time_s`` (s, increasing): ``agent_ids (n,)`` and ``states (n, 6|7)``."""
        ids = np.asarray(agent_ids, dtype=np.int64).reshape(-1)
        states = np.asarray(states, dtype=np.float64)
        if states.ndim != 2 or states.shape[0] != ids.shape[0] or states.shape[1] not in (6, 7):
            raise MrtgnError(f"expected states of shape ({ids.shape[0]}, 6|7) for {ids.shape[0]} agents, "
                             f"got {states.shape}", field="states")
        if len(np.unique(ids)) != len(ids):
            raise MrtgnError("an agent id appears twice in one sample", field="agent_ids")
        if not np.isfinite(states).all():
            raise MrtgnError("non-finite agent state", field="states")
        try:
            nodes, edges, _ = self._features.update(float(time_s), ids, states)  # (n, 10), (n, n, 11)
        except ValueError as err:
            raise MrtgnError(str(err), field="time_s") from None
        slots = self._assign_slots(ids)  # (n,)
        window = self._window(nodes, edges, slots)
        out, self._state = self.model(window, self._state)
        team, intent, prob = self.model.decode(out, window.observed)
        self._samples += 1
        role = out.role_probs[0, 0, slots].cpu().numpy() if out.role_probs is not None else None
        return PredictorOutput(
            time_s=float(time_s), agent_ids=ids,
            team=team[0, 0, slots].cpu().numpy().astype(np.int64),
            intent=intent[0, 0, slots].cpu().numpy().astype(np.int64),
            intent_prob=prob[0, 0, slots].cpu().numpy().astype(np.float32),
            role_probs=role,
        )

    def _assign_slots(self, ids: np.ndarray) -> np.ndarray:
        if self.max_absence_samples is not None:
            self._release_absent()
        for agent in ids:
            if int(agent) not in self._slots:
                self._slots[int(agent)] = len(self._slot_ids)
                self._slot_ids.append(int(agent))
                self._last_seen.append(self._samples)
        if self.num_slots > self._state.num_agents:
            self._state = self._state.pad_agents(self.num_slots)
        slots = np.array([self._slots[int(a)] for a in ids], dtype=np.int64)
        for k in slots:
            self._last_seen[k] = self._samples
        return slots

    def _release_absent(self) -> None:
        """Drop the slots of agents absent for more than ``max_absence_samples`` samples."""
        keep = [k for k, seen in enumerate(self._last_seen)
                if self._samples - 1 - seen <= self.max_absence_samples]
        if len(keep) == self.num_slots:
            return
        self._slot_ids = [self._slot_ids[k] for k in keep]
        self._last_seen = [self._last_seen[k] for k in keep]
        self._slots = {agent: k for k, agent in enumerate(self._slot_ids)}
        if self._state.num_agents:
            self._state = self._state.select_agents(torch.tensor(keep, dtype=torch.long))

    def _window(self, nodes: np.ndarray, edges: np.ndarray, slots: np.ndarray) -> WindowBatch:
        """A B = 1, L = 1 WindowBatch over every slot; only the present agents are observed."""
        s, n = self.num_slots, len(slots)
        node_x = np.zeros((1, 1, s, nodes.shape[-1]), dtype=np.float32)
        edge_x = np.zeros((1, 1, s, s, edges.shape[-1]), dtype=np.float32)
        observed = np.zeros((1, 1, s), dtype=bool)
        node_x[0, 0, slots] = self.normalization.apply_nodes(nodes)
        off_diagonal = ~np.eye(n, dtype=bool)
        edge_x[0, 0, slots[:, None], slots[None, :]] = self.normalization.apply_edges(edges) * off_diagonal[..., None]
        observed[0, 0, slots] = True
        unlabelled = torch.full((1, 1, s), -1, dtype=torch.long, device=self.device)
        return WindowBatch(
            node_features=torch.from_numpy(node_x).to(self.device),
            edge_features=torch.from_numpy(edge_x).to(self.device),
            observed=torch.from_numpy(observed).to(self.device),
            team=unlabelled, intent=unlabelled, phase=unlabelled, role=unlabelled,
            valid_time=torch.ones((1, 1), dtype=torch.bool, device=self.device),
            reset=torch.tensor([self._samples == 0], device=self.device),
            time_index=torch.tensor([[self._samples]], dtype=torch.long, device=self.device),
            agent_ids=torch.tensor([self._slot_ids], dtype=torch.long, device=self.device),
            scenario_ids=["stream"],
        )
