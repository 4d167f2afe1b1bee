"""Confidence intervals for pooled figures and paired model comparisons.

A headline figure (IP, TA, same-team pair F1, phase-wise IP) pools counts over the scenarios of
an evaluation set: correct / total, or F1 from summed TP / FP / FN (:mod:`mrtgn.eval.metrics`).
Its uncertainty has two sources, the scenarios drawn and the training seed, and this module
gives an interval for each:

- **scenario bootstrap** (``scipy.stats.bootstrap``, percentile method): resample the set's
  scenarios with replacement, keep every seed in each draw, recompute each seed's pooled figure
  from the summed counts of the drawn scenarios and average over the seeds. The 95 % interval is
  the 2.5 / 97.5 percentiles of those averages. It says how much the figure would move on
  another set of scenarios from the same distribution.
- **t-interval over seeds** (``scipy.stats.t``): mean of the seeds' figures +- t(0.975, n - 1) x
  their standard error; none with one seed.

A paired comparison of two variants (A - B, "MR-TGN - TGN") uses the two models' runs of the
same seeds on the same scenarios: each bootstrap draw picks one set of scenarios for both and
takes the difference of the seed-averaged figures, so what the scenarios share (a hard scenario
is hard for both) cancels; beside it the t-interval over the seeds' differences. A difference is
*decided* only when its bootstrap interval excludes 0.

The counts come from each evaluation's ``metrics.json`` ``per_scenario`` entries
(:func:`mrtgn.eval.metrics.per_scenario`). Everything is seeded (a fixed ``random_state``), so
the same metrics give the same intervals.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

import numpy as np
from scipy import stats
from threadpoolctl import threadpool_limits

CONFIDENCE = 0.95
N_RESAMPLES = 9999
RANDOM_STATE = 0
BATCH = 500
"""Bootstrap draws evaluated at once (bounds the memory of a 200-scenario set)."""


def _ratio(summed: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore", divide="ignore"):
        return summed[..., 0] / summed[..., 1]


def _f1(summed: np.ndarray) -> np.ndarray:
    tp, fp, fn = summed[..., 0], summed[..., 1], summed[..., 2]
    with np.errstate(invalid="ignore", divide="ignore"):
        return 2 * tp / (2 * tp + fp + fn)


@dataclass(frozen=True)
class Figure:
    """A pooled figure: ``name`` (its results.csv column), the counts of one ``per_scenario``
    entry it sums (``path`` of each count into the entry) and ``value`` (summed counts (..., k)
    -> figure, NaN where undefined)."""

    name: str
    counts: tuple[tuple[str, ...], ...]
    value: Callable[[np.ndarray], np.ndarray]

    def scenario_counts(self, entry: Mapping[str, Any]) -> tuple[float, ...] | None:
        """This figure's counts in one ``per_scenario`` entry; None where one is absent or null
        (TA without a team head, phase counts of a metrics.json older than version 5)."""
        out = []
        for path in self.counts:
            node: Any = entry
            for key in path:
                if not isinstance(node, Mapping) or node.get(key) is None:
                    return None
                node = node[key]
            out.append(float(node))
        return tuple(out)


def _phase_ip(phase: str) -> Figure:
    return Figure(f"{phase}/ip_accuracy", (("by_phase", phase, "ip_correct"), ("by_phase", phase, "ip_total")), _ratio)


FIGURES: dict[str, Figure] = {f.name: f for f in (
    Figure("ip_accuracy", (("ip_correct",), ("ip_total",)), _ratio),
    Figure("ta_accuracy", (("ta_correct",), ("ta_total",)), _ratio),
    Figure("ta_pair_f1", (("pair_tp",), ("pair_fp",), ("pair_fn",)), _f1),
    *(_phase_ip(p) for p in ("1", "2", "3")),
)}
"""The figures with intervals, by column name (:mod:`mrtgn.eval.columns`)."""


@dataclass(frozen=True)
class Interval:
    """A figure (or a difference of two) with its intervals, as fractions.

    ``estimate``: the seed mean of the pooled figure on all scenarios (a comparison: of the
    differences); ``low`` / ``high``: the scenario-bootstrap interval; ``seeds_low`` /
    ``seeds_high``: the t-interval over seeds (None with one seed); ``scenarios``, ``seeds``:
    what it was computed from."""

    estimate: float
    low: float | None
    high: float | None
    seeds_low: float | None
    seeds_high: float | None
    scenarios: int
    seeds: int

    @property
    def decided(self) -> bool:
        """The bootstrap interval excludes 0 (for a difference: one model is ahead)."""
        return self.low is not None and self.high is not None and (self.low > 0 or self.high < 0)

    @property
    def half_width(self) -> float | None:
        """Half the bootstrap interval's width: for a difference, the smallest one this set of
        scenarios separates."""
        return None if self.low is None or self.high is None else (self.high - self.low) / 2


def counts_array(per_seed: Sequence[Sequence[Mapping[str, Any]]], figure: Figure) -> tuple[list[str], np.ndarray] | None:
    """(scenario ids, counts (seeds, scenarios, k)) of ``figure`` from each seed's
    ``per_scenario`` list, scenarios in sorted id order; None when a count is missing or the seeds
    were scored on different scenarios."""
    if not per_seed:
        return None
    ids = sorted(e["scenario_id"] for e in per_seed[0])
    out = []
    for entries in per_seed:
        by_id = {e["scenario_id"]: figure.scenario_counts(e) for e in entries}
        if sorted(by_id) != ids or any(v is None for v in by_id.values()):
            return None
        out.append([by_id[sid] for sid in ids])
    if not ids:
        return None
    return ids, np.asarray(out, dtype=np.float64)


def seed_values(counts: np.ndarray, figure: Figure) -> np.ndarray:
    """(seeds,) each seed's pooled figure over all scenarios of ``counts`` (seeds, scenarios, k)."""
    return figure.value(counts.sum(axis=1))


