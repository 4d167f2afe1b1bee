"""The results schema (eval/columns.py): registry lookups, the old metrics.json layout, the
per-scenario counts and the integer ECS / TTSS cells, on hand-made inputs."""

import dataclasses
import json
import math

import numpy as np
import pandas as pd
import pytest

from mrtgn.errors import MrtgnError
from mrtgn.eval import columns, evaluate, metrics
from mrtgn.eval.metrics import ScenarioResult
from mrtgn.eval.report import ResultRow, ResultTable, early_table
from mrtgn.eval.resulttable import Stat, fmt_count, fmt_share
from mrtgn.labels import INTENT_INDEX

SSS, NM = INTENT_INDEX["SSS"], INTENT_INDEX["NM"]

OLD_RESULT_PATHS = (
    ("ta_accuracy", ("ta_accuracy",)), ("ip_accuracy", ("ip_accuracy",)), ("ip_macro_f1", ("ip_macro_f1",)),
    ("ta_pair_precision", ("ta", "precision")), ("ta_pair_recall", ("ta", "recall")), ("ta_pair_f1", ("ta", "f1")),
    ("ta_ari", ("ta", "ari")), ("ip_mission_accuracy", ("ip_mission_accuracy",)),
    ("ip_unambiguous_accuracy", ("ip_unambiguous_accuracy",)),
    *((f"{p}/{m}", ("by_phase", p, m)) for p in ("1", "2", "3", "NM") for m in ("ta_accuracy", "ip_accuracy", "ta_pair_f1")),
    *((f"{e}/{c}", ("early", e, c)) for e in ("ecs", "ttss@3")
      for c in ("within_5", "within_10", "within_15", "within_20", "median", "never", "agents")),
)
"""results.csv as metrics version 3 wrote it: (header, path into the version-3 metrics.json)."""


def _early(within_5: int, agents: int) -> dict:
    return {"within_5": within_5, "within_10": within_5 + 1, "within_15": within_5 + 2, "within_20": within_5 + 3,
            "median": 2.0, "never": agents - within_5 - 3, "agents": agents, "earliness": 0.25}


def old_metrics() -> dict:
    """A version-3 metrics.json: the headline scores flat *and* nested, the confusion at the top."""
    phase = {p: {"ta_accuracy": 0.9 + i / 100, "ip_accuracy": 0.8 + i / 100, "ta_pair_f1": 0.7 + i / 100,
                 "ip_scored": 10} for i, p in enumerate(("1", "2", "3", "NM"))}
    phase["NM"]["ta_pair_f1"] = None
    return {
        "metrics_version": 3,
        "ta_accuracy": 0.96, "ta_pair_precision": 0.75, "ta_pair_recall": 0.6, "ta_pair_f1": 2 / 3, "ta_ari": 0.5,
        "ip_accuracy": 0.875, "ip_macro_f1": 0.8, "ip_mission_accuracy": 0.85, "ip_mission_macro_f1": 0.7,
        "ip_unambiguous_accuracy": 0.9,
        "confusion": [[7, 1], [0, 8]], "confusion_labels": ["SSS", "NM"],
        "ta": {"accuracy": 0.96, "precision": 0.75, "recall": 0.6, "f1": 2 / 3, "ari": 0.5, "exact_match": 0.25,
               "pairs": 100, "same_team_pairs": 20, "samples": 8},
        "ip": {"accuracy": 0.875, "macro_f1": 0.8, "f1": {"SSS": 0.9, "NM": 0.7}, "scored": 16},
        "ip_mission": {"accuracy": 0.85, "macro_f1": 0.7, "scored": 9, "confusion": [[7, 1], [0, 0]]},
        "ip_unambiguous": {"accuracy": 0.9, "macro_f1": 0.8, "scored": 12},
        "by_phase": phase,
        "early": {"ecs": _early(169, 200), "ttss@3": _early(150, 200), "k": 3},
        "counts": {"scenarios": 2, "agents": 200, "agent_samples": 16, "eligible_samples": 8, "pairs": 100},
        "split": "test", "observe": "full",
    }


# --- the registry -------------------------------------------------------------------------------


def test_registry_lookup_by_hand():
    m = columns.upgrade_metrics(old_metrics())
    assert columns.value(m, "ta_pair_f1") == pytest.approx(2 / 3)
    assert columns.value(m, "ip_accuracy") == 0.875 and columns.value(m, "ta_accuracy") == 0.96
    assert columns.value(m, "2/ip_accuracy") == pytest.approx(0.81)
    assert columns.value(m, "NM/ta_pair_f1") is None  # null in the file
    assert columns.lookup(m, "ecs/within_5") == 169 and isinstance(columns.lookup(m, "ecs/within_5"), int)
    assert columns.value(m, "ecs/within_5") == 169.0 and columns.value(m, "roles/purity") is None  # absent
    assert columns.value({"ta": {"accuracy": math.nan}}, "ta_accuracy") is None
    assert columns.value({"ta": None}, "ta_pair_f1") is None
    col = columns.column("ta_ari")
    assert (col.path, col.kind, col.scale, col.label, col.short) == (("ta", "ari"), "fraction", 1.0, "ARI", "ARI")
    assert columns.column("ip_accuracy").scale == 100.0
    assert columns.phase_column("overall", "ta_pair_f1") == "ta_pair_f1"
    assert columns.phase_column("3", "ip_accuracy") == "3/ip_accuracy"


