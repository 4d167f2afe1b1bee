"""Eval metrics on hand-made cases: every expected value below is worked out by hand."""

import math

import numpy as np
import pytest
from sklearn.metrics import adjusted_rand_score, f1_score, normalized_mutual_info_score

from mrtgn.eval import early, metrics, roles
from mrtgn.eval.metrics import ScenarioResult
from mrtgn.labels import INTENT_INDEX

SSS, EPS, ASS, RECON, NM = (INTENT_INDEX[n] for n in ("SSS", "EPS", "ASS", "Recon", "NM"))


def make(team, team_pred=None, intent=None, intent_pred=None, phase=None, observed=None, role=None,
         role_probs=None, sid="s0"):
    """A ScenarioResult from (T, N) nested lists; missing labels default to 'known, phase 1'."""
    team = np.atleast_2d(np.asarray(team, dtype=np.int64))
    shape = team.shape
    arr = lambda x, fill: np.full(shape, fill, dtype=np.int64) if x is None else np.atleast_2d(np.asarray(x, dtype=np.int64))  # noqa: E731
    return ScenarioResult(
        scenario_id=sid,
        time=np.arange(shape[0], dtype=np.float64),
        agent_ids=np.arange(shape[1]) + 100,
        observed=np.ones(shape, bool) if observed is None else np.atleast_2d(np.asarray(observed, bool)),
        team=team,
        intent=arr(intent, SSS),
        phase=arr(phase, 1),
        role=arr(role, -1),
        intent_pred=arr(intent_pred, SSS),
        team_pred=None if team_pred is None else np.atleast_2d(np.asarray(team_pred, dtype=np.int64)),
        role_probs=None if role_probs is None else np.asarray(role_probs, dtype=np.float64),
    )


# --- team assignment ---------------------------------------------------------------------------


def test_one_team_of_four_predicted_as_two_plus_two():
    ta = metrics.team_assignment([make([[0, 0, 0, 0]], [[0, 0, 1, 1]])])
    # 6 pairs, all truly together; {0,1} and {2,3} kept together -> 2 right, 4 split wrongly
    assert ta["pairs"] == 6 and ta["accuracy"] == pytest.approx(2 / 6)
    assert ta["precision"] == 1.0 and ta["recall"] == pytest.approx(1 / 3)
    assert ta["f1"] == pytest.approx(0.5)  # 2*2 / (2*2 + 0 + 4)
    assert ta["exact_match"] == 0.0
    assert ta["ari"] == pytest.approx(0.0)  # the small-team pitfall: ARI 0 although 2 of 6 right
    assert ta["ari"] == pytest.approx(adjusted_rand_score([0, 0, 0, 0], [0, 0, 1, 1]))


def test_two_plus_two_merged_into_one():
    ta = metrics.team_assignment([make([[0, 0, 1, 1]], [[5, 5, 5, 5]])])
    assert ta["accuracy"] == pytest.approx(2 / 6)
    assert ta["precision"] == pytest.approx(2 / 6) and ta["recall"] == 1.0
    assert ta["same_team_pairs"] == 2


def test_singletons():
    right = metrics.team_assignment([make([[0, 1, 2]], [[7, 8, 9]])])  # relabelled, still right
    assert right["accuracy"] == 1.0 and right["exact_match"] == 1.0 and right["ari"] == 1.0
    assert right["recall"] is None  # no truly-together pair: recall undefined, not 0 or 1
    wrong = metrics.team_assignment([make([[0, 1, 2]], [[0, 0, 1]])])
    assert wrong["accuracy"] == pytest.approx(2 / 3)
    assert wrong["precision"] == 0.0 and wrong["f1"] == 0.0
    assert wrong["ari"] == pytest.approx(adjusted_rand_score([0, 1, 2], [0, 0, 1]))


