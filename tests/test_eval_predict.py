"""``mrtgn predict``: resampling, stable team labels, the input-profile guard, outputs and bad inputs,
on a toy run; round trips (ACMI, feet and knots) in test_eval_predict_roundtrip.py."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from mrtgn.cli import app
from mrtgn.dataset import load_graphs, write_toy_dataset
from mrtgn.dataset.profile import PROFILE_FILE, graph_statistics, profile_graphs, read_profile, warning
from mrtgn.errors import MrtgnError
from mrtgn.eval import predict as pr
from mrtgn.labels import INTENT_NAMES
from mrtgn.model import ModelConfig
from mrtgn.model.train import TrainConfig, train

runner = CliRunner()
TINY = ModelConfig(embed_dim=8, memory_dim=8, message_dim=8, num_heads=2, num_prototypes=3,
                   window=10, team_dim=4, behaviour_window=5)


@pytest.fixture(scope="module")
def toy(tmp_path_factory):
    root = tmp_path_factory.mktemp("predict")
    write_toy_dataset(root / "raw", root / "graphs", scenarios=8, samples=40, seed=1)
    train(root / "graphs", root / "run", model_name="mr-tgn", model_config=TINY,
          train_config=TrainConfig(epochs=1, batch_size=4, seed=0))
    return root


def tracks_csv(path, rows):
    pd.DataFrame(rows, columns=["time", "id", "x", "y", "z"]).to_csv(path, index=False)
    return path


# --- pieces --------------------------------------------------------------------------------------


def test_stable_teams_follow_groups_by_overlap():
    team = np.array([
        [0, 0, 1, 1, -1],
        [1, 1, 0, 0, -1],   # the per-sample labels swap: the teams do not
        [0, 1, 1, 1, 2],    # agent 0 leaves its team; agent 4 appears alone
        [0, 0, 0, 0, 0],    # everyone together: the largest overlap keeps its label
    ])
    out = pr.stable_teams(team)
    assert out[:2].tolist() == [[0, 0, 1, 1, -1]] * 2
    # sample 2: {1, 2, 3} shares 2 members with team 1 and 1 with team 0; {0} shares 1 with team 0:
    # the best one-to-one matching is {0} -> 0, {1, 2, 3} -> 1; {4} is new
    assert out[2].tolist() == [0, 1, 1, 1, 2]
    assert out[3].tolist() == [1, 1, 1, 1, 1]  # overlaps 1 (team 0), 3 (team 1), 1 (team 2): team 1


def test_resample_interpolates_each_track_inside_its_span(tmp_path):
    # agent 1 at 5 Hz moving +100 m/s in x; agent 2 at 10 Hz from 0.3 s to 0.6 s, then gone
    rows = [(0.2 * k, 1, 20.0 * k, 0.0, 1000.0) for k in range(6)]
    rows += [(round(0.1 * k, 1), 2, 0.0, 50.0 * k, 2000.0) for k in range(3, 7)]
    tracks = pr.read_tracks(tracks_csv(tmp_path / "t.csv", rows))
    res = pr.resample(tracks, 0.1)
    assert np.allclose(res.time, np.arange(11) * 0.1)
    assert res.active[:, 0].all() and res.active[:, 1].tolist() == [False] * 3 + [True] * 4 + [False] * 4
    assert np.allclose(res.position[:, 0, 0], 10.0 * np.arange(11))  # interpolated between 5 Hz samples
    assert np.allclose(res.velocity[:, 0], [100.0, 0.0, 0.0])  # from the track (no velocity given)
    assert np.allclose(res.velocity[3:7, 1, 1], 500.0)
    assert np.allclose(res.yaw[:, 0], math.pi / 2) and np.allclose(res.yaw[3:7, 1], 0.0)  # yaw from velocity
    assert res.source_interval_s == pytest.approx(0.1)


def test_resample_keeps_a_10hz_source_and_splits_at_gaps(tmp_path):
    rows = [(round(0.1 * k, 1), 1, float(k), 0.0, 1000.0) for k in range(10)]
    rows += [(round(0.1 * k, 1), 2, float(k), 5.0, 1000.0) for k in range(10) if k not in (4, 5, 6, 7)]
    res = pr.resample(pr.read_tracks(tracks_csv(tmp_path / "g.csv", rows)), 0.1)
    assert np.allclose(res.time, [round(0.1 * k, 1) for k in range(10)])
    assert np.allclose(res.position[:, 0, 0], np.arange(10))
    # agent 2 is absent for 4 samples (more than GAP_FACTOR steps): not bridged
    assert res.active[:, 1].tolist() == [True] * 4 + [False] * 4 + [True] * 2


def test_detect_format(tmp_path):
    (tmp_path / "a.csv").write_text("time,id,x,y,z\n0,1,0,0,0\n")
    (tmp_path / "b.csv").write_text("time,id,x,y,z,vx,vy,vz,yaw,pitch,roll,Team_id,Intent_id\n")
    assert pr.detect_format(tmp_path / "a.csv") == "csv" and pr.detect_format(tmp_path / "b.csv") == "htid"
    assert pr.detect_format(tmp_path / "s.zip.acmi") == "acmi" and pr.detect_format(tmp_path / "s.parquet") == "mrtgn"
    assert pr.source_name(tmp_path / "s0.zip.acmi") == "s0" and pr.source_name(tmp_path / "s0.acmi") == "s0"
    with pytest.raises(MrtgnError, match="format"):
        pr.detect_format(tmp_path / "x.json")


# --- the input-profile guard ----------------------------------------------------------------------


def near_static(path, agents=6, samples=40):
    """The published samples' character: aircraft barely moving (about 0.45 m/s)."""
    rows = [(round(0.1 * k, 1), a, 2000.0 * a + 0.045 * k, 300.0 * a, 1000.0) for k in range(samples)
            for a in range(agents)]
    return tracks_csv(path, rows)


