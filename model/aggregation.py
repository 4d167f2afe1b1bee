"""Neighbour aggregation and temporal attention: the edge encoder, the TGN's multi-head
temporal attention and its mean-aggregation ablation, and the baselines' causal window attention
and convolution, each with its one-sample numpy plan (``dense_plan``) beside it.

Shapes: B batch, N agents, E edge features, F node features, H heads, d_k head width.
Edge features are stored as ``e[b, i, j]`` = edge i -> j. Agent i attends over its neighbours j
with the key/value built from c_j and its *own* view of the pair, g_ij = f_e(e[b, i, j]).

Speed: every linear map of a concatenation is split into its parts (W [c_j || g_ij] =
W_c c_j + W_g g_ij); node parts are computed once per node, and the linear edge encoder is
folded into the key/value maps, so attention contracts in the small edge space and never builds
a (B, N, N, d) tensor.
"""

from __future__ import annotations

import functools
import math
from typing import Callable, NamedTuple

import numpy as np
import torch
from torch import Tensor, nn

from mrtgn.model import hostops as hx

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
    """g_ij = f_e(e_ij) = W_e e + b_e, the learned (linear) edge encoding. Every later use of g is
    linear (W_K g, W_V g), so :meth:`compose` folds W_e into those maps and attention contracts in
    the E-dimensional raw edge space: exact, and no (B, N, N, d) tensor."""

    def __init__(self, edge_dim: int, embed_dim: int):
        super().__init__()
        self.embed_dim = embed_dim
        self.net = nn.Linear(edge_dim, embed_dim)
        self.feature_dim = edge_dim

    def compose(self, weight: Tensor) -> tuple[Tensor, Tensor]:
        """For a map y = weight @ g, return (W, b) with y = W @ e + b."""
        return weight @ self.net.weight, weight @ self.net.bias

    def forward(self, e: Tensor) -> Tensor:
        """g_ij itself (explicit; used by tests)."""
        return self.net(e)


class EdgeMaps(NamedTuple):
    """The edge parts of W_V and W_K composed with the edge encoder (constant over a window)."""

    value_w: Tensor            # (D, E)
    value_b: Tensor            # (D,)
    key_w: Tensor | None       # (D, E); None without attention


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
        alpha_of = self.dense_alpha

        def aggregate(c: np.ndarray, e: np.ndarray) -> np.ndarray:
            n = c.shape[0]
            node = c @ weight                                                  # (n, maps * D [+ H * G] + D)
            node += bias
            if n == 1:  # no neighbour: z = q
                return node[:, :d]
            alpha = alpha_of(node, e)                                          # (n, H, n)
            vc = node[:, d:2 * d].reshape(n, h, dk).transpose(1, 0, 2)         # (H, n, dk)
            agg = np.matmul(alpha.transpose(1, 0, 2), vc)                      # (H, n, dk)
            agg += np.matmul(np.matmul(alpha, e).transpose(1, 0, 2), value_w)  # edge part, per head
            return agg.transpose(1, 0, 2).reshape(n, d) + node[:, -d:]         # + q + b_V

        return aggregate

    def forward(self, c: Tensor, e: Tensor, mask: Tensor, maps: EdgeMaps | None = None) -> Tensor:
        """c (B, N, Dc) node contexts, e (B, N, N, E) edges, mask (B, N, N) -> z (B, N, D)."""
        b, n, _ = c.shape
        h, dk = self.num_heads, self.head_dim
        maps = self.edge_maps() if maps is None else maps
        g = e.reshape(b * n, n, -1)                                           # (B*N_i, N_j, E)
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
