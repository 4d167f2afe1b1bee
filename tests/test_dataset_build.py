"""build-graphs: bad inputs via the CLI, repairs, skipping/resuming, splits, normalisation, round trip."""

import json

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from mrtgn.cli import app
from mrtgn.dataset import BuildConfig, build_graphs, load_graphs, load_scenario, make_splits, save_scenario
from mrtgn.dataset.inputs import FEATURE_SETS
from mrtgn.dataset.normalization import fit_statistics, robust_center_scale
from mrtgn.dataset.pipeline import fit_pipeline
from mrtgn.dataset.splits import SplitConfig
from mrtgn.errors import MrtgnError
from mrtgn.dataset.synthetic import toy_raw_scenario, write_raw_parquet, write_toy_dataset


def toy_df(sid="bad", samples=12):
    return toy_raw_scenario(sid, 1, teams=("SSS", "NM"), samples=samples)


def _set(df, col, value, row=5):
    df = df.copy()
    df.loc[row, col] = value
    return df


BAD_INPUTS = {
    "missing column": (lambda df: df.drop(columns=["vz"]), "vz: missing column"),
    "mistyped column": (lambda df: df.astype({"x": str}), "x: expected numeric"),
    "mistyped id": (lambda df: df.astype({"agent_id": float}), "agent_id: expected integer"),
    "nan": (lambda df: _set(df, "y", np.nan), "y: non-finite value nan at row 5"),
    "inf": (lambda df: _set(df, "vx", np.inf), "vx: non-finite value inf"),
    "duplicate": (lambda df: pd.concat([df, df.iloc[[7]]]).sort_values("time", kind="stable"), "duplicate row"),
    "backwards": (lambda df: _set(df, "time", 0.0, row=len(df) - 1), "time goes backwards"),
    "irregular": (lambda df: df[df.time.round(3) != 0.5], "irregular sampling"),
    "one agent": (lambda df: df[df.agent_id == 1], "fewer than two agents"),
    "no rows": (lambda df: df.iloc[:0], "empty file"),
    "unknown intent": (lambda df: _set(df, "intent", "Attack"), "intent: unknown intent 'Attack'"),
}


@pytest.mark.parametrize("case", sorted(BAD_INPUTS))
def test_bad_input_exit_2_one_line_no_graph(tmp_path, case):
    corrupt, message = BAD_INPUTS[case]
    raw = tmp_path / "raw"
    write_raw_parquet(toy_df("good"), raw / "good.parquet", {})
    write_raw_parquet(corrupt(toy_df()).reset_index(drop=True), raw / "bad.parquet", {})
    res = CliRunner().invoke(app, ["build-graphs", str(raw), "--out", str(tmp_path / "g")])
    assert res.exit_code == 2, res.output
    lines = [ln for ln in res.stderr.strip().splitlines() if ln.startswith("error")]
    assert len(lines) == 1 and "bad.parquet" in lines[0] and message in lines[0], res.stderr
    assert not (tmp_path / "g" / "bad.npz").exists()
    assert (tmp_path / "g" / "good.npz").exists()  # the good one is built and will be skipped next time
    assert not (tmp_path / "g" / "splits.json").exists()  # the folder is not usable until fixed
    entry = {e["scenario_id"]: e for e in json.loads((tmp_path / "g" / "manifest.json").read_text())["scenarios"]}
    assert entry["bad"]["status"] == "failed" and entry["good"]["status"] == "ok"


def test_empty_file(tmp_path):
    raw = tmp_path / "raw"
    raw.mkdir()
    (raw / "empty.parquet").write_bytes(b"")
    res = CliRunner().invoke(app, ["build-graphs", str(raw), "--out", str(tmp_path / "g")])
    assert res.exit_code == 2 and "empty.parquet: empty file" in res.stderr


def test_missing_samples_make_an_agent_inactive(tmp_path):
    df = toy_df("gap", samples=20)
    gone = (df.agent_id == 2) & df.time.between(0.45, 0.85)
    write_raw_parquet(df[~gone].reset_index(drop=True), tmp_path / "raw" / "gap.parquet", {})
    build_graphs(tmp_path / "raw", tmp_path / "g")
    g = load_graphs(tmp_path / "g")[0]
    col = list(g.agent_ids).index(2)
    np.testing.assert_array_equal(np.flatnonzero(~g.active[:, col]), [5, 6, 7, 8])
    assert g.first_sample[9, col] and not g.node_features[5:9, col].any()
    assert (g.intent[5:9, col] == -1).all() and (g.team[5:9, col] == -1).all()
    assert not g.edge_features[5:9, col].any() and not g.edge_features[5:9, :, col].any()


def test_rerun_skips_unchanged_and_rebuilds_changed_or_lost(tmp_path):
    raw, out = tmp_path / "raw", tmp_path / "g"
    for i in range(4):
        write_raw_parquet(toy_raw_scenario(f"s{i}", i, samples=20), raw / f"s{i}.parquet", {})
    first = build_graphs(raw, out)
    assert first.built == ("s0", "s1", "s2", "s3") and first.skipped == ()
    assert build_graphs(raw, out).built == ()
    write_raw_parquet(toy_raw_scenario("s2", 99, samples=20), raw / "s2.parquet", {})
    (out / "s0.npz").unlink()  # as if killed before this file was written
    report = build_graphs(raw, out, BuildConfig(workers=2))
    assert report.built == ("s0", "s2") and report.skipped == ("s1", "s3")
    (raw / "s3.parquet").unlink()
    report = build_graphs(raw, out)
    assert report.scenarios == 3 and not (out / "s3.npz").exists()
    assert [s.scenario_id for s in load_graphs(out)] == ["s0", "s1", "s2"]


