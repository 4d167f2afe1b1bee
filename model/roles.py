"""The global meta-role module (paper section "Global Meta-Role Module"): the behaviour
descriptor, the soft role assignment over K prototypes and the fusion h = Fuse(z, r), each with
its numpy twin for the streaming plans beside it."""

from __future__ import annotations

import math
from typing import Callable

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from mrtgn.model import hostops as hx
from mrtgn.model.state import RecurrentState, StateSpec

def behaviour_descriptor(diffs: Tensor, valid: Tensor) -> Tensor:
    """Pool(Delta X) over a window, the paper's mean of the consecutive differences: diffs
    (..., L, F), valid (..., L) -> (..., F). It telescopes to (x_t - x_{t-L}) / L when the agent
    is seen throughout; zero when no difference is valid."""
    w = valid.to(diffs.dtype)[..., None, :]                                   # (..., 1, L)
    count = w.sum(-1).clamp(min=1.0)                                          # (..., 1)
    return (w @ diffs)[..., 0, :] / count


def behaviour_descriptor_np(diffs: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """:func:`behaviour_descriptor` of one sample in numpy (the streaming plans): diffs (n, L, F),
    valid (n, L) -> (n, F)."""
    w = valid.astype(diffs.dtype)[:, None, :]                                 # (n, 1, L)
    count = np.maximum(w.sum(-1), 1.0)                                        # (n, 1)
    return np.matmul(w, diffs)[:, 0, :] / count


def sliding_sums(vals: Tensor, window: int) -> Tensor:
    """Sums of vals (..., S, C) over every length-``window`` window that fits, in float64: the
    window ending at position l (l = window - 1 .. S - 1) at output l - window + 1. Differences
    of one cumulative sum: O(S) instead of O(S * window)."""
    cs = torch.cumsum(F.pad(vals.to(torch.float64), (0, 0, 1, 0)), dim=-2)  # (..., S + 1, C)
    return cs[..., window:, :] - cs[..., :-window, :]


def sliding_behaviour_descriptor(seq: Tensor, valid: Tensor, window: int) -> Tensor:
    """``behaviour_descriptor`` of every length-``window`` window ending at the last
    S - window positions of seq (..., S, F) (invalid entries already zero), exact to float32
    rounding. Returns (..., S - window, F)."""
    sums = sliding_sums(torch.cat([seq, valid[..., None].to(seq.dtype)], dim=-1), window)[..., 1:, :]
    sums = sums.to(seq.dtype)  # divided in the input precision, as trained runs were
    return sums[..., :-1] / sums[..., -1:].clamp(min=1.0)


def bounded_softmax(logits: Tensor, bound: float) -> Tensor:
    """softmax over the last axis of logits known to lie in [-bound, bound] (cosine / tau):
    exp(x - bound) / sum cannot overflow, and needs no max reduction, which over a short axis
    (K = 8) is the slow part of ``torch.softmax`` on CPU (about 3x). Falls back to
    ``torch.softmax`` where exp(-2 bound) could underflow."""
    if bound > 40.0:
        return torch.softmax(logits, dim=-1)
    a = torch.exp(logits - bound)
    return a / a.sum(-1, keepdim=True)


def bounded_softmax_np(x: np.ndarray, bound: float) -> np.ndarray:
    """:func:`bounded_softmax` in numpy (the streaming plans)."""
    if bound > 40.0:
        return hx.softmax(x)
    y = np.exp(x - bound)
    y /= y.sum(axis=-1, keepdims=True)
    return y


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
                 similarity: str, temperature: float, fuse: str):
        super().__init__()
        self.window = window
        self.similarity, self.temperature = similarity, temperature
        # phi_beh: one ReLU layer; a second linear layer would compose with W_b into one map
        self.phi_beh = nn.Sequential(nn.Linear(node_dim, embed_dim), nn.ReLU())
        self.gate = nn.Linear(embed_dim, embed_dim)
        self.prototypes = nn.Parameter(torch.randn(num_prototypes, embed_dim) / math.sqrt(embed_dim))
        self.fuse = Fuse(embed_dim, fuse)

    def descriptors(self, x: Tensor, observed: Tensor, last_x: Tensor, last_obs: Tensor,
                    hist: Tensor, hist_valid: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor, Tensor]:
        """Behaviour descriptors for every sample of a window, and the carried behaviour state.

        x (B, L, N, F), observed (B, L, N); state: last_x (B, N, F) / last_obs (B, N) = the
        previous sample, hist (B, N, W, F) / hist_valid (B, N, W) = the last W differences.
        Returns d (B, L, N, F) and the new (last_x, last_obs, hist, hist_valid).
        """
        xs = torch.cat([last_x[:, None], x], dim=1)                            # (B, L+1, N, F)
        os_ = torch.cat([last_obs[:, None], observed], dim=1)
        valid = os_[:, 1:] & os_[:, :-1]                                       # (B, L, N)
        diffs = (xs[:, 1:] - xs[:, :-1]) * valid[..., None]
        seq = torch.cat([hist, diffs.transpose(1, 2)], dim=2)                  # (B, N, W+L, F)
        seq_valid = torch.cat([hist_valid, valid.transpose(1, 2)], dim=2)
        w = self.window
        d = sliding_behaviour_descriptor(seq, seq_valid, w)                     # (B, N, L, F)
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
        w, assign = self.window, self.assign_plan()

        def roles(z: np.ndarray, x: np.ndarray, rows: dict[str, np.ndarray], sample: int
                  ) -> tuple[np.ndarray, np.ndarray]:
            seen_next = rows["beh_seen_next"]
            consecutive = seen_next == sample if sample > 0 else seen_next < 0  # (n,) seen at sample - 1
            pos = sample % w
            rows["beh_ring"][:, pos] = (x - rows["beh_last_x"]) * consecutive[:, None]
            rows["beh_ring_sample"][:, pos] = np.where(consecutive, sample, -1)
            valid = rows["beh_ring_sample"] > max(sample - w, 0)               # (n, W)
            d = behaviour_descriptor_np(rows["beh_ring"], valid)               # (n, F)
            rows["beh_last_x"] = x
            seen_next[:] = sample + 1
            return assign(z, d)

        return roles

    def assign_plan(self) -> Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
        """:meth:`forward` as a numpy closure over host copies of :meth:`constants`:
        (z (n, D), d (n, F)) -> (h, alpha)."""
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
                alpha = bounded_softmax_np(logits, bound)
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
        """z (..., D), d (..., F) -> (h (..., D), alpha (..., K))."""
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
