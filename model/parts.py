"""Small swappable modules that every encoder is composed of.

Shapes: B batch, N agents, E edge features, F node features, H heads, d_k head width.
Edge features are stored as ``e[b, i, j]`` = edge i -> j. Agent i attends over its neighbours j
with the key/value built from c_j and its *own* view of the pair, g_ij = f_e(e[b, i, j]); a
receiver i aggregates the messages m_{u->i} built from e[b, u, i].

Speed: every linear map of a concatenation is split into its parts (W [c_j || g_ij] =
W_c c_j + W_g g_ij); node parts are computed once per node, and with a linear edge encoder the
edge part is contracted in the small edge space, so attention never builds a (B, N, N, d) tensor.
"""

from __future__ import annotations

import functools
import math
from typing import Callable, NamedTuple

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from mrtgn.model import hostops as hx
from mrtgn.model.state import RecurrentState, StateSpec

NEG_INF = -1e9
"""Score of a masked pair: large and finite, so a row without neighbours gives no NaN."""


@functools.lru_cache(maxsize=64)
def _eye(n: int, dtype: torch.dtype, device: torch.device) -> Tensor:
    """Cached identity (read-only; built outside inference mode so autograd may use it)."""
    with torch.inference_mode(False):
        return torch.eye(n, dtype=dtype, device=device)


@functools.lru_cache(maxsize=64)
def _off_diagonal(n: int, device: torch.device) -> Tensor:
    with torch.inference_mode(False):
        return ~torch.eye(n, dtype=torch.bool, device=device)


def pair_mask(observed: Tensor) -> Tensor:
    """(..., N) bool -> (..., N, N): both ends observed and i != j."""
    return observed[..., :, None] & observed[..., None, :] & _off_diagonal(observed.shape[-1], observed.device)


class EdgeEncoder(nn.Module):
    """g_ij = f_e(e_ij), the learned edge encoding.

    ``linear``: g = W_e e + b_e. Every later use of g is linear (W_K g, W_V g), so
    :meth:`compose` folds W_e into those maps and attention contracts in the E-dimensional raw
    edge space: exact, and no (B, N, N, d) tensor. ``mlp``: g = ReLU(W_2 ReLU(W_1 e)), built
    explicitly (more expressive; TGN training step about 1.6x slower, measured at B=52, N=20).
    """

    def __init__(self, edge_dim: int, embed_dim: int, kind: str):
        super().__init__()
        self.kind = kind
        self.embed_dim = embed_dim
        if kind == "linear":
            self.net = nn.Linear(edge_dim, embed_dim)
            self.feature_dim = edge_dim
        else:
            self.net = nn.Sequential(nn.Linear(edge_dim, embed_dim), nn.ReLU(),
                                     nn.Linear(embed_dim, embed_dim), nn.ReLU())
            self.feature_dim = embed_dim

    def features(self, e: Tensor) -> Tensor:
        """What attention contracts against: e itself (linear) or g (mlp). (..., feature_dim)"""
        return e if self.kind == "linear" else self.net(e)

    def features_plan(self) -> Callable[[np.ndarray], np.ndarray]:
        """:meth:`features` as a numpy closure over host copies of the weights (streaming plans)."""
        if self.kind == "linear":
            return lambda e: e
        (w1, b1), (w2, b2) = hx.linear_weights(self.net[0]), hx.linear_weights(self.net[2])
        return lambda e: hx.relu_(hx.linear(hx.relu_(hx.linear(e, w1, b1)), w2, b2))

    def compose(self, weight: Tensor) -> tuple[Tensor, Tensor | None]:
        """For a map y = weight @ g, return (W, b) with y = W @ features(e) + b."""
        if self.kind == "linear":
            return weight @ self.net.weight, weight @ self.net.bias
        return weight, None

    def forward(self, e: Tensor) -> Tensor:
        """g_ij itself (explicit; used by tests and by models that need g)."""
        return self.net(e) if self.kind == "linear" else self.features(e)


class EdgeMaps(NamedTuple):
    """The edge parts of W_V and W_K composed with the edge encoder (constant over a window)."""

    value_w: Tensor            # (D, G)
    value_b: Tensor | None     # (D,)
    key_w: Tensor | None       # (D, G); None without attention


