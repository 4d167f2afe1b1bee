"""Synthetic, learnable window batches with the fields of ``mrtgn.dataset.loader.WindowBatch``,
for model tests and benchmarks that must not depend on the simulator.

Each scenario has teams of 1-4 agents; a team shares a random offset and drift (so team mates
have small pairwise edge differences) and an intent class, written into the node features as a
fixed class pattern (scale 3) plus noise. Edge i -> j holds x_j - x_i (10 values) and their
norm, matching the 11 edge features of the real graphs in shape only.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import torch
from torch import Tensor

NODE_DIM, EDGE_DIM, NUM_INTENTS = 10, 11, 5


@dataclass
class SyntheticWindow:
    """Duck-typed WindowBatch (see docs/architecture.md section 3)."""

    node_features: Tensor   # (B, L, N, F)
    edge_features: Tensor   # (B, L, N, N, E)
    observed: Tensor        # (B, L, N) bool
    team: Tensor            # (B, L, N) long
    intent: Tensor          # (B, L, N) long
    phase: Tensor           # (B, L, N) long
    role: Tensor            # (B, L, N) long
    valid_time: Tensor      # (B, L) bool
    reset: Tensor           # (B,) bool
    time_index: Tensor      # (B, L) long
    agent_ids: Tensor       # (B, N) long
    scenario_ids: list[str]
    track_start: Tensor | None = None  # (B, L, N) bool: a new track in a reused slot; None: none

    def to(self, device: torch.device | str) -> "SyntheticWindow":
        return replace(self, **{k: v.to(device) for k, v in vars(self).items() if isinstance(v, Tensor)})

    def slice_time(self, start: int, stop: int) -> "SyntheticWindow":
        """Samples [start, stop) of this window; ``reset`` only if ``start == 0``."""
        out = {}
        for k, v in vars(self).items():
            if k in ("reset", "agent_ids", "scenario_ids") or v is None:
                out[k] = v
            else:
                out[k] = v[:, start:stop]
        out["reset"] = self.reset & (start == 0)
        return SyntheticWindow(**out)


def edges_from_nodes(x: Tensor, observed: Tensor) -> Tensor:
    """(B, T, N, F) -> (B, T, N, N, F+1): x_j - x_i and its norm, zero unless both observed."""
    diff = x[..., None, :, :] - x[..., :, None, :]
    e = torch.cat([diff, diff.norm(dim=-1, keepdim=True)], dim=-1)
    both = observed[..., :, None] & observed[..., None, :]
    return e * both[..., None]


def synthetic_scenarios(batch_size: int, num_agents: int, num_samples: int, seed: int = 0,
                        noise: float = 0.3, active_fraction: float = 1.0) -> SyntheticWindow:
    """One batch of whole scenarios (L = num_samples, reset = True)."""
    gen = torch.Generator().manual_seed(seed)
    b, n, t = batch_size, num_agents, num_samples
    patterns = torch.randn(NUM_INTENTS, NODE_DIM, generator=torch.Generator().manual_seed(1234))
    team = torch.zeros(b, n, dtype=torch.long)
    intent = torch.zeros(b, n, dtype=torch.long)
    for row in range(b):
        slot, tid = 0, 0
        while slot < n:
            size = int(torch.randint(1, 5, (1,), generator=gen))
            team[row, slot:slot + size] = tid
            intent[row, slot:slot + size] = int(torch.randint(0, NUM_INTENTS, (1,), generator=gen))
            slot, tid = slot + size, tid + 1
    per_team = torch.randn(b, n + 1, 2, NODE_DIM, generator=gen)             # offset, drift per team id
    offset, drift = torch.gather(per_team, 1, team[..., None, None].expand(-1, -1, 2, NODE_DIM)).unbind(2)
    steps = torch.arange(t, dtype=torch.float32)[None, :, None, None] / max(t, 1)
    x = (offset[:, None] + drift[:, None] * steps + 3.0 * patterns[intent][:, None]
         + noise * torch.randn(b, t, n, NODE_DIM, generator=gen))
    observed = torch.rand(b, t, n, generator=gen) < active_fraction
    x = x * observed[..., None]
    e = edges_from_nodes(x, observed)
    team_t = torch.where(observed, team[:, None].expand(-1, t, -1), -1)
    intent_t = torch.where(observed, intent[:, None].expand(-1, t, -1), -1)
    return SyntheticWindow(
        node_features=x, edge_features=e, observed=observed, team=team_t, intent=intent_t,
        phase=torch.where(observed, 1, -1), role=torch.full((b, t, n), -1, dtype=torch.long),
        valid_time=torch.ones(b, t, dtype=torch.bool), reset=torch.ones(b, dtype=torch.bool),
        time_index=torch.arange(t)[None].expand(b, -1).clone(),
        agent_ids=torch.arange(n)[None].expand(b, -1).clone(),
        scenario_ids=[f"synthetic-{seed}-{i}" for i in range(b)])
