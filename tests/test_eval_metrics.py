"""Eval metrics on hand-made cases: every expected value below is worked out by hand."""

import itertools
import math

import numpy as np
import pytest
from sklearn.metrics import (adjusted_rand_score, confusion_matrix, f1_score, normalized_mutual_info_score,
                             precision_score, recall_score)
from sklearn.metrics.cluster import pair_confusion_matrix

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


def test_pair_counts_equal_sklearn_pair_confusion_matrix():
    # sklearn counts ordered pairs: [[tn, fp], [fn, tp]], every count twice
    cases = [([0, 0, 0, 0], [0, 0, 1, 1]), ([0, 0, 1, 1], [5, 5, 5, 5]), ([0, 1, 2], [7, 8, 9]),
             ([0, 0, 1, 1, 2], [0, 0, 1, 2, 2]), ([3, 3], [1, 1])]
    rng = np.random.default_rng(1)
    cases += [(rng.integers(0, 4, n), rng.integers(0, 4, n)) for n in rng.integers(2, 9, 100)]
    for t, p in cases:
        t, p = np.asarray(t), np.asarray(p)
        c = metrics.pair_counts(t[None], p[None], np.ones((1, t.size), bool))
        (tn, fp), (fn, tp) = pair_confusion_matrix(t, p) // 2
        assert (c.tp[0], c.fp[0], c.fn[0], c.tn[0]) == (tp, fp, fn, tn)


@pytest.mark.parametrize("true, pred, expected", [
    ([0, 0, 0, 0], [1, 1, 1, 1], 1.0),  # one team on both sides, relabelled
    ([0, 0, 0, 0], [0, 0, 1, 1], 0.0),  # 4 predicted as 2 + 2
    ([0, 0, 1, 1], [0, 0, 0, 0], 0.0),  # 2 + 2 predicted as 4
    ([0, 1, 2, 3], [4, 5, 6, 7], 1.0),  # all singletons on both sides
    ([0, 1, 2, 3], [0, 0, 0, 0], 0.0),  # all singletons predicted as one team
    # tp 1 (0,1), fp 1 (3,4), fn 1 (2,3), tn 7: 2 (1*7 - 1*1) / ((1+1)(1+7) + (1+1)(1+7)) = 12/32
    ([0, 0, 1, 1, 2], [0, 0, 1, 2, 2], 0.375),
])
def test_ari_edge_cases_by_hand_and_sklearn(true, pred, expected):
    ta = metrics.team_assignment([make([true], [pred])])
    assert ta["ari"] == pytest.approx(expected) and ta["ari"] == pytest.approx(adjusted_rand_score(true, pred))
    assert ta["exact_match"] == (1.0 if expected == 1.0 else 0.0)


def test_pooled_pair_precision_recall_f1_equal_sklearn_on_pair_labels():
    # s0 t0: truth {0,1} {2}, pred {0,1,2}: tp 1, fp 2; s0 t1: agent 2 unobserved, pair (0,1)
    # split: fn 1; s1: truth {0,1,2}, pred {0,1} {2}: tp 1, fn 2.
    # Pooled: tp 2, fp 2, fn 3, tn 0 -> precision 2/4, recall 2/5, F1 4/9 (not a mean of samples)
    a = make(team=[[0, 0, 1], [0, 0, 1]], team_pred=[[0, 0, 0], [0, 1, 1]], observed=[[1, 1, 1], [1, 1, 0]])
    b = make(team=[[0, 0, 0]], team_pred=[[4, 4, 5]], sid="s1")
    ta = metrics.team_assignment([a, b])
    assert (ta["precision"], ta["recall"]) == (pytest.approx(2 / 4), pytest.approx(2 / 5))
    assert ta["f1"] == pytest.approx(4 / 9) and ta["same_team_pairs"] == 5 and ta["pairs"] == 7
    same_true, same_pred = [], []  # the binary "same team" label of every scored pair, by brute force
    for r in (a, b):
        for t in range(r.team.shape[0]):
            idx = np.flatnonzero(r.ta_mask[t])
            for i, j in itertools.combinations(idx, 2):
                same_true.append(r.team[t, i] == r.team[t, j])
                same_pred.append(r.team_pred[t, i] == r.team_pred[t, j])
    assert ta["precision"] == pytest.approx(precision_score(same_true, same_pred))
    assert ta["recall"] == pytest.approx(recall_score(same_true, same_pred))
    assert ta["f1"] == pytest.approx(f1_score(same_true, same_pred))