class NeighbourAggregator(nn.Module):
    """Shared body of TemporalAttention and MeanAggregation.

    Per head k: q_i = W_Q c_i, v_ij = W_V [c_j || g_ij]; z_i^(k) = sum_j a_ij v_ij + q_i with
    weights a over the active neighbours (sum to 1; all zero for a node without neighbours, so
    z_i = q_i); heads concatenated. Subclasses define the weights.
    """

    num_node_maps = 2
    """Node projections computed in one matmul: query, value (+ key for attention)."""

    def __init__(self, node_dim: int, edge_encoder: EdgeEncoder, embed_dim: int, num_heads: int):
        super().__init__()
        self.edge_encoder = edge_encoder
        self.embed_dim, self.num_heads = embed_dim, num_heads
        self.head_dim = embed_dim // num_heads
        # rows [0, D) = W_Q, [D, 2D) = node part of W_V, [2D, 3D) = node part of W_K
        self.node_maps = nn.Linear(node_dim, self.num_node_maps * embed_dim)
        self.value_edge = nn.Parameter(torch.empty(embed_dim, edge_encoder.embed_dim))
        nn.init.xavier_uniform_(self.value_edge)

    def edge_maps(self) -> EdgeMaps:
        """Compose once per window (the recurrent encoders call this outside their time loop)."""
        w_v, b_v = self.edge_encoder.compose(self.value_edge)
        return EdgeMaps(w_v, b_v, None)

    def weights(self, q: Tensor, node: Tensor, g: Tensor, mask: Tensor, maps: EdgeMaps) -> Tensor:
        """(B, N_i, H, N_j) aggregation weights, zero where ``mask`` (B, N_i, N_j) is False.
        q (B, N, H, dk) queries, node (B, N, maps, H, dk) all node projections."""
        raise NotImplementedError

    def dense_weights(self) -> tuple[Tensor, Tensor, Tensor]:
        """Weights of :meth:`dense_plan`, composed once: the node map (Dc, maps * D [+ extra] + D)
        and its bias, whose last D outputs are q + b_V (the value bias, added once because the
        weights sum to 1), and the edge part of W_V per head (H, G, dk)."""
        h, dk = self.num_heads, self.head_dim
        maps = self.edge_maps()
        value_w = maps.value_w.view(h, dk, -1).transpose(1, 2).contiguous()
        weight, bias = self.node_maps.weight.T, self.node_maps.bias
        q_w, q_b = weight[:, :self.embed_dim], bias[:self.embed_dim]
        if maps.value_b is not None:
            q_b = q_b + maps.value_b
        return torch.cat([weight, q_w], dim=1).contiguous(), torch.cat([bias, q_b]), value_w

    def _extend_node_map(self, weight: Tensor, bias: Tensor, extra_w: Tensor, extra_b: Tensor
                         ) -> tuple[Tensor, Tensor]:
        """Insert extra outputs before the final q + b_V block of a ``dense_weights`` map."""
        d = self.embed_dim
        return (torch.cat([weight[:, :-d], extra_w, weight[:, -d:]], dim=1).contiguous(),
                torch.cat([bias[:-d], extra_b, bias[-d:]]))

    def dense_alpha(self, node: np.ndarray, g: np.ndarray) -> np.ndarray:
        """(n, H, n) weights of :meth:`dense_plan` from its node projections and edge features."""
        raise NotImplementedError

    def dense_plan(self) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
        """``forward`` for one sample whose n agents are all observed (every pair active), as a
        numpy closure over weights composed once (:meth:`dense_weights`): (c (n, Dc),
        e (n, n, E)) -> z (n, D), with no padding and no masks. For the streaming Predictor
        (see :mod:`mrtgn.model.hostops`): build it again whenever the weights change."""
        h, dk, d = self.num_heads, self.head_dim, self.embed_dim
        weight, bias, value_w = (hx.host(t) for t in self.dense_weights())
        features, alpha_of = self.edge_encoder.features_plan(), self.dense_alpha

        def aggregate(c: np.ndarray, e: np.ndarray) -> np.ndarray:
            n = c.shape[0]
            node = c @ weight                                                  # (n, maps * D [+ H * G] + D)
            node += bias
            if n == 1:  # no neighbour: z = q
                return node[:, :d]
            g = features(e)                                                    # (n, n, G)
            alpha = alpha_of(node, g)                                          # (n, H, n)
            vc = node[:, d:2 * d].reshape(n, h, dk).transpose(1, 0, 2)         # (H, n, dk)
            agg = np.matmul(alpha.transpose(1, 0, 2), vc)                      # (H, n, dk)
            agg += np.matmul(np.matmul(alpha, g).transpose(1, 0, 2), value_w)  # edge part, per head
            return agg.transpose(1, 0, 2).reshape(n, d) + node[:, -d:]         # + q + b_V

        return aggregate

    def forward(self, c: Tensor, e: Tensor, mask: Tensor, maps: EdgeMaps | None = None) -> Tensor:
        """c (B, N, Dc) node contexts, e (B, N, N, E) edges, mask (B, N, N) -> z (B, N, D)."""
        b, n, _ = c.shape
        h, dk = self.num_heads, self.head_dim
        maps = self.edge_maps() if maps is None else maps
        g = self.edge_encoder.features(e).reshape(b * n, n, -1)               # (B*N_i, N_j, G)
        node = self.node_maps(c).view(b, n, self.num_node_maps, h, dk)
        q = node[:, :, 0]                                                      # (B, N, H, dk)
        alpha = self.weights(q, node, g, mask, maps)                           # (B, N_i, H, N_j)
        vc = node[:, :, 1].transpose(1, 2)                                     # (B, H, N_j, dk)
        agg_node = torch.matmul(alpha.transpose(1, 2), vc).transpose(1, 2)     # (B, N_i, H, dk)
        w_v, b_v = maps.value_w, maps.value_b                                  # (D, G), (D,)
        agg_g = torch.bmm(alpha.reshape(b * n, h, n), g)                       # (B*N, H, G)
        # per head: agg_edge_h = W_V,h (sum_j alpha_ijh g_ij); einsum makes this one bmm over heads
        agg_edge = torch.einsum("xhg,hdg->xhd", agg_g, w_v.view(h, dk, -1))   # (B*N, H, dk)
        out = agg_node + agg_edge.view(b, n, h, dk) + q
        if b_v is not None:
            out = out + alpha.sum(-1, keepdim=True) * b_v.view(h, dk)
        return out.reshape(b, n, h * dk)


