"""The recurrent state a model carries from one window (or one sample) to the next.

Every model keeps what it needs from the past in named tensors whose first two axes are
(batch, agent): TGN memory and the raw message store, the role module's behaviour window, the
windowed baselines' last W-1 per-sample embeddings, LSTM states. The initial value of every
field is zero (False for masks), so ``reset`` just zeroes the rows of the scenarios that start.
State objects are immutable: models return a new one.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import torch
from torch import Tensor


@dataclass(frozen=True)
class StateSpec:
    """Shape (after the (batch, agent) axes) and dtype of one state field."""

    shape: tuple[int, ...] = ()
    dtype: torch.dtype = torch.float32


@dataclass(frozen=True)
class RecurrentState:
    """Named (B, N, ...) tensors carried across windows."""

    tensors: Mapping[str, Tensor] = field(default_factory=dict)

    @classmethod
    def zeros(cls, specs: Mapping[str, StateSpec], batch_size: int, num_agents: int,
              device: torch.device | str = "cpu") -> "RecurrentState":
        return cls({name: torch.zeros((batch_size, num_agents, *spec.shape), dtype=spec.dtype,
                                      device=device) for name, spec in specs.items()})

    def __getitem__(self, name: str) -> Tensor:
        return self.tensors[name]

    def __contains__(self, name: str) -> bool:
        return name in self.tensors

    def keys(self):
        return self.tensors.keys()

    @property
    def batch_size(self) -> int:
        return next(iter(self.tensors.values())).shape[0] if self.tensors else 0

    @property
    def num_agents(self) -> int:
        return next(iter(self.tensors.values())).shape[1] if self.tensors else 0

    def replace(self, **tensors: Tensor) -> "RecurrentState":
        """A copy with some fields replaced."""
        unknown = set(tensors) - set(self.tensors)
        if unknown:
            raise KeyError(f"unknown state fields {sorted(unknown)}")
        return RecurrentState({**self.tensors, **tensors})

    def detach(self) -> "RecurrentState":
        """Cut the autograd graph (between training windows: truncated BPTT)."""
        return RecurrentState({k: v.detach() for k, v in self.tensors.items()})

    def reset(self, mask: Tensor) -> "RecurrentState":
        """Zero the state of the batch rows where ``mask`` (B,) is True (a scenario starts)."""
        if not bool(mask.any()):
            return self
        out = {}
        for name, value in self.tensors.items():
            keep = ~mask.to(value.device).view(-1, *([1] * (value.dim() - 1)))
            out[name] = value & keep if value.dtype == torch.bool else value * keep.to(value.dtype)
        return RecurrentState(out)

    def reset_agents(self, mask: Tensor) -> "RecurrentState":
        """Zero the state of the (batch, agent) rows where ``mask`` (B, N) is True: a new track
        starts in that agent slot, which from then on is a new agent."""
        if not bool(mask.any()):
            return self
        out = {}
        for name, value in self.tensors.items():
            keep = ~mask.to(value.device).view(*mask.shape, *([1] * (value.dim() - 2)))
            out[name] = value & keep if value.dtype == torch.bool else value * keep.to(value.dtype)
        return RecurrentState(out)

    def to(self, device: torch.device | str) -> "RecurrentState":
        return RecurrentState({k: v.to(device) for k, v in self.tensors.items()})

    def pad_agents(self, num_agents: int) -> "RecurrentState":
        """Grow the agent axis to ``num_agents`` with initial (zero) state for the new slots
        (a streaming predictor meeting a new agent)."""
        out = {}
        for name, value in self.tensors.items():
            extra = num_agents - value.shape[1]
            if extra < 0:
                raise ValueError(f"cannot shrink the agent axis from {value.shape[1]} to {num_agents}")
            pad = torch.zeros((value.shape[0], extra, *value.shape[2:]), dtype=value.dtype,
                              device=value.device)
            out[name] = torch.cat([value, pad], dim=1)
        return RecurrentState(out)

    def select_agents(self, index: Tensor) -> "RecurrentState":
        """Keep (and reorder) the agent slots ``index`` (LongTensor over the agent axis)."""
        return RecurrentState({k: v.index_select(1, index.to(v.device)) for k, v in self.tensors.items()})
