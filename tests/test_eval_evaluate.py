"""``evaluate`` wiring on the toy dataset with scripted predictors (no training needed).

An *oracle* run that predicts the truth must score exactly 1 everywhere, a run that is always
wrong exactly 0 with every agent in ``never``: this pins the pairing of predictions with labels
(agent order, time alignment, masks) that a tiny trained run could not. The end-to-end test
with a real trained run is in ``test_eval_evaluate_e2e.py``.
"""

import json
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

import mrtgn.model.run as model_run
from mrtgn.cli import app
from mrtgn.dataset import EDGE_FEATURE_NAMES, NODE_FEATURE_NAMES, load_graphs, observation_mask, write_toy_dataset
from mrtgn.errors import MrtgnError
from mrtgn.eval import compare
from mrtgn.io import resolve_stored
from mrtgn.eval import evaluate as ev
from mrtgn.labels import INTENT_NAMES, ROLE_NAMES
from mrtgn.model.config import ModelConfig

FINGERPRINT = {"node_features": list(NODE_FEATURE_NAMES), "edge_features": list(EDGE_FEATURE_NAMES),
               "intent_names": list(INTENT_NAMES)}


@dataclass
class Pred:
    scenario_id: str
    team_pred: np.ndarray
    intent_pred: np.ndarray
    intent_prob: np.ndarray
    role_probs: np.ndarray | None
    observed: np.ndarray


class ScriptedRun:
    """Stands in for mrtgn.model.run.Run: ``mode`` oracle / wrong / no-team."""

    def __init__(self, root: Path, mode: str):
        self.root, self.mode = root, mode
        self.model_name, self.epoch = f"scripted-{mode}", 1
        self.model = SimpleNamespace(config=ModelConfig())  # only its team decoder is read
        self.info = {"model": self.model_name, "seed": 0, "dataset": dict(FINGERPRINT)}
        self.calls = 0

    def use_team_decoder(self, decoder=None):
        """mrtgn.model.run.Run's decoder switch (no calibrated thresholds here)."""
        decoder = decoder or self.model.config.team_decoder
        self.model.config = self.model.config.replace(team_decoder=decoder)
        return decoder

    def predict_scenario(self, sc, observe="full"):
        self.calls += 1
        obs = observation_mask(sc, observe)
        intent = np.where(obs, sc.intent, -1)
        if self.mode == "wrong":
            intent = np.where(obs, (sc.intent + 1) % len(INTENT_NAMES), -1)
        team = np.where(obs, sc.team + 7, -1) if self.mode != "no-team" else np.full(obs.shape, -1)
        prob = np.eye(len(INTENT_NAMES), dtype=np.float32)[np.maximum(intent, 0)]
        roles = np.eye(len(ROLE_NAMES), dtype=np.float32)[np.maximum(sc.role, 0)]
        return Pred(sc.scenario_id, team.astype(np.int64), intent.astype(np.int64), prob, roles, obs)


@pytest.fixture(scope="module")
def graphs(tmp_path_factory):
    root = tmp_path_factory.mktemp("toy")
    write_toy_dataset(root / "raw", root / "graphs", scenarios=6, samples=40, seed=3)
    return root / "graphs"


@pytest.fixture
def scripted(tmp_path, monkeypatch):
    runs = {}

    def make(name, mode):
        root = tmp_path / name
        (root / "checkpoints").mkdir(parents=True)
        (root / "checkpoints" / "best.pt").write_bytes(mode.encode())
        runs[str(root)] = ScriptedRun(root, mode)
        return root

    monkeypatch.setattr(model_run, "load_run", lambda d: runs[str(Path(d))])
    make.runs = runs
    return make