class TemporalAttention(NeighbourAggregator):
    """Multi-head scaled dot-product attention (paper eqs. key/value, score, softmax, head sum).

    k_ij = W_K [c_j || g_ij] (separate from W_V), psi_ij = q_i . k_ij / sqrt(d_k), alpha =
    softmax over the active neighbours j (masked with a large negative, then zeroed, so a node
    without neighbours gets alpha = 0 and z_i = q_i, never NaN). A key bias adds q_i . b_K,
    constant over j, which softmax cancels; the edge part of the key therefore needs none.
    """

    num_node_maps = 3

    def __init__(self, node_dim: int, edge_encoder: EdgeEncoder, embed_dim: int, num_heads: int):
        super().__init__(node_dim, edge_encoder, embed_dim, num_heads)
        self.key_edge = nn.Parameter(torch.empty(embed_dim, edge_encoder.embed_dim))
        nn.init.xavier_uniform_(self.key_edge)

    def edge_maps(self) -> EdgeMaps:
        w_v, b_v = self.edge_encoder.compose(self.value_edge)
        w_k, _ = self.edge_encoder.compose(self.key_edge)                     # bias cancels
        return EdgeMaps(w_v, b_v, w_k)

    def weights(self, q: Tensor, node: Tensor, g: Tensor, mask: Tensor, maps: EdgeMaps) -> Tensor:
        b, n, h, dk = q.shape
        kc = node[:, :, 2]                                                     # (B, N, H, dk)
        score_node = torch.matmul(q.transpose(1, 2), kc.permute(0, 2, 3, 1)).transpose(1, 2)  # (B, N_i, H, N_j)
        qg = torch.einsum("bihd,hdg->bihg", q, maps.key_w.view(h, dk, -1))    # (B, N, H, G)
        score_edge = torch.bmm(qg.view(b * n, h, -1), g.transpose(1, 2))      # (B*N, H, N)
        score = (score_node + score_edge.view(b, n, h, n)) * (1.0 / math.sqrt(dk))
        m = mask[:, :, None, :]
        alpha = torch.softmax(score.masked_fill(~m, NEG_INF), dim=-1)
        return alpha * m

    def dense_weights(self) -> tuple[Tensor, Tensor, Tensor]:
        """Adds the key parts, scaled by 1/sqrt(d_k): W_K c_j, and per head the edge-space query
        qg_i = W_K,g,h^T q_i,h composed with W_Q into one map of c_i (Dc, H * G)."""
        weight, bias, value_w = super().dense_weights()
        h, dk, d = self.num_heads, self.head_dim, self.embed_dim
        scale = 1.0 / math.sqrt(dk)
        key_w = self.edge_maps().key_w.view(h, dk, -1)                         # (H, dk, G)
        w_q, b_q = weight[:, :d].view(-1, h, dk), bias[:d].view(h, dk)
        qg_w = torch.einsum("chk,hkg->chg", w_q, key_w).reshape(w_q.shape[0], -1)
        qg_b = torch.einsum("hk,hkg->hg", b_q, key_w).reshape(-1)
        weight = torch.cat([weight[:, :2 * d], scale * weight[:, 2 * d:3 * d], weight[:, 3 * d:]], dim=1)
        bias = torch.cat([bias[:2 * d], scale * bias[2 * d:3 * d], bias[3 * d:]])
        return (*self._extend_node_map(weight, bias, scale * qg_w, scale * qg_b), value_w)

    def dense_alpha(self, node: np.ndarray, g: np.ndarray) -> np.ndarray:
        n, h, dk, d = node.shape[0], self.num_heads, self.head_dim, self.embed_dim
        q = node[:, :d].reshape(n, h, dk).transpose(1, 0, 2)                   # (H, n, dk)
        kc = node[:, 2 * d:3 * d].reshape(n, h, dk).transpose(1, 2, 0)         # (H, dk, n)
        qg = node[:, 3 * d:-d].reshape(n, h, -1)                               # (n, H, G), scaled
        score = np.matmul(qg, g.transpose(0, 2, 1))                            # (n, H, n)
        score += hx.diagonal_bias(n, NEG_INF)
        score += np.matmul(q, kc).transpose(1, 0, 2)
        return hx.softmax(score)


class MeanAggregation(NeighbourAggregator):
    """The "w/o attention" ablation (and the GNN layer of GNN+BiLSTM / STGCN): uniform weights
    1 / |N(i)| over the active neighbours, same query and value projections."""

    def weights(self, q: Tensor, node: Tensor, g: Tensor, mask: Tensor, maps: EdgeMaps) -> Tensor:
        m = mask.to(q.dtype)
        w = m / m.sum(2, keepdim=True).clamp(min=1.0)
        return w[:, :, None, :].expand(-1, -1, q.shape[2], -1)

    def dense_alpha(self, node: np.ndarray, g: np.ndarray) -> np.ndarray:
        n = node.shape[0]
        return np.broadcast_to(hx.uniform_neighbours(n), (n, self.num_heads, n))


AGGREGATORS: dict[bool, type[NeighbourAggregator]] = {True: TemporalAttention, False: MeanAggregation}
"""``use_attention`` -> aggregator class."""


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

    def aggregate(self, z: Tensor, e: Tensor, weights: Tensor, has_message: Tensor) -> tuple[Tensor, Tensor]:
        """``forward`` with precomputed ``mean_weights``."""
        b, n, _ = z.shape
        # receiver-major layout [b, i, u] so that the mean over senders is one batched matmul
        sender, receiver = self.nodes(z).split(self.message_dim, dim=-1)      # (B, N, Dm) each
        hidden = self.edge(e.transpose(1, 2))                                 # (B, I, U, Dm)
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


def behaviour_descriptor(diffs: Tensor, valid: Tensor, kind: str) -> Tensor:
    """Pool(Delta X) over a window: diffs (..., L, F) consecutive differences, valid (..., L).

    ``mean-diff``: mean of the valid differences (the paper's definition; it telescopes to
    (x_t - x_{t-L}) / L when the agent is seen throughout); ``mean-abs-diff``: mean of |diffs|;
    ``both``: the two concatenated. Zero when no difference is valid.
    """
    w = valid.to(diffs.dtype)[..., None, :]                                   # (..., 1, L)
    count = w.sum(-1).clamp(min=1.0)                                          # (..., 1)
    parts = []
    if kind in ("mean-diff", "both"):
        parts.append((w @ diffs)[..., 0, :] / count)
    if kind in ("mean-abs-diff", "both"):
        parts.append((w @ diffs.abs())[..., 0, :] / count)
    return parts[0] if len(parts) == 1 else torch.cat(parts, dim=-1)


def behaviour_descriptor_np(diffs: np.ndarray, valid: np.ndarray, kind: str) -> np.ndarray:
    """:func:`behaviour_descriptor` of one sample in numpy (the streaming plans): diffs (n, L, F),
    valid (n, L) -> (n, Fd)."""
    w = valid.astype(diffs.dtype)[:, None, :]                                 # (n, 1, L)
    count = np.maximum(w.sum(-1), 1.0)                                        # (n, 1)
    parts = []
    if kind in ("mean-diff", "both"):
        parts.append(np.matmul(w, diffs)[:, 0, :] / count)
    if kind in ("mean-abs-diff", "both"):
        parts.append(np.matmul(w, np.abs(diffs))[:, 0, :] / count)
    return parts[0] if len(parts) == 1 else np.concatenate(parts, axis=-1)


