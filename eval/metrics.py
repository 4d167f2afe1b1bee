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

Honest companions of the headline figures (TA has a high floor: cross-team pairs dominate, so
"every agent alone" already scores ~89 % on the default test split; NM aircraft are ~35 % of the
agent-samples and trivially their own teams):

- same-team pair precision / recall / F1 beside TA, pooled like TA (counts summed, ratio at the
  end), overall and per phase; ARI of each sample's partition (mean over eligible samples);
- mission-only IP (:func:`mission_only`): IP over agent-samples whose true intent is not NM. The
  phase-wise IP of phases 1-3 is mission-only by construction (NM aircraft have phase 0);
- unambiguous IP (:func:`unambiguous`): IP without the phase-1 agent-samples whose true intent
  is SSS or EPS, which the simulator makes indistinguishable by design (identical formations and
  ingress; ~11 % of the default test split, a coin flip on them): the figure that separates two
  models whose full-history IP differs by a point or two;
- :func:`reference_scores`: the scores of two label-only predictors, "every agent alone" (the TA
  floor) and "always the majority intent" (the IP floor), on the same agent-samples.

scikit-learn computes what it has a function for: the intent confusion matrix
(``confusion_matrix(labels=...)``) and the per-class / macro F1 (``f1_score``). Pair counting and
the ARI stay vectorised over all samples of a scenario at once (sklearn's ``pair_confusion_matrix``
and ``adjusted_rand_score`` take one partition per call, 1-5 ms each, and an evaluation has
thousands of samples); the tests check both against sklearn sample by sample.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Iterable, Sequence

import dataclasses

import numpy as np
from sklearn.metrics import confusion_matrix as sk_confusion_matrix
from sklearn.metrics import f1_score

from mrtgn.labels import INTENT_INDEX, INTENT_NAMES, MISSION_INTENTS, PHASE_NONE, PHASES

PHASE_KEYS: dict[str, int] = {**{str(p): p for p in PHASES}, "NM": PHASE_NONE}
"""Phase-wise report keys -> phase label in the graph files."""

