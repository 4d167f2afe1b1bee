"""REPORT.md's intervals, comparisons, composition table and resolution note, and intervals.csv,
from hand-made metrics (no training): the study report path end to end."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from mrtgn import study as ex
from mrtgn.eval import interval_report, intervals
from test_study_run import TOY_SPEC, write_spec  # toy_graphs: conftest's shared toy graph folder

SPEC = TOY_SPEC.replace("seeds = [0]", 'seeds = [0, 1]\nablations = ["no-attention"]').replace(
    "k_sweep = [4, 8]\n", "") + "\n[output]\nplots = false\n"


def per_scenario(ids, correct, total=100):
    """Entries with ``correct[i]`` of ``total`` IP samples right, TA and phase-3 likewise."""
    return [{"scenario_id": sid, "ip_correct": c, "ip_total": total, "ta_correct": c, "ta_total": total,
             "pair_tp": c, "pair_fp": total - c, "pair_fn": 0,
             "by_phase": {p: {"ip_correct": c, "ip_total": total} for p in ("1", "2", "3", "NM")}}
            for sid, c in zip(ids, correct)]


def test_verdict_reads_the_interval_and_its_sign():
    iv = intervals.Interval
    assert interval_report.verdict(iv(0.02, 0.01, 0.03, None, None, 5, 1)) == "holds"
    assert interval_report.verdict(iv(-0.02, -0.03, -0.01, None, None, 5, 1)) == "reversed"
    assert interval_report.verdict(iv(0.02, -0.01, 0.05, None, None, 5, 1)) == "not decided"


def test_report_shows_intervals_and_paired_comparisons(tmp_path, toy_graphs):
    spec = ex.load_spec(write_spec(tmp_path, SPEC.format(graphs=toy_graphs)))
    plan = ex.plan_study(spec)
    out = tmp_path / "study"
    journal = ex.Journal(out)
    test_ids = json.loads((toy_graphs / "splits.json").read_text())["test"]
    ids = [f"x{i}" for i in range(6)]  # the per-scenario ids need not be the graph folder's
    base = np.array([60, 70, 80, 90, 95, 99])
    # MR-TGN = TGN + 5 samples per scenario on each seed: a constant gap, decided;
    # no-attention = MR-TGN + 1 on half the scenarios and - 1 on the other half: level on the
    # whole set, either way on a draw
    swing = np.array([1, 1, 1, -1, -1, -1])
    correct = {("mr-tgn", 0): base, ("mr-tgn", 1): base - 1, ("tgn", 0): base - 5, ("tgn", 1): base - 6,
               ("mr-tgn-no-attention", 0): base + swing, ("mr-tgn-no-attention", 1): base - 1 + swing}
    for job in plan.eval_jobs():
        c = correct[(job.variant, job.params["seed"])]
        m = {"ip": {"accuracy": c.sum() / 600}, "per_scenario": per_scenario(ids, c.tolist())}
        path = out / job.folder / "metrics.json"
        path.parent.mkdir(parents=True)
        path.write_text(json.dumps({"metrics_version": 5, **m}))
        journal.mark_started(job)
        journal.mark_done(job, ["metrics.json"], 0.0)
    report_path, _ = ex.write_study_report(plan, out, command="x")
    report = report_path.read_text()
    section = report.split("## Confidence intervals (95 %)")[1]
    assert "### test (6 scenarios), full history" in section
    lines = section.splitlines()
    diff = next(l for l in lines if l.startswith("| MR-TGN − TGN |"))
    # +5 samples of 100 on every scenario and seed: +5.0 pp, a zero-width interval, decided
    assert diff.split("|")[2].strip() == "**+5.0 [5.0, 5.0]** decided"
    assert diff.split("|")[3].strip() == "[5.0, 5.0]"  # the seeds' differences agree
    abl = next(l for l in lines if l.startswith("| MR-TGN − w/o Attention |"))
    cell = abl.split("|")[2].strip()
    assert cell.startswith("+0.0 [-") and "decided" not in cell and abl.split("|")[3].strip() == "[0.0, 0.0]"
    # the claims table answers each comparison: a constant +5 gap holds, a swing is not decided
    claims = {l.split("|")[1].strip() + " / " + l.split("|")[3].strip(): l.split("|")[7].strip()
              for l in lines if l.startswith("| MR-TGN > ")}
    assert claims == {"MR-TGN > TGN / full history": "holds", "MR-TGN > w/o Attention / full history": "not decided",
                      "MR-TGN > TGN / observation from phase 2": "holds",
                      "MR-TGN > w/o Attention / observation from phase 2": "not decided"}
    # the figure table: MR-TGN's pooled IP per seed 494 / 600 and 488 / 600 -> mean 81.8 %
    mr = next(l for l in lines if l.startswith("| MR-TGN |"))
    assert mr.split("|")[2].strip().startswith("81.8 [")
    # the note on what the split resolves, and the composition table from the graph files
    assert "**What the `test` split can resolve:** on its 6 scenarios the paired 95 % interval of MR-TGN − TGN" in report
    assert "a half-width of 0.00 pp" in report
    comp = next(l for l in report.splitlines() if l.startswith("| `test` split |"))
    assert comp.split("|")[2].strip() == str(len(test_ids))
    rows = list(csv.DictReader(open(out / "intervals.csv")))
    d = next(r for r in rows if r["kind"] == "difference" and r["minus"] == "tgn" and r["figure"] == "ip_accuracy"
             and r["observe"] == "full")
    assert float(d["estimate"]) == pytest.approx(0.05) and d["decided"] == "true" and d["seeds"] == "2" and d["scenarios"] == "6"
    # the CSV's figures are those of eval/intervals.py on the same counts
    f = next(r for r in rows if r["kind"] == "figure" and r["variant"] == "tgn" and r["figure"] == "ip_accuracy"
             and r["observe"] == "full")
    counts = np.stack([np.stack([correct[("tgn", s)], np.full(6, 100)], -1) for s in (0, 1)]).astype(float)
    want = intervals.figure_interval(counts, intervals.FIGURES["ip_accuracy"])
    assert (float(f["low"]), float(f["high"])) == (want.low, want.high)
    assert {r["figure"] for r in rows} == set(interval_report.REPORT_FIGURES)
