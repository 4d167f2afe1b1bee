"""``TeamIntentModel``: an encoder, the optional global meta-role module (MR-TGN = TGN encoder +
role module) and the sequential multi-task decoder (team head, team pooling, intent head), with
the interface of docs/architecture.md section 4.

Decoder design (the partition is not differentiable):
- Step 1, team assignment: pairwise same-team logits from z (``TeamHead``; an MLP projection,
  ``team_head_hidden``, plus a learned score of the pair's edge features, ``team_edge_hidden``),
  trained with the class-balanced pairwise BCE, of which a part ``team_grad_scale`` reaches the
  encoder. At inference ``decode`` partitions the observed agents by average linkage (or
  connected components) at a threshold: the number of teams is inferred.
- Step 2, intent: while training, each agent's intent comes from its *soft* team pool
  u_i = sum_j P_ij h_j / sum_j P_ij with P = sigmoid(team logits), which approximates pooling
  over the predicted team and keeps training and inference consistent. The pool weights are
  detached: the team head learns from the team loss only (chosen on validation:
  docs/results/levers/README.md, "keep the intent loss out of the team head"). ``decode`` pools
  h over the predicted hard teams, so every member of a team gets the same intent distribution.
- Auxiliary role head (``role_loss_weight`` > 0): a linear map of h to the simulator's roles,
  trained with cross-entropy outside phase 1; training only, ``decode`` and the streaming plan
  do not use it.
- Without a team head (the ablation, Attention-LSTM) each agent's intent is f_intent(h_i) and
  ``decode`` returns team_pred = -1 everywhere (the evaluator reports TA as null).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Callable, NamedTuple

import numpy as np
import torch
from torch import Tensor, nn

from mrtgn.labels import ROLE_NAMES
from mrtgn.model import hostops as hx
from mrtgn.model.config import ModelConfig
from mrtgn.model.decode import DENSE_PARTITIONERS, PARTITIONERS, same_team_matrix
from mrtgn.model.encoders import Encoder
from mrtgn.model.losses import label_mask, role_balance_penalty, total_loss
from mrtgn.model.heads import IntentHead, TeamHead, team_pool
from mrtgn.model.roles import MetaRoleModule
from mrtgn.model.state import RecurrentState, StateSpec


@dataclass
class ModelOutput:
    """What a forward pass over one window returns."""

    team_logits: Tensor | None
    """(B, L, N, N) pairwise same-team logits (symmetric), or None without a team head."""
    intent_logits: Tensor
    """(B, L, N, I) per-agent intent logits (from the team-pooled embedding while training)."""
    role_probs: Tensor | None
    """(B, L, N, K) soft role assignments, or None without a role module."""
    embeddings: Tensor
    """(B, L, N, D) h, the embeddings the intent head pools (used by ``decode``)."""
    observed: Tensor
    """(B, L, N) bool, the agent-samples the outputs are meaningful for."""
    role_balance_weight: float = 0.0
    role_logits: Tensor | None = None
    """(B, L, N, R) logits of the auxiliary role head (``role_loss_weight`` > 0), else None."""

    @property
    def aux_loss(self) -> Tensor:
        """Scalar, already weighted: the prototype-usage regulariser (0 without a role module).
        Computed on access, so streaming inference does not pay for it."""
        if self.role_probs is None or self.role_balance_weight == 0.0:
            return self.intent_logits.new_zeros(())
        return self.role_balance_weight * role_balance_penalty(self.role_probs, self.observed)


TIME_FIELDS: tuple[str, ...] = ("node_features", "edge_features", "observed", "team", "intent", "phase", "role",
                                 "valid_time", "time_index", "track_start")
"""Window fields with a time axis (axis 1), cut by :func:`window_part`."""


def window_part(window: Any, lo: int, hi: int) -> Any:
    """Samples ``[lo, hi)`` of a window (a ``WindowBatch``); only the first part keeps ``reset``."""
    parts = {name: getattr(window, name)[:, lo:hi] for name in TIME_FIELDS if getattr(window, name) is not None}
    if lo > 0:
        parts["reset"] = torch.zeros_like(window.reset)
    return dataclasses.replace(window, **parts)


def concat_outputs(outs: list[ModelOutput]) -> ModelOutput:
    """The outputs of consecutive window parts as one window's (time axis 1)."""
    def cat(name: str) -> Tensor | None:
        values = [getattr(o, name) for o in outs]
        return None if values[0] is None else torch.cat(values, dim=1)

    return ModelOutput(cat("team_logits"), cat("intent_logits"), cat("role_probs"), cat("embeddings"),
                       cat("observed"), outs[0].role_balance_weight, cat("role_logits"))