def test_pairs_pooled_not_averaged_and_ineligible_samples_skipped():
    # sample 0: two agents right (1 pair); sample 1: one team of 4 as 2+2 (2 of 6);
    # sample 2: a single observed agent -> not eligible, no pairs
    r = make(
        team=[[0, 0, 1, 1], [0, 0, 0, 0], [0, 0, 0, 0]],
        team_pred=[[3, 3, 0, 0], [0, 0, 1, 1], [0, 1, 2, 3]],
        observed=[[1, 1, 0, 0], [1, 1, 1, 1], [1, 0, 0, 0]],
    )
    ta = metrics.team_assignment([r])
    assert ta["pairs"] == 7 and ta["accuracy"] == pytest.approx(3 / 7)  # not (1 + 1/3) / 2
    assert ta["samples"] == 2
    assert ta["exact_match"] == pytest.approx(1 / 2)
    assert ta["ari"] == pytest.approx((1.0 + 0.0) / 2)
    # pooled across scenarios the same way
    both = metrics.team_assignment([r, make([[0, 1]], [[0, 1]], sid="s1")])
    assert both["pairs"] == 8 and both["accuracy"] == pytest.approx(4 / 8)


def test_unobserved_and_unlabelled_agents_are_left_out():
    r = make(team=[[0, 0, -1, 1]], team_pred=[[0, 0, 0, 0]], observed=[[1, 1, 1, 0]])
    ta = metrics.team_assignment([r])  # agent 2 has no team label, agent 3 is unobserved
    assert ta["pairs"] == 1 and ta["accuracy"] == 1.0


def test_ari_matches_sklearn_on_random_partitions():
    rng = np.random.default_rng(0)
    for _ in range(200):
        n = int(rng.integers(2, 8))
        t, p = rng.integers(0, 4, n), rng.integers(0, 4, n)
        c = metrics.pair_counts(t[None], p[None], np.ones((1, n), bool))
        assert metrics.adjusted_rand_from_pairs(c)[0] == pytest.approx(adjusted_rand_score(t, p))


def test_no_team_head_gives_none():
    r = make([[0, 0]])
    assert metrics.team_assignment([r]) is None
    assert metrics.team_assignment_by_phase([r]) is None
    assert metrics.by_phase([r])["1"]["ta_accuracy"] is None


def test_team_assignment_by_phase_both_and_any():
    # team A = agents 0, 1 in phase 1; team B = agents 2, 3 in phase 2; NM agents 4, 5 (own teams)
    # prediction: agent 2 wrongly joins team A, agent 3 alone, NMs kept apart
    r = make(
        team=[[0, 0, 1, 1, 2, 3]],
        team_pred=[[0, 0, 0, 1, 2, 3]],
        phase=[[1, 1, 2, 2, 0, 0]],
    )
    ph = metrics.team_assignment_by_phase([r])
    assert ph["1"]["pairs"] == 1 and ph["1"]["accuracy"] == 1.0  # (0,1)
    assert ph["2"]["pairs"] == 1 and ph["2"]["accuracy"] == 0.0  # (2,3) split
    assert ph["NM"]["pairs"] == 1 and ph["NM"]["accuracy"] == 1.0  # (4,5) apart
    assert ph["3"]["pairs"] == 0 and ph["3"]["accuracy"] is None
    # any: pairs touching phase 1 = 9, wrong ones (0,2), (1,2)
    assert ph["1"]["pairs_any"] == 9 and ph["1"]["accuracy_any"] == pytest.approx(7 / 9)
    # touching phase 2: (0,2) (1,2) (2,3) wrong among 9 pairs
    assert ph["2"]["pairs_any"] == 9 and ph["2"]["accuracy_any"] == pytest.approx(6 / 9)


# --- intent prediction -------------------------------------------------------------------------


def test_confusion_counts_accuracy_and_macro_f1():
    true = [SSS, SSS, EPS, ASS, NM, NM]
    pred = [SSS, EPS, EPS, ASS, SSS, NM]
    r = make(team=[[0] * 6], intent=[true], intent_pred=[pred])
    ip = metrics.intent_prediction([r])
    c = np.array(ip["confusion"])
    assert c.shape == (5, 5) and c.sum() == 6
    assert c[SSS, SSS] == 1 and c[SSS, EPS] == 1 and c[EPS, EPS] == 1
    assert c[ASS, ASS] == 1 and c[NM, SSS] == 1 and c[NM, NM] == 1 and c[RECON].sum() == 0
    assert ip["accuracy"] == pytest.approx(4 / 6)
    # per class F1: SSS 2*1/(2+1+1)=.5, EPS 2/(2+1)=2/3, ASS 1, NM 2/(2+0+1)=2/3; Recon absent
    assert ip["f1"]["Recon"] is None
    assert ip["macro_f1"] == pytest.approx((0.5 + 2 / 3 + 1 + 2 / 3) / 4)
    assert ip["macro_f1"] == pytest.approx(f1_score(true, pred, average="macro"))