def test_round_trip_and_plain_numpy_readable(tmp_path):
    ds = write_toy_dataset(tmp_path / "raw", tmp_path / "g", scenarios=3, seed=1)
    g = ds[0]
    save_scenario(g, tmp_path / "copy.npz")
    back = load_scenario(tmp_path / "copy.npz")
    for name in ("time", "agent_ids", "node_features", "edge_features", "active", "first_sample", "team", "intent", "phase", "role"):
        np.testing.assert_array_equal(getattr(back, name), getattr(g, name))
    assert back.scenario_id == g.scenario_id and back.node_feature_names == g.node_feature_names
    assert isinstance(back.edge_features, np.memmap) and not back.edge_features.flags.writeable
    in_memory = load_scenario(tmp_path / "copy.npz", mmap=False)
    np.testing.assert_array_equal(in_memory.edge_features, back.edge_features)
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(MrtgnError, match="junk.npz: not a readable graph file"):
        load_scenario(tmp_path / "junk.npz")
    with np.load(tmp_path / "copy.npz", allow_pickle=False) as data:  # no project code needed
        assert data["edge_features"].shape == (60, g.num_agents, g.num_agents, 11)
        assert list(data["intent_names"]) == ["SSS", "EPS", "ASS", "Recon", "NM"]


def test_splits_seeded_70_15_15():
    ids = [f"sc{i:02d}" for i in range(74)]
    a = make_splits(ids)
    assert (len(a.train), len(a.val), len(a.test)) == (52, 11, 11)
    assert sorted(a.train + a.val + a.test) == ids
    assert make_splits(list(reversed(ids))) == a
    assert make_splits(ids, SplitConfig(seed=1)).train != a.train


def test_normalisation_uses_training_scenarios_only(tmp_path):
    raw, out = tmp_path / "raw", tmp_path / "g"
    ds = write_toy_dataset(raw, out, scenarios=8, seed=0)
    assert not (out / "normalization.json").exists()  # the statistics are the run's

    def statistics():
        return fit_pipeline(load_graphs(out).split("train")).to_json()

    before = statistics()
    assert before["train_scenarios"] == list(ds.splits.train)
    test_id, train_id = ds.splits.test[0], ds.splits.train[0]
    df = pd.read_parquet(raw / f"{test_id}.parquet")
    df["x"] += 1e6  # a wildly different test scenario
    write_raw_parquet(df, raw / f"{test_id}.parquet", {})
    assert build_graphs(raw, out).built == (test_id,)
    assert statistics() == before
    df = pd.read_parquet(raw / f"{train_id}.parquet")
    df["x"] += 1e6
    write_raw_parquet(df, raw / f"{train_id}.parquet", {})
    build_graphs(raw, out)
    assert statistics()["node"]["center"][0] != before["node"]["center"][0]


def test_robust_statistics_ignore_spikes():
    rng = np.random.default_rng(0)
    values = rng.normal(3.0, 2.0, (10_000, 3))
    values[:200, 0] = 1e4  # 2 % spikes
    values[:, 1:] = 0.0
    values[:50, 1] = 30.0  # 0.5 % non-zero: IQR and 1..99 % range both 0 -> scale 1
    values[:500, 2] = 30.0  # 5 % non-zero: IQR 0, the 1..99 % range is used
    center, scale = robust_center_scale(values)
    assert center[0] == pytest.approx(3.0, abs=0.15) and scale[0] == pytest.approx(2.0, rel=0.1)
    assert center[1] == 0.0 and scale[1] == 1.0
    assert center[2] == 0.0 and scale[2] == pytest.approx(30.0 / 4.653)
    with pytest.raises(MrtgnError):
        fit_statistics([], FEATURE_SETS["paper"])


def test_cli_unknown_format_and_missing_folder(tmp_path):
    runner = CliRunner()
    res = runner.invoke(app, ["build-graphs", str(tmp_path), "--out", str(tmp_path / "g"), "--format", "csv"])
    assert res.exit_code == 2 and "unknown source format 'csv'" in res.stderr
    res = runner.invoke(app, ["build-graphs", str(tmp_path / "nope"), "--out", str(tmp_path / "g")])
    assert res.exit_code == 2 and "nope: raw trajectory folder does not exist" in res.stderr
    res = runner.invoke(app, ["build-graphs", str(tmp_path), "--out", str(tmp_path / "g")])
    assert res.exit_code == 2 and "no mrtgn trajectory files found" in res.stderr


def test_same_input_same_graph_folder(tmp_path):
    raw = tmp_path / "raw"
    for i in range(5):
        write_raw_parquet(toy_raw_scenario(f"s{i}", i, samples=20), raw / f"s{i}.parquet", {})
    build_graphs(raw, tmp_path / "a", BuildConfig(workers=2))
    build_graphs(raw, tmp_path / "b")
    assert (tmp_path / "a" / "splits.json").read_text() == (tmp_path / "b" / "splits.json").read_text()
    stats = [fit_pipeline(load_graphs(tmp_path / k).split("train")).to_json() for k in "ab"]
    assert stats[0] == stats[1]
    for i in range(5):
        a, b = load_scenario(tmp_path / "a" / f"s{i}.npz"), load_scenario(tmp_path / "b" / f"s{i}.npz")
        np.testing.assert_array_equal(a.edge_features, b.edge_features)
        np.testing.assert_array_equal(a.team, b.team)
    build_graphs(raw, tmp_path / "c", BuildConfig(splits=SplitConfig(seed=7)))
    assert (tmp_path / "c" / "splits.json").read_text() != (tmp_path / "a" / "splits.json").read_text()