def _weights(idx: np.ndarray, n: int) -> np.ndarray:
    """(..., n) how often each of the n scenarios is in each draw of ``idx`` (..., m)."""
    idx = np.asarray(idx, dtype=np.int64)
    draws = idx.reshape(-1, idx.shape[-1])
    flat = (np.arange(len(draws))[:, None] * n + draws).ravel()
    return np.bincount(flat, minlength=len(draws) * n).reshape(*idx.shape[:-1], n).astype(np.float64)


def _seed_mean(counts: np.ndarray, figure: Figure, weights: np.ndarray) -> np.ndarray:
    """Seed mean of the pooled figure of each draw, given as scenario ``weights`` (..., n)."""
    summed = np.tensordot(weights, counts, axes=([-1], [1]))  # (..., seeds, k)
    return figure.value(summed).mean(axis=-1)


def t_interval(values: Sequence[float], confidence: float = CONFIDENCE) -> tuple[float | None, float | None]:
    """Mean +- t(1 - alpha / 2, n - 1) x standard error over ``values``; (None, None) for fewer
    than two values, the mean twice when they all agree."""
    v = np.asarray(values, dtype=np.float64)
    if len(v) < 2 or not np.isfinite(v).all():
        return None, None
    sem = float(v.std(ddof=1) / math.sqrt(len(v)))
    mean = float(v.mean())
    if sem == 0.0:
        return mean, mean
    low, high = stats.t.interval(confidence, len(v) - 1, loc=mean, scale=sem)
    return float(low), float(high)


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _bootstrap(data: tuple[np.ndarray, ...], statistic: Callable[..., np.ndarray], confidence: float,
               n_resamples: int, random_state: int) -> tuple[float | None, float | None]:
    if min(len(d) for d in data) < 2:  # one scenario: nothing to resample
        return None, None
    # one BLAS thread: the products are small, and threads only contend on shared cores; a figure
    # undefined in some draws (no sample of its phase drawn) has no interval: None, not a warning
    with threadpool_limits(limits=1, user_api="blas"), warnings.catch_warnings():
        warnings.simplefilter("ignore", stats.DegenerateDataWarning)
        res = stats.bootstrap(data, statistic, n_resamples=n_resamples, batch=BATCH, vectorized=True, paired=False,
                              confidence_level=confidence, method="percentile",
                              random_state=np.random.default_rng(random_state))
    return _finite(res.confidence_interval.low), _finite(res.confidence_interval.high)


def figure_interval(counts: np.ndarray, figure: Figure, *, confidence: float = CONFIDENCE,
                    n_resamples: int = N_RESAMPLES, random_state: int = RANDOM_STATE) -> Interval:
    """The intervals of one variant's figure from its counts (seeds, scenarios, k)."""
    per_seed = seed_values(counts, figure)
    n = counts.shape[1]
    low, high = _bootstrap((np.arange(n),), lambda idx, axis=-1: _seed_mean(counts, figure, _weights(idx, n)),
                           confidence, n_resamples, random_state)
    return Interval(float(per_seed.mean()), low, high, *t_interval(per_seed, confidence), n, counts.shape[0])


def difference_interval(a: np.ndarray, b: np.ndarray, figure: Figure, *, paired: bool = True,
                        confidence: float = CONFIDENCE, n_resamples: int = N_RESAMPLES,
                        random_state: int = RANDOM_STATE) -> Interval:
    """The intervals of A - B from two variants' counts (seeds, scenarios, k).

    ``paired`` (what a comparison uses): the same seeds on the same scenarios, seed i of ``a``
    against seed i of ``b``; each draw resamples one set of scenarios for both; the t-interval is
    over the seeds' differences. Unpaired (for contrast, or runs on different scenarios): each
    variant's scenarios are resampled on their own, and there is no t-interval (no seed pairs)."""
    est = float(seed_values(a, figure).mean() - seed_values(b, figure).mean())
    if paired:
        if a.shape[:2] != b.shape[:2]:
            raise ValueError(f"a paired comparison needs the same seeds and scenarios, got {a.shape[:2]} and {b.shape[:2]}")
        def paired_stat(idx: np.ndarray, axis: int = -1) -> np.ndarray:
            w = _weights(idx, a.shape[1])
            return _seed_mean(a, figure, w) - _seed_mean(b, figure, w)

        low, high = _bootstrap((np.arange(a.shape[1]),), paired_stat, confidence, n_resamples, random_state)
        diffs = seed_values(a, figure) - seed_values(b, figure)
        return Interval(est, low, high, *t_interval(diffs, confidence), a.shape[1], a.shape[0])
    low, high = _bootstrap((np.arange(a.shape[1]), np.arange(b.shape[1])),
                           lambda ia, ib, axis=-1: (_seed_mean(a, figure, _weights(ia, a.shape[1]))
                                                    - _seed_mean(b, figure, _weights(ib, b.shape[1]))),
                           confidence, n_resamples, random_state)
    return Interval(est, low, high, None, None, a.shape[1], min(a.shape[0], b.shape[0]))
