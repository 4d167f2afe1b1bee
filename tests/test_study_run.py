"""`mrtgn experiment`: spec validation, study planning, a toy study end to end, resume after an
interrupted run, and REPORT.md's mean +- std cells against values worked out by hand."""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from mrtgn.cli import app
from mrtgn.errors import MrtgnError
from mrtgn import study as ex
from mrtgn.study import plan as study_plan
from mrtgn.eval.report import ResultRow, ResultTable, fmt_stat, render_report, seed_stat

TOY_SPEC = """
name = "toy"
models = ["tgn", "mr-tgn"]
seeds = [0]
k_sweep = [4, 8]
protocols = ["full", "from-phase-2"]

[data]
graphs = "{graphs}"

[train]
epochs = 1
batch_size = 4
num_threads = 1  # the same in sequential and parallel studies (bit-identical training)

[model]
embed_dim = 8
memory_dim = 8
message_dim = 8
num_heads = 2
team_dim = 4
"""


def write_spec(folder: Path, text: str, name: str = "spec.toml") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def toy_study(toy_graphs, tmp_path_factory):
    """The toy study run once, uninterrupted, through the CLI."""
    root = tmp_path_factory.mktemp("study")
    spec = write_spec(root, TOY_SPEC.format(graphs=toy_graphs))
    res = CliRunner().invoke(app, ["experiment", str(spec), "--out", str(root / "out")])
    assert res.exit_code == 0, res.output
    return spec, root / "out", res


# --- spec validation ----------------------------------------------------------------------------


BAD_SPECS = [
    ("colour = 1\n", "colour"),  # unknown top-level key
    ("[train]\nepochz = 1\n", "train.epochz"),  # unknown [train] key
    ("[train]\nepochs = \"3\"\n", "train.epochs"),  # wrong type
    ("[train]\nepochs = 0\n", "train.epochs"),  # TrainConfig's own check
    ("[train]\nseed = 1\n", "train.seed"),  # owned by the study's seeds list
    ("[model]\nuse_attention = 1\n", "model.use_attention"),  # int for a bool
    ("[output]\nformat = \"html\"\n", "output.format"),
]


@pytest.mark.parametrize("extra, key", BAD_SPECS)
def test_bad_spec_keys_exit_2_naming_file_and_key(tmp_path, toy_graphs, extra, key):
    base = f'name = "x"\nmodels = ["tgn"]\n'
    tables = f'[data]\ngraphs = "{toy_graphs}"\n'
    text = base + extra + tables if not extra.startswith("[") else base + tables + extra
    spec = write_spec(tmp_path, text)
    res = CliRunner().invoke(app, ["experiment", str(spec), "--out", str(tmp_path / "out")])
    assert res.exit_code == 2, res.output
    line = res.output.strip()
    assert "\n" not in line and str(spec) in line and key in line
    assert not (tmp_path / "out").exists()  # nothing written before the spec is valid


@pytest.mark.parametrize("body, key", [
    ('models = ["tgn", "transformer"]', "models"),  # unknown model name
    ('models = ["tgn"]\nablations = ["no-legs"]', "ablations"),
    ('models = ["tgn"]\nprotocols = ["half"]', "protocols"),
    ('models = ["tgn"]\nsplits = ["holdout"]', "splits"),
    ('models = ["tgn"]\nseeds = [0, 0]', "seeds"),
    ('models = ["tgn"]\nseeds = "0"', "seeds"),
    ('models = ["tgn"]\nk_sweep = [0]', "k_sweep"),
    ('models = []', "models"),
])
def test_bad_spec_values(tmp_path, toy_graphs, body, key):
    spec = write_spec(tmp_path, f'name = "x"\n{body}\n[data]\ngraphs = "{toy_graphs}"\n')
    with pytest.raises(MrtgnError) as err:
        ex.load_spec(spec)
    assert err.value.field == key or err.value.field.startswith(key + "[")
    assert err.value.path == str(spec)