def sliding_sums(vals: Tensor, window: int) -> Tensor:
    """Sums of vals (..., S, C) over every length-``window`` window that fits, in float64: the
    window ending at position l (l = window - 1 .. S - 1) at output l - window + 1. Differences
    of one cumulative sum: O(S) instead of O(S * window)."""
    cs = torch.cumsum(F.pad(vals.to(torch.float64), (0, 0, 1, 0)), dim=-2)  # (..., S + 1, C)
    return cs[..., window:, :] - cs[..., :-window, :]


def sliding_behaviour_descriptor(seq: Tensor, valid: Tensor, window: int, kind: str) -> Tensor:
    """``behaviour_descriptor`` of every length-``window`` window ending at the last
    S - window positions of seq (..., S, F) (invalid entries already zero), exact to float32
    rounding. Returns (..., S - window, Fd)."""
    parts = []
    if kind in ("mean-diff", "both"):
        parts.append(seq)
    if kind in ("mean-abs-diff", "both"):
        parts.append(seq.abs())
    sums = sliding_sums(torch.cat(parts + [valid[..., None].to(seq.dtype)], dim=-1), window)[..., 1:, :]
    sums = sums.to(seq.dtype)  # divided in the input precision, as trained runs were
    return sums[..., :-1] / sums[..., -1:].clamp(min=1.0)


def sliding_moments(seq: Tensor, valid: Tensor, window: int) -> tuple[Tensor, Tensor]:
    """Mean and standard deviation over the valid entries of every length-``window`` window
    ending at the last S - window + 1 positions of seq (..., S, F) (invalid entries already
    zero). Returns two (..., S - window + 1, F); both are zero for a window without a valid entry."""
    x = seq.to(torch.float64)  # squared in float64: float32 rounding of x^2 would survive the sqrt of ~0
    sums = sliding_sums(torch.cat([x, x * x, valid[..., None].to(torch.float64)], dim=-1), window)
    count = sums[..., -1:].clamp(min=1.0)
    f = seq.shape[-1]
    mean = sums[..., :f] / count
    var = (sums[..., f:2 * f] / count - mean * mean).clamp(min=0.0)
    return mean.to(seq.dtype), var.sqrt().to(seq.dtype)


class ActivityWindow(nn.Module):
    """Activity statistics of each agent's own recent motion, appended to its node input:
    x'_i(t) = [x_i(t) || mean_W x_i || std_W x_i], the mean and standard deviation of each node
    feature over the samples of (t - W, t] at which the agent was observed (the current one
    included; causal, and blind to what the observation protocol hides).

    Why: the per-sample inputs carry the instantaneous turn rate and speed, but the missions
    differ in how these *vary* over seconds: a weaving decoy (SSS) has a large turn-rate spread
    around a small mean, an orbiting escort (EPS, phase 3) a steady non-zero turn rate, a
    formation member small speed and turn spreads. The memory can learn such statistics, but 52
    training scenarios are few; computing them costs nothing to learn. No parameters; the carried
    state is the last W - 1 inputs (batch) or a ring of W (streaming), like the role module's
    behaviour window. ``ModelConfig.activity_window`` = W (0: off).
    """

    def __init__(self, node_dim: int, window: int):
        super().__init__()
        self.node_dim, self.window = node_dim, window

    @property
    def out_dim(self) -> int:
        return 3 * self.node_dim

    def state_specs(self) -> dict[str, StateSpec]:
        """The last W - 1 samples' inputs and whether each was observed."""
        w = self.window - 1
        return {"act_hist": StateSpec((w, self.node_dim)), "act_hist_valid": StateSpec((w,), torch.bool)}

    def stream_specs(self) -> dict[str, StateSpec]:
        """A ring of the last W inputs, slot s mod W, each with 1 + the sample it was written at
        (0 = never written)."""
        return {"act_ring": StateSpec((self.window, self.node_dim)), "act_ring_stamp": StateSpec((self.window,), torch.long)}

    def run(self, x: Tensor, observed: Tensor, state: RecurrentState) -> tuple[Tensor, RecurrentState]:
        """x (B, L, N, F), observed (B, L, N) -> x' (B, L, N, 3F), new state."""
        w = self.window - 1
        xs = (x * observed[..., None]).transpose(1, 2)                         # (B, N, L, F)
        seq = torch.cat([state["act_hist"], xs], dim=2)                        # (B, N, W-1+L, F)
        seq_valid = torch.cat([state["act_hist_valid"], observed.transpose(1, 2)], dim=2)
        mean, std = sliding_moments(seq, seq_valid, self.window)              # (B, N, L, F) each
        stats = torch.cat([mean, std], dim=-1).transpose(1, 2) * observed[..., None]
        out = torch.cat([x, stats], dim=-1)                                    # (B, L, N, 3F)
        if w == 0:
            return out, state
        return out, state.replace(act_hist=seq[:, :, -w:], act_hist_valid=seq_valid[:, :, -w:])

    def stream_step(self, x: np.ndarray, rows: dict[str, np.ndarray], sample: int) -> np.ndarray:
        """One sample whose n agents are all observed, in numpy (the streaming plans): x (n, F)
        -> x' (n, 3F); ``rows`` (the :meth:`stream_specs` state of those agents) is updated in
        place."""
        pos = sample % self.window
        rows["act_ring"][:, pos] = x
        rows["act_ring_stamp"][:, pos] = sample + 1
        stamp = rows["act_ring_stamp"]
        valid = (stamp > 0) & (stamp > sample + 1 - self.window)               # (n, W)
        w = valid[..., None].astype(x.dtype)                                   # (n, W, 1)
        count = w.sum(1)                                                       # (n, 1), >= 1
        mean = (rows["act_ring"] * w).sum(1) / count
        # two passes: E[x^2] - mean^2 in float32 would cancel, and the sqrt amplifies that
        var = np.square((rows["act_ring"] - mean[:, None]) * w).sum(1) / count
        return np.concatenate([x, mean, np.sqrt(var)], axis=-1)