class StreamOutput(NamedTuple):
    """``TeamIntentModel.stream_plan``'s result for the n agents of one sample (numpy)."""

    team: np.ndarray            # (n,) int64, 0..M-1 (-1 without a team head)
    intent: np.ndarray          # (n,) int64, index into the intents
    intent_prob: np.ndarray     # (n, I) float32
    role_probs: np.ndarray | None  # (n, K), or None without a role module


class TeamIntentModel(nn.Module):
    """Encoder -> dropout -> [meta-role module] -> team head, team pooling, intent head
    [, role head].

    Dropout is applied once, to z: the team head and the role module (hence h and the intent
    head) see the same dropped embedding, and the recurrence itself stays dropout-free.
    """

    def __init__(self, name: str, config: ModelConfig, encoder: Encoder, node_dim: int = 10, num_intents: int = 5,
                 edge_dim: int = 11):
        super().__init__()
        self.name, self.config, self.num_intents, self.node_dim = name, config, num_intents, node_dim
        self.encoder = encoder
        self.dropout = nn.Dropout(config.dropout)
        self.roles = None
        if config.use_role_memory:
            self.roles = MetaRoleModule(node_dim, config.embed_dim, config.num_prototypes, config.behaviour_window,
                                        config.role_similarity, config.role_temperature, config.fuse)
        self.team_head = (TeamHead(config.embed_dim, config.team_dim, config.team_score, config.team_head_hidden,
                                   edge_dim, config.team_edge_hidden) if config.use_team_head else None)
        self.role_head = nn.Linear(config.embed_dim, len(ROLE_NAMES)) if config.role_loss_weight > 0 else None
        self.intent_head = IntentHead(config.embed_dim, num_intents)

    def initial_state(self, batch_size: int, num_agents: int, device: torch.device | str = "cpu") -> RecurrentState:
        specs = dict(self.encoder.state_specs())
        if self.roles is not None:
            specs.update(MetaRoleModule.state_specs(self.node_dim, self.config.behaviour_window))
        return RecurrentState.zeros(specs, batch_size, num_agents, device)

    def forward(self, window: Any, state: RecurrentState) -> tuple[ModelOutput, RecurrentState]:
        """One window (a ``WindowBatch`` or any object with its fields) -> outputs, new state.

        Where the window has track starts (``track_start`` (B, L, N), a new track in a reused
        agent slot) it runs in consecutive parts cut at those samples, with the state of the
        starting agents zeroed before each part: that slot is a new agent from then on. Without
        track starts (``None``, or none True) it is one pass, as before."""
        starts = window.track_start
        if starts is None or not bool(starts.any()):
            return self._forward(window, state)
        length = starts.shape[1]
        cuts = sorted({0, *torch.nonzero(starts.any(dim=(0, 2))).flatten().tolist()})
        outs = []
        for lo, hi in zip(cuts, [*cuts[1:], length]):
            state = state.reset_agents(starts[:, lo])
            out, state = self._forward(window_part(window, lo, hi), state)
            outs.append(out)
        return concat_outputs(outs), state

    def _forward(self, window: Any, state: RecurrentState) -> tuple[ModelOutput, RecurrentState]:
        state = state.reset(window.reset)
        observed = label_mask(window)
        z, state = self.encoder(window.node_features, window.edge_features, observed, state)
        z = self.dropout(z)                                                   # (B, L, N, D)
        h, role_probs = z, None
        if self.roles is not None:
            h, role_probs, state = self.roles.run(z, window.node_features, observed, state)
        team_logits = None
        if self.team_head is None:
            intent_logits = self.intent_head(h)
        else:
            team_logits = self.team_head(self._team_input(z), window.edge_features)        # (B, L, N, N)
            # soft pool, weights detached: the intent loss stays out of the team head
            intent_logits = self.team_intent_logits(h, torch.sigmoid(team_logits.detach()), observed)
        role_logits = self.role_head(h) if self.role_head is not None else None      # (B, L, N, R)
        out = ModelOutput(team_logits, intent_logits, role_probs, h, observed, self.config.role_balance_weight,
                          role_logits)
        return out, state

    def _team_input(self, z: Tensor) -> Tensor:
        """z as the team head reads it: the same values, the team loss's gradient into the
        encoder scaled by ``team_grad_scale``."""
        scale = self.config.team_grad_scale
        if scale == 1.0:
            return z
        if scale == 0.0:
            return z.detach()
        return scale * z + (1.0 - scale) * z.detach()

    def team_intent_logits(self, h: Tensor, weights: Tensor, observed: Tensor) -> Tensor:
        """(..., N, I) intent logits of each agent from its team pool of h under the (soft or
        0/1) same-team weights (..., N, N)."""
        return self.intent_head(team_pool(h, weights, observed))

    def hard_team_intents(self, h: Tensor, team_pred: Tensor, observed: Tensor) -> tuple[Tensor, Tensor]:
        """intent_pred (..., N) (-1 unobserved) and intent_prob (..., N, I) of each agent's
        predicted team under the hard partition team_pred (..., N): f_intent of the team's mean
        h, so every member of a team gets the same distribution."""
        prob = torch.softmax(self.team_intent_logits(h, same_team_matrix(team_pred), observed), dim=-1)
        return torch.where(observed, prob.argmax(-1), torch.full_like(team_pred, -1)), prob

    def stream_specs(self) -> dict[str, StateSpec] | None:
        """Per-agent state of :meth:`stream_plan`; None when the encoder has no streaming plan."""
        specs = self.encoder.stream_specs()
        if specs is None:
            return None
        if self.roles is not None:
            specs = {**specs, **MetaRoleModule.stream_specs(self.node_dim, self.config.behaviour_window)}
        return specs

    @torch.no_grad()
    def stream_plan(self) -> Callable[[np.ndarray, np.ndarray, dict[str, np.ndarray], int], StreamOutput] | None:
        """Inference on one sample of a stream as a numpy closure over host copies of the
        current weights (build it again after they change), or None without a streaming encoder.
        It runs on the CPU whatever the model's device: one sample is ~130 operations on arrays
        of a few kB, where the per-call cost decides (:mod:`mrtgn.model.hostops`).

        ``step(x (n, F), e (n, n, E), rows, sample)`` (float32 arrays) runs the n agents observed
        at the sample only; ``rows`` is their ``stream_specs`` state (numpy, leading axis n),
        updated in place, and ``sample`` the index of the sample in the stream. It returns what
        :meth:`forward` followed by :meth:`decode` give for those agents (eval mode, up to float
        rounding). Without padding there are no masks, and the decode pools h over each predicted
        team directly (a one-hot product) instead of through an (n, n) team matrix; the
        soft-pooled intent logits of training are not computed.
        """
        encode = self.encoder.stream_plan()
        roles = self.roles.stream_plan() if self.roles is not None else None
        pair_logits = self.team_head.plan() if self.team_head is not None else None
        intent_logits = self.intent_head.plan()
        partition, threshold = DENSE_PARTITIONERS[self.config.team_decoder], self.config.team_threshold

        def step(x: np.ndarray, e: np.ndarray, rows: dict[str, np.ndarray], sample: int) -> StreamOutput:
            z = encode(x, e, rows)                                           # (n, D)
            h, role_probs = roles(z, x, rows, sample) if roles is not None else (z, None)
            if pair_logits is None:
                prob = hx.softmax(intent_logits(h))
                team = np.full(prob.shape[:1], -1, dtype=np.int64)
                return StreamOutput(team, prob.argmax(-1), prob, role_probs)
            team = partition(hx.expit(pair_logits(z, e)), threshold)        # (n,)
            counts = np.bincount(team).astype(h.dtype)[:, None]              # (M, 1)
            members = (team[None, :] == np.arange(counts.shape[0])[:, None]).astype(h.dtype)  # (M, n)
            team_h = members @ h / counts                                    # (M, D)
            team_prob = hx.softmax(intent_logits(team_h))                    # (M, I)
            return StreamOutput(team, team_prob.argmax(-1)[team], team_prob[team], role_probs)

        return step

    def loss(self, out: ModelOutput, window: Any) -> tuple[Tensor, dict[str, Tensor]]:
        """Total loss and its named parts (see ``losses.total_loss``)."""
        return total_loss(self.config, out, window)

    @torch.no_grad()
    def decode(self, out: ModelOutput, observed: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """Hard partition and per-team intents.

        Returns team_pred (B, L, N) long (0..M-1 per sample, -1 unobserved or no team head),
        intent_pred (B, L, N) long (-1 unobserved) and intent_prob (B, L, N, I): with a team
        head, the intent head applied to the mean of h over each predicted team.
        """
        observed = observed.bool()
        if out.team_logits is not None:
            team_pred = PARTITIONERS[self.config.team_decoder](torch.sigmoid(out.team_logits), observed,
                                                                self.config.team_threshold)
            return team_pred, *self.hard_team_intents(out.embeddings, team_pred, observed)
        team_pred = torch.full(observed.shape, -1, dtype=torch.long, device=observed.device)
        intent_prob = torch.softmax(out.intent_logits, dim=-1)
        intent_pred = torch.where(observed, intent_prob.argmax(-1), torch.full_like(team_pred, -1))
        return team_pred, intent_pred, intent_prob