def test_oracle_scores_one_everywhere(graphs, scripted, tmp_path):
    run = scripted("oracle", "oracle")
    m = ev.evaluate_run(run, graphs, split="all")
    out = run / "eval" / "all-full"
    assert m["ta"]["accuracy"] == 1.0 and m["ip"]["accuracy"] == 1.0 and m["ip"]["macro_f1"] == 1.0
    assert m["ta"]["exact_match"] == 1.0 and m["ta"]["ari"] == 1.0 and m["ta"]["f1"] == 1.0
    for key in ("1", "2", "3", "NM"):
        assert m["by_phase"][key]["ip_accuracy"] == 1.0
    assert m["by_phase"]["1"]["ta_accuracy"] == 1.0
    for key in ("ecs", "ttss@3"):
        e = m["early"][key]
        assert e["within_5"] == e["agents"] == m["counts"]["agents"] and e["never"] == 0 and e["median"] == 0
    conf = np.array(m["ip"]["confusion"])
    assert conf.trace() == conf.sum() == m["counts"]["agent_samples"]
    assert m["roles"]["purity"] == 1.0 and m["roles"]["nmi"] == pytest.approx(1.0)
    ds = load_graphs(graphs)
    assert m["counts"]["scenarios"] == len(ds)
    assert m["counts"]["agent_samples"] == sum(int(sc.active.sum()) for sc in ds)

    saved = json.loads((out / "metrics.json").read_text())
    for key in ("ta", "ip", "ip_mission", "ip_unambiguous", "by_phase", "early", "per_scenario", "split", "observe"):
        assert key in saved
    assert saved["split"] == "all" and saved["run"]["model"] == "scripted-oracle"
    table = pd.read_parquet(out / "predictions.parquet")
    assert len(table) == m["counts"]["agent_samples"]  # full protocol: every active agent-sample
    assert (table["intent"] == table["intent_pred"]).all() and table["observed"].all()
    assert set(table.columns) >= {"scenario_id", "t", "time", "agent_id", "observed", "team", "intent", "phase",
                                  "role", "team_pred", "intent_pred", *(f"p_{n}" for n in INTENT_NAMES)}
    for name in ("confusion", "accuracy_vs_samples", "ecs_cumulative", "ttss_heatmap", "role_usage"):
        assert (out / f"{name}.png").stat().st_size > 1000
    summary = (out / "summary.md").read_text()
    assert "IP accuracy | 100.0" in summary and "| TA same-team pair F1 | 100.0 |" in summary
    assert "| IP mission-only (true intent not NM) | 100.0 |" in summary
    assert "## Reference rows (labels only, no model)" in summary and "| every agent alone (TA floor) |" in summary


def _cross_team_fraction(scenarios, observe="full"):
    """Independently of eval: the fraction of agent pairs (both observed, known team) that are
    on different teams, i.e. the TA of "every agent alone"."""
    apart = pairs = 0
    for sc in scenarios:
        mask = observation_mask(sc, observe) & sc.active & (sc.team >= 0)
        for t in range(mask.shape[0]):
            team = sc.team[t][mask[t]]
            same = team[:, None] == team[None, :]
            n = team.size
            pairs += n * (n - 1) // 2
            apart += int((~same).sum()) // 2
    return apart / pairs


