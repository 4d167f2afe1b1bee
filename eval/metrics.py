"""Team-assignment (TA) and intent-prediction (IP) metrics, pooled over scenarios.

Every function works on :class:`ScenarioResult`, the true labels of one scenario side by side
with a model's predictions, both over the scenario's (T, N) grid. Nothing here knows about runs,
models or files: :mod:`mrtgn.eval.evaluate` builds the results, this module scores them.

Pooling (the paper's "dataset-level metrics ... aggregating predictions from all eligible temporal
graph states"): counts are summed over every sample of every scenario first and ratios are taken
once at the end, so a long scenario weighs more than a short one and a sample with many agents
more than one with few. Nothing is averaged per sample or per scenario, except the two
per-sample partition scores (exact partition match and ARI), which are means over eligible
samples because they have no pair-level form.

Which agents count:
- TA: agents observed at t with a known team (``team >= 0``). A sample is *eligible* when at
  least two such agents are present; its pairs are all unordered pairs {i, j}, i < j, of them.
- IP: agents observed at t with a known intent (``intent >= 0``), every sample (a lone agent is
  still scored for its intent).

Phase-wise scores pool by the phase label at that sample: "1", "2", "3" and "NM" (phase 0; NM
aircraft are their own one-agent teams). The overall figure includes NM agents. For TA a pair
belongs to phase p when *both* agents are in phase p (``ta_accuracy``; teams share a phase, so
these are the within-phase pairs) and, as a looser variant, when *either* agent is in phase p
(``ta_accuracy_any``, which adds the cross-phase pairs to both phases).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Iterable, Sequence

import numpy as np

from mrtgn.labels import INTENT_NAMES, PHASE_NONE, PHASES

PHASE_KEYS: dict[str, int] = {**{str(p): p for p in PHASES}, "NM": PHASE_NONE}
"""Phase-wise report keys -> phase label in the graph files."""


@dataclass(frozen=True)
class ScenarioResult:
    """True labels and predictions of one scenario over its (T, N) grid.

    ``observed`` is the evaluation mask (active AND visible under the observation protocol).
    Labels are -1 where unknown or inactive; predictions are -1 where not observed.
    ``team_pred`` is None for a model without a team head, ``role_probs`` None for a model
    without role prototypes.
    """

    scenario_id: str
    time: np.ndarray  # (T,) s
    agent_ids: np.ndarray  # (N,)
    observed: np.ndarray  # (T, N) bool
    team: np.ndarray  # (T, N) int, true team id
    intent: np.ndarray  # (T, N) int, true intent index into INTENT_NAMES
    phase: np.ndarray  # (T, N) int, 1..3, 0 = NM, -1 unknown
    role: np.ndarray  # (T, N) int, index into ROLE_NAMES, -1 unknown
    intent_pred: np.ndarray  # (T, N) int
    team_pred: np.ndarray | None = None  # (T, N) int partition labels
    intent_prob: np.ndarray | None = None  # (T, N, 5)
    role_probs: np.ndarray | None = None  # (T, N, K)

    @property
    def ta_mask(self) -> np.ndarray:
        """(T, N): agents scored for team assignment."""
        return self.observed & (self.team >= 0)

    @property
    def ip_mask(self) -> np.ndarray:
        """(T, N): agents scored for intent."""
        return self.observed & (self.intent >= 0)


def ratio(num: float, den: float) -> float | None:
    """num / den as a float, None (JSON null) when the denominator is zero."""
    return float(num) / float(den) if den else None


# --- team assignment -------------------------------------------------------------------------


@dataclass(frozen=True)
class PairCounts:
    """Per-sample counts of unordered agent pairs, "positive" meaning *same team*.

    Arrays of shape (T,): ``tp`` same in truth and prediction, ``fp`` predicted same but truly
    apart, ``fn`` truly same but predicted apart, ``tn`` apart in both.
    """

    tp: np.ndarray
    fp: np.ndarray
    fn: np.ndarray
    tn: np.ndarray

    @property
    def pairs(self) -> np.ndarray:
        return self.tp + self.fp + self.fn + self.tn


def pair_counts(
    team: np.ndarray, team_pred: np.ndarray, mask: np.ndarray, pair_mask: np.ndarray | None = None
) -> PairCounts:
    """Same-team pair confusion per sample over unordered pairs i < j with both agents in ``mask``.

    ``team``, ``team_pred``, ``mask``: (T, N); ``pair_mask`` (T, N, N) optionally restricts the
    pairs further (phase-wise scores). Partition labels are compared for equality only, so the
    predicted team ids need not match the true ones.
    """
    n = team.shape[1]
    upper = np.triu(np.ones((n, n), dtype=bool), k=1)  # (N, N): each unordered pair once
    valid = mask[:, :, None] & mask[:, None, :] & upper  # (T, N, N)
    if pair_mask is not None:
        valid &= pair_mask
    same_true = team[:, :, None] == team[:, None, :]  # (T, N, N)
    same_pred = team_pred[:, :, None] == team_pred[:, None, :]

    def count(m: np.ndarray) -> np.ndarray:
        return (valid & m).sum(axis=(1, 2)).astype(np.int64)  # (T,)

    return PairCounts(
        tp=count(same_true & same_pred),
        fp=count(~same_true & same_pred),
        fn=count(same_true & ~same_pred),
        tn=count(~same_true & ~same_pred),
    )


def adjusted_rand_from_pairs(c: PairCounts) -> np.ndarray:
    """Adjusted Rand index per sample from pair counts, equal to sklearn's ``adjusted_rand_score``.

    ARI = 2 (tp tn - fn fp) / ((tp + fn)(fn + tn) + (tp + fp)(fp + tn)), and 1.0 when the two
    partitions agree on every pair (fn = fp = 0; sklearn's convention, which also makes "all
    singletons predicted as all singletons" score 1). sklearn counts ordered pairs, which
    doubles every count and leaves the ratio unchanged.
    """
    tp, fp, fn, tn = (x.astype(np.float64) for x in (c.tp, c.fp, c.fn, c.tn))
    den = (tp + fn) * (fn + tn) + (tp + fp) * (fp + tn)
    agree = (fn == 0) & (fp == 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        ari = np.where(agree, 1.0, 2.0 * (tp * tn - fn * fp) / np.where(den == 0, 1.0, den))
    return ari


@dataclass
class TeamScores:
    """Pooled TA scores; see :func:`team_assignment`."""

    tp: int = 0
    fp: int = 0
    fn: int = 0
    tn: int = 0
    samples: int = 0
    exact: int = 0
    ari_sum: float = 0.0

    def add(self, c: PairCounts, eligible: np.ndarray | None) -> None:
        self.tp += int(c.tp.sum())
        self.fp += int(c.fp.sum())
        self.fn += int(c.fn.sum())
        self.tn += int(c.tn.sum())
        if eligible is not None:
            self.samples += int(eligible.sum())
            self.exact += int(((c.fp == 0) & (c.fn == 0) & eligible).sum())
            self.ari_sum += float(adjusted_rand_from_pairs(c)[eligible].sum())

    @property
    def pairs(self) -> int:
        return self.tp + self.fp + self.fn + self.tn

    def to_dict(self, partition: bool = True) -> dict:
        precision = ratio(self.tp, self.tp + self.fp)
        recall = ratio(self.tp, self.tp + self.fn)
        f1 = ratio(2 * self.tp, 2 * self.tp + self.fp + self.fn)
        out = {
            "accuracy": ratio(self.tp + self.tn, self.pairs),
            "precision": precision,
            "recall": recall,
            "f1": f1,
            "pairs": self.pairs,
            "same_team_pairs": self.tp + self.fn,
        }
        if partition:
            out.update(
                exact_match=ratio(self.exact, self.samples),
                ari=ratio(self.ari_sum, self.samples),
                samples=self.samples,
            )
        return out


def team_assignment(results: Iterable[ScenarioResult]) -> dict | None:
    """Pooled TA scores over every eligible sample of every scenario; None without a team head.

    - ``accuracy`` (the headline TA accuracy): (tp + tn) / pairs, same-team agreement over all
      unordered pairs of scored agents of all eligible samples, pairs pooled across samples and
      scenarios (not averaged per sample).
    - ``precision``, ``recall``, ``f1`` of the "same team" relation over the same pooled pairs
      (None when undefined, e.g. precision when no pair is predicted together).
    - ``exact_match``: fraction of eligible samples whose predicted partition equals the true one
      up to relabelling (fp = fn = 0).
    - ``ari``: mean over eligible samples of the adjusted Rand index of that sample's partition.
      At 2-4 agents ARI is erratic (one team of 4 predicted as 2 + 2 gives ARI 0 with 2 of 6
      pairs right), so pairwise accuracy / F1 are the headline figures.
    """
    scores = TeamScores()
    for r in results:
        if r.team_pred is None:
            return None
        mask = r.ta_mask
        c = pair_counts(r.team, r.team_pred, mask)
        scores.add(c, eligible=mask.sum(axis=1) >= 2)
    return scores.to_dict()


def phase_pair_masks(phase: np.ndarray, label: int) -> tuple[np.ndarray, np.ndarray]:
    """(T, N, N) masks of pairs whose both agents / either agent are in phase ``label``."""
    inp = phase == label  # (T, N)
    return inp[:, :, None] & inp[:, None, :], inp[:, :, None] | inp[:, None, :]


def team_assignment_by_phase(results: Sequence[ScenarioResult]) -> dict[str, dict] | None:
    """Pairwise TA per phase key: ``accuracy`` over both-in-phase pairs, ``accuracy_any`` over
    pairs with at least one agent in the phase (see the module docstring)."""
    if any(r.team_pred is None for r in results):
        return None
    both = {key: TeamScores() for key in PHASE_KEYS}
    either = {key: TeamScores() for key in PHASE_KEYS}
    for r in results:
        mask = r.ta_mask
        for key, label in PHASE_KEYS.items():
            m_both, m_any = phase_pair_masks(r.phase, label)
            both[key].add(pair_counts(r.team, r.team_pred, mask, m_both), eligible=None)
            either[key].add(pair_counts(r.team, r.team_pred, mask, m_any), eligible=None)
    out = {}
    for key in PHASE_KEYS:
        d = both[key].to_dict(partition=False)
        d["accuracy_any"] = either[key].to_dict(partition=False)["accuracy"]
        d["pairs_any"] = either[key].pairs
        out[key] = d
    return out


# --- intent prediction -----------------------------------------------------------------------


def confusion_matrix(true: np.ndarray, pred: np.ndarray, n_classes: int = len(INTENT_NAMES)) -> np.ndarray:
    """(n, n) counts, rows = true class, columns = predicted class (classes 0..n-1).

    Predictions outside 0..n-1 (an agent left undecided, -1) count in no column, so they lower
    accuracy (they are never correct) but not the matrix of decided predictions; true labels
    must be valid.
    """
    true = np.asarray(true, dtype=np.int64).ravel()
    pred = np.asarray(pred, dtype=np.int64).ravel()
    ok = (pred >= 0) & (pred < n_classes)
    return np.bincount(true[ok] * n_classes + pred[ok], minlength=n_classes * n_classes).reshape(
        n_classes, n_classes
    )


def f1_per_class(confusion: np.ndarray) -> list[float | None]:
    """F1 of each class from a confusion matrix: 2 tp / (2 tp + fp + fn); None for a class that
    is neither present nor predicted (undefined)."""
    tp = np.diag(confusion)
    fp = confusion.sum(axis=0) - tp
    fn = confusion.sum(axis=1) - tp
    return [ratio(2 * a, 2 * a + b + c) for a, b, c in zip(tp, fp, fn)]


def macro_f1(confusion: np.ndarray) -> float | None:
    """Unweighted mean of the per-class F1 over the classes that occur (as truth or prediction).

    Equal to ``sklearn.metrics.f1_score(average="macro")`` without a ``labels`` argument: a class
    absent from both truth and predictions (e.g. no Recon mission in a small test split) is left
    out rather than counted as F1 = 0.
    """
    f1 = [f for f in f1_per_class(confusion) if f is not None]
    return float(np.mean(f1)) if f1 else None


@dataclass
class IntentScores:
    """Pooled IP counts: confusion of decided predictions plus the number scored."""

    confusion: np.ndarray
    scored: int = 0
    correct: int = 0

    @classmethod
    def empty(cls) -> "IntentScores":
        return cls(confusion=np.zeros((len(INTENT_NAMES), len(INTENT_NAMES)), dtype=np.int64))

    def add(self, true: np.ndarray, pred: np.ndarray) -> None:
        self.confusion += confusion_matrix(true, pred)
        self.scored += int(true.size)
        self.correct += int((true == pred).sum())

    def to_dict(self) -> dict:
        return {
            "accuracy": ratio(self.correct, self.scored),
            "macro_f1": macro_f1(self.confusion),
            "f1": dict(zip(INTENT_NAMES, f1_per_class(self.confusion))),
            "scored": self.scored,
            "confusion": self.confusion.tolist(),
        }


def intent_prediction(
    results: Iterable[ScenarioResult], select: Callable[[ScenarioResult], np.ndarray] | None = None
) -> dict:
    """Pooled IP scores over every scored agent-sample: the predicted intent (that of the agent's
    predicted team) against the agent's true intent.

    ``accuracy`` (headline) = correct / scored; ``macro_f1`` see :func:`macro_f1`; ``confusion``
    5 x 5, rows true, columns predicted, in the order of ``labels.INTENT_NAMES``. ``select``
    optionally narrows the (T, N) mask (phase-wise scores).
    """
    scores = IntentScores.empty()
    for r in results:
        mask = r.ip_mask if select is None else r.ip_mask & select(r)
        scores.add(r.intent[mask], r.intent_pred[mask])
    return scores.to_dict()


def intent_prediction_by_phase(results: Sequence[ScenarioResult]) -> dict[str, dict]:
    """:func:`intent_prediction` pooled per phase key ("1", "2", "3", "NM")."""
    return {
        key: intent_prediction(results, select=lambda r, p=label: r.phase == p)
        for key, label in PHASE_KEYS.items()
    }


def by_phase(results: Sequence[ScenarioResult]) -> dict[str, dict]:
    """The phase table: per phase key ``ta_accuracy`` (both-in-phase pairs; None without a team
    head), ``ta_accuracy_any``, ``ip_accuracy``, ``ip_macro_f1`` and the counts behind them."""
    ta = team_assignment_by_phase(results)
    ip = intent_prediction_by_phase(results)
    out = {}
    for key in PHASE_KEYS:
        t = ta[key] if ta is not None else None
        out[key] = {
            "ta_accuracy": None if t is None else t["accuracy"],
            "ta_accuracy_any": None if t is None else t["accuracy_any"],
            "ta_pairs": None if t is None else t["pairs"],
            "ip_accuracy": ip[key]["accuracy"],
            "ip_macro_f1": ip[key]["macro_f1"],
            "ip_scored": ip[key]["scored"],
        }
    return out