def test_pair_f1_by_phase():
    # phase 1 team {0,1} kept, phase 2 team {2,3} split, NM agents 4, 5 apart
    r = make(team=[[0, 0, 1, 1, 2, 3]], team_pred=[[0, 0, 0, 1, 2, 3]], phase=[[1, 1, 2, 2, 0, 0]])
    bp = metrics.by_phase([r])
    assert bp["1"]["ta_pair_f1"] == 1.0 and bp["1"]["ta_pair_precision"] == 1.0
    assert bp["2"]["ta_pair_f1"] == 0.0 and bp["2"]["ta_pair_recall"] == 0.0 and bp["2"]["ta_same_team_pairs"] == 1
    assert bp["2"]["ta_pair_precision"] is None  # no both-in-phase-2 pair predicted together
    assert bp["NM"]["ta_pair_f1"] is None and bp["NM"]["ta_same_team_pairs"] == 0  # nothing to find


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
    # ... but it is a false negative of its true class (sklearn's f1_score)
    assert ip["f1"]["SSS"] == 1.0 and ip["f1"]["EPS"] == 0.0 and ip["f1"]["NM"] is None


def test_confusion_and_f1_equal_sklearn_pooled_over_scenarios():
    rng = np.random.default_rng(2)
    results, true, pred = [], [], []
    for i in range(3):
        t = rng.integers(0, 5, (4, 6))
        p = rng.integers(-1, 5, (4, 6))  # some undecided
        t[:, 0] = np.where(rng.random(4) < 0.5, t[:, 0], RECON)
        obs = rng.random((4, 6)) < 0.8
        results.append(make(team=np.zeros((4, 6)), intent=t, intent_pred=p, observed=obs, sid=f"s{i}"))
        true.append(t[obs])
        pred.append(p[obs])
    true, pred = np.concatenate(true), np.concatenate(pred)
    ip = metrics.intent_prediction(results)
    assert ip["scored"] == true.size and ip["accuracy"] == pytest.approx((true == pred).mean())
    ok = pred >= 0
    assert ip["confusion"] == confusion_matrix(true[ok], pred[ok], labels=range(5)).tolist()
    assert [ip["f1"][n] for n in INTENT_INDEX] == pytest.approx(list(f1_score(true, pred, labels=range(5), average=None)))
    assert ip["macro_f1"] == pytest.approx(f1_score(true, pred, labels=range(5), average="macro"))


def test_empty_selection_scores_none():
    ip = metrics.intent_prediction([make([[0, 0]])], select=lambda r: r.phase == 3)
    assert ip["scored"] == 0 and ip["accuracy"] is None and ip["macro_f1"] is None
    assert np.array(ip["confusion"]).sum() == 0 and set(ip["f1"].values()) == {None}


def test_mission_only_ip_by_hand():
    true = [SSS, EPS, NM, NM, ASS]
    pred = [SSS, SSS, NM, SSS, NM]
    r = make(team=[[0, 0, 1, 2, 3]], intent=[true], intent_pred=[pred])
    assert metrics.intent_prediction([r])["accuracy"] == pytest.approx(2 / 5)
    mo = metrics.mission_only([r])
    # SSS, EPS, ASS scored; the ASS agent predicted NM is wrong
    assert mo["scored"] == 3 and mo["accuracy"] == pytest.approx(1 / 3)
    # mission classes only: SSS 2*1/(2+1) = 2/3, EPS 0, ASS 0, Recon absent
    assert mo["macro_f1"] == pytest.approx(2 / 9)
    assert mo["macro_f1"] == pytest.approx(f1_score([SSS, EPS, ASS], [SSS, SSS, NM], labels=[SSS, EPS, ASS],
                                                    average="macro"))
    assert np.array(mo["confusion"])[NM].sum() == 0 and np.array(mo["confusion"])[ASS, NM] == 1


# --- reference rows ----------------------------------------------------------------------------


def reference_case():
    """s0: team {0,1} (SSS; phase 1 then 2) + two NM; s1: an EPS trio, agent 2 unobserved;
    s2: two NM alone. Predictions are garbage: the references must not read them."""
    a = make(team=[[0, 0, 1, 2], [0, 0, 1, 2]], team_pred=[[0, 0, 0, 0]] * 2,
             intent=[[SSS, SSS, NM, NM]] * 2, intent_pred=[[ASS] * 4] * 2,
             phase=[[1, 1, 0, 0], [2, 2, 0, 0]], sid="s0")
    b = make(team=[[0, 0, 0]], team_pred=[[1, 2, 3]], intent=[[EPS] * 3], intent_pred=[[NM] * 3],
             phase=[[1, 1, 1]], observed=[[1, 1, 0]], sid="s1")
    c = make(team=[[0, 1]], team_pred=[[0, 0]], intent=[[NM, NM]], intent_pred=[[SSS, SSS]], phase=[[0, 0]], sid="s2")
    return [a, b, c]