def test_bad_data_table(tmp_path, toy_graphs):
    for body, key in [("", "data"), (f'graphs = "{toy_graphs}"\nrecipe = "a.toml"', "data"),
                      (f'graphs = "{toy_graphs}"\ncount = 3', "data.count"), ("graphs = 3", "data.graphs")]:
        spec = write_spec(tmp_path, f'name = "x"\nmodels = ["tgn"]\n[data]\n{body}\n')
        with pytest.raises(MrtgnError) as err:
            ex.load_spec(spec)
        assert err.value.field == key, body
    spec = write_spec(tmp_path, 'name = "x"\nmodels = ["tgn"]\n')
    with pytest.raises(MrtgnError, match="missing"):
        ex.load_spec(spec)
    not_graphs = tmp_path / "empty"
    not_graphs.mkdir()
    spec = write_spec(tmp_path, f'name = "x"\nmodels = ["tgn"]\n[data]\ngraphs = "{not_graphs}"\n')
    with pytest.raises(MrtgnError, match="not a graph folder"):
        ex.plan_study(ex.load_spec(spec))


def test_cli_bad_spec_file_and_bad_override(tmp_path, toy_graphs):
    runner = CliRunner()
    res = runner.invoke(app, ["experiment", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and "not found" in res.output
    broken = write_spec(tmp_path, "name = [\n")
    res = runner.invoke(app, ["experiment", str(broken), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and "TOML" in res.output
    spec = write_spec(tmp_path, TOY_SPEC.format(graphs=toy_graphs), "ok.toml")
    res = runner.invoke(app, ["experiment", str(spec), "--out", str(tmp_path / "o"), "--epochs", "0"])
    assert res.exit_code == 2 and "train.epochs" in res.output


def test_shipped_specs_load():
    root = Path(__file__).resolve().parent.parent / "scenarios" / "experiments"
    paper = ex.load_spec(root / "paper.toml")
    assert paper.models == ("gat", "attn-lstm", "gnn-bilstm", "stgcn", "dysat", "tgn", "mr-tgn")
    assert paper.ablations == tuple(ex.ABLATIONS) and paper.seeds == (0, 1, 2)
    assert paper.k_sweep == (2, 4, 6, 8, 10, 12) and paper.protocols == ("full", "from-phase-2")
    assert paper.train["epochs"] == 100
    variants = ex.plan_variants(paper)
    assert len(variants) == 7 + 4 + 5  # K = 8 is the full MR-TGN
    small = ex.load_spec(root / "small.toml")
    assert len(small.models) == 2 and len(small.ablations) == 1 and len(small.k_sweep) == 2
    assert small.data.count is not None and small.train["epochs"] <= 3
    assert paper.with_train_overrides(epochs=3).train["epochs"] == 3
    memory = ex.load_spec(root / "memory-models-30.toml")
    assert memory.models == ("tgn", "mr-tgn") and memory.splits == ("test", "val")
    assert memory.train["epochs"] == 30 and len(ex.plan_variants(memory)) == 2
    robustness = ex.plan_study(ex.load_spec(root / "robustness.toml"))  # the benchmark as the trackers see it
    assert [(j.job_id, j.depends) for j in robustness.jobs if j.job_id.startswith("eval-sets/")] == [
        ("eval-sets/benchmark-tracker-25m-1hz/simulate", ()),
        ("eval-sets/benchmark-tracker-25m-1hz/graphs", ("eval-sets/benchmark-tracker-25m-1hz/simulate",)),
        ("eval-sets/benchmark-tracker-50m-2s/graphs", ("eval-sets/benchmark-tracker-25m-1hz/simulate",))]
    bench = {(j.variant, j.observation) for j in robustness.eval_set_jobs() if j.eval_set.startswith("benchmark")}
    assert bench == {("mr-tgn", "tracker-25m-1hz"), ("mr-tgn.tracker-25m-1hz", "tracker-25m-1hz"),
                     ("tgn.tracker-25m-1hz", "tracker-25m-1hz"), ("mr-tgn.tracker-50m-2s", "tracker-50m-2s")}


# --- planning -----------------------------------------------------------------------------------


def test_plan_merges_identical_variants_and_orders_jobs(tmp_path, toy_graphs):
    text = TOY_SPEC.format(graphs=toy_graphs).replace('seeds = [0]', 'seeds = [0, 1]\nablations = ["no-attention"]')
    plan = ex.plan_study(ex.load_spec(write_spec(tmp_path, text)))
    names = [v.name for v in plan.variants]
    assert names == ["tgn", "mr-tgn", "mr-tgn-no-attention", "mr-tgn-k4"]
    full = plan.variants[1]
    assert full.tables == {"models", "ablations", "k_sweep"} and full.k == 8 and full.ablation == "full"
    assert plan.variants[3].overrides == {"num_prototypes": 4}
    kinds = [j.kind for j in plan.jobs]
    assert kinds == ["train"] * 8 + ["evaluate"] * 16  # 4 variants x 2 seeds, x 2 protocols
    assert len({j.folder for j in plan.jobs}) == len(plan.jobs)  # one folder per job
    assert len({j.hash for j in plan.jobs}) == len(plan.jobs)
    # a changed [train] table changes every job's hash (training and, through it, evaluation)
    other = ex.plan_study(ex.load_spec(write_spec(tmp_path, text.replace("epochs = 1", "epochs = 2"), "b.toml")))
    assert all(a.hash != b.hash for a, b in zip(plan.jobs, other.jobs))
    assert [a.job_id for a in plan.jobs] == [b.job_id for b in other.jobs]


def test_new_metrics_rerun_the_evaluations_not_the_trainings(tmp_path, toy_graphs, monkeypatch):
    spec = ex.load_spec(write_spec(tmp_path, TOY_SPEC.format(graphs=toy_graphs)))
    plan = ex.plan_study(spec)
    monkeypatch.setattr(study_plan, "METRICS_VERSION", study_plan.METRICS_VERSION + 1)
    newer = ex.plan_study(spec)
    for a, b in zip(plan.jobs, newer.jobs):
        assert (a.hash == b.hash) == (a.kind == "train"), a.job_id


def test_plan_with_a_simulation_recipe(tmp_path):
    recipe = Path(__file__).resolve().parent.parent / "scenarios" / "default.toml"
    text = f'name = "r"\nmodels = ["tgn"]\n[data]\nrecipe = "{recipe}"\ncount = 4\nworkers = 2\n'
    plan = ex.plan_study(ex.load_spec(write_spec(tmp_path, text)))
    sim, graphs, train = plan.jobs[:3]
    assert (sim.job_id, sim.folder, sim.params["count"]) == ("data/simulate", "data/raw", 4)
    assert (graphs.job_id, graphs.folder, graphs.depends) == ("data/graphs", "data/graphs", ("data/simulate",))
    assert train.depends == ("data/graphs",) and plan.graph_dir == Path("data/graphs")
    assert all(j.depends[-1] == "data/graphs" for j in plan.jobs[2:])
    # workers change the wall time, not the data: same hashes; a changed count changes them all
    same = ex.plan_study(ex.load_spec(write_spec(tmp_path, text.replace("workers = 2", "workers = 1"), "b.toml")))
    assert [j.hash for j in same.jobs] == [j.hash for j in plan.jobs]
    other = ex.plan_study(ex.load_spec(write_spec(tmp_path, text.replace("count = 4", "count = 5"), "c.toml")))
    assert all(a.hash != b.hash for a, b in zip(plan.jobs, other.jobs))


# --- a toy study end to end ---------------------------------------------------------------------


def read_results(out: Path) -> list[dict[str, str]]:
    with open(out / "results.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def test_toy_study_end_to_end(toy_study):
    _spec, out, res = toy_study
    assert "9 job(s) run, 0 already done" in res.output  # 3 trainings, 6 evaluations
    rows = read_results(out)
    assert sorted((r["variant"], r["observe"]) for r in rows) == sorted(
        (v, o) for v in ("tgn", "mr-tgn", "mr-tgn-k4") for o in ("full", "from-phase-2"))
    for r in rows:
        assert 0.0 <= float(r["ip_accuracy"]) <= 1.0
        metrics = json.loads((out / "runs" / r["variant"] / "seed-0" / "eval" / f"test-{r['observe']}"
                              / "metrics.json").read_text())
        assert float(r["ip_accuracy"]) == metrics["ip"]["accuracy"]
    journal = json.loads((out / "journal.json").read_text())["jobs"]
    assert len(journal) == 9 and all(e["status"] == "done" for e in journal.values())
    report = (out / "REPORT.md").read_text()
    for heading in ("## Targets", "## Headline scores, full history", "## Headline scores, observation from phase 2",
                    "## Phase-wise TA and IP accuracy, full history",
                    "## Phase-wise TA and IP accuracy, observation from phase 2",
                    "## Same-team pair F1 by phase (%), full history",
                    "## Sensitivity to the number of role prototypes K", "### ECS", "### TTSS@3"):
        assert heading in report
    assert "mrtgn experiment" in report and "1 for every run" in report and "CPU" in report
    assert "Reduced training: at most 1 epoch(s) per run instead of the paper's 100 on CPU" in report
    assert "## Latent roles (full history)" in report
    # the label-only reference rows, from the evaluations' metrics.json, in the main tables
    ref = json.loads((out / "runs" / "tgn" / "seed-0" / "eval" / "test-full" / "metrics.json").read_text())["reference"]
    headline = report.split("## Headline scores, full history")[1].split("\n## ")[0]
    alone = ref["every_agent_alone"]
    assert f"| *Reference: every agent alone* (TA floor) | {100 * alone['ta_accuracy']:.1f} | -- | 0.0 | 0.0 |" in headline
    maj = ref["majority_class"]
    assert f"| *Reference: majority class ({maj['intent']}, training split)* (IP floor) |" in headline
    assert (f"| {100 * maj['ip_accuracy']:.1f} | {100 * maj['ip_mission_accuracy']:.1f} | "
            f"{100 * maj['ip_unambiguous_accuracy']:.1f} | -- |") in headline
    assert all(r["ta_pair_f1"] != "" and r["ip_mission_accuracy"] != "" and r["ip_unambiguous_accuracy"] != ""
               for r in rows)
    for png in ("validation_accuracy", "accuracy_vs_samples", "cumulative_ecs", "ttss3_heatmap", "role_usage",
                "k_sweep_ecs_ttss"):
        path = out / "plots" / f"{png}.png"
        assert path.stat().st_size > 1000 and f"(plots/{png}.png)" in report


def test_rerun_of_finished_study_does_nothing(toy_study):
    spec, out, _ = toy_study
    before = {p: p.stat().st_mtime_ns for p in out.rglob("metrics.json")}
    # a lock left by a killed run (dead pid) is taken over ...
    dead = subprocess.Popen(["true"])
    dead.wait()
    (out / ex.LOCK).write_text(str(dead.pid))
    res = CliRunner().invoke(app, ["experiment", str(spec), "--out", str(out)])
    assert res.exit_code == 0 and "0 job(s) run, 9 already done" in res.output
    assert {p: p.stat().st_mtime_ns for p in out.rglob("metrics.json")} == before
    assert not (out / ex.LOCK).exists()
    # ... a live one is not: two studies never write one folder at once
    (out / ex.LOCK).write_text(str(os.getpid()))
    res = CliRunner().invoke(app, ["experiment", str(spec), "--out", str(out)])
    assert res.exit_code == 2 and "another experiment" in res.output
    (out / ex.LOCK).unlink()


def test_resume_after_interrupted_study(toy_graphs, toy_study, tmp_path, monkeypatch):
    """A job raising midway leaves finished jobs alone; the re-run trains nothing twice and ends
    with exactly the rows of an uninterrupted study (training is deterministic on CPU)."""
    calls: list[str] = []
    real = dict(ex.JOB_KINDS)
    failing = [True]

    def counting(kind):
        def run(job, ctx):
            calls.append(job.job_id)
            if job.job_id == "eval/mr-tgn/seed-0/test-full" and failing[0]:
                raise RuntimeError("killed")
            return real[kind].run(job, ctx)
        return run

    for kind in ("train", "evaluate"):
        monkeypatch.setitem(ex.JOB_KINDS, kind, dataclasses.replace(real[kind], run=counting(kind)))
    # the toy study's tgn and mr-tgn runs, under one protocol (same training jobs, same hashes)
    text = TOY_SPEC.format(graphs=toy_graphs).replace("k_sweep = [4, 8]", "k_sweep = [8]")
    spec = ex.load_spec(write_spec(tmp_path, text.replace('["full", "from-phase-2"]', '["full"]')))
    out = tmp_path / "out"
    with pytest.raises(RuntimeError, match="killed"):
        ex.run_study(spec, out)
    assert calls == ["train/tgn/seed-0", "train/mr-tgn/seed-0", "eval/tgn/seed-0/test-full",
                     "eval/mr-tgn/seed-0/test-full"]
    assert not (out / "runs/mr-tgn/seed-0/eval/test-full/metrics.json").exists()
    done_eval = out / "runs/tgn/seed-0/eval/test-full/metrics.json"
    stamp = done_eval.stat().st_mtime_ns

    failing[0] = False
    calls.clear()
    result = ex.run_study(spec, out)
    assert calls == list(result.ran) == ["eval/mr-tgn/seed-0/test-full"]  # no training redone
    assert len(result.skipped) == 3 and done_eval.stat().st_mtime_ns == stamp
    _, full_out, _ = toy_study
    expected = [r for r in read_results(full_out) if r["observe"] == "full" and r["variant"] != "mr-tgn-k4"]
    assert read_results(out) == expected  # same rows as the uninterrupted study, none duplicated

    # a job whose output went missing counts as not done and is redone, alone
    done_eval.unlink()
    calls.clear()
    ex.run_study(spec, out)
    assert calls == ["eval/tgn/seed-0/test-full"] and read_results(out) == expected

    # more epochs: every training continues from its last checkpoint, every evaluation reruns
    before = (out / "runs/tgn/seed-0/metrics.csv").read_text().splitlines()
    calls.clear()
    ex.run_study(spec.with_train_overrides(epochs=2), out)
    assert len(calls) == 4
    after = (out / "runs/tgn/seed-0/metrics.csv").read_text().splitlines()
    assert len(after) == 3 and after[:2] == before  # header + epoch 1 kept, epoch 2 added
    assert "resume after epoch 1" in (out / "runs/tgn/seed-0/train.log").read_text()
    assert "2 for every run (configured 2)" in (out / "REPORT.md").read_text()


def test_study_killed_with_sigkill_resumes(toy_graphs, toy_study, tmp_path):
    """A real ``kill -9`` of ``mrtgn experiment`` once some jobs are done: the re-run skips them,
    takes over the dead process's lock and ends with the uninterrupted study's rows."""
    spec = write_spec(tmp_path, TOY_SPEC.format(graphs=toy_graphs))
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "mrtgn.cli", "experiment", str(spec), "--out", str(out)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    journal = out / "journal.json"
    deadline = time.monotonic() + 120
    done_at_kill: set[str] = set()
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if journal.is_file():
                entries = json.loads(journal.read_text())["jobs"]
                done_at_kill = {k for k, e in entries.items() if e["status"] == "done"}
                if len(done_at_kill) >= 2:
                    break
            time.sleep(0.05)
    finally:
        proc.kill()
        proc.wait()
    assert proc.returncode == -9, "the study finished before it could be killed"
    assert 2 <= len(done_at_kill) < 9 and (out / ex.LOCK).exists()
    res = CliRunner().invoke(app, ["experiment", str(spec), "--out", str(out)])
    assert res.exit_code == 0, res.output
    skipped = int(re.search(r"(\d+) already done", res.output).group(1))
    assert skipped >= len(done_at_kill)
    _, full_out, _ = toy_study
    assert read_results(out) == read_results(full_out)


def test_parallel_study_gives_the_same_results(toy_graphs, toy_study, tmp_path):
    spec = ex.load_spec(write_spec(tmp_path, TOY_SPEC.format(graphs=toy_graphs)))
    result = ex.run_study(spec, tmp_path / "out", workers=2)
    assert len(result.ran) == 9 and not result.skipped
    _, full_out, _ = toy_study
    assert read_results(tmp_path / "out") == read_results(full_out)
    with pytest.raises(MrtgnError, match="workers"):
        ex.run_study(spec, tmp_path / "out", workers=0)


# --- REPORT.md from fake metrics ----------------------------------------------------------------


FAKE_REFERENCE = {
    "every_agent_alone": {"ta_accuracy": 0.886, "ta_pair_precision": None, "ta_pair_recall": 0.0, "ta_pair_f1": 0.0,
                          "ta_ari": 0.125, "ta_exact_match": 0.1,
                          "by_phase": {"1": {"ta_accuracy": 0.70, "ta_pair_f1": 0.0},
                                       "2": {"ta_accuracy": 0.71, "ta_pair_f1": 0.0},
                                       "3": {"ta_accuracy": 0.72, "ta_pair_f1": 0.0},
                                       "NM": {"ta_accuracy": 1.0, "ta_pair_f1": None}}},
    "majority_class": {"intent": "NM", "source": "training split", "ip_accuracy": 0.35, "ip_mission_accuracy": 0.0,
                       "ip_unambiguous_accuracy": 0.39,
                       "by_phase": {"1": {"ip_accuracy": 0.0}, "2": {"ip_accuracy": 0.0}, "3": {"ip_accuracy": 0.0},
                                    "NM": {"ip_accuracy": 1.0}}},
    "majority_mission_class": {"intent": "SSS", "source": "training split", "ip_accuracy": 0.20,
                               "ip_mission_accuracy": 0.31, "ip_unambiguous_accuracy": 0.15,
                               "by_phase": {"1": {"ip_accuracy": 0.40}, "2": {"ip_accuracy": 0.30},
                                            "3": {"ip_accuracy": 0.25}, "NM": {"ip_accuracy": 0.0}}},
}


def fake_metrics(ip: float, ta: float | None, ecs_within_5: int, f1: float | None = None) -> dict:
    phase = {p: {"ta_accuracy": ta, "ip_accuracy": ip, "ta_pair_f1": None if ta is None else f1}
             for p in ("1", "2", "3", "NM")}
    early = {name: {"within_5": ecs_within_5, "within_10": 10, "within_15": 12, "within_20": 13,
                    "median": 4.0, "never": 0, "agents": 13} for name in ("ecs", "ttss@3")}
    early["per_agent"] = [{"scenario_id": "s", "agent_id": i, "ecs": i, "ttss@3": i + 1} for i in range(3)]
    pairs = None if ta is None else {"accuracy": ta, "precision": f1, "recall": f1, "f1": f1,
                                     "ari": None if f1 is None else f1 - 0.1}
    return {"ta_accuracy": ta, "ip_accuracy": ip, "ip_macro_f1": ip - 0.1, "ip_mission_accuracy": ip - 0.02,
            "ip_unambiguous_accuracy": ip + 0.04,
            "ta": pairs, "by_phase": phase, "early": early, "reference": FAKE_REFERENCE}


def test_report_cells_are_mean_and_std_over_seeds_by_hand(tmp_path, toy_graphs):
    text = TOY_SPEC.format(graphs=toy_graphs).replace(
        'seeds = [0]', 'seeds = [0, 1]\nablations = ["no-team-head"]').replace("k_sweep = [4, 8]", "k_sweep = [8]")
    spec = ex.load_spec(write_spec(tmp_path, text))
    plan = ex.plan_study(spec)
    out = tmp_path / "study"
    journal = ex.Journal(out)
    # by hand: MR-TGN IP 0.90 / 0.94 -> mean 92.0, sample std sqrt(((90-92)^2 + (94-92)^2) / 1) = 2.83
    # TA 0.98 / 1.00 -> 99.0 +- 1.41; TGN IP 0.80 / 0.81 -> 80.5 +- 0.71; ECS within 5: 8 / 11 -> 9.5 +- 2.1
    # pair F1 0.88 / 0.94 -> 91.0 +- 4.2 (0.910 +- 0.042 in the target); ARI = F1 - 0.1
    values = {("mr-tgn", 0): (0.90, 0.98, 8, 0.88), ("mr-tgn", 1): (0.94, 1.00, 11, 0.94),
              ("tgn", 0): (0.80, 0.90, 6, 0.5), ("tgn", 1): (0.81, 0.92, 6, 0.5),
              ("mr-tgn-no-team-head", 0): (0.93, None, 7, None), ("mr-tgn-no-team-head", 1): (0.95, None, 7, None)}
    for job in plan.eval_jobs():
        ip, ta, w5, f1 = values[(job.variant, job.params["seed"])]
        if job.params["observe"] == "from-phase-2":
            ip -= 0.05
        path = out / job.folder / "metrics.json"
        path.parent.mkdir(parents=True)
        metrics = fake_metrics(ip, ta, w5, f1)
        if job.variant == "mr-tgn":  # purity 0.5 / 0.7 -> 60.0 +- 14.1; NMI 0.2 / 0.4 -> 0.300 +- 0.141
            metrics["roles"] = {"effective_number": 3.0, "purity": 0.5 + 0.2 * job.params["seed"],
                                "nmi": 0.2 + 0.2 * job.params["seed"], "contingency": [[1, 0], [0, 1]],
                                "role_names": ["striker", "decoy"]}
        path.write_text(json.dumps(metrics))
        journal.mark_started(job)
        journal.mark_done(job, ["metrics.json"], 0.0)
    report_path, csv_path = ex.write_study_report(plan, out, command="mrtgn experiment x --out y")
    report = report_path.read_text()
    lines = report.splitlines()

    def row(section: str, label: str) -> list[str]:
        start = lines.index(section)
        line = next(l for l in lines[start:] if l.startswith(f"| {label} |"))
        return [c.strip() for c in line.strip("|").split("|")]

    full = row("## Phase-wise TA and IP accuracy, full history", "MR-TGN")
    # Phase 1 TA, Phase 1 IP ... with the paper's figure in parentheses
    assert full[1] == "99.0 ± 1.4 (96.3)" and full[2] == "92.0 ± 2.8 (78.9)"
    assert full[-1] == "92.0 ± 2.8 (92.7)" and full[7] == "99.0 ± 1.4"  # NM: no paper figure
    tgn = row("## Phase-wise TA and IP accuracy, full history", "TGN")
    assert tgn[-1] == "80.5 ± 0.7 (91.5)"
    p2 = row("## Phase-wise TA and IP accuracy, observation from phase 2", "MR-TGN")
    assert p2[2] == "87.0 ± 2.8 (90.6)" and len(p2) == 1 + 2 * 4
    # the reference rows at the foot of the phase table (one value each: labels only, no seeds)
    alone = row("## Phase-wise TA and IP accuracy, full history", "*Reference: every agent alone* (TA floor)")
    assert alone[1:] == ["70.0", "--", "71.0", "--", "72.0", "--", "100.0", "--", "88.6", "--"]
    nm = row("## Phase-wise TA and IP accuracy, full history", "*Reference: majority class (NM, training split)* (IP floor)")
    assert nm[1:] == ["--", "0.0", "--", "0.0", "--", "0.0", "--", "100.0", "--", "35.0"]
    head = row("## Headline scores, full history", "MR-TGN")
    assert head[1:] == ["99.0 ± 1.4 (96.7)", "91.0 ± 4.2", "91.0 ± 4.2", "91.0 ± 4.2", "0.810 ± 0.042",
                        "92.0 ± 2.8 (92.7)", "90.0 ± 2.8", "96.0 ± 2.8", "82.0 ± 2.8"]
    assert row("## Headline scores, full history", "*Reference: every agent alone* (TA floor)")[1:] == [
        "88.6", "--", "0.0", "0.0", "0.125", "--", "--", "--", "--"]
    assert row("## Headline scores, full history",
               "*Reference: majority mission intent (SSS, training split)* (mission-only IP floor)")[1:] == [
        "--", "--", "--", "--", "--", "20.0", "31.0", "15.0", "--"]
    assert row("## Headline scores, observation from phase 2", "TGN")[6] == "75.5 ± 0.7 (90.8)"
    f1_rows = row("## Same-team pair F1 by phase (%), full history", "MR-TGN")
    assert f1_rows[1:] == ["91.0 ± 4.2"] * 4  # phases 1-3 and overall, no NM column
    assert row("## Same-team pair F1 by phase (%), full history", "*Reference: every agent alone* (TA floor)")[1:] == [
        "0.0"] * 4
    ablation = row("## Ablation (full history)", "w/o Team Assignment Head")
    assert ablation[1:] == ["94.00 ± 1.41", "89.43 ± 0.56", "--", "84.00 ± 1.41", "--", "92.00 ± 1.41", "98.00 ± 1.41"]
    assert row("## Ablation (full history)", "MR-TGN (Full)")[1:3] == ["92.00 ± 2.83", "92.73 ± 0.37"]
    ecs = row("### ECS", "MR-TGN")
    # counts of agents with their share of the 13 agents (8/13 = 61.5 %, 11/13 = 84.6 % -> 73.1 +- 16.3)
    assert ecs[1] == "9.5 ± 2.1 (73.1 ± 16.3 %); paper 8/13 (61.5 %)" and ecs[7] == "13"
    assert ecs[2] == "10 (76.9 %); paper 11/13 (84.6 %)" and ecs[6] == "0 (0.0 %)"
    k8 = row("## Sensitivity to the number of role prototypes K (full history)", "8 (paper's choice)")
    assert k8[1] == "92.0 ± 2.8"
    assert row("## Latent roles (full history)", "MR-TGN")[1:] == ["8", "3.0 ± 0.0", "60.0 ± 14.1", "0.300 ± 0.141"]
    assert "| TGN |" not in report.split("## Latent roles")[1].split("##")[0]  # no role module
    # targets, stated plainly with the numbers
    assert "**missed**: MR-TGN IP >= 93 % (full history): 92.00 ± 2.83 % (mean over 2 seed(s))" in report
    assert "**missed**: MR-TGN IP >= 92 % (observed from phase 2): 87.00 ± 2.83 %" in report
    assert ("**met**: MR-TGN TA >= 97.5 % with same-team pair F1 >= 0.90 (full history): TA 99.00 ± 1.41 %, "
            "pair F1 0.910 ± 0.042 (mean over 2 seed(s)); every agent alone: TA 88.60 %") in report
    assert "**missed**: MR-TGN phase-3 IP >= 96 % (full history): 92.00 ± 2.83 %" in report
    # 92.0 - 2.83 > 80.5 + 0.71 and 87.0 - 2.83 > 75.5 + 0.71: ahead outside the spread in both
    assert re.search(r"\*\*met\*\*: MR-TGN ahead of TGN on IP in both protocols, outside the seed spread .*"
                     r"IP full: MR-TGN 92.00 ± 2.83 vs TGN 80.50 ± 0.71; IP from-phase-2: MR-TGN 87.00", report)
    assert "**missed**: every ablation below the full model" in report  # 94.0 > 92.0
    assert "Incomplete study: 6 job(s) not finished" in report  # the trainings were never run
    rows = list(csv.DictReader(open(csv_path)))
    assert len(rows) == 12 and {r["seed"] for r in rows} == {"0", "1"}


def test_seed_stat_and_formatting():
    assert seed_stat([None, None]) is None and fmt_stat(None) == "--"
    one = seed_stat([0.5])
    assert one.std is None and fmt_stat(one) == "0.5"
    two = seed_stat([1.0, None, 3.0])  # a missing value is left out, not counted as 0
    assert two.n == 2 and two.of == 3 and two.mean == 2.0 and abs(two.std - 2 ** 0.5) < 1e-12
    assert fmt_stat(two) == "2.0 ± 1.4 [2/3 seeds]"
    rows = [ResultRow("gat", "gat", 0, "test", "full", {"ta": {"accuracy": 0.5}, "ip": {"accuracy": 0.25}})]
    table = ResultTable(rows, "test")
    assert table.select(observe="full", variant="gat") == rows and table.select(observe="from-phase-2") == []
    from mrtgn.eval.report import ReportContext

    ctx = ReportContext(title="t", command="c", code_version="v", date="d", device="CPU", epochs={"gat": [2]},
                        configured_epochs=2, seeds=[0], data="x", split="test")
    text = render_report(rows, ctx)
    # no by_phase in the metrics: phase cells are "--" (paper figure kept), Overall has the value
    assert "| GAT | -- (95.0) | -- (70.1) |" in text and "| 50.0 (89.0) | 25.0 (79.1) |" in text
    assert "2 for every run (configured 2)" in text


def _rows(values: dict[tuple[str, str], list[float]]) -> ResultTable:
    rows = [ResultRow(variant, variant, seed, "test", observe, {"ip": {"accuracy": ip}})
            for (variant, observe), ips in values.items() for seed, ip in enumerate(ips)]
    return ResultTable(rows, "test")


@pytest.mark.parametrize("mr_tgn, tgn, verdict, evidence", [
    # ahead on the mean but within the spread: 84.0 - 2.83 < 80.5 + 0.71
    ([0.82, 0.86], [0.80, 0.81], False, "IP full: MR-TGN 84.00 ± 2.83 vs TGN 80.50 ± 0.71"),
    ([0.92, 0.94], [0.80, 0.81], True, "IP from-phase-2: MR-TGN 93.00 ± 1.41 vs TGN 80.50 ± 0.71"),
    # one seed: no spread, so ahead is left open and behind is missed
    ([0.92], [0.80], None, "IP full: MR-TGN 92.00 vs TGN 80.00 (one seed: no spread to clear)"),
    ([0.78], [0.80], False, "IP full: MR-TGN 78.00 vs TGN 80.00 (behind)"),
])
def test_ahead_of_tgn_outside_the_seed_spread(mr_tgn, tgn, verdict, evidence):
    from mrtgn.eval.report import _ahead_of_tgn

    table = _rows({("mr-tgn", o): mr_tgn for o in ("full", "from-phase-2")}
                  | {("tgn", o): tgn for o in ("full", "from-phase-2")})
    met, text = _ahead_of_tgn(table)
    assert met is verdict and evidence in text


def test_ahead_of_tgn_needs_both_protocols():
    from mrtgn.eval.report import _ahead_of_tgn

    met, text = _ahead_of_tgn(_rows({("mr-tgn", "full"): [0.92, 0.94], ("tgn", "full"): [0.80, 0.81]}))
    assert met is None and "IP from-phase-2: not evaluated" in text
    assert _ahead_of_tgn(_rows({("mr-tgn", "full"): [0.9]}))[0] is None