def test_new_scores_and_reference_rows(graphs, scripted):
    m = ev.evaluate_run(scripted("honest", "oracle"), graphs, split="test")
    assert m["metrics_version"] == ev.METRICS_VERSION
    assert m["ta"]["precision"] == m["ta"]["recall"] == m["ta"]["f1"] == m["ta"]["ari"] == 1.0
    assert m["ip_mission"]["accuracy"] == 1.0 and m["ip_mission"]["scored"] < m["counts"]["agent_samples"]
    assert m["ip_unambiguous"]["accuracy"] == 1.0 and m["ip_unambiguous"]["scored"] <= m["counts"]["agent_samples"]
    assert all(m["by_phase"][p]["ta_pair_f1"] == 1.0 for p in ("1", "2", "3"))
    ds = load_graphs(graphs)
    test = ds.split("test")
    nm = INTENT_NAMES.index("NM")
    assert m["ip_mission"]["scored"] == sum(int((sc.active & (sc.intent != nm)).sum()) for sc in test)
    ref = m["reference"]
    alone = ref["every_agent_alone"]
    assert alone["ta_accuracy"] == pytest.approx(_cross_team_fraction(test)) and alone["ta_accuracy"] < 1.0
    assert alone["ta_pair_f1"] == 0.0 and alone["ta_pair_recall"] == 0.0
    # the majority intent of the training split's active agent-samples, counted here by hand
    counts = np.zeros(len(INTENT_NAMES), int)
    for sc in ds.split("train"):
        np.add.at(counts, sc.intent[sc.active], 1)
    maj = ref["majority_class"]
    assert maj["intent"] == INTENT_NAMES[int(np.argmax(counts))] and maj["source"] == "training split"
    scored = sum(int(sc.active.sum()) for sc in test)
    hits = sum(int((sc.intent[sc.active] == INTENT_NAMES.index(maj["intent"])).sum()) for sc in test)
    assert maj["ip_accuracy"] == pytest.approx(hits / scored)
    mission = counts.copy()
    mission[nm] = -1
    assert ref["majority_mission_class"]["intent"] == INTENT_NAMES[int(np.argmax(mission))]
    # the one-row table that evaluate prints ends with the reference rows
    table = compare.headline_markdown("honest", m)
    assert "| every agent alone (reference, TA floor) | " + f"{100 * alone['ta_accuracy']:.1f} |" in table
    assert f"| majority class {maj['intent']} (reference, IP floor) | -- | {100 * maj['ip_accuracy']:.1f} |" in table


def test_always_wrong_is_never_correct(graphs, scripted):
    m = ev.evaluate_run(scripted("wrong", "wrong"), graphs, split="test")
    assert m["ip"]["accuracy"] == 0.0 and m["ta"]["accuracy"] == 1.0
    assert m["early"]["ecs"]["never"] == m["early"]["ecs"]["agents"] > 0
    assert m["early"]["ecs"]["within_20"] == 0 and m["early"]["ecs"]["median"] is None
    assert m["early"]["ecs"]["earliness"] == 1.0
    assert np.trace(np.array(m["ip"]["confusion"])) == 0


def test_from_phase_2_counts_from_first_observed_sample(graphs, scripted):
    run = scripted("p2", "oracle")
    m = ev.evaluate_run(run, graphs, split="all", observe="from-phase-2")
    assert m["observe"] == "from-phase-2"
    assert m["by_phase"]["1"]["ip_scored"] == 0 and m["by_phase"]["1"]["ip_accuracy"] is None
    assert m["early"]["ecs"]["median"] == 0  # first sample seen under the protocol is index 0
    ds = load_graphs(graphs)
    assert m["counts"]["agent_samples"] == sum(int(observation_mask(sc, "from-phase-2").sum()) for sc in ds)
    out = run / "eval" / "all-from-phase-2"
    assert m["run"]["dir"] == "../.." and resolve_stored(out, m["run"]["dir"]) == run  # relative to out
    table = pd.read_parquet(resolve_stored(out, m["run"]["dir"]) / "eval" / "all-from-phase-2" / "predictions.parquet")
    assert (~table["observed"]).any()  # unobserved active rows are kept, flagged
    assert (table.loc[~table["observed"], "obs_index"] == -1).all()
    assert (table.loc[~table["observed"], "intent_pred"] == "").all()


def test_model_without_team_head_has_null_ta(graphs, scripted):
    m = ev.evaluate_run(scripted("nt", "no-team"), graphs, split="val")
    assert m["ta"] is None
    assert all(row["ta_accuracy"] is None for row in m["by_phase"].values())
    assert m["ip"]["accuracy"] == 1.0


