"""Training losses of the team-intent models.

- Intent: cross-entropy of the per-agent intent logits (team-pooled, see ``network``) over the
  observed agents with a label.
- Team: pairwise same-team BCE over the observed pairs i != j, class-balanced (mean over the
  same-team pairs and mean over the different-team pairs weigh 1/2 each), because most pairs of a
  20-agent scenario are different-team and an unbalanced loss learns "never same team".
- Role classification (optional, ``role_loss_weight``): cross-entropy of the auxiliary role
  head over the labelled samples outside phase 1.
- Role: the prototype-usage regulariser log K - H(mean alpha) (>= 0, zero when the observed
  agents use the K prototypes equally on average), computed in the forward pass as ``aux_loss``.
"""

from __future__ import annotations

import math
from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor

from mrtgn.model.config import ModelConfig


def label_mask(window: Any) -> Tensor:
    """(B, L, N) bool: observed, inside the scenario."""
    return window.observed & window.valid_time[..., None]


def intent_loss(intent_logits: Tensor, intent: Tensor, mask: Tensor) -> Tensor:
    """Mean cross-entropy over ``mask & intent >= 0``; 0 when nothing is labelled.
    (Masked sums, not boolean indexing: no host sync, no gather of a ragged selection.)"""
    keep = mask & (intent >= 0)
    logp = F.log_softmax(intent_logits, dim=-1)                                # (..., N, I)
    label = intent.clamp(min=0)
    ce = -logp.gather(-1, label[..., None])[..., 0]
    w = keep.to(ce.dtype)
    return (ce * w).sum() / w.sum().clamp(min=1.0)


def same_team_targets(team: Tensor, mask: Tensor) -> tuple[Tensor, Tensor]:
    """(..., N) team ids -> same-team matrix (..., N, N) float and the pair mask of labelled pairs."""
    ok = mask & (team >= 0)
    n = team.shape[-1]
    eye = torch.eye(n, dtype=torch.bool, device=team.device)
    pairs = ok[..., :, None] & ok[..., None, :] & ~eye
    same = (team[..., :, None] == team[..., None, :]).to(torch.float32)
    return same, pairs


def team_loss(team_logits: Tensor, team: Tensor, mask: Tensor) -> Tensor:
    """Class-balanced pairwise BCE: 0.5 mean over same-team pairs + 0.5 mean over the others
    (the mean of whichever class exists when the other is absent; 0 without pairs)."""
    same, pairs = same_team_targets(team, mask)
    bce = F.binary_cross_entropy_with_logits(team_logits, same, reduction="none")
    pos = (pairs & (same > 0)).to(bce.dtype)
    neg = pairs.to(bce.dtype) - pos
    n_pos, n_neg = pos.sum(), neg.sum()
    classes = (n_pos > 0).to(bce.dtype) + (n_neg > 0).to(bce.dtype)
    weight = pos / (n_pos.clamp(min=1.0) * classes.clamp(min=1.0)) + neg / (n_neg.clamp(min=1.0) * classes.clamp(min=1.0))
    return (bce * weight).sum()


def prototype_usage_entropy(role_probs: Tensor, mask: Tensor) -> Tensor:
    """H(mean_i alpha_i) over the observed agent-samples (nats; log K = every prototype used)."""
    keep = mask[..., None].to(role_probs.dtype)
    mean = (role_probs * keep).sum(dim=tuple(range(role_probs.dim() - 1))) / keep.sum().clamp(min=1.0)
    return -(mean * torch.log(mean.clamp(min=1e-12))).sum()


def role_balance_penalty(role_probs: Tensor, mask: Tensor) -> Tensor:
    """log K - H(mean alpha): 0 for balanced usage, log K when all agents pick one prototype,
    0 when no agent is observed."""
    penalty = math.log(role_probs.shape[-1]) - prototype_usage_entropy(role_probs, mask)
    return penalty * mask.any().to(penalty.dtype)


def total_loss(config: ModelConfig, out: Any, window: Any) -> tuple[Tensor, dict[str, Tensor]]:
    """Weighted sum of the parts; returns (total, {"loss/intent", "loss/team" (with a team head),
    "loss/role" (with a role head), "loss/role_reg", "role/usage_entropy" (diagnostic, present
    with a role module)})."""
    mask = label_mask(window)
    intent = intent_loss(out.intent_logits, window.intent, mask)
    parts = {"loss/intent": intent}
    total = config.intent_loss_weight * parts["loss/intent"]
    if out.team_logits is not None:
        parts["loss/team"] = team_loss(out.team_logits, window.team, mask)
        total = total + config.team_loss_weight * parts["loss/team"]
    if out.role_logits is not None:
        # outside phase 1, where SSS and EPS roles fly the same slots (ModelConfig.role_loss_weight)
        # (the same masked cross-entropy as the intent's, over the role labels)
        parts["loss/role"] = intent_loss(out.role_logits, window.role, mask & (window.phase != 1))
        total = total + config.role_loss_weight * parts["loss/role"]
    parts["loss/role_reg"] = out.aux_loss
    total = total + out.aux_loss
    if out.role_probs is not None:
        parts["role/usage_entropy"] = prototype_usage_entropy(out.role_probs.detach(), mask)
    return total, parts
