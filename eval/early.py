"""Early-prediction metrics per agent: ECS, TTSS@k, cumulative counts, earliness.

Each agent's *series* is the sequence of samples at which it is scored for intent (observed,
intent known), in time order; sample index 0 is the agent's first observed sample, so an agent
entering late (or, under ``from-phase-2``, first seen in phase 2) is counted from when it is
first seen, never from the scenario start. Gaps (an agent unseen for a while) are skipped: the
index counts observed samples.

- ECS (Early Correct Sample): index of the first correct intent prediction; ECS = 0 means
  correct at first sight.
- TTSS@k (Time To Stable Sample): index of the first sample that starts k consecutive correct
  predictions (indices i .. i+k-1 all correct); TTSS@k >= ECS.
- ``within_k``: number of agents whose value is < k, i.e. reached within the first k samples
  (indices 0 .. k-1): "8 agents within 5 samples" counts ECS in {0, 1, 2, 3, 4}.
- ``median``: median value over the agents that get there; ``never``: agents that never get
  there (kept in ``agents``, never dropped); ``agents``: all agents with a non-empty series.
- earliness (aeon's definition): mean over agents of decision point / series length, where the
  decision point is the number of samples seen when the criterion is met (ECS + 1, or
  TTSS@k + k, the sample at which the k-run is complete), and an agent that never meets it
  counts as 1. The harmonic mean with accuracy is HM = 2 acc (1 - E) / (acc + 1 - E); for
  ECS / TTSS@k, ``acc`` is the pooled IP accuracy passed in.
- ``decision``: an aeon-style early classifier on top of the model, which never looks at the
  truth: it commits to an intent at the first sample where the last k predictions agree (or at
  the last sample if they never do, earliness 1); its own accuracy, earliness and HM.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np

from mrtgn.eval.metrics import ScenarioResult, ratio
from mrtgn.labels import INTENT_NAMES

THRESHOLDS: tuple[int, ...] = (5, 10, 15, 20)
DEFAULT_K = 3
"""The k of TTSS@k that ``mrtgn evaluate`` reports (and ``plot-predictions`` marks)."""


@dataclass(frozen=True)
class AgentSeries:
    """One agent's scored samples, in order: sample indices into the scenario, truth, predictions."""

    scenario_id: str
    agent_id: int
    t: np.ndarray  # (L,) sample indices into the scenario
    intent: np.ndarray  # (L,) true intent
    intent_pred: np.ndarray  # (L,) predicted intent

    @property
    def length(self) -> int:
        return int(self.t.size)

    @property
    def correct(self) -> np.ndarray:
        return self.intent_pred == self.intent


def agent_series(results: Iterable[ScenarioResult]) -> list[AgentSeries]:
    """Every agent with at least one scored sample, scenarios in order, agents in column order."""
    out = []
    for r in results:
        mask = r.ip_mask
        for n in range(mask.shape[1]):
            t = np.flatnonzero(mask[:, n])
            if t.size:
                out.append(
                    AgentSeries(r.scenario_id, int(r.agent_ids[n]), t, r.intent[t, n], r.intent_pred[t, n])
                )
    return out


def first_run(flags: np.ndarray, k: int) -> int | None:
    """Index of the first position that starts k consecutive True values, None if there is none.

    k = 1 gives ECS (the first True), k = 3 TTSS@3.
    """
    if k < 1:
        raise ValueError(f"k must be >= 1, got {k}")
    flags = np.asarray(flags, dtype=bool)
    if flags.size < k:
        return None
    run = np.convolve(flags.astype(np.int64), np.ones(k, dtype=np.int64), mode="valid") == k  # (L-k+1,)
    hits = np.flatnonzero(run)
    return int(hits[0]) if hits.size else None


def ecs(correct: np.ndarray) -> int | None:
    """Early Correct Sample: index of the first correct prediction (0 = correct at first sight)."""
    return first_run(correct, 1)


def ttss(correct: np.ndarray, k: int = 3) -> int | None:
    """Time To Stable Sample @k: first index starting k consecutive correct predictions."""
    return first_run(correct, k)


def earliness(points: Sequence[int | None], lengths: Sequence[int]) -> float | None:
    """Mean of decision point / series length; a missing decision point (never) counts as 1.

    ``points`` are numbers of samples seen at the decision (1 .. L).
    """
    if not lengths:
        return None
    fractions = [1.0 if p is None else min(p / n, 1.0) for p, n in zip(points, lengths)]
    return float(np.mean(fractions))


def harmonic_mean(accuracy: float | None, earliness_value: float | None) -> float | None:
    """aeon's trade-off score HM = 2 acc (1 - E) / (acc + 1 - E); 0 when both terms are 0."""
    if accuracy is None or earliness_value is None:
        return None
    den = accuracy + 1.0 - earliness_value
    return 2.0 * accuracy * (1.0 - earliness_value) / den if den > 0 else 0.0