def test_results_csv_names_are_kept_and_old_names_map():
    # the results.csv header of metrics version 3, column for column
    assert columns.RESULTS_CSV == tuple(name for name, _ in OLD_RESULT_PATHS)
    assert columns.results_csv_header()[:7] == ["variant", "model", "ablation", "k", "seed", "split", "observe"]
    for name, _ in OLD_RESULT_PATHS:
        assert columns.current_name(name) == name
    with pytest.raises(MrtgnError, match="unknown results column 'ip_acc'"):
        columns.current_name("ip_acc")
    assert set(columns.COMPARISON) <= set(columns.COLUMNS) and set(columns.HEADLINE) <= set(columns.COLUMNS)
    assert set(columns.ALIASES.values()) <= set(columns.COLUMNS)


# --- the old layout -----------------------------------------------------------------------------


def _old_value(m: dict, path: tuple[str, ...]) -> float | None:
    node = m
    for key in path:
        if not isinstance(node, dict) or key not in node:
            return None
        node = node[key]
    return None if node is None else float(node)


def test_old_layout_reads_to_the_same_figures(tmp_path):
    old = old_metrics()
    path = tmp_path / "metrics.json"
    path.write_text(json.dumps(old))
    m = columns.read_metrics(path)
    # every results.csv cell is the one version 3 wrote, from the version-3 paths
    want = ["" if v is None else repr(v) for v in (_old_value(old, p) for _, p in OLD_RESULT_PATHS)]
    assert columns.results_csv_cells(m) == want
    # each figure once: no flat copy left, the confusion under ip, counts without the TA copies
    assert not set(columns.FLAT_TO_NESTED) & set(m)
    assert m["ip"]["confusion"] == [[7, 1], [0, 8]] and m["ip"]["confusion_labels"] == ["SSS", "NM"]
    assert m["ip"]["f1"] == {"SSS": 0.9, "NM": 0.7} and m["ip_mission"]["macro_f1"] == 0.7
    assert m["ip_mission"]["confusion"] == [[7, 1], [0, 0]]
    assert m["counts"] == {"scenarios": 2, "agents": 200, "agent_samples": 16}
    assert m["ta"]["pairs"] == 100 and m["ta"]["samples"] == 8
    assert m["metrics_version"] == columns.METRICS_VERSION and m["upgraded_from"] == 3
    assert columns.upgrade_metrics(m) == m  # today's layout is read as is


def test_old_flat_only_file_and_missing_team_head():
    # a file with the flat keys only (versions 1-2 wrote fewer scores) and no team head
    m = columns.upgrade_metrics({"ta_accuracy": None, "ta": None, "ip_accuracy": 0.5, "confusion": [[1]]})
    assert m["ta"] is None and columns.value(m, "ta_accuracy") is None
    assert m["ip"] == {"accuracy": 0.5, "confusion": [[1]]} and columns.value(m, "ip_mission_accuracy") is None
    assert m["upgraded_from"] is None


def test_read_metrics_bad_file_is_one_line(tmp_path):
    bad = tmp_path / "metrics.json"
    bad.write_text("{oops")
    with pytest.raises(MrtgnError) as err:
        columns.read_metrics(bad)
    assert str(bad) in str(err.value) and "\n" not in str(err.value)


def test_reference_entry_reads_through_the_registry():
    alone = {"ta_accuracy": 0.886, "ta_pair_precision": None, "ta_pair_recall": 0.0, "ta_pair_f1": 0.0,
             "ta_ari": 0.125, "by_phase": {"1": {"ta_accuracy": 0.7, "ta_pair_f1": 0.0}}}
    ref = columns.reference_metrics(alone)
    assert columns.value(ref, "ta_accuracy") == 0.886 and columns.value(ref, "ta_ari") == 0.125
    assert columns.value(ref, "ta_pair_precision") is None and columns.value(ref, "1/ta_accuracy") == 0.7
    assert columns.value(ref, "ip_accuracy") is None
    floor = columns.reference_metrics({"intent": "NM", "ip_accuracy": 0.35, "ip_unambiguous_accuracy": None})
    assert columns.value(floor, "ip_accuracy") == 0.35 and floor["ip_unambiguous"] is None


# --- per-scenario counts --------------------------------------------------------------------------