def bounded_softmax(logits: Tensor, bound: float) -> Tensor:
    """softmax over the last axis of logits known to lie in [-bound, bound] (cosine / tau):
    exp(x - bound) / sum cannot overflow, and needs no max reduction, which over a short axis
    (K = 8) is the slow part of ``torch.softmax`` on CPU (about 3x). Falls back to
    ``torch.softmax`` where exp(-2 bound) could underflow."""
    if bound > 40.0:
        return torch.softmax(logits, dim=-1)
    a = torch.exp(logits - bound)
    return a / a.sum(-1, keepdim=True)


class Fuse(nn.Module):
    """h = Fuse(z, r): ``concat`` ReLU(W [z || r] + b); ``sum`` z + r; ``gate`` a z + (1 - a) r,
    a = sigmoid(W [z || r] + b). Concat is the default: it lets the model weigh role against
    coordination per dimension and costs one small matmul."""

    def __init__(self, dim: int, kind: str):
        super().__init__()
        self.kind = kind
        self.linear = None if kind == "sum" else nn.Linear(2 * dim, dim)

    def forward(self, z: Tensor, r: Tensor) -> Tensor:
        if self.kind == "sum":
            return z + r
        y = self.linear(torch.cat([z, r], dim=-1))
        if self.kind == "concat":
            return torch.relu(y)
        a = torch.sigmoid(y)
        return a * z + (1.0 - a) * r

    def constants(self, prototypes: Tensor) -> dict[str, Tensor]:
        """The weight-only parts of :meth:`soft`: the prototypes R (K, D) and, with a linear map,
        W_z^T (D, D) and R W_r^T (K, D)."""
        out = {"prototypes": prototypes}
        if self.linear is not None:
            w_z, w_r = self.linear.weight.split(prototypes.shape[-1], dim=1)
            out.update(w_z=w_z.T, role_w=prototypes @ w_r.T)
        return out

    def soft_plan(self, prototypes: Tensor) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
        """:meth:`soft` as a numpy closure (the streaming plans): (z (n, D), alpha (n, K)) -> h."""
        protos = hx.host(prototypes)
        if self.kind == "sum":
            return lambda z, alpha: z + alpha @ protos
        consts = self.constants(prototypes)
        w_z, role_w, bias = hx.host(consts["w_z"]), hx.host(consts["role_w"]), hx.host(self.linear.bias)
        concat = self.kind == "concat"

        def soft(z: np.ndarray, alpha: np.ndarray) -> np.ndarray:
            y = z @ w_z
            y += bias
            y += alpha @ role_w
            if concat:
                return hx.relu_(y)
            a = hx.expit(y)
            return a * z + (1.0 - a) * (alpha @ protos)

        return soft

    def soft(self, z: Tensor, alpha: Tensor, constants: dict[str, Tensor]) -> Tensor:
        """``forward(z, alpha @ prototypes)`` without building [z || r]: W [z || r] =
        W_z z + alpha (R W_r^T), the role part contracted in the K-dimensional space.
        ``constants`` from :meth:`constants`."""
        if self.kind == "sum":
            return z + alpha @ constants["prototypes"]
        if z.dim() == 2:  # one streamed sample: no reshapes
            y = torch.addmm(torch.addmm(self.linear.bias, z, constants["w_z"]), alpha, constants["role_w"])
        else:
            y = torch.addmm(self.linear.bias, z.reshape(-1, z.shape[-1]), constants["w_z"])
            y = torch.addmm(y, alpha.reshape(-1, alpha.shape[-1]), constants["role_w"]).view(z.shape)
        if self.kind == "concat":
            return torch.relu(y)
        a = torch.sigmoid(y)
        return a * z + (1.0 - a) * (alpha @ constants["prototypes"])