def test_reference_every_agent_alone_by_hand():
    ref = metrics.reference_scores(reference_case())["every_agent_alone"]
    # pairs: s0 6 + 6 (one same-team each), s1 1 (same team), s2 1 (apart): 14, 11 apart
    assert ref["ta_accuracy"] == pytest.approx(11 / 14)
    assert ref["ta_pair_precision"] is None and ref["ta_pair_recall"] == 0.0 and ref["ta_pair_f1"] == 0.0
    # ARI 0 for the three samples with a team, 1 for s2's singletons; only s2 matches exactly
    assert ref["ta_ari"] == pytest.approx(1 / 4) and ref["ta_exact_match"] == pytest.approx(1 / 4)
    bp = ref["by_phase"]
    assert bp["1"]["ta_accuracy"] == 0.0 and bp["1"]["ta_pair_f1"] == 0.0  # (0,1) in s0 t0 and s1
    assert bp["2"]["ta_accuracy"] == 0.0 and bp["3"]["ta_accuracy"] is None
    assert bp["NM"]["ta_accuracy"] == 1.0 and bp["NM"]["ta_pair_f1"] is None


def test_reference_majority_class_by_hand():
    ref = metrics.reference_scores(reference_case())
    # scored agent-samples: SSS 4, EPS 2 (one agent unobserved), NM 6 -> NM; mission majority SSS
    assert ref["intent_counts"] == {"SSS": 4, "EPS": 2, "ASS": 0, "Recon": 0, "NM": 6}
    maj, mis = ref["majority_class"], ref["majority_mission_class"]
    assert maj["intent"] == "NM" and maj["source"] == "evaluated split"
    assert maj["ip_accuracy"] == pytest.approx(6 / 12) and maj["ip_mission_accuracy"] == 0.0
    assert maj["by_phase"]["NM"]["ip_accuracy"] == 1.0 and maj["by_phase"]["1"]["ip_accuracy"] == 0.0
    assert mis["intent"] == "SSS"
    assert mis["ip_accuracy"] == pytest.approx(4 / 12) and mis["ip_mission_accuracy"] == pytest.approx(4 / 6)
    assert mis["by_phase"]["1"]["ip_accuracy"] == pytest.approx(2 / 4) and mis["by_phase"]["2"]["ip_accuracy"] == 1.0
    assert mis["by_phase"]["3"]["ip_accuracy"] is None
    # the majority from other counts (e.g. the training split's): always EPS
    train = metrics.reference_scores(reference_case(), counts=np.array([1, 9, 0, 0, 3]), source="training split")
    assert train["majority_class"]["intent"] == "EPS" and train["majority_class"]["source"] == "training split"
    assert train["majority_class"]["ip_accuracy"] == pytest.approx(2 / 12)
    assert train["majority_class"]["ip_mission_accuracy"] == pytest.approx(2 / 6)
    # without the 4 phase-1 SSS / EPS samples: 8 left (SSS in phase 2 x 2, NM x 6)
    assert maj["ip_unambiguous_accuracy"] == pytest.approx(6 / 8)
    assert mis["ip_unambiguous_accuracy"] == pytest.approx(2 / 8)
    assert train["majority_class"]["ip_unambiguous_accuracy"] == 0.0


def test_unambiguous_ip_leaves_out_only_phase1_sss_and_eps_by_hand():
    """Agents 0, 1 SSS (phase 1, then 2), agent 2 EPS (phase 1, then 3), agent 3 NM. At t0 the
    three phase-1 SSS / EPS samples are all swapped (left out: ambiguous by design); at t1 an
    SSS agent predicted EPS in phase 2 still counts as wrong."""
    r = make(team=[[0, 0, 1, 2]] * 2, team_pred=[[0, 0, 1, 2]] * 2, intent=[[SSS, SSS, EPS, NM]] * 2,
             intent_pred=[[EPS, EPS, SSS, NM], [SSS, EPS, EPS, NM]], phase=[[1, 1, 1, 0], [2, 2, 3, 0]], sid="u")
    full, clear = metrics.intent_prediction([r]), metrics.unambiguous([r])
    assert full["scored"] == 8 and full["accuracy"] == pytest.approx(4 / 8)
    assert clear["scored"] == 5 and clear["accuracy"] == pytest.approx(4 / 5)
    assert metrics.is_unambiguous(r).tolist() == [[False, False, False, True], [True, True, True, True]]


def test_intent_counts_and_majority_ties():
    assert metrics.intent_counts([np.array([[0, -1, 4], [4, 4, 1]])]).tolist() == [1, 1, 0, 0, 3]
    assert metrics.majority(np.array([2, 2, 0, 0, 1])) == 0  # a tie goes to the lowest index
    assert metrics.majority(np.array([0, 0, 0, 0, 5]), classes=metrics.MISSION_INDICES) is None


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
