"""The decoder's heads: the pairwise team head, the team pooling and the intent head, each
with its one-sample numpy plan beside it."""

from __future__ import annotations

import math
from typing import Callable

import numpy as np
import torch
from torch import Tensor, nn

from mrtgn.model import hostops as hx
from mrtgn.model.aggregation import _eye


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
        return logits if self.edge is None else logits + symmetric_edge_score(self._edge_score(e))

    def _edge_score(self, e: Tensor) -> Tensor:
        """``self.edge(e)``, g(e_ij) (..., N, N, 1). The last layer maps to one output, so its
        input gradient is an outer product (one rounding per element): :class:`_OuterInputGrad`
        forms it by broadcasting instead of a K = 1 matmul, the same values, several times faster."""
        first, relu, last = self.edge
        hidden = relu(first(e))
        if not (torch.is_grad_enabled() and hidden.requires_grad):
            return last(hidden)
        # the weight and bias gradients come from the layer's own backward, as before
        return _OuterInputGrad.apply(last(hidden.detach()), hidden, last.weight.detach())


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


class _OuterInputGrad(torch.autograd.Function):
    """Identity on y = Linear(H, 1)(x.detach()) whose backward adds x's gradient g W, computed
    as the broadcast product g (..., 1) * W (1, H): equal element by element to the g @ W
    (K = 1) of autograd's linear backward."""

    @staticmethod
    def forward(ctx, y: Tensor, x: Tensor, weight: Tensor) -> Tensor:
        ctx.save_for_backward(weight)
        return y.view_as(y)

    @staticmethod
    def backward(ctx, grad: Tensor) -> tuple[Tensor, Tensor, None]:
        (weight,) = ctx.saved_tensors
        return grad, grad * weight, None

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


def team_pool(h: Tensor, weights: Tensor, observed: Tensor) -> Tensor:
    """u_i = sum_j P_ij h_j / sum_j P_ij over the observed j, with P_ii = 1 (the paper's mean
    pooling). h (..., N, D), weights (..., N, N) same-team probabilities (soft) or a 0/1
    partition (hard: then u_i is the mean of h over i's team), observed (..., N)."""
    eye = _eye(h.shape[-2], h.dtype, h.device)
    p = torch.where(observed[..., None, :], weights, 0.0) * (1.0 - eye) + eye
    total = p.sum(-1, keepdim=True)
    return (p @ h) / total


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
