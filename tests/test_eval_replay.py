"""``plot-predictions`` and ``export-acmi --predictions`` on toy data with scripted predictions.

The predictions files are written by the evaluation's own ``predictions_table`` from an oracle
with known, planted mistakes (one aircraft's intent wrong for its first 20 samples, one aircraft
put in another team from sample 10), so every check knows what the picture must show.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from typer.testing import CliRunner

from mrtgn.cli import app
from mrtgn.dataset import load_graphs, write_toy_dataset
from mrtgn.eval import early, replay as rp
from mrtgn.eval import replay_plot
from mrtgn.eval.evaluate import predictions_table
from mrtgn.eval.metrics import ScenarioResult
from mrtgn.labels import INTENT_NAMES
from mrtgn.sim.scenario import dumps_toml
from scenario_docs import sss_and_nm_scenario

runner = CliRunner()
WRONG_UNTIL = 20  # the planted intent mistake covers samples 0 .. 19
TEAM_FROM = 10  # the planted team mistake starts here


def scripted(truth: rp.Truth, plant: bool = True) -> tuple[ScenarioResult, dict]:
    """Oracle predictions of one scenario, with the two planted mistakes (``plant``)."""
    obs = truth.active.copy()
    intent = np.where(obs, truth.intent, -1)
    team = np.where(obs, truth.team + 7, -1)  # partition labels need not equal team ids
    nm = INTENT_NAMES.index("NM")
    mission_cols = [n for n in range(truth.agent_ids.size) if truth.active[0, n] and truth.intent[0, n] != nm]
    teams = sorted({int(truth.team[0, n]) for n in mission_cols})
    a = mission_cols[0]  # intent wrong at first
    b = next(n for n in mission_cols if truth.team[0, n] == teams[1])  # put in a's team later
    if plant:
        intent[:WRONG_UNTIL, a] = (truth.intent[:WRONG_UNTIL, a] + 1) % len(INTENT_NAMES)
        team[TEAM_FROM:, b] = team[TEAM_FROM, a]
    prob = np.eye(len(INTENT_NAMES), dtype=np.float32)[np.maximum(intent, 0)] * 0.8 + 0.04
    result = ScenarioResult(truth.scenario_id, truth.time, truth.agent_ids, obs, truth.team, truth.intent,
                            truth.phase, truth.role, intent.astype(np.int64), team.astype(np.int64), prob)
    return result, {"intent_wrong": int(truth.agent_ids[a]), "team_wrong": int(truth.agent_ids[b]),
                    "team_of_a": int(truth.team[0, a]), "a_col": a}


def write_predictions(results, actives, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    predictions_table(results, actives).to_parquet(path, index=False)
    return path


@pytest.fixture(scope="module")
def toy(tmp_path_factory):
    """A toy graph folder, an eval folder of planted predictions inside a run folder, and a second
    toy folder with the same scenario ids but other aircraft."""
    root = tmp_path_factory.mktemp("replay")
    write_toy_dataset(root / "raw", root / "graphs", scenarios=2, samples=40, seed=5)
    write_toy_dataset(root / "raw2", root / "graphs2", scenarios=2, samples=40, seed=8)
    run = root / "run"
    run.mkdir()
    (run / "run.json").write_text("{}")
    plants, results, actives = {}, [], []
    for sc in load_graphs(root / "graphs"):
        res, plants[sc.scenario_id] = scripted(rp.truth_from_graph(sc))
        results.append(res)
        actives.append(sc.active)
    write_predictions(results, actives, run / "eval" / "test-full" / "predictions.parquet")
    return {"root": root, "graphs": root / "graphs", "run": run, "plants": plants, "results": results}


def test_resolve_predictions_from_run_eval_folder_or_file(toy, tmp_path):
    want = toy["run"] / "eval" / "test-full" / "predictions.parquet"
    assert rp.resolve_predictions(toy["run"]) == want
    assert rp.resolve_predictions(want.parent) == want
    assert rp.resolve_predictions(want) == want
    with pytest.raises(Exception, match=r"eval/all-full.*the run has: test-full; pick one with --eval"):
        rp.resolve_predictions(toy["run"], "all-full")


def test_replays_need_no_model(toy, tmp_path):
    """Rendering from predictions.parquet imports neither torch nor the model code."""
    import subprocess
    import sys

    code = ("import sys\nfrom mrtgn.eval.replay_plot import plot_predictions\n"
            f"plot_predictions('toy_000', {str(toy['run'])!r}, {str(toy['graphs'])!r}, {str(tmp_path / 'p.png')!r}, dpi=30)\n"
            "assert 'torch' not in sys.modules and 'mrtgn.model' not in sys.modules, sorted(sys.modules)\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "p.png").stat().st_size > 1000


def test_snapshots_show_the_planted_mistakes(toy, tmp_path):
    png = tmp_path / "snap.png"
    res = replay_plot.plot_predictions("toy_000", toy["run"], toy["graphs"], png, snapshots=4, dpi=40)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and res.kind == "snapshots"
    assert [f.sample for f in res.frames] == [0, 13, 26, 39]
    plant = toy["plants"]["toy_000"]
    a, b = plant["intent_wrong"], plant["team_wrong"]
    first, second, third = res.frames[:3]
    # sample 0: only the intent mistake; 13: both; 26: only the team mistake
    assert [m.agent_id for m in first.wrong] == [a]
    assert sorted(m.agent_id for m in second.wrong) == sorted([a, b])
    assert [m.agent_id for m in third.wrong] == [b]
    ma = second.mark(a)
    assert not ma.intent_ok and ma.team_ok and ma.intent_pred != ma.true_intent and ma.prob == pytest.approx(0.84)
    mb = second.mark(b)
    assert mb.intent_ok and not mb.team_ok and mb.shown_team == plant["team_of_a"] != mb.true_team
    assert third.mark(a).intent_ok and not third.mark(a).wrong
    # b is labelled as a member of a's team, and that group's label lists both intents
    group = next(g for g in third.groups if g.shown_team == plant["team_of_a"])
    assert b in group.members and "x" in group.text  # mixed intents: "SSSx4 EPSx1"
    assert all(m.observed for m in third.aircraft)


def test_ecs_and_ttss_are_the_evaluations(toy):
    """The sample marked on the timeline is early.py's ECS / TTSS@3, on the evaluation's rows."""
    pred = toy["run"] / "eval" / "test-full" / "predictions.parquet"
    for res in toy["results"]:
        replay, _, _ = rp.load_replay(res.scenario_id, pred, toy["graphs"])
        per_agent = early.early_metrics([res], k=early.DEFAULT_K)["per_agent"]
        col = {int(x): i for i, x in enumerate(replay.truth.agent_ids)}
        assert len(per_agent) == len(replay.ecs_index) > 0
        for entry in per_agent:
            n = col[entry["agent_id"]]
            assert replay.ecs_index[n] == entry["ecs"] and replay.ttss_index[n] == entry["ttss@3"]
    replay, _, _ = rp.load_replay("toy_000", pred, toy["graphs"])
    a = toy["plants"]["toy_000"]["a_col"]
    assert replay.ecs_index[a] == WRONG_UNTIL and replay.ecs[a] == WRONG_UNTIL  # full protocol: index = sample
    assert replay.ttss[a] == WRONG_UNTIL


def test_animation_writes_the_frames_asked_for_deterministically(toy, tmp_path):
    gif = tmp_path / "a.gif"
    res = runner.invoke(app, ["plot-predictions", "toy_001", "--run", str(toy["run"]), "--data", str(toy["graphs"]),
                              "--out", str(gif), "--fps", "2", "--dpi", "30"])
    assert res.exit_code == 0, res.output
    # 40 samples at 10 Hz: 3.9 s of scenario time -> frames at 0, 0.5, ..., 3.5 s
    with Image.open(gif) as im:
        assert im.n_frames == 8 and im.info["duration"] == 100  # played at 10 frames/s
        size = im.size
    again = replay_plot.plot_predictions("toy_001", toy["run"], toy["graphs"], tmp_path / "b.gif", fps=2, dpi=30)
    assert [f.sample for f in again.frames] == list(range(0, 40, 5)) and again.size_px == size
    assert (tmp_path / "b.gif").read_bytes() == gif.read_bytes()
    fast = replay_plot.plot_predictions("toy_001", toy["run"], toy["graphs"], tmp_path / "c.gif", fps=10, dpi=30,
                                        playback_fps=4)
    with Image.open(tmp_path / "c.gif") as im:
        assert im.n_frames == len(fast.frames) == 40 and im.info["duration"] == 250


def test_events_table_marks_phase_changes_and_engagements(toy, tmp_path):
    import pandas as pd

    raw = toy["root"] / "raw"
    events = pd.DataFrame({"scenario_id": "toy_000", "time": [1.0, 1.0, 2.5], "agent_id": [1, 2, 1],
                           "kind": ["phase", "phase", "engage"], "target": ["T1", "T1", "T1"],
                           "detail": ["1->2", "1->2", "role=striker"]})
    events.to_parquet(raw / "toy_000.events.parquet", index=False)
    try:
        replay, evs, targets = rp.load_replay("toy_000", toy["run"], toy["graphs"], raw_dir=raw)
    finally:
        (raw / "toy_000.events.parquet").unlink()
    team = int(replay.truth.team[0, 0])
    assert [(e.kind, e.sample, e.team, e.text) for e in evs] == [("phase", 10, team, "P2"), ("engage", 25, team, "engage T1")]
    assert targets == []  # toy trajectories carry no scenario metadata
    frame = rp.frame_data(replay, 20, evs)
    assert [e.kind for e in frame.events] == ["phase"]
    # without the events table phase changes come from the labels, one per team and change
    labelled = rp.events_from_labels(replay.truth)
    assert labelled and all(e.kind == "phase" and e.text in ("P2", "P3") for e in labelled)
    assert len({(e.team, e.text) for e in labelled}) == len(labelled)


def _one_line_error(res, *needles):
    assert res.exit_code == 2, res.output
    assert len(res.output.strip().splitlines()) == 1, res.output
    for needle in needles:
        assert needle in res.output, res.output


def test_bad_inputs_give_one_line_and_write_nothing(toy, tmp_path):
    out = tmp_path / "x.png"
    args = ["plot-predictions", "toy_000", "--data", str(toy["graphs"]), "--out", str(out)]
    pred = toy["run"] / "eval" / "test-full" / "predictions.parquet"
    # predictions evaluated on another graph folder with the same scenario ids
    other = []
    for sc in load_graphs(toy["root"] / "graphs2"):
        other.append((scripted(rp.truth_from_graph(sc), plant=False)[0], sc.active))
    foreign = write_predictions([r for r, _ in other], [a for _, a in other], tmp_path / "foreign" / "predictions.parquet")
    res = runner.invoke(app, [*args, "--run", str(foreign)])
    _one_line_error(res, str(foreign), "another graph folder")
    # a scenario the predictions do not cover
    only_one = write_predictions(toy["results"][1:], [r.observed for r in toy["results"][1:]],
                                 tmp_path / "one" / "predictions.parquet")
    res = runner.invoke(app, [*args, "--run", str(only_one)])
    _one_line_error(res, str(only_one), "scenario_id", "no predictions for scenario 'toy_000'", "toy_001")
    # a scenario the graph folder does not have, an evaluation the run does not have
    res = runner.invoke(app, [*args[:1], "toy_999", *args[2:], "--run", str(pred)])
    _one_line_error(res, "SCENARIO_ID", "no scenario 'toy_999'")
    res = runner.invoke(app, [*args, "--run", str(toy["run"]), "--eval", "val-full"])
    _one_line_error(res, "eval/val-full", "the run has: test-full")
    # not a predictions file; a bad frame rate; mp4 without ffmpeg; an unknown format
    res = runner.invoke(app, [*args, "--run", str(toy["root"] / "raw" / "toy_000.parquet")])
    _one_line_error(res, "missing column(s)", "toy_000.parquet")
    res = runner.invoke(app, [*args[:-1], str(tmp_path / "x.gif"), "--run", str(pred), "--fps", "20"])
    _one_line_error(res, "fps", "exceeds the scenario's sample rate of 10 Hz")
    res = runner.invoke(app, [*args[:-1], str(tmp_path / "x.webm"), "--run", str(pred)])
    _one_line_error(res, "unknown output format '.webm'")
    assert not list(tmp_path.glob("x*")), list(tmp_path.glob("x*"))


def test_mp4_needs_ffmpeg(toy, tmp_path, monkeypatch):
    monkeypatch.setattr(replay_plot.animation.writers, "is_available", lambda name: False)
    res = runner.invoke(app, ["plot-predictions", "toy_000", "--run", str(toy["run"]), "--data", str(toy["graphs"]),
                              "--out", str(tmp_path / "x.mp4")])
    _one_line_error(res, "writing .mp4 needs ffmpeg on PATH")
    assert not (tmp_path / "x.mp4").exists()


def test_mp4_goes_through_the_ffmpeg_writer(toy, tmp_path, monkeypatch):
    """A stand-in ffmpeg that stores how many bytes of raw frames it was fed."""
    import matplotlib

    fake = tmp_path / "ffmpeg"
    fake.write_text('#!/bin/sh\nfor a; do last="$a"; done\nwc -c > "$last"\n')
    fake.chmod(0o755)
    monkeypatch.setitem(matplotlib.rcParams, "animation.ffmpeg_path", str(fake))
    out = tmp_path / "a.mp4"
    res = replay_plot.plot_predictions("toy_000", toy["run"], toy["graphs"], out, fps=2, dpi=30)
    w, h = res.size_px
    assert w == 360 and h > 300  # 12 in at 30 dpi
    assert int(out.read_text().split()[0]) == len(res.frames) * w * h * 4 == 8 * w * h * 4  # raw RGBA frames


def test_model_without_team_head_is_coloured_by_true_team(toy):
    truth = rp.truth_from_graph(load_graphs(toy["graphs"]).by_id("toy_000"))
    res, _ = scripted(truth, plant=False)
    res = ScenarioResult(res.scenario_id, res.time, res.agent_ids, res.observed, res.team, res.intent, res.phase,
                         res.role, res.intent_pred, None, res.intent_prob)
    replay = rp.build_replay(truth, predictions_table([res], [truth.active]), "p.parquet")
    assert not replay.has_team_head and replay.team_ok.all()
    assert np.array_equal(replay.shown_team[truth.active], truth.team[truth.active])


# --- ACMI -------------------------------------------------------------------------------------------


def scenario_doc() -> dict:
    return sss_and_nm_scenario("acmi")


def parse_acmi(text: str) -> tuple[list[float], dict[float, dict[str, dict[str, str]]]]:
    """Frame times and, per frame, every live object's properties as Tacview would hold them
    (properties persist until changed; ``-id`` removes an object; ``\\,`` is an escaped comma)."""
    import re

    state: dict[str, dict[str, str]] = {}
    frames: dict[float, dict[str, dict[str, str]]] = {}
    times: list[float] = []
    now = None
    for line in text.splitlines()[2:]:
        if line.startswith("#"):
            if now is not None:
                frames[now] = {k: dict(v) for k, v in state.items()}
            now = float(line[1:])
            times.append(now)
        elif line.startswith("-"):
            state.pop(line[1:], None)
        elif not line.startswith("0,"):
            obj, _, rest = line.partition(",")
            props = state.setdefault(obj, {})
            for part in re.split(r"(?<!\\),", rest):
                key, _, value = part.partition("=")
                props[key] = value.replace("\\,", ",")
    frames[now] = {k: dict(v) for k, v in state.items()}
    return times, frames


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    root = tmp_path_factory.mktemp("acmi")
    spec = root / "spec.toml"
    spec.write_text(dumps_toml(scenario_doc()))
    res = runner.invoke(app, ["simulate", str(spec), "--out", str(root / "raw")])
    assert res.exit_code == 0, res.output
    from mrtgn.sim.acmi import read_recording

    df, _ = read_recording(root / "raw" / "acmi.parquet")
    truth = rp.truth_from_trajectory(df, "acmi")
    result = ScenarioResult(truth.scenario_id, truth.time, truth.agent_ids, truth.active.copy(), truth.team,
                            truth.intent, truth.phase, truth.role,
                            np.where(truth.active, truth.intent, -1),
                            np.where(truth.active, truth.team, -1),
                            np.eye(len(INTENT_NAMES), dtype=np.float32)[np.maximum(truth.intent, 0)] * 0.9 + 0.02)
    col = {int(a): i for i, a in enumerate(truth.agent_ids)}
    result.intent_pred[:15, col[2]] = INTENT_NAMES.index("EPS")  # aircraft 2: wrong intent for 1.5 s
    result.team_pred[10:, col[9]] = 1  # NM aircraft 9 put in the SSS team from 1 s
    write_predictions([result], [truth.active], root / "eval" / "predictions.parquet")
    return root


def test_acmi_with_predictions_parses_back(flown, tmp_path):
    out = tmp_path / "p.acmi"
    res = runner.invoke(app, ["export-acmi", str(flown / "raw" / "acmi.parquet"), "--out", str(out),
                              "--predictions", str(flown / "eval")])
    assert res.exit_code == 0, res.output
    assert "5 aircraft" in res.output and "predictions.parquet" in res.output
    plain = tmp_path / "plain.acmi"
    assert runner.invoke(app, ["export-acmi", str(flown / "raw" / "acmi.parquet"), "--out", str(plain)]).exit_code == 0
    times, frames = parse_acmi(out.read_text())
    plain_times, plain_frames = parse_acmi(plain.read_text())
    assert times == plain_times and len(times) == 30 and times[0] == 0.0 and times[-1] == pytest.approx(2.9)
    for t in times:  # same objects, same positions and true coalitions as the plain export
        assert set(frames[t]) == set(plain_frames[t])
        for obj, props in plain_frames[t].items():
            assert frames[t][obj]["T"] == props["T"] and frames[t][obj].get("Coalition") == props.get("Coalition")
    aircraft = {f"{a + 1:x}" for a in (1, 2, 3, 4, 9)}
    assert aircraft | {"10000"} == set(frames[0.0])  # 5 aircraft + the target
    first = frames[0.0]
    assert first["3"]["Name"] == "f16 left_flanker #2 | EPS 2% | WRONG intent (true SSS)"  # p(EPS) = 0.02
    assert first["3"]["PredIntent"] == "EPS" and first["3"]["PredCorrect"] == "0"
    assert first["2"]["Name"] == "f16 striker #1 | SSS 92%" and first["2"]["PredCorrect"] == "1"
    assert first["2"]["Color"] == "Red" and first["a"]["Color"] == "Grey"  # colour = predicted team
    later = frames[times[16]]
    assert later["3"]["PredCorrect"] == "1" and "WRONG" not in later["3"]["Name"]
    # NM aircraft 9 in the SSS team: SSS's colour, marked wrong, the true team kept as coalition
    assert later["a"]["Color"] == "Red" and later["a"]["Name"].endswith("| WRONG team")
    assert later["a"]["PredTeam"] == "Team 1" and later["a"]["Coalition"] == "Team 2 NM"
    assert "a" not in frames[times[-1]]  # it leaves at 2 s
    assert all(frames[t][obj]["PredCorrect"] == "1" for t in times[16:] for obj in aircraft - {"a"}
               if obj in frames[t])


def test_acmi_rejects_predictions_of_another_recording(flown, toy, tmp_path):
    out = tmp_path / "p.acmi"
    res = runner.invoke(app, ["export-acmi", str(flown / "raw" / "acmi.parquet"), "--out", str(out),
                              "--predictions", str(toy["run"])])
    _one_line_error(res, "no predictions for scenario 'acmi'", "scenario_id")
    # the same scenario id, other aircraft: rows checked against the recording
    import pandas as pd

    pred = pd.read_parquet(flown / "eval" / "predictions.parquet")
    pred.loc[pred["agent_id"] == 3, "intent"] = "EPS"
    pred.to_parquet(tmp_path / "edited.parquet", index=False)
    res = runner.invoke(app, ["export-acmi", str(flown / "raw" / "acmi.parquet"), "--out", str(out),
                              "--predictions", str(tmp_path / "edited.parquet")])
    _one_line_error(res, "edited.parquet: intent", "true intent of agent 3")
    assert not out.exists()
