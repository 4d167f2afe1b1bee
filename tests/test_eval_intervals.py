"""Scenario-bootstrap and seed intervals (eval/intervals.py) on hand-made counts."""

import itertools

import numpy as np
import pytest

from mrtgn.eval import intervals as iv

IP, F1 = iv.FIGURES["ip_accuracy"], iv.FIGURES["ta_pair_f1"]


def entry(sid, ip=(1, 2), pairs=(1, 0, 1), phase3=None):
    e = {"scenario_id": sid, "ip_correct": ip[0], "ip_total": ip[1], "ta_correct": 0, "ta_total": 1,
         "pair_tp": pairs[0], "pair_fp": pairs[1], "pair_fn": pairs[2]}
    if phase3 is not None:
        e["by_phase"] = {"3": {"ip_correct": phase3[0], "ip_total": phase3[1]}}
    return e


def test_counts_array_aligns_scenarios_and_refuses_mismatches():
    seed0 = [entry("b", (3, 4)), entry("a", (1, 2))]
    seed1 = [entry("a", (2, 2)), entry("b", (0, 4))]
    ids, counts = iv.counts_array([seed0, seed1], IP)
    assert ids == ["a", "b"] and counts.tolist() == [[[1, 2], [3, 4]], [[2, 2], [0, 4]]]
    # pooled per seed (sum correct / sum total), then the mean over seeds
    np.testing.assert_allclose(iv.seed_values(counts, IP), [4 / 6, 2 / 6])
    assert iv.counts_array([seed0, [entry("a")]], IP) is None  # another scenario set
    assert iv.counts_array([seed0], iv.FIGURES["3/ip_accuracy"]) is None  # no phase counts (version 4)
    no_head = [{**entry("a"), "pair_tp": None}]
    assert iv.counts_array([no_head], F1) is None
    _, c3 = iv.counts_array([[entry("a", phase3=(2, 5))]], iv.FIGURES["3/ip_accuracy"])
    assert c3.tolist() == [[[2, 5]]]


def test_pair_f1_pools_summed_counts():
    _, counts = iv.counts_array([[entry("a", pairs=(2, 0, 4)), entry("b", pairs=(0, 1, 1))]], F1)
    assert iv.seed_values(counts, F1)[0] == pytest.approx(2 * 2 / (2 * 2 + 1 + 5))


def test_percentile_interval_equals_the_exact_bootstrap_distribution():
    # one seed, 4 scenarios: the bootstrap distribution is the 4^4 equally likely ordered draws
    c = np.array([[(1, 2), (3, 4), (0, 3), (5, 5)]], dtype=float)
    draws = np.array([c[0, list(t), 0].sum() / c[0, list(t), 1].sum()
                      for t in itertools.product(range(4), repeat=4)])
    lo, hi = np.quantile(draws, [0.025, 0.975], method="inverted_cdf")
    # the 2.5 / 97.5 % points fall well inside the steps of the exact distribution function, so
    # 20000 seeded draws land on the same values
    assert (draws < lo).mean() < 0.022 < 0.028 < (draws <= lo).mean()
    assert (draws < hi).mean() < 0.972 < 0.978 < (draws <= hi).mean()
    got = iv.figure_interval(c, IP, n_resamples=20000)
    assert got.low == pytest.approx(lo) and got.high == pytest.approx(hi)
    assert got.estimate == pytest.approx(9 / 14) and got.seeds_low is None and got.scenarios == 4


def test_identical_models_differ_by_zero_with_a_zero_width_interval():
    rng = np.random.default_rng(0)
    total = rng.integers(50, 500, size=(3, 11)).astype(float)
    a = np.stack([rng.binomial(total.astype(int), 0.9), total], axis=-1).astype(float)
    d = iv.difference_interval(a, a.copy(), IP, n_resamples=500)
    assert (d.estimate, d.low, d.high, d.seeds_low, d.seeds_high) == (0.0, 0.0, 0.0, 0.0, 0.0)
    assert not d.decided and d.half_width == 0.0


def test_paired_interval_is_narrower_than_unpaired_and_decides():
    # scenario difficulty varies a lot (40 % .. 100 % correct); B is A with 2 % of every
    # scenario's samples wrong: a constant gap the paired bootstrap sees through
    rng = np.random.default_rng(1)
    total = np.full((3, 30), 1000.0)
    rate = rng.uniform(0.4, 1.0, size=30)
    a = np.stack([np.broadcast_to(np.round(rate * 1000), (3, 30)), total], axis=-1)
    b = a.copy()
    b[..., 0] -= 20
    paired = iv.difference_interval(a, b, IP, n_resamples=2000)
    unpaired = iv.difference_interval(a, b, IP, paired=False, n_resamples=2000)
    assert paired.estimate == pytest.approx(0.02) == unpaired.estimate
    assert paired.decided and paired.low == pytest.approx(0.02) and paired.high == pytest.approx(0.02)
    assert unpaired.high - unpaired.low > 0.05 and not unpaired.decided and unpaired.seeds_low is None
    with pytest.raises(ValueError, match="same seeds and scenarios"):
        iv.difference_interval(a, b[:2], IP)


def test_seed_t_interval_by_hand():
    # mean 2, sd 1, n 3: 2 +- t(0.975, 2) / sqrt(3), t(0.975, 2) = 4.302653
    low, high = iv.t_interval([1.0, 2.0, 3.0])
    assert low == pytest.approx(2 - 4.302653 / 3 ** 0.5, abs=1e-6) and high == pytest.approx(2 + 4.302653 / 3 ** 0.5, abs=1e-6)
    assert iv.t_interval([0.5]) == (None, None) and iv.t_interval([0.5, 0.5]) == (0.5, 0.5)


def test_paired_seed_interval_is_over_the_seed_differences():
    total = np.full((3, 2), 100.0)
    a = np.stack([np.array([[90, 90], [80, 80], [70, 70]], float), total], axis=-1)
    b = np.stack([np.array([[89, 89], [78, 78], [67, 67]], float), total], axis=-1)
    d = iv.difference_interval(a, b, IP, n_resamples=200)
    low, high = iv.t_interval([0.01, 0.02, 0.03])
    assert d.estimate == pytest.approx(0.02) and (d.seeds_low, d.seeds_high) == (pytest.approx(low), pytest.approx(high))


def test_seeded_and_deterministic():
    rng = np.random.default_rng(2)
    total = rng.integers(50, 500, size=(2, 15)).astype(float)
    a = np.stack([rng.binomial(total.astype(int), 0.8), total], axis=-1).astype(float)
    first = iv.figure_interval(a, IP, n_resamples=300)
    assert iv.figure_interval(a, IP, n_resamples=300) == first
    assert iv.figure_interval(a, IP, n_resamples=300, random_state=1) != first
