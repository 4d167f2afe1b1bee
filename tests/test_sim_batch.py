"""The batch runner: determinism across worker counts, resume after a kill, failures, atomicity."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from mrtgn.sim import batch, world
from mrtgn.sim.aircraft import FlightDiverged
from mrtgn.sim.recorder import read_metadata

TINY_RECIPE = """
[recipe]
name = "tiny"
count = 3
seed = 11
duration_s = 3.0

[recipe.origin]
lat_deg = 36.0
lon_deg = -115.0

[recipe.mix]
missions_min = 1
missions_max = 1
aircraft_min = 5
aircraft_max = 6
nm_min = 1
nm_max = 2
nm_late_entry_probability = 0.5
nm_early_exit_probability = 0.5

[recipe.geometry]
nm_spawn_s = [0.5, 1.5]
nm_exit_s = [2.0, 2.8]
"""


@pytest.fixture
def recipe(tmp_path) -> Path:
    path = tmp_path / "tiny.toml"
    path.write_text(TINY_RECIPE)
    return path


def manifest(out: Path) -> list[dict]:
    return json.loads((out / "manifest.json").read_text())["scenarios"]


def tables(out: Path, scenario_id: str):
    return pq.read_table(out / f"{scenario_id}.parquet"), pq.read_table(out / f"{scenario_id}.events.parquet")


def test_same_tables_for_any_worker_count(recipe, tmp_path):
    one = batch.simulate(recipe, tmp_path / "w1", count=2, workers=1)
    two = batch.simulate(recipe, tmp_path / "w2", count=2, workers=2)
    assert one.ran == two.ran == 2 and one.failed == two.failed == 0
    assert manifest(tmp_path / "w1") == manifest(tmp_path / "w2")
    for entry in manifest(tmp_path / "w1"):
        a, b = tables(tmp_path / "w1", entry["scenario_id"]), tables(tmp_path / "w2", entry["scenario_id"])
        assert a[0].equals(b[0]) and a[1].equals(b[1])
        assert a[0].schema.metadata == b[0].schema.metadata
        assert a[0].num_rows == entry["rows"] > 0


def test_outputs_layout_and_metadata(recipe, tmp_path):
    out = tmp_path / "out"
    batch.simulate(recipe, out, count=1)
    entry = manifest(out)[0]
    assert entry["status"] == "ok" and entry["file"] == "tiny_000.parquet" and entry["samples"] == 30
    meta = read_metadata(out / "tiny_000.parquet")
    assert meta["spec_hash"] == entry["spec_hash"]
    assert set(meta) >= {"scenario", "seed", "rates", "versions"} and "jsbsim" in meta["versions"]
    assert (out / "scenarios" / "tiny_000.toml").exists()  # each scenario re-runnable alone
    again = batch.simulate(out / "scenarios" / "tiny_000.toml", tmp_path / "alone")
    assert again.ran == 1
    assert tables(out, "tiny_000")[0].equals(tables(tmp_path / "alone", "tiny_000")[0])
    assert not [p for p in out.rglob("*") if p.name.endswith(".tmp")]


def test_resume_after_a_kill_loses_and_duplicates_nothing(recipe, tmp_path, monkeypatch):
    reference = tmp_path / "ref"
    batch.simulate(recipe, reference)
    out = tmp_path / "out"
    real = batch.run_one
    calls = []

    def killed_on_second(*args):
        calls.append(args[0]["scenario"]["id"])
        if len(calls) == 2:
            raise KeyboardInterrupt  # the process dies mid-run
        return real(*args)

    monkeypatch.setattr(batch, "run_one", killed_on_second)
    with pytest.raises(KeyboardInterrupt):
        batch.simulate(recipe, out)
    assert [e["scenario_id"] for e in manifest(out)] == ["tiny_000"]
    monkeypatch.setattr(batch, "run_one", real)
    resumed = batch.simulate(recipe, out)
    assert (resumed.ran, resumed.skipped) == (2, 1)
    ids = [e["scenario_id"] for e in manifest(out)]
    assert ids == ["tiny_000", "tiny_001", "tiny_002"]
    assert manifest(out) == manifest(reference)
    for sid in ids:
        assert tables(out, sid)[0].equals(tables(reference, sid)[0])
    assert batch.simulate(recipe, out).ran == 0  # a third run has nothing left to do


def test_trajectory_written_but_manifest_missing_is_adopted(recipe, tmp_path):
    out = tmp_path / "out"
    batch.simulate(recipe, out)
    before = manifest(out)
    (out / "manifest.json").unlink()  # killed between the trajectory and the manifest write
    resumed = batch.simulate(recipe, out)
    assert (resumed.ran, resumed.skipped) == (0, 3)
    assert manifest(out) == before
    # the opposite: the manifest lists a scenario whose file was deleted -> flown again
    reference = tables(out, "tiny_001")[0]
    (out / "tiny_001.parquet").unlink()
    again = batch.simulate(recipe, out)
    assert (again.ran, again.skipped) == (1, 2) and manifest(out) == before
    assert tables(out, "tiny_001")[0].equals(reference)


def test_changed_spec_is_flown_again(recipe, tmp_path):
    out = tmp_path / "out"
    batch.simulate(recipe, out, count=1)
    first = manifest(out)[0]["spec_hash"]
    rerun = batch.simulate(recipe, out, count=1, seed=12)
    assert rerun.ran == 1 and manifest(out)[0]["spec_hash"] != first


def test_divergence_is_retried_then_recorded_as_failed(recipe, tmp_path, monkeypatch):
    attempts = []

    def always_diverges(scenario, attempt=0):
        attempts.append(attempt)
        raise FlightDiverged(f"ground contact at t=1.00 s (attempt {attempt})")

    monkeypatch.setattr(world, "fly", always_diverges)
    out = tmp_path / "out"
    summary = batch.simulate(recipe, out, count=1)
    entry = manifest(out)[0]
    assert summary.failed == 1 and attempts == [0, 1, 2, 3]  # max_retries = 3
    assert entry["status"] == "failed" and "ground contact" in entry["reason"] and entry["attempts"] == 4
    assert entry["file"] is None and not (out / "tiny_000.parquet").exists()
    assert batch.simulate(recipe, out, count=1).ran == 0  # the same spec is not retried forever


def test_a_retry_with_a_new_sub_seed_can_succeed(recipe, tmp_path, monkeypatch):
    real = world.fly

    def diverges_once(scenario, attempt=0):
        if attempt == 0:
            raise FlightDiverged("NaN or infinite state at t=0.50 s")
        return real(scenario, attempt)

    monkeypatch.setattr(world, "fly", diverges_once)
    out = tmp_path / "out"
    batch.simulate(recipe, out, count=1)
    entry = manifest(out)[0]
    assert entry["status"] == "ok" and entry["attempts"] == 2
    assert read_metadata(out / "tiny_000.parquet")["attempt"] == 1
    # attempt 1 jitters the initial states, so it is not a copy of attempt 0
    monkeypatch.setattr(world, "fly", real)
    plain = tmp_path / "plain"
    batch.simulate(recipe, plain, count=1)
    assert not tables(out, "tiny_000")[0].column("x").equals(tables(plain, "tiny_000")[0].column("x"))


def test_resume_after_sigkill_of_the_cli(recipe, tmp_path):
    """A real kill: SIGKILL the `mrtgn simulate` process once its first scenario is recorded."""
    longer = tmp_path / "longer.toml"
    longer.write_text(recipe.read_text().replace("duration_s = 3.0", "duration_s = 12.0").replace(
        "nm_exit_s = [2.0, 2.8]", "nm_exit_s = [8.0, 11.0]"))
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "mrtgn.cli", "simulate", str(longer), "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline and proc.poll() is None:
        if (out / "manifest.json").exists() and manifest(out):
            os.kill(proc.pid, signal.SIGKILL)
            break
        time.sleep(0.05)
    proc.wait(timeout=60)
    done_before = [e["scenario_id"] for e in manifest(out)]
    assert 1 <= len(done_before) <= 3
    resumed = batch.simulate(longer, out)
    assert resumed.skipped >= len(done_before) and resumed.ran == 3 - resumed.skipped
    assert [e["scenario_id"] for e in manifest(out)] == ["tiny_000", "tiny_001", "tiny_002"]
    reference = tmp_path / "ref"
    batch.simulate(longer, reference)
    assert manifest(out) == manifest(reference)
    for e in manifest(out):
        assert tables(out, e["scenario_id"])[0].equals(tables(reference, e["scenario_id"])[0])
    assert not [p for p in out.iterdir() if p.name.endswith(".tmp")]


def test_count_past_the_recipe_extends_an_existing_folder(recipe, tmp_path):
    """The tiny recipe has count 3. A folder of its 3 (as written before --count could pass the
    recipe) resumes under --count 4: the 3 are kept byte for byte, 1 more is flown, and all 4
    are the tables a --count 4 run from scratch writes."""
    out = tmp_path / "out"
    first = batch.simulate(recipe, out)
    assert (first.total, first.ran, first.recipe_count) == (3, 3, 3)
    before = {p.name: p.read_bytes() for p in out.glob("*.parquet")}
    assert sorted(before) == sorted(f"tiny_00{i}{ext}" for i in range(3) for ext in (".parquet", ".events.parquet"))
    more = batch.simulate(recipe, out, count=4)
    assert (more.total, more.ran, more.skipped, more.failed) == (4, 1, 3, 0)
    assert more.line() == f"4 scenarios asked for (the recipe's own count is 3): 1 flown, 3 already done, 0 failed -> {out}"
    assert {name: (out / name).read_bytes() for name in before} == before
    ids = [e["scenario_id"] for e in manifest(out)]
    assert ids == [f"tiny_00{i}" for i in range(4)]
    fresh = tmp_path / "fresh"
    batch.simulate(recipe, fresh, count=4, workers=2)
    assert manifest(fresh) == manifest(out)
    for sid in ids:
        a, b = tables(out, sid), tables(fresh, sid)
        assert a[0].equals(b[0]) and a[1].equals(b[1]) and a[0].schema.metadata == b[0].schema.metadata
    # fewer than the recipe: the first N, nothing flown again
    fewer = batch.simulate(recipe, out, count=2)
    assert (fewer.total, fewer.ran, fewer.skipped) == (2, 0, 2)
    assert fewer.line().startswith("2 scenarios asked for (the recipe's own count is 3): 0 flown, 2 already done")
    assert batch.simulate(recipe, out).line().startswith("3 scenarios asked for: 0 flown, 3 already done")


def test_flight_cost_counts_steps_and_aircraft_by_hand():
    """3 s at 10 Hz control / 60 Hz physics: 30 ticks of 6 steps. Four aircraft stay (4 x 180),
    one spawns at 0.5 s and leaves at 2.0 s (ticks 5..19: 15 x 6 = 90)."""
    from mrtgn.sim.scenario import scenario_from_dict

    base = {"airframe": "f16", "alt_m": 3000.0, "heading_deg": 0.0, "speed_mps": 220.0, "y_m": 0.0}
    doc = {
        "scenario": {"id": "cost", "seed": 1, "duration_s": 3.0},
        "origin": {"lat_deg": 36.0, "lon_deg": -115.0},
        "teams": [{"id": k + 1, "mission": "NM", "params": {"pattern": "transit"},
                   "aircraft": [{**base, "id": k + 1, "role": "nm", "x_m": 3000.0 * k,
                                 **({"spawn_s": 0.5, "exit_s": 2.0} if k == 4 else {})}]} for k in range(5)],
    }
    s = scenario_from_dict(doc, "cost.toml")
    assert s.num_ticks == 30
    assert s.active_ticks() == {1: (0, 30), 2: (0, 30), 3: (0, 30), 4: (0, 30), 5: (5, 20)}
    assert s.aircraft_steps() == 4 * 180 + 90
    assert batch.flight_cost(s) == 4 * 180 + 90 + 5 * batch.CONSTRUCTION_STEPS
    rows = world.run_scenario(s).trajectory.num_rows
    assert rows == 4 * 30 + 15  # one row per active aircraft per tick (record_hz = control_hz)


def test_pool_takes_the_longest_scenarios_first(recipe, tmp_path):
    """The executor is handed the scenarios in decreasing flight cost; the manifest stays in id order."""
    from mrtgn.executor import LocalExecutor

    submitted = []

    class Recording(LocalExecutor):  # runs each task in this process, in the order it is handed them
        def map_unordered(self, fn, args, **kw):
            args = list(args)
            submitted.extend(a[0]["scenario"]["id"] for a in args)
            return super().map_unordered(fn, args, **kw)

    out = tmp_path / "out"
    batch.simulate(recipe, out, executor=Recording(), seed=5)  # seed 5: the costs grow with the id
    from mrtgn.sim.recipe import load_spec

    costs = {s.id: batch.flight_cost(s) for s in load_spec(recipe, seed=5)}
    assert costs["tiny_000"] < costs["tiny_001"] < costs["tiny_002"]
    assert submitted == ["tiny_002", "tiny_001", "tiny_000"]
    assert [e["scenario_id"] for e in manifest(out)] == ["tiny_000", "tiny_001", "tiny_002"]
    assert len(list((out / "scenarios").glob("*.toml"))) == 3


def test_recording_rate_is_configurable():
    """record_hz = 5 with control at 10 Hz: every second control tick, time step 0.2 s."""
    from mrtgn.sim.scenario import scenario_from_dict

    doc = {
        "scenario": {"id": "rates", "seed": 1, "duration_s": 2.0},
        "origin": {"lat_deg": 36.0, "lon_deg": -115.0},
        "rates": {"physics_hz": 120.0, "control_hz": 10.0, "record_hz": 5.0},
        "teams": [{"id": 1, "mission": "NM", "params": {"pattern": "transit"},
                   "aircraft": [{"id": 1, "role": "nm", "x_m": 0.0, "y_m": 0.0, "alt_m": 3000.0,
                                 "heading_deg": 90.0, "speed_mps": 220.0}]}],
    }
    out = world.run_scenario(scenario_from_dict(doc, "rates.toml"))
    df = out.trajectory.to_pandas()
    assert list(df.time) == [k / 5.0 for k in range(10)]
    # heading east at ~220 m/s: about 0.2 s x 220 m/s = 44 m per recorded sample
    assert abs(df.x.diff().dropna().median() - 44.0) < 2.0 and abs(df.y.iloc[-1] - df.y.iloc[0]) < 5.0
