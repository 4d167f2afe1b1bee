"""``mrtgn evaluate`` end to end: toy dataset -> tiny 1-epoch runs -> metrics, table, plots.

The scores of a 1-epoch toy model mean nothing; what is checked is that the files agree with
each other (metrics.json against predictions.parquet recomputed with pandas), the bounds and
keys of metrics.json, determinism, and null TA for a model without a team head.
"""

import json
import math

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from mrtgn.cli import app
from mrtgn.dataset import load_graphs, write_toy_dataset
from mrtgn.model.config import ModelConfig
from mrtgn.model.train import TrainConfig, train

TINY = ModelConfig(embed_dim=8, memory_dim=8, message_dim=8, num_heads=2, num_prototypes=3,
                   window=10, team_dim=4, behaviour_window=5)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("e2e")
    write_toy_dataset(root / "raw", root / "graphs", scenarios=8, samples=40, seed=1)
    for name in ("mr-tgn", "attn-lstm"):
        train(root / "graphs", root / "runs" / name, model_name=name, model_config=TINY,
              train_config=TrainConfig(epochs=1, batch_size=4, seed=0))
    return root


def _fractions(obj, path=""):
    """Every value under a key containing 'accuracy' is a fraction in [0, 1] or null."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            if "accuracy" in k and not isinstance(v, (dict, list)):
                assert v is None or 0.0 <= v <= 1.0, f"{path}/{k} = {v}"
            _fractions(v, f"{path}/{k}")


def test_evaluate_two_runs_end_to_end(trained):
    runs = trained / "runs"
    res = CliRunner().invoke(app, ["evaluate", str(runs / "mr-tgn"), str(runs / "attn-lstm"),
                                   "--data", str(trained / "graphs")])
    assert res.exit_code == 0, res.output
    assert "| mr-tgn |" in res.stdout and "| attn-lstm | -- |" in res.stdout  # no TA for attn-lstm
    assert (runs / "comparison" / "test-full" / "comparison.md").is_file()

    test_ids = set(load_graphs(trained / "graphs").splits["test"])
    active_rows = sum(int(sc.active.sum()) for sc in load_graphs(trained / "graphs") if sc.scenario_id in test_ids)
    for name in ("mr-tgn", "attn-lstm"):
        out = runs / name / "eval" / "test-full"
        m = json.loads((out / "metrics.json").read_text())
        for key in ("ta", "ip", "by_phase", "early", "per_scenario"):
            assert key in m
        assert set(m["by_phase"]) == {"1", "2", "3", "NM"}
        for e in ("ecs", "ttss@3"):
            assert set(m["early"][e]) >= {"within_5", "within_10", "within_15", "within_20", "median", "never", "agents"}
            assert m["early"][e]["agents"] == m["counts"]["agents"] > 0
            assert m["early"][e]["within_5"] <= m["early"][e]["within_20"] <= m["early"][e]["agents"] - m["early"][e]["never"]
        _fractions(m)

        table = pd.read_parquet(out / "predictions.parquet")
        assert len(table) == active_rows and set(table["scenario_id"]) == test_ids
        obs = table[table["observed"]]
        assert int(np.array(m["ip"]["confusion"]).sum()) == len(obs) == m["counts"]["agent_samples"]
        assert m["ip"]["accuracy"] == pytest.approx((obs["intent"] == obs["intent_pred"]).mean())
        for key, phase in (("1", 1), ("2", 2), ("3", 3), ("NM", 0)):
            part = obs[obs["phase"] == phase]
            want = (part["intent"] == part["intent_pred"]).mean() if len(part) else None
            got = m["by_phase"][key]["ip_accuracy"]
            assert (got is None and want is None) or got == pytest.approx(want)
        probs = obs[[c for c in table.columns if c.startswith("p_")]].to_numpy()
        assert np.allclose(probs.sum(axis=1), 1.0, atol=1e-4)
        for png in ("confusion", "accuracy_vs_samples", "ecs_cumulative", "ttss_heatmap"):
            assert (out / f"{png}.png").stat().st_size > 1000

    mr = json.loads((runs / "mr-tgn" / "eval" / "test-full" / "metrics.json").read_text())
    lstm = json.loads((runs / "attn-lstm" / "eval" / "test-full" / "metrics.json").read_text())
    assert mr["ta"]["accuracy"] is not None and 0.0 <= mr["ta"]["accuracy"] <= 1.0
    assert lstm["ta"] is None
    assert mr["roles"]["k"] == 3 and sum(mr["roles"]["usage"]) == pytest.approx(1.0)
    assert (runs / "mr-tgn" / "eval" / "test-full" / "role_usage.png").stat().st_size > 1000
    # TA recomputed from the table: pooled unordered pairs of observed agents per (scenario, t)
    table = pd.read_parquet(runs / "mr-tgn" / "eval" / "test-full" / "predictions.parquet")
    right = pairs = 0
    for _, g in table[table["observed"]].groupby(["scenario_id", "t"]):
        team, pred = g["team"].to_numpy(), g["team_pred"].to_numpy()
        iu = np.triu_indices(len(g), k=1)
        agree = (team[:, None] == team[None, :]) == (pred[:, None] == pred[None, :])
        right += int(agree[iu].sum())
        pairs += len(iu[0])
    assert mr["ta"]["pairs"] == pairs and mr["ta"]["accuracy"] == pytest.approx(right / pairs)


def test_evaluate_is_deterministic_and_protocol_aware(trained, tmp_path):
    run = trained / "runs" / "mr-tgn"
    runner = CliRunner()
    for name, observe in (("a", "full"), ("b", "full"), ("c", "from-phase-2")):
        res = runner.invoke(app, ["evaluate", str(run), "--data", str(trained / "graphs"), "--split", "val",
                                  "--observe", observe, "--out", str(tmp_path / name)])
        assert res.exit_code == 0, res.output
    a, b, c = (json.loads((tmp_path / n / "metrics.json").read_text()) for n in "abc")
    assert a["ip"]["accuracy"] == b["ip"]["accuracy"] and a["early"] == b["early"]
    assert a["ip"]["confusion"] == b["ip"]["confusion"]
    assert c["observe"] == "from-phase-2" and c["by_phase"]["1"]["ip_scored"] == 0
    assert c["counts"]["agent_samples"] < a["counts"]["agent_samples"]
    assert not math.isnan(c["ip"]["accuracy"])


def test_evaluate_with_another_team_decoder(trained, tmp_path):
    """--team-decoder replaces the run's decoder: its own folder, recorded in metrics.json, the
    same TA as predicting with the switched model by hand, and no reuse of predictions cached
    under the other decoder."""
    from mrtgn.eval import evaluate as ev
    from mrtgn.model.run import load_run

    run_dir, graphs = trained / "runs" / "mr-tgn", trained / "graphs"
    res = CliRunner().invoke(app, ["evaluate", str(run_dir), "--data", str(graphs), "--split", "all",
                                   "--team-decoder", "components"])
    assert res.exit_code == 0, res.output
    m = json.loads((run_dir / "eval" / "all-full-components" / "metrics.json").read_text())
    assert m["team_decoder"] == "components"

    run = load_run(run_dir)
    assert run.model.config.team_decoder == "average-linkage"  # the run itself is unchanged
    run.use_team_decoder("components")  # at the threshold calibrated for it on validation
    assert run.model.config.team_threshold == run.team_thresholds["components"] == m["team_threshold"]
    results = []
    for sc in load_graphs(graphs):
        p = run.predict_scenario(sc)
        pred = {f: getattr(p, f) for f in ("team_pred", "intent_pred", "intent_prob", "role_probs", "observed")}
        results.append(ev.scenario_result(sc, pred, True))
    assert ev.score(results)["ta"]["accuracy"] == pytest.approx(m["ta"]["accuracy"])

    out = tmp_path / "same"
    own = ev.evaluate_run(run_dir, graphs, split="all", out_dir=out)
    assert own["team_decoder"] == "average-linkage"
    switched = ev.evaluate_run(run_dir, graphs, split="all", out_dir=out, team_decoder="components")
    assert switched["ta"]["accuracy"] == pytest.approx(m["ta"]["accuracy"])
    keys = {str(np.load(f)["key"]).rsplit(":", 2)[1] for f in (out / "cache").glob("*.npz")}
    assert keys == {"components"}

    bad = CliRunner().invoke(app, ["evaluate", str(run_dir), "--data", str(graphs), "--team-decoder", "kmeans"])
    assert bad.exit_code == 2 and "team_decoder: unknown team decoder 'kmeans'" in bad.output
