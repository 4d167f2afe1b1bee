"""TGN node memory: the raw message function and the GRU memory updater, each with its
one-sample numpy plan (``dense_plan``) beside it."""

from __future__ import annotations

from typing import Callable

import numpy as np
import torch
from torch import Tensor, nn

from mrtgn.model import hostops as hx


class MessageFunction(nn.Module):
    """Raw messages m_{u->i} = MLP_m(z_u, z_i, e_ui) = W_2 ReLU(W_s z_u + W_r z_i + W_e e_ui + b_1)
    + b_2, and their mean over the senders u active with i: m_bar_i = (1/|N(i)|) sum_u m_{u->i}.

    W_2 is linear, so it is applied after the mean (exact, N times cheaper). Returns
    (m_bar (B, N, Dm), has_message (B, N)): a node with no active neighbour receives nothing.
    """

    def __init__(self, embed_dim: int, edge_dim: int, message_dim: int):
        super().__init__()
        self.message_dim = message_dim
        # rows [0, Dm) = W_s, [Dm, 2Dm) = W_r, computed in one matmul; b_1 = sum of their biases
        self.nodes = nn.Linear(embed_dim, 2 * message_dim)
        self.edge = nn.Linear(edge_dim, message_dim, bias=False)
        self.out = nn.Linear(message_dim, message_dim)

    @staticmethod
    def mean_weights(mask: Tensor, dtype: torch.dtype = torch.float32) -> tuple[Tensor, Tensor]:
        """(..., I, U) symmetric pair mask -> the receivers' averaging weights 1 / |N(i)| over
        their senders (..., I, U) and has_message (..., I). Any leading shape: the recurrent
        encoders compute them for a whole window at once."""
        m = mask.to(dtype)
        count = m.sum(-1)
        return m / count.clamp(min=1.0)[..., None], count > 0

    def forward(self, z: Tensor, e: Tensor, mask: Tensor) -> tuple[Tensor, Tensor]:
        """z (B, N, D), e (B, N, N, E) with e[b, u, i] = edge u -> i, mask (B, N, N) symmetric."""
        return self.aggregate(z, e, *self.mean_weights(mask, z.dtype))

    def aggregate(self, z: Tensor, e: Tensor, weights: Tensor, has_message: Tensor,
                  e_receiver: Tensor | None = None) -> tuple[Tensor, Tensor]:
        """``forward`` with precomputed ``mean_weights``; ``e_receiver`` is e.transpose(1, 2)
        when the caller holds it contiguous (the same values: one copy per window, not per sample)."""
        b, n, _ = z.shape
        # receiver-major layout [b, i, u] so that the mean over senders is one batched matmul
        sender, receiver = self.nodes(z).split(self.message_dim, dim=-1)      # (B, N, Dm) each
        hidden = self.edge(e.transpose(1, 2) if e_receiver is None else e_receiver)  # (B, I, U, Dm)
        hidden += sender[:, None, :, :]
        hidden += receiver[:, :, None, :]
        hidden = torch.relu_(hidden)
        w = weights.reshape(b * n, 1, n)                                      # (B*I, 1, U)
        mean_hidden = torch.bmm(w, hidden.reshape(b * n, n, -1)).view(b, n, -1)  # (B, I, Dm)
        return self.out(mean_hidden), has_message

    def dense_plan(self) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
        """m_bar for one sample whose n >= 2 agents are all observed, as a numpy closure over the
        transposed weights: (z (n, D), e (n, n, E)) -> (n, Dm), the mean over the n - 1 other
        agents (no padding, no masks; see ``NeighbourAggregator.dense_plan``)."""
        dm = self.message_dim
        (nodes_w, nodes_b), (edge_w, _), (out_w, out_b) = (hx.linear_weights(layer) for layer in
                                                           (self.nodes, self.edge, self.out))

        def message(z: np.ndarray, e: np.ndarray) -> np.ndarray:
            n = z.shape[0]
            sender_receiver = hx.linear(z, nodes_w, nodes_b)                  # (n, 2 Dm)
            # sender-major [u, i] (e's own layout, no transposed copy); the mean over u != i
            # is the sum over u minus the diagonal term
            hidden = hx.pair_hidden(e, edge_w, None, sender_receiver[:, :dm], sender_receiver[:, dm:])  # (U, I, Dm)
            total = hidden.sum(0) - hidden.diagonal(axis1=0, axis2=1).T       # (I, Dm)
            total = total @ out_w
            total *= 1.0 / (n - 1)
            total += out_b
            return total

        return message


class NodeMemory(nn.Module):
    """TGN memory updater: s_i <- GRU(m_bar_i, s_i) for the nodes that interact now (observed
    with at least one observed neighbour: the paper updates "only nodes that participate in at
    least one interaction event within the batch") and hold pending messages from an earlier
    sample; every other memory row is left untouched."""

    def __init__(self, message_dim: int, memory_dim: int):
        super().__init__()
        self.gru = nn.GRUCell(message_dim, memory_dim)

    def forward(self, memory: Tensor, pending: Tensor, pending_mask: Tensor, interacting: Tensor) -> Tensor:
        b, n, d = memory.shape
        updated = self.gru(pending.reshape(b * n, -1), memory.reshape(b * n, d)).view(b, n, d)
        return torch.where((pending_mask & interacting)[..., None], updated, memory)

    def dense_plan(self) -> Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]:
        """``forward`` for n agents that all interact now, as a numpy closure:
        (memory (n, M), pending (n, Dm), pending_mask (n,)) -> memory (n, M). The GRU cell of
        ``nn.GRUCell``: r, z = sigmoid(W_i{r,z} x + W_h{r,z} s + b), c = tanh(W_in x + b_in +
        r (W_hn s + b_hn)), s' = (1 - z) c + z s."""
        m = self.gru.hidden_size
        w_ih, w_hh = hx.host(self.gru.weight_ih.T), hx.host(self.gru.weight_hh.T)   # (Dm, 3M), (M, 3M)
        b_ih, b_hh = hx.host(self.gru.bias_ih), hx.host(self.gru.bias_hh)

        def update(memory: np.ndarray, pending: np.ndarray, pending_mask: np.ndarray) -> np.ndarray:
            gi = pending @ w_ih
            gi += b_ih
            gh = memory @ w_hh
            gh += b_hh
            rz = hx.expit(gi[:, :2 * m] + gh[:, :2 * m])                     # (n, 2M): r, z
            c = np.tanh(gi[:, 2 * m:] + rz[:, :m] * gh[:, 2 * m:])
            new = c + rz[:, m:] * (memory - c)
            return new if pending_mask.all() else np.where(pending_mask[:, None], new, memory)

        return update