class MetaRoleModule(nn.Module):
    """Global meta-role module (paper section "Global Meta-Role Module").

    d_i = Pool(Delta X_i) over the last L samples of the agent's node features (its behaviour
    window, carried in the state so it spans window boundaries); h_beh = phi_beh(d_i) =
    ReLU(W d_i + b) (the "lightweight projection"); gate g_i = sigmoid(W_b h_beh + b_b);
    b_i = z_i * g_i; alpha_ik = softmax_k(sim(b_i, r_k) / tau) over K learnable global
    prototypes; r_i = sum_k alpha_ik r_k; h_i = Fuse(z_i, r_i). All samples of a window are
    processed at once (the descriptor is a sliding mean).
    """

    def __init__(self, node_dim: int, embed_dim: int, num_prototypes: int, window: int,
                 descriptor: str, similarity: str, temperature: float, fuse: str):
        super().__init__()
        self.window, self.descriptor = window, descriptor
        self.similarity, self.temperature = similarity, temperature
        desc_dim = node_dim * (2 if descriptor == "both" else 1)
        # phi_beh: one ReLU layer; a second linear layer would compose with W_b into one map
        self.phi_beh = nn.Sequential(nn.Linear(desc_dim, embed_dim), nn.ReLU())
        self.gate = nn.Linear(embed_dim, embed_dim)
        self.prototypes = nn.Parameter(torch.randn(num_prototypes, embed_dim) / math.sqrt(embed_dim))
        self.fuse = Fuse(embed_dim, fuse)

    def descriptors(self, x: Tensor, observed: Tensor, last_x: Tensor, last_obs: Tensor,
                    hist: Tensor, hist_valid: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor, Tensor]:
        """Behaviour descriptors for every sample of a window, and the carried behaviour state.

        x (B, L, N, F), observed (B, L, N); state: last_x (B, N, F) / last_obs (B, N) = the
        previous sample, hist (B, N, W, F) / hist_valid (B, N, W) = the last W differences.
        Returns d (B, L, N, Fd) and the new (last_x, last_obs, hist, hist_valid).
        """
        xs = torch.cat([last_x[:, None], x], dim=1)                            # (B, L+1, N, F)
        os_ = torch.cat([last_obs[:, None], observed], dim=1)
        valid = os_[:, 1:] & os_[:, :-1]                                       # (B, L, N)
        diffs = (xs[:, 1:] - xs[:, :-1]) * valid[..., None]
        seq = torch.cat([hist, diffs.transpose(1, 2)], dim=2)                  # (B, N, W+L, F)
        seq_valid = torch.cat([hist_valid, valid.transpose(1, 2)], dim=2)
        w = self.window
        d = sliding_behaviour_descriptor(seq, seq_valid, w, self.descriptor)     # (B, N, L, Fd)
        return (d.transpose(1, 2), x[:, -1], observed[:, -1],
                seq[:, :, -w:], seq_valid[:, :, -w:])

    @staticmethod
    def state_specs(node_dim: int, window: int) -> dict[str, StateSpec]:
        return {"beh_last_x": StateSpec((node_dim,)), "beh_last_obs": StateSpec((), torch.bool),
                "beh_hist": StateSpec((window, node_dim)), "beh_hist_valid": StateSpec((window,), torch.bool)}

    @staticmethod
    def stream_specs(node_dim: int, window: int) -> dict[str, StateSpec]:
        """The streaming state (see :meth:`stream_plan`): a ring of the last ``window``
        differences with the sample each was written at (-1 for a difference that is not valid),
        the previous features, and the sample after the agent's last observation (0 = never)."""
        return {"beh_ring": StateSpec((window, node_dim)), "beh_ring_sample": StateSpec((window,), torch.long),
                "beh_last_x": StateSpec((node_dim,)), "beh_seen_next": StateSpec((), torch.long)}

    def stream_plan(self) -> Callable[[np.ndarray, np.ndarray, dict[str, np.ndarray], int],
                                      tuple[np.ndarray, np.ndarray]]:
        """:meth:`run` for one sample whose agents are all observed, as a numpy closure over
        host copies of :meth:`constants`: (z (n, D), x (n, F), rows, sample) -> (h, alpha).
        ``rows`` holds the agents' ``stream_specs`` state (leading axis n) and is updated in
        place; ``sample`` is the stream's sample index.

        Equal to the window state of :meth:`descriptors`, but nothing has to change for the
        agents absent at this sample: the difference written at sample s sits in ring slot
        s mod W, and a slot counts only if it was written inside the last W samples by a pair
        of consecutive observations. A valid difference is never written at sample 0, so the
        zero start and the -1 of an invalid one both fall outside (max(sample - W, 0), sample]."""
        w, kind, assign = self.window, self.descriptor, self.assign_plan()

        def roles(z: np.ndarray, x: np.ndarray, rows: dict[str, np.ndarray], sample: int
                  ) -> tuple[np.ndarray, np.ndarray]:
            seen_next = rows["beh_seen_next"]
            consecutive = seen_next == sample if sample > 0 else seen_next < 0  # (n,) seen at sample - 1
            pos = sample % w
            rows["beh_ring"][:, pos] = (x - rows["beh_last_x"]) * consecutive[:, None]
            rows["beh_ring_sample"][:, pos] = np.where(consecutive, sample, -1)
            valid = rows["beh_ring_sample"] > max(sample - w, 0)               # (n, W)
            d = behaviour_descriptor_np(rows["beh_ring"], valid, kind)         # (n, Fd)
            rows["beh_last_x"] = x
            seen_next[:] = sample + 1
            return assign(z, d)

        return roles

    def assign_plan(self) -> Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
        """:meth:`forward` as a numpy closure over host copies of :meth:`constants`:
        (z (n, D), d (n, Fd)) -> (h, alpha)."""
        consts = self.constants()
        keys = hx.host(consts["keys"])                                         # (D, K)
        (phi_w, phi_b), (gate_w, gate_b) = hx.linear_weights(self.phi_beh[0]), hx.linear_weights(self.gate)
        fuse, cosine, bound = self.fuse.soft_plan(self.prototypes), self.similarity == "cosine", 1.0 / self.temperature

        def assign(z: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            gate = hx.expit(hx.linear(hx.relu_(hx.linear(d, phi_w, phi_b)), gate_w, gate_b))
            b = z * gate
            logits = b @ keys                                                  # (n, K)
            if cosine:
                norm = np.sqrt(np.einsum("ij,ij->i", b, b))[:, None]
                logits /= np.maximum(norm, 1e-12)
                alpha = hx.bounded_softmax(logits, bound)
            else:
                alpha = hx.softmax(logits)
            return fuse(z, alpha), alpha

        return assign

    def run(self, z: Tensor, x: Tensor, observed: Tensor, state: RecurrentState
            ) -> tuple[Tensor, Tensor, RecurrentState]:
        """A whole window: z (B, L, N, D), x (B, L, N, F) -> h, alpha (B, L, N, K), new state."""
        d, last_x, last_obs, hist, hist_valid = self.descriptors(
            x, observed, state["beh_last_x"], state["beh_last_obs"], state["beh_hist"], state["beh_hist_valid"])
        h, alpha = self(z, d)
        return h, alpha, state.replace(beh_last_x=last_x, beh_last_obs=last_obs, beh_hist=hist,
                                       beh_hist_valid=hist_valid)

    def constants(self) -> dict[str, Tensor]:
        """What :meth:`forward` reads or derives from the weights alone: the prototype keys
        (D, K), phi_beh and the gate, and Fuse's parts (``Fuse.constants``). The streaming plan
        computes them once."""
        protos = self.prototypes
        if self.similarity == "cosine":
            keys = (F.normalize(protos, dim=-1) / self.temperature).T
        else:
            keys = protos.T / (math.sqrt(protos.shape[-1]) * self.temperature)
        phi = self.phi_beh[0]
        return {"keys": keys.contiguous(), "phi": (phi.weight, phi.bias), "gate": (self.gate.weight, self.gate.bias),
                **self.fuse.constants(protos)}

    def forward(self, z: Tensor, d: Tensor, constants: dict[str, Tensor] | None = None
                ) -> tuple[Tensor, Tensor]:
        """z (..., D), d (..., Fd) -> (h (..., D), alpha (..., K))."""
        consts = self.constants() if constants is None else constants
        gate = torch.sigmoid(F.linear(torch.relu(F.linear(d, *consts["phi"])), *consts["gate"]))
        b = z * gate
        logits = b @ consts["keys"]                                           # (..., K)
        if self.similarity == "cosine":
            # cos(b, r_k) / tau: normalise after the product, on K values instead of D
            logits = logits / torch.linalg.vector_norm(b, dim=-1, keepdim=True).clamp(min=1e-12)
            alpha = bounded_softmax(logits, 1.0 / self.temperature)
        else:
            alpha = torch.softmax(logits, dim=-1)
        return self.fuse.soft(z, alpha, consts), alpha


class TeamHead(nn.Module):
    """Pairwise same-team logits from z, symmetric by construction.

    ``distance``: l_ij = beta - ||P z_i - P z_j||^2 / d (the 1/d keeps the initial logits O(1));
    ``bilinear``: l_ij = (P z_i).(P z_j) / sqrt(d) + beta. Both are one (B, N, d) x (B, d, N)
    matmul. P is linear, or with ``hidden`` > 0 Linear(D, hidden)-ReLU-Linear(hidden, d).
    With ``edge_hidden`` > 0 the score also reads the pair's own edge features:
    l_ij += (g(e_ij) + g(e_ji)) / 2, g = Linear(E, edge_hidden)-ReLU-Linear(edge_hidden, 1), so
    the head sees the pair's current geometry without the encoder having to carry it.
    """

    def __init__(self, embed_dim: int, team_dim: int, kind: str, hidden: int = 0, edge_dim: int = 0,
                 edge_hidden: int = 0):
        super().__init__()
        self.kind = kind
        self.proj = (nn.Linear(embed_dim, team_dim) if hidden == 0 else
                     nn.Sequential(nn.Linear(embed_dim, hidden), nn.ReLU(), nn.Linear(hidden, team_dim)))
        self.edge = (nn.Sequential(nn.Linear(edge_dim, edge_hidden), nn.ReLU(), nn.Linear(edge_hidden, 1))
                     if edge_hidden > 0 else None)
        self.beta = nn.Parameter(torch.tensor(1.0))

    def forward(self, z: Tensor, e: Tensor | None = None) -> Tensor:
        """z (..., N, D), e (..., N, N, E) (read only with an edge term) -> logits (..., N, N)."""
        logits = pair_logits(self.proj(z), self.beta, self.kind)
        return logits if self.edge is None else logits + symmetric_edge_score(self.edge(e))

    def plan(self) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
        """``forward`` as a numpy closure over host copies of the weights (the streaming
        Predictor): (z (n, D), e (n, n, E)) -> logits (n, n)."""
        beta, kind = float(self.beta.detach()), self.kind
        if isinstance(self.proj, nn.Linear):
            weight, bias = hx.linear_weights(self.proj)
            project = lambda z: hx.linear(z, weight, bias)  # noqa: E731
        else:
            (w1, b1), (w2, b2) = hx.linear_weights(self.proj[0]), hx.linear_weights(self.proj[2])
            project = lambda z: hx.linear(hx.relu_(hx.linear(z, w1, b1)), w2, b2)  # noqa: E731
        if self.edge is None:
            return lambda z, e: pair_logits_np(project(z), beta, kind)
        (v1, c1), (v2, c2) = hx.linear_weights(self.edge[0]), hx.linear_weights(self.edge[2])

        def logits(z: np.ndarray, e: np.ndarray) -> np.ndarray:
            out = pair_logits_np(project(z), beta, kind)
            score = hx.linear(hx.pair_hidden(e, v1, c1), v2, c2)[..., 0]      # (n, n) g(e_ij)
            score += score.T
            score *= 0.5
            out += score
            return out

        return logits


def symmetric_edge_score(score: Tensor) -> Tensor:
    """(..., N, N, 1) per-direction edge scores g(e_ij) -> (..., N, N) (g(e_ij) + g(e_ji)) / 2."""
    s = score.squeeze(-1)
    return 0.5 * (s + s.transpose(-1, -2))


def pair_logits(a: Tensor, beta: Tensor, kind: str) -> Tensor:
    """``TeamHead``'s score of the projected embeddings a (..., N, d) -> (..., N, N)."""
    gram = a @ a.transpose(-1, -2)
    if kind == "bilinear":
        return gram / math.sqrt(a.shape[-1]) + beta
    sq = (a * a).sum(-1)
    return beta - (sq[..., :, None] + sq[..., None, :] - 2.0 * gram) / a.shape[-1]


def pair_logits_np(a: np.ndarray, beta: float, kind: str) -> np.ndarray:
    """:func:`pair_logits` of one sample in numpy: a (n, d) -> (n, n)."""
    gram = a @ a.T
    if kind == "bilinear":
        gram /= math.sqrt(a.shape[-1])
        gram += beta
        return gram
    sq = np.einsum("ij,ij->i", a, a)
    return beta - (sq[:, None] + sq[None, :] - 2.0 * gram) / a.shape[-1]


def team_pool(h: Tensor, weights: Tensor, observed: Tensor, stats: str = "mean") -> Tensor:
    """u_i = sum_j P_ij h_j / sum_j P_ij over the observed j, with P_ii = 1.

    h (..., N, D), weights (..., N, N) same-team probabilities (soft) or a 0/1 partition (hard:
    then u_i is the mean of h over i's team), observed (..., N). ``stats = "mean-std"`` returns
    (..., N, 2D) [mu_i || sigma_i] with sigma_i = sqrt(sum_j a_ij h_j^2 - mu_i^2 + eps),
    a_ij = P_ij / sum_j P_ij (0 spread -> sqrt(eps)).
    """
    eye = _eye(h.shape[-2], h.dtype, h.device)
    p = torch.where(observed[..., None, :], weights, 0.0) * (1.0 - eye) + eye
    total = p.sum(-1, keepdim=True)
    mean = (p @ h) / total
    if stats == "mean":
        return mean
    return torch.cat([mean, spread_from_moments(mean, (p @ (h * h)) / total)], dim=-1)


POOL_STD_EPS = 1e-6


def spread_from_moments(mean: Tensor, mean_sq: Tensor) -> Tensor:
    """sqrt(E[h^2] - E[h]^2 + eps), clamped at 0 variance (float error)."""
    return torch.sqrt((mean_sq - mean * mean).clamp(min=0.0) + POOL_STD_EPS)


def spread_from_moments_np(mean: np.ndarray, mean_sq: np.ndarray) -> np.ndarray:
    """:func:`spread_from_moments` in numpy (the streaming plans)."""
    return np.sqrt(np.maximum(mean_sq - mean * mean, 0.0) + np.float32(POOL_STD_EPS))


def pooled_dim(embed_dim: int, stats: str) -> int:
    """Width of ``team_pool``'s output for ``stats``."""
    return embed_dim * (2 if stats == "mean-std" else 1)


class IntentHead(nn.Module):
    """f_intent: two-layer MLP from a (pooled) embedding to logits over the intents."""

    def __init__(self, embed_dim: int, num_intents: int):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(embed_dim, embed_dim), nn.ReLU(), nn.Linear(embed_dim, num_intents))

    def forward(self, u: Tensor) -> Tensor:
        return self.net(u)

    def plan(self) -> Callable[[np.ndarray], np.ndarray]:
        """``forward`` as a numpy closure over host copies of the weights (the streaming Predictor)."""
        (w1, b1), (w2, b2) = hx.linear_weights(self.net[0]), hx.linear_weights(self.net[2])
        return lambda u: hx.linear(hx.relu_(hx.linear(u, w1, b1)), w2, b2)