NM_INDEX = INTENT_INDEX["NM"]
MISSION_INDICES: tuple[int, ...] = tuple(INTENT_INDEX[name] for name in MISSION_INTENTS)
AMBIGUOUS_PHASE1_INDICES: tuple[int, ...] = (INTENT_INDEX["SSS"], INTENT_INDEX["EPS"])
"""Intents that phase 1 does not tell apart (the same formation and ingress by design)."""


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
    """Adjusted Rand index per sample from pair counts: sklearn's ``adjusted_rand_score``,
    vectorised over samples (the tests check equality on hand-made and random partitions).

    sklearn computes the ARI from the pair confusion matrix (``pair_confusion_matrix``, ordered
    pairs: every count doubled, ratio unchanged) as 2 (tp tn - fn fp) / ((tp + fn)(fn + tn) +
    (tp + fp)(fp + tn)), and returns 1.0 when the two partitions agree on every pair (fn = fp = 0,
    which also covers "all singletons predicted as all singletons" and one team on both sides).
    This is that formula on :func:`pair_counts`, for every sample of a scenario at once.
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
      (None when undefined, e.g. precision when no pair is predicted together): equal to
      sklearn's ``precision_score`` / ``recall_score`` / ``f1_score`` on the binary "same team"
      labels of every pair, truth against prediction. ``same_team_pairs`` = tp + fn.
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


def per_scenario(results: Iterable[ScenarioResult]) -> list[dict]:
    """The counts behind the pooled TA / IP of each scenario (what a per-scenario bootstrap
    resamples): ``ip_correct`` / ``ip_total`` scored agent-samples, ``ta_correct`` (tp + tn) /
    ``ta_total`` pairs and the same-team ``pair_tp`` / ``pair_fp`` / ``pair_fn``, over the masks
    and pairs of :func:`intent_prediction` and :func:`team_assignment` (their sums over the
    scenarios are the pooled counts); the TA counts are None without a team head. ``by_phase``:
    per phase key ("1", "2", "3", "NM") the ``ip_correct`` / ``ip_total`` of the phase-wise IP."""
    out = []
    for r in results:
        mask = r.ip_mask
        hit = r.intent == r.intent_pred
        row: dict = {"scenario_id": r.scenario_id, "ip_correct": int(hit[mask].sum()), "ip_total": int(mask.sum())}
        if r.team_pred is None:
            row.update(ta_correct=None, ta_total=None, pair_tp=None, pair_fp=None, pair_fn=None)
        else:
            c = pair_counts(r.team, r.team_pred, r.ta_mask)
            tp, fp, fn, tn = (int(x.sum()) for x in (c.tp, c.fp, c.fn, c.tn))
            row.update(ta_correct=tp + tn, ta_total=tp + fp + fn + tn, pair_tp=tp, pair_fp=fp, pair_fn=fn)
        phases = {key: mask & (r.phase == label) for key, label in PHASE_KEYS.items()}
        row["by_phase"] = {key: {"ip_correct": int(hit[m].sum()), "ip_total": int(m.sum())} for key, m in phases.items()}
        out.append(row)
    return out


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
    """(n, n) counts, rows = true class, columns = predicted class (classes 0..n-1): sklearn's
    ``confusion_matrix(labels=range(n))``.

    Predictions outside 0..n-1 (an agent left undecided, -1) count in no column (sklearn drops a
    sample whose label is not in ``labels``), so they lower accuracy (they are never correct)
    but do not enter the matrix of decided predictions; true labels must be valid.
    """
    true = np.asarray(true, dtype=np.int64).ravel()
    pred = np.asarray(pred, dtype=np.int64).ravel()
    if true.size == 0:
        return np.zeros((n_classes, n_classes), dtype=np.int64)
    return sk_confusion_matrix(true, pred, labels=np.arange(n_classes)).astype(np.int64)


def f1_per_class(true: np.ndarray, pred: np.ndarray, n_classes: int = len(INTENT_NAMES)) -> list[float | None]:
    """F1 of each class 0..n-1, sklearn's ``f1_score(labels=range(n), average=None)``
    (= 2 tp / (2 tp + fp + fn); an undecided prediction, -1, is a false negative of its true
    class); None for a class that is neither present nor predicted (undefined)."""
    true = np.asarray(true, dtype=np.int64).ravel()
    pred = np.asarray(pred, dtype=np.int64).ravel()
    if true.size == 0:
        return [None] * n_classes
    f1 = f1_score(true, pred, labels=np.arange(n_classes), average=None, zero_division=np.nan)
    return [None if np.isnan(v) else float(v) for v in f1]


def macro_f1(per_class: Sequence[float | None], classes: Sequence[int] | None = None) -> float | None:
    """Unweighted mean of the per-class F1 over the classes that occur (as truth or decided
    prediction), optionally only among ``classes``.

    Equal to ``sklearn.metrics.f1_score(average="macro", labels=<the classes that occur>)``:
    a class absent from both truth and predictions (e.g. no Recon mission in a small test split)
    is left out rather than counted as F1 = 0.
    """
    keep = range(len(per_class)) if classes is None else classes
    f1 = [per_class[c] for c in keep if per_class[c] is not None]
    return float(np.mean(f1)) if f1 else None


@dataclass
class IntentScores:
    """Pooled IP: every scored agent-sample's true and predicted intent, scored at the end."""

    true: list[np.ndarray] = dataclasses.field(default_factory=list)
    pred: list[np.ndarray] = dataclasses.field(default_factory=list)

    @classmethod
    def empty(cls) -> "IntentScores":
        return cls()

    def add(self, true: np.ndarray, pred: np.ndarray) -> None:
        self.true.append(np.asarray(true, dtype=np.int64).ravel())
        self.pred.append(np.asarray(pred, dtype=np.int64).ravel())

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        empty = np.zeros(0, dtype=np.int64)
        return (np.concatenate(self.true) if self.true else empty, np.concatenate(self.pred) if self.pred else empty)

    @property
    def scored(self) -> int:
        return int(sum(t.size for t in self.true))

    @property
    def correct(self) -> int:
        return int(sum((t == p).sum() for t, p in zip(self.true, self.pred)))

    def to_dict(self, classes: Sequence[int] | None = None) -> dict:
        """``classes``: the classes ``macro_f1`` averages over (default every class)."""
        true, pred = self.arrays()
        per_class = f1_per_class(true, pred)
        return {
            "accuracy": ratio(self.correct, self.scored),
            "macro_f1": macro_f1(per_class, classes),
            "f1": dict(zip(INTENT_NAMES, per_class)),
            "scored": self.scored,
            "confusion": confusion_matrix(true, pred).tolist(),
        }