def test_undecided_prediction_is_wrong_and_not_in_confusion():
    r = make(team=[[0, 0]], intent=[[SSS, EPS]], intent_pred=[[SSS, -1]])
    ip = metrics.intent_prediction([r])
    assert ip["accuracy"] == 0.5 and np.array(ip["confusion"]).sum() == 1


def test_intent_by_phase_pools_per_phase_and_overall_includes_nm():
    r = make(
        team=[[0, 0, 1, 2], [0, 0, 1, 2]],
        team_pred=[[0, 0, 1, 2], [0, 1, 1, 2]],
        intent=[[SSS, SSS, NM, EPS], [SSS, SSS, NM, EPS]],
        intent_pred=[[EPS, SSS, NM, EPS], [SSS, SSS, SSS, EPS]],
        phase=[[1, 1, 0, 2], [2, 2, 0, 3]],
    )
    bp = metrics.by_phase([r])
    assert bp["1"]["ip_accuracy"] == pytest.approx(1 / 2) and bp["1"]["ip_scored"] == 2
    assert bp["2"]["ip_accuracy"] == pytest.approx(3 / 3)
    assert bp["3"]["ip_accuracy"] == 1.0
    assert bp["NM"]["ip_accuracy"] == pytest.approx(1 / 2)
    assert metrics.intent_prediction([r])["accuracy"] == pytest.approx(6 / 8)
    # TA phase 2 (both): sample 0 none... sample 1 pair (0,1) split wrongly -> 0.0
    assert bp["2"]["ta_accuracy"] == 0.0 and bp["1"]["ta_accuracy"] == 1.0


# --- early prediction --------------------------------------------------------------------------


def test_ecs_and_ttss_by_hand():
    c = np.array([0, 1, 0, 1, 1, 1], bool)
    assert early.ecs(c) == 1 and early.ttss(c, 3) == 3 and early.ttss(c, 1) == 1
    assert early.ecs(np.array([1, 0], bool)) == 0  # correct at first sight
    assert early.ttss(np.array([1, 1], bool), 3) is None  # too short for a 3-run
    assert early.ecs(np.zeros(4, bool)) is None


def test_cumulative_counts_median_and_never():
    out = early.cumulative_counts([0, 4, 5, 12, None])
    assert (out["within_5"], out["within_10"], out["within_15"], out["within_20"]) == (2, 3, 4, 4)
    assert out["median"] == 4.5 and out["never"] == 1 and out["agents"] == 5


def test_early_metrics_late_entry_and_never_correct():
    # agent 0: seen from t=0, correct from t=2 on; agent 1: enters at t=3, correct at once;
    # agent 2: always wrong
    T = 6
    observed = np.ones((T, 3), bool)
    observed[:3, 1] = False
    intent = np.full((T, 3), SSS)
    pred = np.full((T, 3), SSS)
    pred[:2, 0] = EPS
    pred[:, 2] = ASS
    r = make(team=np.zeros((T, 3)), intent=intent, intent_pred=pred, observed=observed)
    em = early.early_metrics([r], k=3, accuracy=0.5)
    per = {a["agent_id"]: a for a in em["per_agent"]}
    assert per[100]["ecs"] == 2 and per[100]["ttss@3"] == 2 and per[100]["length"] == 6
    assert per[101]["ecs"] == 0 and per[101]["ttss@3"] == 0 and per[101]["length"] == 3
    assert per[102]["ecs"] is None and per[102]["ttss@3"] is None
    assert em["ecs"]["never"] == 1 and em["ecs"]["agents"] == 3 and em["ecs"]["within_5"] == 2
    assert em["ttss@3"]["median"] == 1.0
    # earliness: ECS points (2+1)/6, (0+1)/3, never 1 ; TTSS points (2+3)/6, (0+3)/3, 1
    assert em["ecs"]["earliness"] == pytest.approx((3 / 6 + 1 / 3 + 1) / 3)
    assert em["ttss@3"]["earliness"] == pytest.approx((5 / 6 + 1 + 1) / 3)
    e = em["ecs"]["earliness"]
    assert em["ecs"]["harmonic_mean"] == pytest.approx(2 * 0.5 * (1 - e) / (0.5 + 1 - e))
    # truth-free decision: agent 0 stable SSS from t=2..4 -> decides at 5 seen, right;
    # agent 1 decides at 3 seen (SSS, right); agent 2 decides ASS at 3 seen, wrong
    assert em["decision"]["accuracy"] == pytest.approx(2 / 3)
    assert em["decision"]["earliness"] == pytest.approx((5 / 6 + 3 / 3 + 3 / 6) / 3)


