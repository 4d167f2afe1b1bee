"""Simulation benchmark: aircraft-steps/s of ``simulate`` vs a bare JSBSim loop, and the default
dataset's wall time and phase shares.

Part 1 (always): one scenario (default: ``scenarios/examples/all_missions.toml``, 18 aircraft,
cut to ``--seconds``) flown by the world loop (missions + guidance + autopilot + physics +
recording + building the parquet tables), against a bare loop that builds the same aircraft
(same :class:`mrtgn.sim.aircraft.Aircraft` constructor, so the same trims) over the same active
intervals and only calls ``fdm.run()`` ``physics_hz / control_hz`` times per control tick. The
two sides alternate ``--repeats`` times and each keeps its best CPU time (``time.process_time``),
so load from other processes on a shared machine hits both alike. Figure of merit: the ratio
simulate / bare of aircraft-steps per second (goal >= 0.6).

Part 2 (``--dataset``): ``mrtgn simulate scenarios/default.toml`` on ``--workers`` processes into
``--out`` (a temporary folder by default; an existing one resumes), its wall time, and the share of
each phase in every mission team's samples over the whole dataset (the evaluation is phase-wise,
so every team should spend a fair share in each phase).

    .venv/bin/python -m bench.bench_simulate [--scenario FILE] [--seconds 50] [--repeats 3]
    .venv/bin/python -m bench.bench_simulate --dataset [--workers 2] [--out DIR]
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import tempfile
import time
from pathlib import Path

import pandas as pd

from mrtgn.sim.aircraft import Aircraft, InitialState
from mrtgn.sim.frames import GeoOrigin
from mrtgn.sim.scenario import Scenario, load_scenario

REPO = Path(__file__).resolve().parents[1]


def active_ticks(s: Scenario) -> dict[int, tuple[int, int]]:
    """agent -> (spawn tick, exit tick), as the world loop computes them."""
    hz = s.rates.control_hz
    n = int(round(s.duration_s * hz))
    return {
        a.id: (int(round(a.spawn_s * hz)), n if a.exit_s is None else int(round(a.exit_s * hz)))
        for _, a in s.aircraft
    }


def steps_of(s: Scenario) -> int:
    per_tick = int(round(s.rates.physics_hz / s.rates.control_hz))
    return sum((stop - start) * per_tick for start, stop in active_ticks(s).values())


def time_simulate(s: Scenario) -> float:
    from mrtgn.sim.world import World

    t0 = time.process_time()
    recorder = World(s, 0).run()
    recorder.trajectory_table({"scenario": s.to_dict()})
    recorder.events_table()
    return time.process_time() - t0


def time_bare(s: Scenario) -> float:
    o = s.origin
    origin = GeoOrigin(o.lat_deg, o.lon_deg, o.alt_m)
    ticks = active_ticks(s)
    per_tick = range(int(round(s.rates.physics_hz / s.rates.control_hz)))
    specs = {a.id: a for _, a in s.aircraft}
    n = int(round(s.duration_s * s.rates.control_hz))
    t0 = time.process_time()
    active: dict[int, object] = {}
    for k in range(n):
        for agent_id, (start, stop) in ticks.items():
            if k == start:
                a = specs[agent_id]
                active[agent_id] = Aircraft(
                    a.airframe, InitialState(a.x_m, a.y_m, a.alt_m, math.radians(a.heading_deg), a.speed_mps),
                    origin, physics_hz=s.rates.physics_hz, terrain_elevation_m=s.terrain_elevation_m,
                    min_agl_m=s.min_agl_m, control_hz=s.rates.control_hz,
                ).fdm.run
            elif k == stop:
                active.pop(agent_id, None)
        for run in active.values():
            for _ in per_tick:
                run()
    return time.process_time() - t0


def bench_ratio(scenario_file: Path, seconds: float, repeats: int) -> None:
    s = load_scenario(scenario_file)
    if seconds < s.duration_s:
        s = dataclasses.replace(
            s,
            duration_s=seconds,
            teams=tuple(
                dataclasses.replace(t, aircraft=tuple(
                    dataclasses.replace(a, exit_s=None if a.exit_s is None or a.exit_s > seconds else a.exit_s)
                    for a in t.aircraft if a.spawn_s < seconds
                ))
                for t in s.teams
            ),
        )
    steps = steps_of(s)
    best_sim = best_bare = math.inf
    for _ in range(repeats):
        best_bare = min(best_bare, time_bare(s))
        best_sim = min(best_sim, time_simulate(s))
    bare, sim = steps / best_bare, steps / best_sim
    print(f"scenario {s.id}: {len(s.aircraft)} aircraft, {s.duration_s:g} s, {steps:,} aircraft-steps; "
          f"best of {repeats} (CPU time)")
    print(f"  bare JSBSim loop     {bare:10,.0f} aircraft-steps/s  ({best_bare:.2f} s)")
    print(f"  simulate world loop  {sim:10,.0f} aircraft-steps/s  ({best_sim:.2f} s)")
    print(f"  ratio simulate / bare = {sim / bare:.3f}  (goal >= 0.6)")


def phase_shares(out_dir: Path) -> pd.DataFrame:
    """One row per mission team: the share of its samples in each phase."""
    rows = []
    for path in sorted(out_dir.glob("*.parquet")):
        if path.name.endswith(".events.parquet"):
            continue
        df = pd.read_parquet(path, columns=["time", "team_id", "intent", "phase"])
        df = df[df.intent != "NM"]
        for (team, intent), g in df.groupby(["team_id", "intent"]):
            shares = g.groupby("time").phase.first().value_counts(normalize=True)
            rows.append({"scenario": path.stem, "team": int(team), "intent": intent,
                         **{f"P{p}": float(shares.get(p, 0.0)) for p in (1, 2, 3)}})
    return pd.DataFrame(rows)


def bench_dataset(workers: int, out: Path | None) -> None:
    from mrtgn.sim.batch import read_manifest, simulate

    with tempfile.TemporaryDirectory() as tmp:
        out_dir = out if out is not None else Path(tmp) / "default"
        t0 = time.perf_counter()
        summary = simulate(REPO / "scenarios" / "default.toml", out_dir, workers=workers)
        wall = time.perf_counter() - t0
        entries = read_manifest(out_dir)
        rows = sum(e["rows"] for e in entries)
        print(f"default dataset: {summary.total} scenarios ({summary.ran} flown, {summary.skipped} already done, "
              f"{summary.failed} failed), {rows:,} rows, {workers} workers: {wall:.1f} s wall")
        shares = phase_shares(out_dir)
        agg = shares.groupby("intent")[["P1", "P2", "P3"]].agg(["mean", "min"])
        print(f"phase shares of the {len(shares)} mission teams (share of each team's samples):")
        print(agg.round(3).to_string())
        low = shares[shares[["P1", "P2", "P3"]].min(axis=1) < 0.2]
        smallest = shares[["P1", "P2", "P3"]].min().min()
        print(f"teams with a phase under 20 %: {len(low)}; smallest share of any team {smallest:.3f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", type=Path, default=REPO / "scenarios" / "examples" / "all_missions.toml")
    parser.add_argument("--seconds", type=float, default=50.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--dataset", action="store_true", help="also simulate the default dataset")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    bench_ratio(args.scenario, args.seconds, args.repeats)
    if args.dataset:
        bench_dataset(args.workers, args.out)


if __name__ == "__main__":
    main()