def published_like(path, samples=30):
    """A file in the published dataset's format and character (speeds about 0.45 m/s, labels that
    predict ignores); the released samples are not redistributed here."""
    lines = ["time,id,x,y,z,vx,vy,vz,yaw,pitch,roll,Team_id,Intent_id"]
    for k in range(samples):
        for a in range(1, 7):
            v = 0.45 if k else 0.0
            lines.append(f"{0.1 * (k + 1):.1f},{a}.0,{100.0 * a + 0.045 * k},{50.0 * a},{500.0},{v},0.0,0.0,0.0,0.0,0.0,"
                         f"{1 + a % 2}.0,{1 + a % 2}.0")
    path.write_text("\n".join(lines) + "\n")
    return path


def test_run_stores_its_input_profile_and_held_out_toy_data_passes(toy):
    profile = read_profile(toy / "run" / PROFILE_FILE)
    ds = load_graphs(toy / "graphs")
    want = profile_graphs(ds.split("train"))
    assert profile.to_json() == want.to_json()
    lo, hi = profile.medians["speed_mps"]
    assert profile.ranges["speed_mps"] == pytest.approx((lo / 2, hi * 2))  # the default margin, 1.0
    for sc in ds.split("test") + ds.split("val"):
        assert profile.check(sc.scenario_id, graph_statistics(sc)) == []


def test_statistics_by_hand():
    from mrtgn.dataset.features import node_features
    from mrtgn.dataset.profile import scenario_statistics

    time = np.arange(3) * 0.5
    pos = np.zeros((3, 3, 3))
    pos[:, 1, 0] = 30.0  # agent 1 stays 30 m east of agent 0; agent 2 100 m north, from sample 1
    pos[:, 2, 1] = 100.0
    pos[..., 2] = [[100.0, 100.0, 300.0]] * 3
    vel = np.zeros((3, 3, 3))
    vel[..., 1] = 10.0
    active = np.ones((3, 3), dtype=bool)
    active[0, 2] = False
    nodes, _ = node_features(time, pos, vel, active)
    s = scenario_statistics(time, nodes, active)
    assert s["speed_mps"] == 10.0 and s["altitude_m"] == 100.0 and s["turn_rate_rps"] == 0.0
    assert s["nn_distance_m"] == 30.0  # 30, 30 at sample 0; 30, 30, 224 at samples 1 and 2
    assert s["agent_count"] == 3.0 and s["sample_interval_s"] == 0.5