def test_gaps_are_skipped_when_counting_samples():
    observed = np.array([[1], [0], [1], [1]], bool)
    pred = np.array([[EPS], [SSS], [SSS], [SSS]])
    r = make(team=np.zeros((4, 1)), intent_pred=pred, observed=observed)
    em = early.early_metrics([r], k=2)
    assert em["per_agent"][0]["ecs"] == 1 and em["per_agent"][0]["ttss@2"] == 1
    assert em["per_agent"][0]["length"] == 3


def test_harmonic_mean_and_earliness():
    assert early.harmonic_mean(0.8, 0.2) == pytest.approx(0.8)
    assert early.harmonic_mean(0.0, 1.0) == 0.0
    assert early.earliness([1, None], [4, 2]) == pytest.approx((0.25 + 1.0) / 2)


def test_stable_decision():
    assert early.stable_decision(np.array([1, 1, 2, 2, 2]), 3) == (5, 2)
    assert early.stable_decision(np.array([1, 2, 1, 2]), 2) == (4, None)
    assert early.stable_decision(np.array([-1, -1, -1, 3]), 3) == (4, None)


def test_accuracy_by_observed_index():
    observed = np.array([[1, 0], [1, 1], [1, 1]], bool)
    pred = np.array([[EPS, SSS], [SSS, EPS], [SSS, SSS]])
    r = make(team=np.zeros((3, 2)), intent_pred=pred, observed=observed)
    acc = early.accuracy_by_observed_index([r])
    # index 0: agent 0 wrong (t0), agent 1 wrong (t1); index 1: right, right; index 2: right
    assert acc["index"] == [0, 1, 2] and acc["count"] == [2, 2, 1]
    assert acc["accuracy"] == [0.0, 1.0, 1.0]


# --- roles -------------------------------------------------------------------------------------


def test_prototype_usage():
    even = roles.prototype_usage(np.array([[1.0, 0.0], [0.0, 1.0]]))
    assert even["usage"] == [0.5, 0.5] and even["entropy"] == pytest.approx(math.log(2))
    assert even["effective_number"] == pytest.approx(2.0) and even["mean_assignment_entropy"] == 0.0
    one = roles.prototype_usage(np.array([[1.0, 0.0, 0.0]] * 3))
    assert one["effective_number"] == pytest.approx(1.0)
    soft = roles.prototype_usage(np.array([[0.5, 0.5]]))
    assert soft["mean_assignment_entropy"] == pytest.approx(math.log(2))


def test_role_alignment_purity_and_nmi():
    proto, role = np.array([0, 0, 1, 1]), np.array([2, 2, 3, 4])
    out = roles.role_alignment(proto, role, k=3)
    assert out["purity"] == pytest.approx(3 / 4)
    assert out["nmi"] == pytest.approx(normalized_mutual_info_score(role, proto))
    table = np.array(out["contingency"])
    assert table.shape == (3, 9) and table[0, 2] == 2 and table[1, 3] == 1 and table[2].sum() == 0


def test_role_metrics_uses_observed_known_roles_only():
    probs = np.array([[[0.9, 0.1], [0.2, 0.8], [0.6, 0.4]]])  # (T=1, N=3, K=2)
    r = make(team=[[0, 0, 1]], role=[[0, 1, -1]], observed=[[1, 1, 1]], role_probs=probs)
    out = roles.role_metrics([r])
    assert out["k"] == 2 and out["scored"] == 2 and out["purity"] == 1.0
    assert out["usage"] == pytest.approx([(0.9 + 0.2 + 0.6) / 3, (0.1 + 0.8 + 0.4) / 3])
    assert roles.role_metrics([make([[0]])]) is None
