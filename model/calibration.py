"""Team-decoder calibration: the same-team probability threshold chosen on the validation split.

The team head is trained with a class-balanced BCE, so its probabilities are not calibrated for
the hard partition: at the default 0.5, one ambiguous pair is enough for connected components to
chain two teams into one (and the merged team then gets one intent). After training,
:func:`calibrate_team_decoder` scores the best checkpoint on the *validation* split for every
threshold of :func:`candidate_thresholds` and every decoder, and keeps per decoder the threshold
with the highest same-team pair F1 (ties: the higher pairwise accuracy, then the lower threshold).

Pair F1, not pairwise accuracy (TA), is the objective because TA is dominated by the easy
cross-team pairs: predicting every agent alone already scores ~89 % TA on this data, while its
pair F1 is 0. The chosen thresholds go to ``RUN_DIR/calibration.json`` with the whole sweep
(TA, pair precision / recall / F1 and IP per threshold), and :func:`~mrtgn.model.run.load_run`
applies them: the calibration changes nothing but the decode threshold, never the weights.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable

import torch
from torch import Tensor

from mrtgn.dataset.graphs import ScenarioGraph
from mrtgn.dataset.loader import WindowLoader
from mrtgn.dataset.pipeline import InputPipeline
from mrtgn.model.decode import PARTITIONERS, average_linkage_cuts
from mrtgn.model.validation import pair_tally
from mrtgn.model.windows import carried_windows

THRESHOLDS: tuple[float, ...] = tuple(round(0.3 + 0.05 * k, 2) for k in range(14)) + (0.97, 0.98, 0.99)
"""Candidate same-team probability thresholds, 0.30 to 0.95 by 0.05, then 0.97, 0.98, 0.99. With
the ``distance`` team score a pair's probability never exceeds sigmoid(beta) (see
:data:`DISTANCE_CUTS`); trained on 518 scenarios the team head separates teams more sharply and
the best one reached 0.95, the top of the first grid (docs/results/learning-curve), hence the
finer top end."""
DISTANCE_CUTS: tuple[float, ...] = (0.01, 0.02, 0.05, 0.1, 0.2, 0.35, 0.5, 0.75, 1.0)
"""Extra candidates for the ``distance`` team score, as cuts on the projected squared distance:
P_ij = sigmoid(beta - d_ij) with d_ij >= 0, so P never exceeds sigmoid(beta) and "P > t" is
"d < beta - logit(t)". The same-team pairs sit just under that ceiling, so the useful thresholds
crowd into its last few hundredths, where the 0.05 grid has one point or none (the default
recipe's MR-TGN, seeds 0-2: beta 2.13-2.27, ceiling 0.894-0.906; the grid's best was 0.85 for
each, with 0.90 at or above nearly every pair). Each cut c adds the threshold sigmoid(beta - c)."""
OBJECTIVE = "pair_f1"


def candidate_thresholds(model: torch.nn.Module) -> tuple[float, ...]:
    """:data:`THRESHOLDS`, plus sigmoid(beta - c) for every c of :data:`DISTANCE_CUTS` when the
    model's team head uses the ``distance`` score (rounded to 1e-4, sorted, no duplicates)."""
    head = getattr(model, "team_head", None)
    if head is None or head.kind != "distance":
        return THRESHOLDS
    beta = float(head.beta.detach().cpu())
    extra = (round(1.0 / (1.0 + math.exp(c - beta)), 4) for c in DISTANCE_CUTS)
    return tuple(sorted(set(THRESHOLDS) | {t for t in extra if 0.0 < t < 1.0}))


@dataclass
class _Counts:
    """Unordered observed pairs and intents of one (decoder, threshold)."""

    pairs: int = 0
    agree: int = 0  # same-team decision right (TA numerator)
    tp: int = 0  # same team in truth and prediction
    pred_same: int = 0
    true_same: int = 0
    ip_correct: int = 0
    ip_total: int = 0

    def add(self, team_pred: Tensor, team: Tensor, intent_pred: Tensor, intent: Tensor, observed: Tensor) -> None:
        tally = pair_tally(team_pred, team, observed)
        self.pairs += tally.pairs
        self.agree += tally.agree
        self.tp += tally.tp
        self.pred_same += tally.pred_same
        self.true_same += tally.true_same
        scored = observed & (intent >= 0)
        self.ip_correct += int(((intent_pred == intent) & scored).sum())
        self.ip_total += int(scored.sum())

    def row(self, threshold: float) -> dict[str, float | None]:
        precision = self.tp / self.pred_same if self.pred_same else None
        recall = self.tp / self.true_same if self.true_same else None
        f1 = 2 * self.tp / (self.pred_same + self.true_same) if self.pred_same + self.true_same else None
        return {"threshold": threshold, "ta_accuracy": self.agree / self.pairs if self.pairs else None,
                "pair_precision": precision, "pair_recall": recall, "pair_f1": f1,
                "ip_accuracy": self.ip_correct / self.ip_total if self.ip_total else None}


def _key(row: dict) -> tuple:
    return (row[OBJECTIVE] or 0.0, row["ta_accuracy"] or 0.0, -row["threshold"])


@torch.no_grad()
def calibrate_team_decoder(model: torch.nn.Module, scenarios: Iterable[ScenarioGraph], normalization: InputPipeline, *,
                           window: int, batch_size: int, observe: str, device: torch.device | str = "cpu",
                           decoders: tuple[str, ...] = tuple(PARTITIONERS),
                           thresholds: tuple[float, ...] | None = None) -> dict:
    """Sweep ``thresholds`` (default :func:`candidate_thresholds`) for each decoder on
    ``scenarios``; returns the ``calibration.json`` dict:
    ``{"objective", "thresholds": {decoder: best}, "sweep": {decoder: [row per threshold]}}``.
    A model without a team head gets empty tables."""
    if getattr(model, "team_head", None) is None:
        return {"objective": OBJECTIVE, "thresholds": {}, "sweep": {}}
    thresholds = candidate_thresholds(model) if thresholds is None else tuple(thresholds)
    loader = WindowLoader(list(scenarios), normalization, window=window, batch_size=batch_size,
                          observe=observe, shuffle=False)
    was_training = model.training
    model.eval()
    counts = {(d, t): _Counts() for d in decoders for t in thresholds}
    for batch, out in carried_windows(model, loader, device):
        observed = batch.observed & batch.valid_time[..., None]
        prob = torch.sigmoid(out.team_logits)
        for decoder in decoders:
            cuts = (average_linkage_cuts(prob, observed, thresholds) if decoder == "average-linkage"
                    else [PARTITIONERS[decoder](prob, observed, t) for t in thresholds])
            for t, team_pred in zip(thresholds, cuts):
                intent_pred, _ = model.hard_team_intents(out.embeddings, team_pred, observed)
                counts[(decoder, t)].add(team_pred, batch.team, intent_pred, batch.intent, observed)
    model.train(was_training)
    sweep = {d: [counts[(d, t)].row(t) for t in thresholds] for d in decoders}
    best = {d: max(rows, key=_key)["threshold"] for d, rows in sweep.items()}
    return {"objective": OBJECTIVE, "split": "val", "observe": observe, "thresholds": best, "sweep": sweep}