def _result(sid, team, team_pred, intent_pred, observed) -> ScenarioResult:
    team = np.asarray(team, dtype=np.int64)
    shape = team.shape
    return ScenarioResult(scenario_id=sid, time=np.arange(shape[0], dtype=np.float64),
                          agent_ids=np.arange(shape[1]), observed=np.asarray(observed, bool), team=team,
                          intent=np.full(shape, SSS), phase=np.ones(shape, np.int64), role=np.full(shape, -1),
                          intent_pred=np.asarray(intent_pred, dtype=np.int64),
                          team_pred=None if team_pred is None else np.asarray(team_pred, dtype=np.int64))


def test_per_scenario_counts_by_hand():
    # s0: one team of 4 predicted 2 + 2: 6 pairs, tp 2 ({0,1}, {2,3}), fn 4; agent 2's intent wrong
    s0 = _result("s0", [[0, 0, 0, 0]], [[0, 0, 1, 1]], [[SSS, SSS, NM, SSS]], [[1, 1, 1, 1]])
    # s1 t0: (0,1) apart but predicted together (fp), (0,2) apart (tn), (1,2) together but split (fn);
    # t1: agent 2 unobserved, (0,1) apart (tn). Agent 1's intent wrong at t0.
    s1 = _result("s1", [[0, 1, 1], [0, 1, 1]], [[5, 5, 6], [5, 6, 6]], [[SSS, NM, SSS], [SSS, SSS, NM]],
                 [[1, 1, 1], [1, 1, 0]])
    rows = metrics.per_scenario([s0, s1])
    # every agent of _result is in phase 1: the phase-1 IP counts are the overall ones
    phases = [{"1": {"ip_correct": c, "ip_total": n}, "2": {"ip_correct": 0, "ip_total": 0},
               "3": {"ip_correct": 0, "ip_total": 0}, "NM": {"ip_correct": 0, "ip_total": 0}} for c, n in ((3, 4), (4, 5))]
    assert rows == [
        {"scenario_id": "s0", "ip_correct": 3, "ip_total": 4, "ta_correct": 2, "ta_total": 6,
         "pair_tp": 2, "pair_fp": 0, "pair_fn": 4, "by_phase": phases[0]},
        {"scenario_id": "s1", "ip_correct": 4, "ip_total": 5, "ta_correct": 2, "ta_total": 4,
         "pair_tp": 0, "pair_fp": 1, "pair_fn": 1, "by_phase": phases[1]},
    ]
    m = evaluate.score([s0, s1])
    assert m["per_scenario"] == rows
    # the pooled figures are the sums of the per-scenario counts
    assert m["ta"]["accuracy"] == pytest.approx(4 / 10) and m["ip"]["accuracy"] == pytest.approx(7 / 9)
    assert m["ta"]["f1"] == pytest.approx(2 * 2 / (2 * 2 + 1 + 5))
    no_head = _result("s2", [[0, 0]], None, [[SSS, SSS]], [[1, 1]])
    assert metrics.per_scenario([no_head]) == [{"scenario_id": "s2", "ip_correct": 2, "ip_total": 2, "ta_correct": None,
                                               "ta_total": None, "pair_tp": None, "pair_fp": None, "pair_fn": None,
                                               "by_phase": {**phases[0], "1": {"ip_correct": 2, "ip_total": 2}}}]


def test_per_scenario_phase_counts_sum_to_the_phase_ip():
    s0 = _result("s0", [[0, 0, 1, 2], [0, 0, 1, 2]], [[0, 0, 1, 2], [0, 0, 1, 2]],
                 [[SSS, NM, SSS, NM], [SSS, SSS, NM, NM]], [[1, 1, 1, 1], [1, 1, 1, 0]])
    s0 = dataclasses.replace(s0, phase=np.array([[1, 1, 2, 0], [2, 2, 3, 0]]),
                             intent=np.array([[SSS, SSS, SSS, NM], [SSS, SSS, SSS, NM]]))
    row = metrics.per_scenario([s0])[0]["by_phase"]
    # phase 1: agents 0, 1 at t0 (1 right); phase 2: agent 2 at t0, agents 0, 1 at t1 (3 right);
    # phase 3: agent 2 at t1 (wrong); NM: agent 3 at t0 (right; unobserved at t1)
    assert row == {"1": {"ip_correct": 1, "ip_total": 2}, "2": {"ip_correct": 3, "ip_total": 3},
                   "3": {"ip_correct": 0, "ip_total": 1}, "NM": {"ip_correct": 1, "ip_total": 1}}
    by_phase = metrics.by_phase([s0])
    for key, counts in row.items():
        assert by_phase[key]["ip_accuracy"] == pytest.approx(counts["ip_correct"] / counts["ip_total"])