def intent_prediction(
    results: Iterable[ScenarioResult], select: Callable[[ScenarioResult], np.ndarray] | None = None,
    classes: Sequence[int] | None = None,
) -> dict:
    """Pooled IP scores over every scored agent-sample: the predicted intent (that of the agent's
    predicted team) against the agent's true intent.

    ``accuracy`` (headline) = correct / scored; ``macro_f1`` see :func:`macro_f1` (over
    ``classes``, default all); ``f1`` per class; ``confusion`` 5 x 5, rows true, columns
    predicted, in the order of ``labels.INTENT_NAMES``. ``select`` optionally narrows the (T, N)
    mask (phase-wise and mission-only scores).
    """
    scores = IntentScores.empty()
    for r in results:
        mask = r.ip_mask if select is None else r.ip_mask & select(r)
        scores.add(r.intent[mask], r.intent_pred[mask])
    return scores.to_dict(classes)


def is_mission(r: ScenarioResult) -> np.ndarray:
    """(T, N): agents whose true intent is a mission (not NM)."""
    return (r.intent >= 0) & (r.intent != NM_INDEX)


def mission_only(results: Sequence[ScenarioResult]) -> dict:
    """:func:`intent_prediction` over agent-samples whose true intent is not NM (a mission
    agent predicted NM counts as wrong); ``macro_f1`` averages the four mission intents only."""
    return intent_prediction(results, select=is_mission, classes=MISSION_INDICES)


def is_unambiguous(r: ScenarioResult) -> np.ndarray:
    """(T, N): every agent-sample but the phase-1 ones whose true intent is SSS or EPS."""
    return ~((r.phase == 1) & np.isin(r.intent, AMBIGUOUS_PHASE1_INDICES))


def unambiguous(results: Sequence[ScenarioResult]) -> dict:
    """:func:`intent_prediction` without the phase-1 SSS / EPS agent-samples (see the module
    docstring)."""
    return intent_prediction(results, select=is_unambiguous)


def intent_prediction_by_phase(results: Sequence[ScenarioResult]) -> dict[str, dict]:
    """:func:`intent_prediction` pooled per phase key ("1", "2", "3", "NM")."""
    return {
        key: intent_prediction(results, select=lambda r, p=label: r.phase == p)
        for key, label in PHASE_KEYS.items()
    }


def by_phase(results: Sequence[ScenarioResult]) -> dict[str, dict]:
    """The phase table: per phase key ``ta_accuracy`` (both-in-phase pairs; None without a team
    head), ``ta_accuracy_any``, the same-team pair ``ta_pair_precision`` / ``ta_pair_recall`` /
    ``ta_pair_f1`` over the both-in-phase pairs, ``ip_accuracy``, ``ip_macro_f1`` and the counts
    behind them (``ta_pairs``, ``ta_same_team_pairs``, ``ip_scored``). Phases 1-3 hold mission
    aircraft only, so their IP is mission-only IP; "NM" pairs are never on one team (pair recall
    and F1 undefined there)."""
    ta = team_assignment_by_phase(results)
    ip = intent_prediction_by_phase(results)
    out = {}
    for key in PHASE_KEYS:
        t = ta[key] if ta is not None else None
        out[key] = {
            "ta_accuracy": None if t is None else t["accuracy"],
            "ta_accuracy_any": None if t is None else t["accuracy_any"],
            "ta_pairs": None if t is None else t["pairs"],
            "ta_pair_precision": None if t is None else t["precision"],
            "ta_pair_recall": None if t is None else t["recall"],
            "ta_pair_f1": None if t is None else t["f1"],
            "ta_same_team_pairs": None if t is None else t["same_team_pairs"],
            "ip_accuracy": ip[key]["accuracy"],
            "ip_macro_f1": ip[key]["macro_f1"],
            "ip_scored": ip[key]["scored"],
        }
    return out


# --- reference predictors (labels only, no model) ----------------------------------------------


def every_agent_alone(r: ScenarioResult) -> ScenarioResult:
    """``r`` with every observed agent predicted as its own team (the TA floor)."""
    alone = np.broadcast_to(np.arange(r.team.shape[1], dtype=np.int64), r.team.shape)
    return dataclasses.replace(r, team_pred=np.where(r.observed, alone, -1))


def intent_counts(intents: Iterable[np.ndarray]) -> np.ndarray:
    """(5,) agent-sample count of each intent over label arrays (entries < 0 are skipped)."""
    counts = np.zeros(len(INTENT_NAMES), dtype=np.int64)
    for a in intents:
        a = np.asarray(a, dtype=np.int64).ravel()
        counts += np.bincount(a[a >= 0], minlength=len(INTENT_NAMES))[: len(INTENT_NAMES)]
    return counts