def test_turn_rate_statistic_is_the_heading_change_over_the_horizon_and_ignores_holding():
    from mrtgn.dataset.profile import TURN_HORIZON_S, scenario_statistics

    dt = 0.1
    time = np.arange(201) * dt  # 20 s
    nodes = np.zeros((201, 2, 10))
    nodes[:, 0, 7] = 0.02 * time  # agent 0 turns at 0.02 rad/s, agent 1 flies straight
    active = np.ones((201, 2), dtype=bool)
    active[150:, 1] = False  # agent 1 leaves at 15 s: 101 straight pairs against 151 turning ones
    assert TURN_HORIZON_S == 5.0
    assert scenario_statistics(time, nodes, active)["turn_rate_rps"] == pytest.approx(0.02)
    turning = scenario_statistics(time, nodes[:, :1], active[:, :1])
    assert turning["turn_rate_rps"] == pytest.approx(0.02)
    held = nodes[:, :1].copy()
    held[:, 0, 7] = held[(np.arange(201) // 10) * 10, 0, 7]  # a report a second, held in between
    assert scenario_statistics(time, held, active[:, :1])["turn_rate_rps"] == pytest.approx(0.02)
    wrapped = nodes[:, :1].copy()
    wrapped[:, 0, 7] = np.angle(np.exp(1j * (np.pi - 0.01 + 0.02 * time)))  # crosses +-pi
    assert scenario_statistics(time, wrapped, active[:, :1])["turn_rate_rps"] == pytest.approx(0.02)


def test_near_static_and_published_like_inputs_warn(toy, tmp_path):
    out = tmp_path / "p"
    res = runner.invoke(app, ["predict", str(near_static(tmp_path / "still.csv")),
                              str(published_like(tmp_path / "scenario_01.csv")), "--out", str(out),
                              "--run", str(toy / "run")])
    assert res.exit_code == 0, res.output
    profile = read_profile(toy / "run" / PROFILE_FILE)
    lo, hi = profile.ranges["speed_mps"]
    line = warning("still", "speed_mps", 0.45, lo, hi)
    assert line == (f"warning: still: speed_mps 0.45 outside the training range {lo:.3g}-{hi:.3g}; "
                    "predictions are unreliable")
    assert line in res.output
    assert "warning: scenario_01: speed_mps 0.45 outside the training range" in res.output
    info = json.loads((out / "predict.json").read_text())
    assert line in info["warnings"] and any(w.startswith("warning: scenario_01: ") for w in info["warnings"])
    assert {s["format"] for s in info["sources"]} == {"csv", "htid"}


def test_strict_exits_3_and_writes_nothing(toy, tmp_path):
    out = tmp_path / "p"
    res = runner.invoke(app, ["predict", str(near_static(tmp_path / "still.csv")), "--out", str(out),
                              "--run", str(toy / "run"), "--strict"])
    assert res.exit_code == 3 and "warning: still: speed_mps" in res.output
    assert not out.exists()
    clean = runner.invoke(app, ["predict", str(toy / "raw" / "toy_000.parquet"), "--out", str(out),
                                "--run", str(toy / "run"), "--strict"])
    assert clean.exit_code == 0 and "warning" not in clean.output, clean.output


def test_evaluate_records_the_warnings(toy, tmp_path, no_evaluation_figures):
    res = runner.invoke(app, ["evaluate", str(toy / "run"), "--data", str(toy / "graphs"), "--out", str(tmp_path / "e")])
    assert res.exit_code == 0, res.output
    m = json.loads((tmp_path / "e" / "metrics.json").read_text())
    assert m["warnings"] == []
    # a run trained on slower aircraft: every test scenario's speed is outside its range
    import shutil

    slow = tmp_path / "slow-run"
    shutil.copytree(toy / "run", slow)
    profile = json.loads((slow / PROFILE_FILE).read_text())
    profile["statistics"]["speed_mps"].update(lo=1.0, hi=10.0)
    (slow / PROFILE_FILE).write_text(json.dumps(profile))
    res = runner.invoke(app, ["evaluate", str(slow), "--data", str(toy / "graphs"), "--out", str(tmp_path / "s")])
    assert res.exit_code == 0, res.output
    m = json.loads((tmp_path / "s" / "metrics.json").read_text())
    test_ids = load_graphs(toy / "graphs").splits["test"]
    assert [w.split(":")[1].strip() for w in m["warnings"]] == list(test_ids)
    assert all(" speed_mps " in w and w.endswith("outside the training range 1-10; predictions are unreliable")
               for w in m["warnings"])


# --- outputs ------------------------------------------------------------------------------------------


def test_predictions_of_a_parquet_at_its_own_samples(toy, tmp_path):
    out = tmp_path / "p"
    src = toy / "raw" / "toy_003.parquet"
    res = runner.invoke(app, ["predict", str(src), "--out", str(out), "--run", str(toy / "run"), "--acmi", "--plot"])
    assert res.exit_code == 0, res.output
    table = pd.read_parquet(out / "predictions.parquet")
    assert list(table.columns) == list(pr.COLUMNS)
    raw = pd.read_parquet(src)
    assert len(table) == len(raw) and (table.source == "toy_003").all()
    assert np.allclose(table.time, raw.time) and (table.agent_id.values == raw.agent_id.values).all()
    assert np.allclose(table[["x", "y", "z"]], raw[["x", "y", "z"]])
    assert set(table.intent_pred) <= set(INTENT_NAMES)
    assert np.allclose(table[[f"p_{n}" for n in INTENT_NAMES]].sum(axis=1), 1.0, atol=1e-5)
    # the same as the Predictor fed by hand, up to the stable renaming of teams
    from mrtgn.model import load_run

    predictor = load_run(toy / "run").predictor()
    for time_s, frame in raw.groupby("time"):
        step = predictor.step(time_s, frame.agent_id, frame[["x", "y", "z", "vx", "vy", "vz", "yaw"]])
        got = table[np.isclose(table.time, time_s)]
        assert list(got.intent_pred) == [INTENT_NAMES[k] for k in step.intent]
        same = step.team[:, None] == step.team[None, :]
        assert (same == (got.team_pred.values[:, None] == got.team_pred.values[None, :])).all()
    assert "## toy_003" in (out / "summary.md").read_text()
    info = json.loads((out / "predict.json").read_text())
    assert info["model"] == "mr-tgn" and info["warnings"] == [] and info["version"]
    # the ACMI written back: mrtgn's own (ids map back), predicted intent in each name
    from mrtgn.dataset.acmi_reader import read_acmi

    back = pr.read_tracks(out / "toy_003.acmi").rows
    assert sorted(back.agent_id.unique()) == sorted(raw.agent_id.unique())
    last = read_acmi(out / "toy_003.acmi").groupby("agent_id").name.last()
    assert all(" | " in name and name.split(" | ")[1].split()[0] in INTENT_NAMES for name in last)
    assert (out / "toy_003.png").read_bytes()[:4] == b"\x89PNG"


def test_run_without_profile_warns_once_and_continues(toy, tmp_path):
    import shutil

    old = tmp_path / "old-run"
    shutil.copytree(toy / "run", old)
    (old / PROFILE_FILE).unlink()
    res = runner.invoke(app, ["predict", str(toy / "raw" / "toy_000.parquet"), str(toy / "raw" / "toy_001.parquet"),
                              "--out", str(tmp_path / "p"), "--run", str(old)])
    assert res.exit_code == 0, res.output
    assert res.output.count("warning:") == 1 and f"no {PROFILE_FILE}" in res.output


def test_run_with_an_older_profile_format_warns_once_and_continues(toy, tmp_path):
    import shutil

    old = tmp_path / "old-format"
    shutil.copytree(toy / "run", old)
    profile = json.loads((old / PROFILE_FILE).read_text())
    (old / PROFILE_FILE).write_text(json.dumps({**profile, "format": "mrtgn-input-profile/1"}))
    res = runner.invoke(app, ["predict", str(toy / "raw" / "toy_000.parquet"), "--out", str(tmp_path / "p"),
                              "--run", str(old), "--strict"])
    assert res.exit_code == 0, res.output  # not an out-of-range warning: --strict does not stop it
    assert res.output.count("warning:") == 1 and "older format (mrtgn-input-profile/1)" in res.output
    (old / PROFILE_FILE).write_text(json.dumps({**profile, "format": "something-else"}))
    res = runner.invoke(app, ["predict", str(toy / "raw" / "toy_000.parquet"), "--out", str(tmp_path / "q"),
                              "--run", str(old)])
    _one_line(res, PROFILE_FILE, "not a readable input profile")
    assert not (tmp_path / "q").exists()


def _one_line(res, *needles):
    lines = [line for line in res.output.splitlines() if line.strip()]
    assert res.exit_code == 2 and len(lines) == 1, res.output
    for n in needles:
        assert n in lines[0], lines[0]


@pytest.mark.parametrize("content, field", [
    ("time,id,x,y\n0,1,0,0\n", "z"),
    ("time,id,x,y,z\n0,1,0,0,zero\n0,2,0,0,0\n", "z"),
    ("time,id,x,y,z\n0,1.5,0,0,0\n", "id"),
    ("time,id,x,y,z\n0,1,0,0,0\n0.1,1,1,0,0\n", "agent_id"),  # one aircraft
])
def test_bad_inputs_give_one_line_and_write_nothing(toy, tmp_path, content, field):
    bad = tmp_path / "bad.csv"
    bad.write_text(content)
    out = tmp_path / "p"
    res = runner.invoke(app, ["predict", str(toy / "raw" / "toy_000.parquet"), str(bad), "--out", str(out),
                              "--run", str(toy / "run")])
    _one_line(res, str(bad), field)
    assert not out.exists()


def test_bad_options_and_files_give_one_line(toy, tmp_path):
    out = tmp_path / "p"
    base = ["--out", str(out), "--run", str(toy / "run")]
    good = str(toy / "raw" / "toy_000.parquet")
    _one_line(runner.invoke(app, ["predict", str(tmp_path / "missing.acmi"), *base]), "missing.acmi", "INPUT")
    acmi = tmp_path / "x.acmi"
    acmi.write_text("FileType=text/acmi/tacview\nFileVersion=9.9\n")
    _one_line(runner.invoke(app, ["predict", str(acmi), *base]), "x.acmi", "FileVersion")
    _one_line(runner.invoke(app, ["predict", good, *base, "--origin", "north"]), "origin")
    _one_line(runner.invoke(app, ["predict", good, *base, "--format", "kml"]), "format")
    _one_line(runner.invoke(app, ["predict", good, good, *base]), "INPUT", "toy_000")
    _one_line(runner.invoke(app, ["predict", good, "--out", str(out), "--run", str(tmp_path)]), "run.json")
    assert not out.exists()


def test_foreign_acmi_keeps_hex_ids_and_is_resampled(toy, tmp_path):
    """An ACMI of another tool (DataSource not mrtgn's) at 1 Hz: agent ids are the hex ids, the
    tracks are put on the 10 Hz grid, an object not written in a frame keeps its state."""
    lines = ["FileType=text/acmi/tacview", "FileVersion=2.1", "0,ReferenceLongitude=10", "0,ReferenceLatitude=45",
             "0,DataSource=DCS 2.9"]
    for k in range(3):
        lines.append(f"#{k}")
        lines.append(f"a1,T={0.002 * k}|0|3000,Type=Air+FixedWing,Name=F-16C")
        if k != 1:  # b2 not written at 1 s: unchanged there
            lines.append(f"b2,T=0|{0.002 * k}|4000,Type=Air+FixedWing,Name=MiG-29")
    acmi = tmp_path / "dcs.acmi"
    acmi.write_text("\n".join(lines) + "\n")
    res = runner.invoke(app, ["predict", str(acmi), "--out", str(tmp_path / "p"), "--run", str(toy / "run")])
    assert res.exit_code == 0, res.output
    table = pd.read_parquet(tmp_path / "p" / "predictions.parquet")
    assert sorted(table.agent_id.unique()) == [0xA1, 0xB2]
    assert np.allclose(np.unique(table.time), np.arange(21) * 0.1)
    a1 = table[table.agent_id == 0xA1]
    assert (a1.name == "F-16C").all()
    assert np.allclose(np.diff(a1.x), np.diff(a1.x)[0], rtol=1e-3) and a1.x.iloc[-1] > 300.0  # ~0.002 deg of lon
    assert np.allclose(a1.z, 3000.0)