def test_resume_reuses_cached_predictions(graphs, scripted, tmp_path, monkeypatch):
    # the cache key holds the code version: pin it, other commits may land while this test runs
    monkeypatch.setattr(ev, "code_version", lambda: "pinned")
    run = scripted("res", "oracle")
    first = ev.evaluate_run(run, graphs, split="all", out_dir=tmp_path / "o")
    fake = scripted.runs[str(run)]
    assert fake.calls == first["counts"]["scenarios"]
    (tmp_path / "o" / "metrics.json").unlink()  # as if killed before the end
    cached = sorted((tmp_path / "o" / "cache").glob("*.npz"))
    cached[0].unlink()  # ... and before the last scenarios were cached
    again = ev.evaluate_run(run, graphs, split="all", out_dir=tmp_path / "o")
    assert fake.calls == first["counts"]["scenarios"] + 1  # only the missing scenario was predicted
    assert again["ip"]["accuracy"] == first["ip"]["accuracy"] and again["counts"] == first["counts"]
    # every evaluate scores the cached predictions afresh: scores added to eval later appear in
    # metrics.json without predicting (let alone training) again
    (tmp_path / "o" / "metrics.json").unlink()
    rescored = ev.evaluate_run(run, graphs, split="all", out_dir=tmp_path / "o")
    assert fake.calls == first["counts"]["scenarios"] + 1
    assert rescored["ta"]["f1"] == 1.0 and rescored["reference"] == first["reference"]
    # a new checkpoint invalidates the cache
    (run / "checkpoints" / "best.pt").write_bytes(b"retrained")
    ev.evaluate_run(run, graphs, split="all", out_dir=tmp_path / "o")
    assert fake.calls == 2 * first["counts"]["scenarios"] + 1


def test_compare_runs_writes_one_table(graphs, scripted, tmp_path):
    a, b = scripted("a", "oracle"), scripted("b", "wrong")
    res = CliRunner().invoke(app, ["evaluate", str(a), str(b), "--data", str(graphs), "--out", str(tmp_path / "cmp")])
    assert res.exit_code == 0, res.output
    assert "| a | 100.0 | 100.0 |" in res.stdout and "| b | 100.0 | 0.0 |" in res.stdout
    text = (tmp_path / "cmp" / "comparison.md").read_text()
    assert text.count("\n| a |") == 1 and text.count("\n| b |") == 1
    rows = json.loads((tmp_path / "cmp" / "comparison.json").read_text())["rows"]
    assert [r["run"] for r in rows] == ["a", "b"] and rows[1]["IP"] == 0.0
    for name in ("ecs_cumulative", "ttss_heatmap", "accuracy_vs_samples"):
        assert (tmp_path / "cmp" / f"{name}.png").stat().st_size > 1000
    assert (tmp_path / "cmp" / "a" / "metrics.json").is_file() and (tmp_path / "cmp" / "b" / "metrics.json").is_file()


def test_default_comparison_folder_and_labels(tmp_path):
    dirs = [tmp_path / "x" / "seed-0", tmp_path / "y" / "seed-0", tmp_path / "y" / "other"]
    assert compare.run_labels(dirs) == ["x/seed-0", "y/seed-0", "other"]
    assert Path(*compare._common_parts(dirs)) == tmp_path
    with pytest.raises(MrtgnError, match="--out"):
        compare.compare_runs([Path("/a/r1"), Path("/b/r2")], tmp_path)  # nothing in common but "/"


# --- bad input ---------------------------------------------------------------------------------


def _one_line_exit_2(res):
    assert res.exit_code == 2, res.output
    assert len(res.output.strip().splitlines()) == 1, res.output
    return res.output


def test_unknown_split_and_protocol(graphs, scripted):
    run = scripted("ok", "oracle")
    runner = CliRunner()
    out = _one_line_exit_2(runner.invoke(app, ["evaluate", str(run), "--data", str(graphs), "--split", "dev"]))
    assert "split" in out and "dev" in out
    out = _one_line_exit_2(runner.invoke(app, ["evaluate", str(run), "--data", str(graphs), "--observe", "half"]))
    assert "observe" in out and "half" in out
    assert not (run / "eval").exists()  # nothing written