def majority(counts: np.ndarray, classes: Sequence[int] | None = None) -> int | None:
    """The most frequent class (among ``classes``; ties -> the lowest index); None if no count."""
    keep = list(range(len(counts))) if classes is None else list(classes)
    best = max(keep, key=lambda c: (counts[c], -c))
    return int(best) if counts[best] > 0 else None


def _constant_intent(results: Sequence[ScenarioResult], intent: int | None) -> dict:
    """IP of always predicting ``intent``: overall, mission-only and per phase (accuracies)."""

    def acc(select: Callable[[ScenarioResult], np.ndarray] | None) -> float | None:
        scored = correct = 0
        for r in results:
            mask = r.ip_mask if select is None else r.ip_mask & select(r)
            scored += int(mask.sum())
            correct += 0 if intent is None else int((r.intent[mask] == intent).sum())
        return ratio(correct, scored)

    return {
        "intent": None if intent is None else INTENT_NAMES[intent],
        "ip_accuracy": acc(None),
        "ip_mission_accuracy": acc(is_mission),
        "ip_unambiguous_accuracy": acc(is_unambiguous),
        "by_phase": {key: {"ip_accuracy": acc(lambda r, p=label: r.phase == p)} for key, label in PHASE_KEYS.items()},
    }


def reference_scores(results: Sequence[ScenarioResult], counts: np.ndarray | None = None,
                     source: str = "evaluated split") -> dict:
    """Scores of label-only reference predictors on the agent-samples of ``results`` (the
    results' own predictions are ignored; only labels and the ``observed`` mask are read):

    - ``every_agent_alone``: every agent its own team, the TA floor. Pooled ``ta_accuracy``
      (= the fraction of cross-team pairs), ``ta_pair_precision`` (None: no pair is predicted
      together), ``ta_pair_recall`` and ``ta_pair_f1`` (0 when any same-team pair exists),
      ``ta_ari`` (mean per-sample ARI: 0 for a sample with a team of two or more, 1 for a
      sample of singletons only), ``ta_exact_match`` and ``by_phase`` {key: ``ta_accuracy``,
      ``ta_pair_f1``}.
    - ``majority_class``: always the most frequent intent in ``counts`` (the IP floor);
      ``majority_mission_class``: always the most frequent mission intent (the floor of
      mission-only IP, where the majority class NM scores 0). Each gives ``intent`` (its name),
      ``source`` (where ``counts`` come from), ``ip_accuracy``, ``ip_mission_accuracy``,
      ``ip_unambiguous_accuracy`` and ``by_phase`` {key: ``ip_accuracy``}.

    ``counts`` (5,) are the intent counts the majority is taken from (e.g. the training split's,
    :func:`intent_counts`); None takes them from ``results`` themselves (the evaluated split),
    and ``source`` should say which.
    """
    if counts is None:
        counts = intent_counts(r.intent[r.ip_mask] for r in results)
    alone = [every_agent_alone(r) for r in results]
    ta = team_assignment(alone)
    ta_phase = team_assignment_by_phase(alone)
    out: dict = {
        "every_agent_alone": {
            "ta_accuracy": ta["accuracy"],
            "ta_pair_precision": ta["precision"],
            "ta_pair_recall": ta["recall"],
            "ta_pair_f1": ta["f1"],
            "ta_ari": ta["ari"],
            "ta_exact_match": ta["exact_match"],
            "by_phase": {key: {"ta_accuracy": v["accuracy"], "ta_pair_f1": v["f1"]} for key, v in ta_phase.items()},
        },
    }
    for name, classes in (("majority_class", None), ("majority_mission_class", MISSION_INDICES)):
        out[name] = {**_constant_intent(results, majority(counts, classes)), "source": source}
    out["intent_counts"] = dict(zip(INTENT_NAMES, (int(c) for c in counts)))
    return out


def majority_keys(reference: dict) -> list[str]:
    """The majority references worth a row: ``majority_class``, plus ``majority_mission_class``
    when the overall majority is not already a mission intent (else the two rows are equal)."""
    keys = ["majority_class"]
    mission = reference.get("majority_mission_class")
    if mission is not None and mission.get("intent") != (reference.get("majority_class") or {}).get("intent"):
        keys.append("majority_mission_class")
    return keys
