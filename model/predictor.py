"""The streaming :class:`Predictor`: one sample of agent states in, current teams and intents out.

This is how a live system uses a trained model. Each :meth:`Predictor.step` takes the time and
the raw states (x, y, z, vx, vy, vz[, yaw]; m, m/s, rad, ENU) of the agents present at that
sample. Agents may appear and disappear at any sample:

- every agent id gets a *slot* the first time it is seen and keeps it for the rest of the
  stream, so its memory survives a gap exactly as in batch evaluation (an absent agent is simply
  not observed at that sample); the model state grows by zero-initialised slots when a new
  agent appears. A long-running stream may bound
  its slots with ``max_absence_samples``: the slot (and memory) of an agent absent for more
  samples than that is released, and the agent starts afresh if it comes back (unobserved slots
  never influence the others, so this changes nothing for the agents present);
- features come from the dataset's :class:`~mrtgn.dataset.features.OnlineFeatures` (the same
  formulas as the graph builder) normalised with the run's statistics, and are zeroed outside the
  present agents as the loader does;
- the model runs the sample with the carried state and decodes it into a partition and
  per-team intents. Two engines do this:

  - ``DenseEngine``, for models with a streaming plan (``model.stream_plan()``: the TGN
    encoder, hence MR-TGN, TGN and their ablations). It runs only the agents present, on
    (n, ...) numpy arrays without padding or masks, on the CPU whatever the model's device
    (one sample is ~130 small operations, where numpy's per-call cost is about half of
    torch's; :mod:`mrtgn.model.hostops`). It gathers their state rows, steps, and writes them
    back, so an absent agent's state is never touched. This is the fast path, against more
    than 900 aten operators for a padded window.
  - ``WindowEngine``, for every other model and as the reference. It runs ``model.forward``
    on a B = 1, L = 1 WindowBatch over every slot, on the model's device, and only the agents
    present are observed.

Because the models are causal, padding-invariant and permutation-equivariant, the outputs equal
``Run.predict_scenario`` on the same scenario up to float rounding (tested), with team labels
equal up to renaming.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from mrtgn.dataset.features import OnlineFeatures
from mrtgn.dataset.loader import WindowBatch
from mrtgn.dataset.pipeline import InputPipeline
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


class WindowEngine:
    """Runs ``model.forward`` on one-sample windows over every slot (any model), on the model's
    device. Its state is a (1, slots, ...) ``RecurrentState`` that grows with new agents (zero
    state) and keeps the slots that are not released."""

    def __init__(self, model: nn.Module, device: torch.device):
        self.model, self.device = model, device
        self.state = model.initial_state(1, 0, device)
        self.num_slots = 0

    def resize(self, num_slots: int) -> None:
        self.state = self.state.pad_agents(num_slots)
        self.num_slots = num_slots

    def keep(self, index: list[int]) -> None:
        self.state = self.state.select_agents(torch.tensor(index, dtype=torch.long))
        self.num_slots = len(index)

    def restart(self, slots: np.ndarray) -> None:
        """Zero the state of ``slots``: a new track starts there."""
        mask = torch.zeros((1, self.num_slots), dtype=torch.bool)
        mask[0, torch.from_numpy(slots)] = True
        self.state = self.state.reset_agents(mask)

    def step(self, x: np.ndarray, e: np.ndarray, slots: np.ndarray, slot_ids: list[int], sample: int,
             ordered: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
        """x (n, F), e (n, n, E) normalised, in the order of ``slots`` (n,; ``ordered`` when they
        increase) -> team, intent, intent_prob, role_probs over those agents, in that order."""
        s = len(slot_ids)
        node_x = np.zeros((1, 1, s, x.shape[-1]), dtype=np.float32)
        edge_x = np.zeros((1, 1, s, s, e.shape[-1]), dtype=np.float32)
        observed = np.zeros((1, 1, s), dtype=bool)
        node_x[0, 0, slots] = x
        edge_x[0, 0, slots[:, None], slots[None, :]] = e
        observed[0, 0, slots] = True
        unlabelled = torch.full((1, 1, s), -1, dtype=torch.long, device=self.device)
        window = WindowBatch(
            node_features=torch.from_numpy(node_x).to(self.device),
            edge_features=torch.from_numpy(edge_x).to(self.device),
            observed=torch.from_numpy(observed).to(self.device),
            team=unlabelled, intent=unlabelled, phase=unlabelled, role=unlabelled,
            valid_time=torch.ones((1, 1), dtype=torch.bool, device=self.device),
            reset=torch.tensor([sample == 0], device=self.device),
            time_index=torch.tensor([[sample]], dtype=torch.long, device=self.device),
            agent_ids=torch.tensor([slot_ids], dtype=torch.long, device=self.device),
            scenario_ids=["stream"],
        )
        out, self.state = self.model(window, self.state)
        team, intent, prob = self.model.decode(out, window.observed)
        index = torch.from_numpy(slots).to(self.device)
        role = out.role_probs[0, 0, index].cpu().numpy() if out.role_probs is not None else None
        return team[0, 0, index].cpu().numpy(), intent[0, 0, index].cpu().numpy(), \
            prob[0, 0, index].cpu().numpy(), role


class DenseEngine:
    """Runs ``model.stream_plan()`` on the agents present only (models with a streaming plan),
    in numpy on the CPU whatever the model's device (the plan copies the weights to the host
    once; :mod:`mrtgn.model.hostops` says why).

    The state holds ``model.stream_specs()`` as numpy ``rows`` (slots, ...). Each sample gathers
    the rows of the agents present, steps, and writes the rows back (this engine owns the
    arrays); when every slot is present in order, the plan updates ``rows`` itself. The agents
    are taken in slot order, so team labels are numbered exactly as in batch evaluation. The
    plan holds the weights of the moment the engine was made (:meth:`Predictor.reset` makes a
    new one).
    """

    def __init__(self, model: nn.Module, device: torch.device):
        # ``device`` is not read: the engines share one constructor, and this one runs on the CPU
        self.model, self.plan = model, model.stream_plan()
        self.rows = {name: np.zeros((0, *spec.shape), dtype=torch.empty((), dtype=spec.dtype).numpy().dtype)
                     for name, spec in model.stream_specs().items()}
        self.num_slots = 0

    def resize(self, num_slots: int) -> None:
        """New slots start from the zero state."""
        self.rows = {name: np.concatenate([v, np.zeros((num_slots - v.shape[0], *v.shape[1:]), dtype=v.dtype)])
                     for name, v in self.rows.items()}
        self.num_slots = num_slots

    def keep(self, index: list[int]) -> None:
        self.rows = {name: v[index] for name, v in self.rows.items()}
        self.num_slots = len(index)

    def restart(self, slots: np.ndarray) -> None:
        """Zero the rows of ``slots``: a new track starts there."""
        for value in self.rows.values():
            value[slots] = 0

    def step(self, x: np.ndarray, e: np.ndarray, slots: np.ndarray, slot_ids: list[int], sample: int,
             ordered: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
        n = len(slots)
        if n == 0:
            empty = np.zeros((0,), dtype=np.int64)
            role = np.zeros((0, self.model.config.num_prototypes), np.float32) if self.model.roles is not None else None
            return empty, empty, np.zeros((0, self.model.num_intents), np.float32), role
        order = None
        if n > 1 and not ordered:
            order = np.argsort(slots)
            slots, x, e = slots[order], x[order], e[order][:, order]
        if n == self.num_slots and slots[-1] == n - 1:
            # every slot present, in order (the steady state): the plan works on the rows themselves
            out = self.plan(x, e, self.rows, sample)
        else:
            rows = {name: v[slots] for name, v in self.rows.items()}
            out = self.plan(x, e, rows, sample)
            for name, value in rows.items():
                self.rows[name][slots] = value
        if order is None:
            return out
        back = np.argsort(order)  # back to the caller's order
        return out.team[back], out.intent[back], out.intent_prob[back], \
            out.role_probs[back] if out.role_probs is not None else None


class Predictor:
    """Stateful, sample-by-sample inference with a trained model (see the module docstring).

    ``device``: where the window engine runs the model (default: where its weights are); the
    dense engine runs on the CPU in numpy either way, and outputs are numpy on the CPU.

    ``engine``: ``"auto"`` (the dense engine where the model has a streaming step, else the
    window engine), ``"dense"`` or ``"window"``. The model's weights must not change while a
    predictor uses it (call :meth:`reset` after changing them).
    """

    def __init__(self, model: nn.Module, normalization: InputPipeline, device: torch.device | str | None = None,
                 max_absence_samples: int | None = None, engine: str = "auto"):
        if max_absence_samples is not None and max_absence_samples < 0:
            raise MrtgnError(f"must be >= 0 or None, got {max_absence_samples}", field="max_absence_samples")
        dense = model.stream_specs() is not None
        if engine not in ("auto", *ENGINES) or (engine == "dense" and not dense):
            raise MrtgnError(f"unknown engine {engine!r} for model {model.name!r}: choose from "
                             f"{', '.join(['auto', 'dense', 'window'] if dense else ['auto', 'window'])}",
                             field="engine")
        self.engine_name = ("dense" if dense else "window") if engine == "auto" else engine
        self.model = model.eval()
        self.normalization = normalization
        # where the model's weights are, unless told (the inputs are moved there each step)
        self.device = torch.device(device) if device is not None else next(model.parameters()).device
        self.max_absence_samples = max_absence_samples
        self.reset()

    def reset(self) -> None:
        """Forget every agent and all memory (a new scenario starts)."""
        self._features = OnlineFeatures()
        self._slots: dict[int, int] = {}
        self._slot_ids: list[int] = []
        self._last_seen = np.zeros(0, dtype=np.int64)  # the sample each slot's agent was last present at
        self._engine = ENGINES[self.engine_name](self.model, self.device)
        self._samples = 0

    @property
    def num_slots(self) -> int:
        """Distinct agents seen since the last reset."""
        return len(self._slot_ids)

    @torch.inference_mode()
    def step(self, time_s: float, agent_ids, states, track_start=None) -> PredictorOutput:
        """Feed the sample at ``time_s`` (s, increasing): ``agent_ids (n,)`` and ``states (n, 6|7)``;
        ``track_start (n,)`` bool, where given, marks the agents whose id is a new track from this
        sample on (a tracker's reused slot): their memory is reset first, as in batch windows
        with the graph's ``track_start``."""
        ids = np.asarray(agent_ids, dtype=np.int64).reshape(-1)
        states = np.asarray(states, dtype=np.float64)
        n = ids.shape[0]
        if states.ndim != 2 or states.shape[0] != n or states.shape[1] not in (6, 7):
            raise MrtgnError(f"expected states of shape ({n}, 6|7) for {n} agents, got {states.shape}",
                             field="states")
        id_list = ids.tolist()
        if len(set(id_list)) != n:
            raise MrtgnError("an agent id appears twice in one sample", field="agent_ids")
        if not math.isfinite(states.sum()) and not np.isfinite(states).all():  # a finite sum: all finite
            raise MrtgnError("non-finite agent state", field="states")
        try:
            nodes, edges, _ = self._features.update(float(time_s), ids, states)  # (n, 10), (n, n, 11)
        except ValueError as err:
            raise MrtgnError(str(err), field="time_s") from None
        slots, ordered = self._assign_slots(id_list)  # (n,), whether the slots increase
        if track_start is not None:
            starts = np.asarray(track_start, dtype=bool).reshape(-1)
            if starts.shape[0] != n:
                raise MrtgnError(f"expected {n} track_start flags, got {starts.shape[0]}", field="track_start")
            if starts.any():
                self._engine.restart(slots[starts])
        x, e = self.normalization.apply(nodes, edges)  # the run's feature set, normalised
        e.reshape(n * n, e.shape[-1])[:: n + 1] = 0.0  # no self-edges, as in the graph files
        team, intent, prob, role = self._engine.step(x, e, slots, self._slot_ids, self._samples, ordered)
        self._samples += 1
        return PredictorOutput(time_s=float(time_s), agent_ids=ids, team=team, intent=intent,
                               intent_prob=prob, role_probs=role)

    def _assign_slots(self, id_list: list[int]) -> tuple[np.ndarray, bool]:
        if self.max_absence_samples is not None:
            self._release_absent()
        slot_of = self._slots
        for agent in id_list:
            if agent not in slot_of:
                slot_of[agent] = len(self._slot_ids)
                self._slot_ids.append(agent)
        if len(self._slot_ids) > self._last_seen.shape[0]:
            self._last_seen = np.concatenate(
                [self._last_seen, np.full(len(self._slot_ids) - self._last_seen.shape[0], self._samples)])
            self._engine.resize(self.num_slots)
        slots = np.array([slot_of[a] for a in id_list], dtype=np.int64)
        self._last_seen[slots] = self._samples
        return slots, bool((slots[1:] > slots[:-1]).all())

    def _release_absent(self) -> None:
        """Drop the slots of agents absent for more than ``max_absence_samples`` samples."""
        keep = np.flatnonzero(self._samples - 1 - self._last_seen <= self.max_absence_samples)
        if len(keep) == self.num_slots:
            return
        self._slot_ids = [self._slot_ids[k] for k in keep]
        self._last_seen = self._last_seen[keep]
        self._slots = {agent: k for k, agent in enumerate(self._slot_ids)}
        self._engine.keep(keep.tolist())


ENGINES: dict[str, type] = {"dense": DenseEngine, "window": WindowEngine}
"""``Predictor(engine=...)`` -> engine class."""