def test_threads_option_same_scores_and_restored(graphs, scripted, tmp_path):
    import torch

    run = scripted("ok", "oracle")
    threads = torch.get_num_threads()
    torch.set_num_threads(2)  # not the 1 asked for below (conftest starts the tests at 1)
    runner, before = CliRunner(), torch.get_num_threads()
    try:
        res = runner.invoke(app, ["evaluate", str(run), "--data", str(graphs), "--threads", "1",
                                  "--out", str(tmp_path / "t1")])
        after = torch.get_num_threads()
        default = runner.invoke(app, ["evaluate", str(run), "--data", str(graphs), "--out", str(tmp_path / "t0")])
    finally:
        torch.set_num_threads(threads)
    assert res.exit_code == 0, res.output
    assert before == 2 and after == before  # set for the evaluation only
    assert default.exit_code == 0, default.output
    one, default = (json.loads((tmp_path / d / "metrics.json").read_text()) for d in ("t1", "t0"))
    assert (one["ip"]["accuracy"], one["ta"]["accuracy"], one["ip"]["confusion"]) == \
        (default["ip"]["accuracy"], default["ta"]["accuracy"], default["ip"]["confusion"])
    out = _one_line_exit_2(runner.invoke(app, ["evaluate", str(run), "--data", str(graphs), "--threads", "-1",
                                               "--out", str(tmp_path / "bad")]))
    assert "threads" in out and not (tmp_path / "bad").exists()


def test_run_without_checkpoint(graphs, tmp_path):
    (tmp_path / "empty").mkdir()
    out = _one_line_exit_2(CliRunner().invoke(app, ["evaluate", str(tmp_path / "empty"), "--data", str(graphs)]))
    assert "checkpoints/best.pt" in out and "empty" in out
    out = _one_line_exit_2(CliRunner().invoke(app, ["evaluate", str(tmp_path / "nope"), "--data", str(graphs)]))
    assert "not found" in out


def test_mismatched_features_or_intents(graphs, scripted):
    run = scripted("fp", "oracle")
    fake = scripted.runs[str(run)]
    fake.info["dataset"]["node_features"] = list(NODE_FEATURE_NAMES)[:-1]
    with pytest.raises(MrtgnError, match="node_features"):
        ev.evaluate_run(run, graphs)
    fake.info["dataset"] = dict(FINGERPRINT, intent_names=["SSS", "EPS", "ASS", "Recon"])
    out = _one_line_exit_2(CliRunner().invoke(app, ["evaluate", str(run), "--data", str(graphs)]))
    assert "intent_names" in out
    assert not (run / "eval").exists()


def test_not_a_graph_folder(scripted, tmp_path):
    run = scripted("g", "oracle")
    out = _one_line_exit_2(CliRunner().invoke(app, ["evaluate", str(run), "--data", str(tmp_path / "nothing")]))
    assert "nothing" in out


def test_eval_target_validation():
    with pytest.raises(MrtgnError, match="split"):
        ev.EvalTarget(split="validation")
    assert ev.EvalTarget("val", "from-phase-2").name == "val-from-phase-2"


def test_validation_curve_reads_metrics_csv(tmp_path):
    from mrtgn.model.runfolder import write_metrics_csv

    write_metrics_csv(tmp_path / "metrics.csv", [
        {"epoch": 1.0, "train/loss": 1.0, "val/ip_accuracy": 0.5},
        {"epoch": 2.0, "train/loss": 0.8, "val/ip_accuracy": float("nan")},
        {"epoch": 3.0, "train/loss": 0.6, "val/ip_accuracy": 0.75},
    ])
    assert ev.validation_curve(tmp_path) == ([1.0, 3.0], [0.5, 0.75])
    with pytest.raises(MrtgnError, match="val/nope"):
        ev.validation_curve(tmp_path, "val/nope")
    with pytest.raises(MrtgnError, match="metrics.csv"):
        ev.validation_curve(tmp_path / "missing")