def band_mask(num_queries: int, seq_len: int, window: int, device: torch.device | str) -> Tensor:
    """(L, S) bool: query l (= sequence position S - L + l) sees positions [p - window + 1, p]."""
    pos = torch.arange(seq_len, device=device)
    p = pos[seq_len - num_queries:, None]
    return (pos[None, :] <= p) & (pos[None, :] > p - window)


class CausalWindowAttention(nn.Module):
    """Per-agent multi-head self-attention of each sample t over its own valid samples in the
    past window [t - W + 1, t] (never the future): the temporal half of DySAT and of
    Attention-LSTM. Optional learned relative-age key embeddings (age 0..W-1) give order.

    Input: seq (B, N, S, D) = the carried W-1 past samples followed by the L new ones, valid
    (B, N, S); output (B, N, L, D) = W_o(attention) + x_t (residual).
    """

    def __init__(self, dim: int, num_heads: int, window: int, positional: bool):
        super().__init__()
        self.num_heads, self.window = num_heads, window
        self.qkv = nn.Linear(dim, 3 * dim)
        self.out = nn.Linear(dim, dim)
        self.age_keys = nn.Parameter(torch.randn(window, dim) * 0.02) if positional else None

    def forward(self, seq: Tensor, valid: Tensor, num_queries: int) -> Tensor:
        b, n, s, d = seq.shape
        h, dk, lq = self.num_heads, d // self.num_heads, num_queries
        q, k, v = self.qkv(seq).view(b, n, s, 3, h, dk).unbind(3)             # (B, N, S, H, dk)
        q = q[:, :, s - lq:]
        score = torch.einsum("bnlhd,bnshd->bnhls", q, k)                      # (B, N, H, L, S)
        if self.age_keys is not None:
            age = torch.einsum("bnlhd,ahd->bnhla", q, self.age_keys.view(self.window, h, dk))
            # query l sits at position s - lq + l; a key at age a sits at s - lq + l - a
            cols = (s - lq + torch.arange(lq, device=seq.device)[:, None]
                    - torch.arange(self.window, device=seq.device)[None, :])  # (L, W)
            ok = cols >= 0
            idx = cols.clamp(min=0).expand(b, n, h, lq, self.window)
            score = score + torch.zeros_like(score).scatter_add(-1, idx, age * ok)
        allowed = band_mask(lq, s, self.window, seq.device)[None, None, None] & valid[:, :, None, None, :]
        alpha = torch.softmax(score.masked_fill(~allowed, NEG_INF) / math.sqrt(dk), dim=-1) * allowed
        ctx = torch.einsum("bnhls,bnshd->bnlhd", alpha, v).reshape(b, n, lq, d)
        return self.out(ctx) + seq[:, :, s - lq:]


def causal_conv_window(conv: nn.Conv1d, hist: Tensor, x: Tensor) -> tuple[Tensor, Tensor]:
    """Causal temporal convolution over a window with carried history.

    hist (B, N, k-1, C) the last k-1 inputs, x (B, N, L, C) the new ones -> (B, N, L, C_out) and
    the new history; equal to convolving the whole scenario with k-1 zeros in front.
    """
    b, n, lq, c = x.shape
    seq = torch.cat([hist, x], dim=2)                                         # (B, N, k-1+L, C)
    y = conv(seq.reshape(b * n, -1, c).transpose(1, 2)).transpose(1, 2)      # (B*N, L, C_out)
    return y.reshape(b, n, lq, -1), seq[:, :, seq.shape[2] - hist.shape[2]:]
