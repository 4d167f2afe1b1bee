"""Validation figures computed after every training epoch (monitoring and best-checkpoint choice).

- ``val/ip_accuracy``: intent prediction accuracy over every observed (scenario, sample, agent),
  the decoded intent (the intent of the agent's predicted team) against the label.
- ``val/ta_accuracy``: team-assignment pairwise accuracy over every unordered pair of agents
  observed at the same sample: 1 when "same predicted team" equals "same true team". NaN for a
  model without a team head. (The eval stage reports the paper's full metric set; these two are
  the cheap, robust ones for model selection.)
- ``val/loss`` and its parts: the training losses without dropout.
- ``val/role_perplexity``: exp of the entropy of the mean soft role assignment over observed
  agents, i.e. the effective number of prototypes in use (1 = collapsed, K = uniform use).
"""

from __future__ import annotations

import math
from typing import Iterable, NamedTuple

import torch
from torch import Tensor

from mrtgn.dataset.graphs import ScenarioGraph
from mrtgn.dataset.loader import WindowLoader
from mrtgn.dataset.pipeline import InputPipeline
from mrtgn.model.config import ModelConfig
from mrtgn.model.windows import carried_windows

VALIDATION_METRICS = ("val/ip_accuracy", "val/ta_accuracy")
"""Validation figures that may select the best checkpoint (higher is better)."""


def metric_name(split: str, part: str) -> str:
    """``("train", "loss/intent") -> "train/loss_intent"``: one namespace level per CSV column."""
    return f"{split}/{part.replace('/', '_')}"


class PairTally(NamedTuple):
    """Unordered pairs of agents observed at the same sample, with a team label at both ends."""

    pairs: int
    agree: int       # "same predicted team" == "same true team" (the TA numerator)
    tp: int          # on one team in truth and in the prediction
    pred_same: int   # on one predicted team
    true_same: int   # on one true team


def pair_tally(team_pred: Tensor, team_true: Tensor, observed: Tensor) -> PairTally:
    """Same-team pair decisions over ``(..., N)`` label tensors (TA and pair precision / recall)."""
    n = observed.shape[-1]
    upper = torch.ones(n, n, dtype=torch.bool, device=observed.device).triu(1)
    labelled = observed & (team_true >= 0)
    pairs = labelled[..., :, None] & labelled[..., None, :] & upper      # (..., N, N)
    same_pred = (team_pred[..., :, None] == team_pred[..., None, :]) & pairs
    same_true = (team_true[..., :, None] == team_true[..., None, :]) & pairs
    return PairTally(int(pairs.sum()), int(((same_pred == same_true) & pairs).sum()),
                     int((same_pred & same_true).sum()), int(same_pred.sum()), int(same_true.sum()))


def pairwise_team_counts(team_pred: Tensor, team_true: Tensor, observed: Tensor) -> tuple[int, int]:
    """(correct, total) unordered same-team pair decisions over ``(..., N)`` label tensors."""
    tally = pair_tally(team_pred, team_true, observed)
    return tally.agree, tally.pairs


@torch.inference_mode()  # no autograd and no view/version tracking: the same values, faster
def validate(model: torch.nn.Module, scenarios: Iterable[ScenarioGraph], normalization: InputPipeline, *,
             model_config: ModelConfig,
             batch_size: int, observe: str, device: torch.device | str = "cpu") -> dict[str, float]:
    """Score ``model`` (in eval mode) on ``scenarios``; returns ``val/...`` figures."""
    loader = WindowLoader(list(scenarios), normalization, window=model_config.window,
                          batch_size=batch_size, observe=observe, shuffle=False)
    was_training = model.training
    model.eval()
    ip_correct = ip_total = ta_correct = ta_total = 0
    loss_sums: dict[str, float] = {}
    loss_weight = 0
    role_mass: Tensor | None = None
    for batch, out in carried_windows(model, loader, device):
        observed = batch.observed
        team_pred, intent_pred, _ = model.decode(out, observed)
        ip_correct += int(((intent_pred == batch.intent) & observed).sum())
        ip_total += int(observed.sum())
        if out.team_logits is not None:
            c, t = pairwise_team_counts(team_pred, batch.team, observed)
            ta_correct, ta_total = ta_correct + c, ta_total + t
        n_obs = int(observed.sum())
        if n_obs:
            loss, parts = model.loss(out, batch)
            for name, value in {"loss": loss, **parts}.items():
                loss_sums[name] = loss_sums.get(name, 0.0) + float(value) * n_obs
            loss_weight += n_obs
        if out.role_probs is not None:
            mass = out.role_probs[observed].sum(dim=0)  # (K,)
            role_mass = mass if role_mass is None else role_mass + mass
    model.train(was_training)
    row = {
        "val/ip_accuracy": ip_correct / ip_total if ip_total else math.nan,
        "val/ta_accuracy": ta_correct / ta_total if ta_total else math.nan,
    }
    row.update({metric_name("val", name): total / loss_weight for name, total in loss_sums.items()})
    row["val/role_perplexity"] = _perplexity(role_mass) if role_mass is not None else math.nan
    return row


def _perplexity(mass: Tensor) -> float:
    p = mass / mass.sum().clamp_min(1e-12)
    entropy = -(p * p.clamp_min(1e-12).log()).sum()
    return float(entropy.exp())