def test_score_holds_each_figure_once_with_the_values_of_the_scoring_functions():
    s0 = _result("s0", [[0, 0, 0, 0]], [[0, 0, 1, 1]], [[SSS, SSS, NM, SSS]], [[1, 1, 1, 1]])
    s1 = _result("s1", [[0, 1, 1], [0, 1, 1]], [[5, 5, 6], [5, 6, 6]], [[SSS, NM, SSS], [SSS, SSS, NM]],
                 [[1, 1, 1], [1, 1, 0]])
    m = evaluate.score([s0, s1])
    ta, ip = metrics.team_assignment([s0, s1]), metrics.intent_prediction([s0, s1])
    assert m["ta"] == ta and m["ip"]["confusion"] == ip["confusion"] and m["ip"]["accuracy"] == ip["accuracy"]
    assert m["ip_mission"] == metrics.mission_only([s0, s1])
    assert not set(columns.FLAT_TO_NESTED) & set(m) and m["metrics_version"] == columns.METRICS_VERSION
    assert columns.value(m, "ta_pair_f1") == ta["f1"] and columns.value(m, "ip_macro_f1") == ip["macro_f1"]


# --- integer ECS / TTSS cells -----------------------------------------------------------------------


def test_counts_of_agents_are_integers_with_their_share():
    assert evaluate.agents_cell(169, 200) == "169 (84.5 %)" and evaluate.agents_cell(0, 0) == "0"
    assert fmt_count(Stat(169.0, None, 1, 1)) == "169"
    assert fmt_count(Stat(13.0, 0.0, 2, 2)) == "13"  # every seed agrees
    assert fmt_count(Stat(9.5, 2.1213, 2, 2)) == "9.5 ± 2.1"
    assert fmt_share(Stat(169.0, None, 1, 1), Stat(84.5, None, 1, 1)) == "169 (84.5 %)"
    row = ResultRow(variant="mr-tgn", model="mr-tgn", seed=0, split="test", observe="full",
                    metrics=columns.upgrade_metrics(old_metrics()))
    line = early_table(ResultTable([row], "test"), "full", "ecs").splitlines()[2]
    cells = [c.strip() for c in line.strip("|").split("|")]
    assert cells == ["MR-TGN", "169 (84.5 %); paper 8/13 (61.5 %)", "170 (85.0 %); paper 11/13 (84.6 %)",
                     "171 (85.5 %); paper 12/13 (92.3 %)", "172 (86.0 %); paper 13/13 (100.0 %)", "2.0",
                     "28 (14.0 %)", "200"]


def test_summary_early_table_counts_are_integers():
    m = columns.upgrade_metrics(old_metrics())
    m.update(reference=None, roles=None, early={**m["early"], "decision": {"accuracy": 0.5, "earliness": 0.2,
                                                                            "harmonic_mean": 0.6}})
    text = evaluate.summary_markdown(m, "t")
    assert "| ECS | 169 (84.5 %) | 170 (85.0 %) | 171 (85.5 %) | 172 (86.0 %) | 2.0 | 28 (14.0 %) | 200 | 0.25 |" in text
    assert "169.0" not in text


# --- the replay's truth: dataset.raw.densify with its checks ------------------------------------------


def _trajectory(rows):
    return pd.DataFrame(rows, columns=["scenario_id", "time", "agent_id", "x", "y", "z", "team_id", "intent",
                                       "phase", "role"])


def test_truth_from_trajectory_uses_densify_checks(tmp_path):
    from mrtgn.eval.replay import truth_from_trajectory

    rows = [("s", t, a, 1.0 * a, 2.0, 3.0, a // 2, "SSS", 1, "striker") for t in (0.0, 0.1) for a in (0, 1, 2)]
    truth = truth_from_trajectory(_trajectory(rows[:5]), tmp_path / "traj.parquet")
    assert truth.scenario_id == "s" and truth.active.tolist() == [[True, True, True], [True, True, False]]
    assert truth.team.tolist() == [[0, 0, 1], [0, 0, -1]] and truth.intent[1, 2] == -1 and truth.role[1, 2] == -1
    assert truth.position[1, 2].tolist() == [0.0, 0.0, 0.0] and truth.position[0, 1].tolist() == [1.0, 2.0, 3.0]
    assert truth.where == f"trajectory file {tmp_path / 'traj.parquet'}"
    for bad, field in ((rows + rows[-1:], "agent_id"), (rows + [("s", 0.35, 0, 0, 0, 0, 0, "SSS", 1, "striker")], "time"),
                       ([r[:7] + ("FOO",) + r[8:] for r in rows], "intent")):
        with pytest.raises(MrtgnError) as err:
            truth_from_trajectory(_trajectory(bad), tmp_path / "traj.parquet")
        text = str(err.value)
        assert text.startswith(f"{tmp_path / 'traj.parquet'}: {field}: ") and "\n" not in text
