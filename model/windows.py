"""The one loop over WindowBatches that carries model state (TBPTT), shared by training,
validation and batch prediction.

State is reset (``model.initial_state``) on the first window of every scenario group
(``batch.reset``) and otherwise carried from the previous window *detached*, so gradients never
flow across a window boundary (truncated back-propagation through time, one window = 20 samples)
while memory persists over the whole scenario.
"""

from __future__ import annotations

from typing import Any, Iterable, Iterator

import torch
from torch import nn


def carried_windows(model: nn.Module, batches: Iterable[Any], device: torch.device | str = "cpu") -> Iterator[tuple[Any, Any]]:
    """Yield ``(batch, out)`` for each window, running ``model`` with carried, detached state.

    The caller may back-propagate through ``out`` before asking for the next window: the state is
    detached only when the next window starts.
    """
    state = None
    for batch in batches:
        batch = batch.to(device)
        if batch.reset.all() or state is None:
            batch_size, num_agents = batch.observed.shape[0], batch.observed.shape[2]
            state = model.initial_state(batch_size, num_agents, device)
        elif batch.reset.any():
            raise ValueError("a window batch mixes reset and carried scenarios")
        else:
            state = state.detach()
        out, state = model(batch, state)
        yield batch, out