def cumulative_counts(values: Sequence[int | None], thresholds: Sequence[int] = THRESHOLDS) -> dict:
    """``within_<k>`` = #values < k for each threshold, the median of the reached values, the
    number that never get there (None) and the number of agents."""
    reached = np.array([v for v in values if v is not None], dtype=np.float64)
    out: dict = {f"within_{k}": int((reached < k).sum()) for k in thresholds}
    out["median"] = float(np.median(reached)) if reached.size else None
    out["mean"] = float(reached.mean()) if reached.size else None
    out["never"] = int(len(values) - reached.size)
    out["agents"] = int(len(values))
    return out


def stable_decision(pred: np.ndarray, k: int) -> tuple[int, int | None]:
    """Truth-free early decision: (samples seen, decided intent) at the first sample where the
    last k predictions are equal and valid; (L, None) when that never happens."""
    pred = np.asarray(pred, dtype=np.int64)
    if pred.size == 0:
        return 0, None
    start = np.r_[True, pred[1:] != pred[:-1]]  # (L,) a run of one value begins here
    run_start = np.maximum.accumulate(np.where(start, np.arange(pred.size), 0))
    run_len = np.arange(pred.size) - run_start + 1  # (L,) length of the run ending at i
    hits = np.flatnonzero((run_len >= k) & (pred >= 0))
    if hits.size:
        i = int(hits[0])
        return i + 1, int(pred[i])
    return int(pred.size), None


def early_metrics(
    results: Sequence[ScenarioResult],
    k: int = 3,
    thresholds: Sequence[int] = THRESHOLDS,
    accuracy: float | None = None,
) -> dict:
    """ECS and TTSS@k summaries (see the module docstring), the aeon-style decision and the
    per-agent values (for heatmaps and scatter plots).

    ``accuracy`` is the pooled IP accuracy the ECS / TTSS earliness is traded against.
    """
    series = agent_series(results)
    lengths = [s.length for s in series]
    ecs_values = [ecs(s.correct) for s in series]
    ttss_values = [ttss(s.correct, k) for s in series]
    key = f"ttss@{k}"

    e = cumulative_counts(ecs_values, thresholds)
    e["earliness"] = earliness([None if v is None else v + 1 for v in ecs_values], lengths)
    e["harmonic_mean"] = harmonic_mean(accuracy, e["earliness"])
    s = cumulative_counts(ttss_values, thresholds)
    s["earliness"] = earliness([None if v is None else v + k for v in ttss_values], lengths)
    s["harmonic_mean"] = harmonic_mean(accuracy, s["earliness"])

    seen, right = [], 0
    for srs in series:
        n_seen, decided = stable_decision(srs.intent_pred, k)
        final = decided if decided is not None else int(srs.intent_pred[-1])
        right += int(final == srs.intent[n_seen - 1])
        seen.append(n_seen if decided is not None else None)
    dec_acc = ratio(right, len(series))
    dec_earliness = earliness(seen, lengths)
    decision = {
        "accuracy": dec_acc,
        "earliness": dec_earliness,
        "harmonic_mean": harmonic_mean(dec_acc, dec_earliness),
        "decided": int(sum(v is not None for v in seen)),
        "agents": len(series),
    }
    per_agent = [
        {
            "scenario_id": srs.scenario_id,
            "agent_id": srs.agent_id,
            "intent": INTENT_NAMES[int(srs.intent[0])],
            "length": srs.length,
            "ecs": ev,
            key: tv,
        }
        for srs, ev, tv in zip(series, ecs_values, ttss_values)
    ]
    return {"k": k, "thresholds": list(thresholds), "ecs": e, key: s, "decision": decision, "per_agent": per_agent}


def accuracy_by_observed_index(results: Iterable[ScenarioResult]) -> dict:
    """Pooled IP accuracy as a function of the agent's observed-sample index (0 = first seen):
    ``index``, ``accuracy`` and ``count`` (agents that have an index-th sample), index ascending."""
    idx_parts, ok_parts = [], []
    for srs in agent_series(results):
        idx_parts.append(np.arange(srs.length))
        ok_parts.append(srs.correct)
    if not idx_parts:
        return {"index": [], "accuracy": [], "count": []}
    idx = np.concatenate(idx_parts)
    ok = np.concatenate(ok_parts)
    count = np.bincount(idx)
    correct = np.bincount(idx, weights=ok.astype(np.float64))
    return {
        "index": list(range(count.size)),
        "accuracy": (correct / np.maximum(count, 1)).tolist(),
        "count": count.tolist(),
    }
