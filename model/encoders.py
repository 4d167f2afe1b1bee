"""Encoders: TGN (of TGN and MR-TGN) and the paper's baselines, each a small composition of the
parts in ``aggregation`` and ``memory``. (MR-TGN = the TGN encoder + the meta-role module, which
``network`` adds.)

An encoder maps one window of inputs plus its carried state to per-sample embeddings:
``forward(x (B, L, N, F), e (B, L, N, N, E), observed (B, L, N), state) -> (z (B, L, N, D),
state)``. Every encoder is strictly causal: the output at sample t depends on samples <= t only,
through the window and through the state (which holds exactly what later samples need), so a
scenario run window by window or one sample at a time gives the same outputs. Unobserved agents
(padding, not yet spawned, hidden) send and receive nothing and their state rows are untouched;
their outputs are computed but meaningless (heads and losses ignore them).
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from mrtgn.model.config import ModelConfig
from mrtgn.model.aggregation import AGGREGATORS, CausalWindowAttention, EdgeEncoder, causal_conv_window, pair_mask
from mrtgn.model.memory import MessageFunction, NodeMemory
from mrtgn.model.state import RecurrentState, StateSpec


class Encoder(nn.Module):
    """Base class: ``state_specs`` names the carried state; ``forward`` runs one window and
    returns the coordination embeddings z (B, L, N, D) and the new state."""

    def state_specs(self) -> dict[str, StateSpec]:
        return {}

    def forward(self, x: Tensor, e: Tensor, observed: Tensor, state: RecurrentState
                ) -> tuple[Tensor, RecurrentState]:
        raise NotImplementedError

    def stream_specs(self) -> dict[str, StateSpec] | None:
        """The per-agent state of :meth:`stream_plan`, or None: this encoder has no streaming
        plan, and streaming inference runs ``forward`` on one-sample windows instead."""
        return None

    def stream_plan(self) -> Callable[[np.ndarray, np.ndarray, dict[str, np.ndarray]], np.ndarray]:
        """One sample, only the n agents observed at it, as a numpy closure over host copies of
        the weights (:mod:`mrtgn.model.hostops`): (x (n, F), e (n, n, E), rows) -> z (n, D).
        ``rows`` holds those agents' state (leading axis n), updated in place; the caller gathers
        and writes back the rows, so an absent agent's state is never touched. Equal to
        ``forward`` on that sample up to float rounding."""
        raise NotImplementedError


def _flatten_time(x: Tensor) -> Tensor:
    """(B, L, ...) -> (B*L, ...): per-sample modules see every sample of the window at once."""
    return x.reshape(x.shape[0] * x.shape[1], *x.shape[2:])


def _window_sequence(hist: Tensor, hist_valid: Tensor, new: Tensor, new_valid: Tensor
                     ) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """Append a window's per-sample embeddings new (B, L, N, D) to the carried last W-1 ones
    hist (B, N, W-1, D): returns seq (B, N, W-1+L, D), its validity, and the new history."""
    w1 = hist.shape[2]
    seq = torch.cat([hist, (new * new_valid[..., None]).transpose(1, 2)], dim=2)
    seq_valid = torch.cat([hist_valid, new_valid.transpose(1, 2)], dim=2)
    return seq, seq_valid, seq[:, :, seq.shape[2] - w1:], seq_valid[:, :, seq.shape[2] - w1:]


class TGNEncoder(Encoder):
    """TGN encoder (the encoder of TGN and of MR-TGN; the role module is added by the model).

    Per sample t, strictly causal (paper "TGN for Coordination Representation Learning"):
    (i) s_i <- GRU(m_bar_i, s_i) for the nodes that interact at t (observed, with at least one
    observed neighbour) and hold messages from their last interacting sample (the raw message
    store keeps the mean message of that sample); every other memory is untouched; (ii) c_i = [s_i || x_i^t], z_i = multi-head temporal
    attention over the observed neighbours with edge-aware keys/values; (iii) m_{u->i} =
    MLP_m(z_u, z_i, e_ui) averaged per receiver and stored for the next sample. No memory update
    uses the messages of the current sample, so the output at t never sees t's own messages.

    Switches: ``use_node_memory`` False drops memory and messages (c_i = x_i);
    ``use_attention`` False replaces attention by the mean of the same value projections.
    """

    def __init__(self, config: ModelConfig, node_dim: int, edge_dim: int):
        super().__init__()
        self.config = config
        node_in = node_dim + (config.memory_dim if config.use_node_memory else 0)
        edge_encoder = EdgeEncoder(edge_dim, config.embed_dim)
        self.aggregator = AGGREGATORS[config.use_attention](node_in, edge_encoder, config.embed_dim,
                                                            config.num_heads)
        if config.use_node_memory:
            self.message = MessageFunction(config.embed_dim, edge_dim, config.message_dim)
            self.memory = NodeMemory(config.message_dim, config.memory_dim)

    def state_specs(self) -> dict[str, StateSpec]:
        cfg = self.config
        if not cfg.use_node_memory:
            return {}
        return {"memory": StateSpec((cfg.memory_dim,)), "pending": StateSpec((cfg.message_dim,)),
                "pending_mask": StateSpec((), torch.bool)}

    def forward(self, x, e, observed, state):
        use_memory = self.config.use_node_memory
        if use_memory:
            memory, pending, pending_mask = state["memory"], state["pending"], state["pending_mask"]
        # everything that does not depend on the recurrence is computed once per window
        masks = pair_mask(observed)                                            # (B, L, N, N)
        maps = self.aggregator.edge_maps()
        # each sample's edges contiguous, sample-major (and receiver-major for the messages): one
        # copy per window instead of one per sample inside the loop, the same values
        e_steps = e.transpose(0, 1).contiguous()                              # (L, B, N, N, E)
        if use_memory:
            msg_weights, has_msg = MessageFunction.mean_weights(masks, x.dtype)  # (B, L, N, N), (B, L, N)
            e_receivers = e.permute(1, 0, 3, 2, 4).contiguous()               # (L, B, I, U, E)
        zs = []
        for t in range(x.shape[1]):
            if use_memory:
                interacting = has_msg[:, t]                                    # (B, N): >= 1 neighbour now
                memory = self.memory(memory, pending, pending_mask, interacting)
                c = torch.cat([memory, x[:, t]], dim=-1)                       # (B, N, M+F)
            else:
                c = x[:, t]
            z = self.aggregator(c, e_steps[t], masks[:, t], maps)              # (B, N, D)
            if use_memory:
                msg, _ = self.message.aggregate(z, e_steps[t], msg_weights[:, t], interacting, e_receivers[t])
                # interacting nodes consume their pending messages and store this sample's;
                # the others (absent, or alone) keep what they hold
                pending = torch.where(interacting[..., None], msg, pending)
                pending_mask = pending_mask | interacting
            zs.append(z)
        z = torch.stack(zs, dim=1)                                             # (B, L, N, D)
        if use_memory:
            state = state.replace(memory=memory, pending=pending, pending_mask=pending_mask)
        return z, state

    def stream_specs(self) -> dict[str, StateSpec]:
        return self.state_specs()

    def stream_plan(self):
        aggregate = self.aggregator.dense_plan()
        if not self.config.use_node_memory:
            return lambda x, e, rows: aggregate(x, e)
        update, message = self.memory.dense_plan(), self.message.dense_plan()

        def encode(x: np.ndarray, e: np.ndarray, rows: dict[str, np.ndarray]) -> np.ndarray:
            # one sample without padding: every pair of the n agents is active, so
            # "interacting" (at least one neighbour) is n >= 2 for everyone
            interacting = x.shape[0] >= 2
            memory = rows["memory"]
            if interacting:
                memory = update(memory, rows["pending"], rows["pending_mask"])
            z = aggregate(np.concatenate([memory, x], axis=-1), e)             # (n, D)
            if interacting:
                rows["memory"], rows["pending"] = memory, message(z, e)
                rows["pending_mask"][:] = True
            return z

        return encode


class GATEncoder(Encoder):
    """GAT baseline: ``gat_layers`` stacked graph-attention layers on each sample's graph
    (edge-aware multi-head attention over the observed neighbours, ELU between layers), no
    memory and no temporal model; all samples of a window are processed at once."""

    def __init__(self, config: ModelConfig, node_dim: int, edge_dim: int):
        super().__init__()
        agg = AGGREGATORS[config.use_attention]
        dims = [node_dim] + [config.embed_dim] * config.gat_layers
        self.layers = nn.ModuleList(
            agg(d_in, EdgeEncoder(edge_dim, config.embed_dim),
                config.embed_dim, config.num_heads) for d_in in dims[:-1])

    def forward(self, x, e, observed, state):
        b, lq = x.shape[:2]
        y, ef = _flatten_time(x), _flatten_time(e)
        mask = pair_mask(_flatten_time(observed))
        for i, layer in enumerate(self.layers):
            y = layer(y, ef, mask)
            if i < len(self.layers) - 1:
                y = F.elu(y)
        z = y.view(b, lq, *y.shape[1:])
        return z, state


class AttentionLSTMEncoder(Encoder):
    """Attention-LSTM baseline: per agent, no graph. x -> ReLU(W x) -> LSTM (state carried over
    the whole scenario, advanced only at samples where the agent is observed) -> temporal
    self-attention over the agent's LSTM outputs in the past window [t-W+1, t]."""

    def __init__(self, config: ModelConfig, node_dim: int, edge_dim: int):
        super().__init__()
        d = config.embed_dim
        self.config = config
        self.embed = nn.Linear(node_dim, d)
        self.lstm = nn.LSTMCell(d, d)
        self.attention = CausalWindowAttention(d, config.num_heads, config.window, positional=False)

    def state_specs(self):
        d, w1 = self.config.embed_dim, self.config.window - 1
        return {"lstm_h": StateSpec((d,)), "lstm_c": StateSpec((d,)),
                "hist": StateSpec((w1, d)), "hist_valid": StateSpec((w1,), torch.bool)}

    def forward(self, x, e, observed, state):
        b, lq, n, _ = x.shape
        inp = torch.relu(self.embed(x))                                        # (B, L, N, D)
        hx, cx = state["lstm_h"].reshape(b * n, -1), state["lstm_c"].reshape(b * n, -1)
        outs = []
        for t in range(lq):
            obs = observed[:, t].reshape(b * n, 1)
            h_new, c_new = self.lstm(inp[:, t].reshape(b * n, -1), (hx, cx))
            hx, cx = torch.where(obs, h_new, hx), torch.where(obs, c_new, cx)
            outs.append(hx.view(b, n, -1))
        o = torch.stack(outs, dim=1)                                           # (B, L, N, D)
        seq, seq_valid, hist, hist_valid = _window_sequence(state["hist"], state["hist_valid"], o, observed)
        z = self.attention(seq, seq_valid, lq).transpose(1, 2)                 # (B, L, N, D)
        state = state.replace(lstm_h=hx.view(b, n, -1), lstm_c=cx.view(b, n, -1), hist=hist,
                              hist_valid=hist_valid)
        return z, state


class GNNBiLSTMEncoder(Encoder):
    """GNN+BiLSTM baseline: a graph layer per sample (mean aggregation of edge-aware values, or
    attention if ``use_attention``), then a bidirectional LSTM over the agent's per-sample
    embeddings in the past window [t-W+1, t] (zeros where unobserved): z_t = [h_fwd || h_bwd]
    of that window. The window ends at t, so the "backward" direction never sees the future.
    z is zero for unobserved agent-samples (the BiLSTM runs only for the observed ones)."""

    def __init__(self, config: ModelConfig, node_dim: int, edge_dim: int):
        super().__init__()
        d = config.embed_dim
        self.config = config
        self.graph = AGGREGATORS[config.use_attention](
            node_dim, EdgeEncoder(edge_dim, config.embed_dim), d, config.num_heads)
        self.bilstm = nn.LSTM(d, d // 2, batch_first=True, bidirectional=True)
        self.out = nn.Linear(2 * (d // 2), d)

    def state_specs(self):
        d, w1 = self.config.embed_dim, self.config.window - 1
        return {"hist": StateSpec((w1, d)), "hist_valid": StateSpec((w1,), torch.bool)}

    def forward(self, x, e, observed, state):
        b, lq, n, _ = x.shape
        w = self.config.window
        s = self.graph(_flatten_time(x), _flatten_time(e), pair_mask(_flatten_time(observed)))
        s = torch.relu(s).view(b, lq, n, -1)                                   # (B, L, N, D)
        seq, _, hist, hist_valid = _window_sequence(state["hist"], state["hist_valid"], s, observed)
        windows = seq.unfold(2, w, 1).transpose(-1, -2).reshape(b * n * lq, w, -1)  # (B*N*L, W, D)
        # the BiLSTM dominates the cost: run it only for the observed (agent, sample) queries
        keep = observed.transpose(1, 2).reshape(-1)                           # (B*N*L,)
        _, (h_n, _) = self.bilstm(windows[keep])                               # (2, kept, D/2)
        z = windows.new_zeros(b * n * lq, self.config.embed_dim)
        z = z.index_put((keep,), self.out(torch.cat([h_n[0], h_n[1]], dim=-1)))
        return z.view(b, n, lq, -1).transpose(1, 2), state.replace(hist=hist, hist_valid=hist_valid)


class STGCNEncoder(Encoder):
    """STGCN baseline: one spatio-temporal block, causal temporal conv (GLU, kernel k) -> graph
    conv per sample (mean aggregation of edge-aware values) -> causal temporal conv (ReLU).
    Receptive field 2k-1 samples; each conv carries its last k-1 inputs in the state."""

    def __init__(self, config: ModelConfig, node_dim: int, edge_dim: int):
        super().__init__()
        d, k = config.embed_dim, config.temporal_kernel
        self.config, self.node_dim = config, node_dim
        self.temporal1 = nn.Conv1d(node_dim, 2 * d, k)
        self.graph = AGGREGATORS[config.use_attention](
            d, EdgeEncoder(edge_dim, config.embed_dim), d, config.num_heads)
        self.temporal2 = nn.Conv1d(d, d, k)

    def state_specs(self):
        k1, d = self.config.temporal_kernel - 1, self.config.embed_dim
        return {"conv1_hist": StateSpec((k1, self.node_dim)), "conv2_hist": StateSpec((k1, d))}

    def forward(self, x, e, observed, state):
        b, lq, n, _ = x.shape
        obs_t = observed.transpose(1, 2)[..., None].to(x.dtype)               # (B, N, L, 1)
        x_in = x.transpose(1, 2) * obs_t                                       # (B, N, L, F)
        y1, hist1 = causal_conv_window(self.temporal1, state["conv1_hist"], x_in)
        y1 = F.glu(y1, dim=-1)                                                 # (B, N, L, D)
        g = self.graph(_flatten_time(y1.transpose(1, 2)), _flatten_time(e), pair_mask(_flatten_time(observed)))
        g = torch.relu(g).view(b, lq, n, -1).transpose(1, 2) * obs_t          # (B, N, L, D)
        y2, hist2 = causal_conv_window(self.temporal2, state["conv2_hist"], g)
        z = torch.relu(y2).transpose(1, 2)                                     # (B, L, N, D)
        return z, state.replace(conv1_hist=hist1, conv2_hist=hist2)


class DySATEncoder(Encoder):
    """DySAT baseline: structural multi-head attention on each sample's graph (ELU), then causal
    temporal self-attention of each sample over the agent's structural embeddings in the past
    window [t-W+1, t], with learned relative-age key embeddings."""

    def __init__(self, config: ModelConfig, node_dim: int, edge_dim: int):
        super().__init__()
        d = config.embed_dim
        self.config = config
        self.structural = AGGREGATORS[config.use_attention](
            node_dim, EdgeEncoder(edge_dim, config.embed_dim), d, config.num_heads)
        self.temporal = CausalWindowAttention(d, config.num_heads, config.window, positional=True)

    def state_specs(self):
        d, w1 = self.config.embed_dim, self.config.window - 1
        return {"hist": StateSpec((w1, d)), "hist_valid": StateSpec((w1,), torch.bool)}

    def forward(self, x, e, observed, state):
        b, lq, n, _ = x.shape
        s = self.structural(_flatten_time(x), _flatten_time(e), pair_mask(_flatten_time(observed)))
        s = F.elu(s).view(b, lq, n, -1)
        seq, seq_valid, hist, hist_valid = _window_sequence(state["hist"], state["hist_valid"], s, observed)
        z = self.temporal(seq, seq_valid, lq).transpose(1, 2)                  # (B, L, N, D)
        return z, state.replace(hist=hist, hist_valid=hist_valid)
