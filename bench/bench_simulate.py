"""Simulation benchmark: ``simulate`` against bare JSBSim loops stepping the same aircraft-steps,
in one scenario and for the whole default dataset; the default dataset's phase shares.

Part 1 (always): one scenario (default: ``scenarios/examples/all_missions.toml``, 18 aircraft,
cut to ``--seconds``) flown by the world loop (missions + guidance + autopilot + physics +
recording + building the parquet tables), against a bare loop that builds the same aircraft
(same :class:`mrtgn.sim.aircraft.Aircraft` constructor, so the same trims) over the same active
intervals and only calls ``fdm.run()`` ``physics_hz / control_hz`` times per control tick. The
two sides alternate ``--repeats`` times and each keeps its best CPU time (``time.process_time``),
so load from other processes on a shared machine hits both alike. Figure of merit: the ratio
simulate / bare of aircraft-steps per second (goal >= 0.6).

Part 2 (``--dataset``): the whole process ``mrtgn simulate scenarios/default.toml --workers W``
(a fresh output folder; interpreter start, imports, validation, scenario files, the pool, every
flight, every parquet write, the manifest), against the bare loops over the same 74 scenarios
run in the same run on ``W`` spawned worker processes: each worker takes scenarios from the
same longest-first queue, builds each aircraft when it spawns and steps it ``fdm.run()`` while it
is active, timing the builds apart from the steps. Two references:

- *stepping*: what ``W`` bare loops take to step the same aircraft-steps (the slowest worker's
  stepping time), the reference of the whole-process goal (>= 0.8);
- *stepping + construction*: the same with each aircraft's model load and trim (fresh, as
  ``simulate`` builds them), what part 1's bare loop measures.

The bare pass and the whole process alternate ``--dataset-repeats`` times; each keeps its best
wall time. Ratios are reference / whole, in wall time and in CPU time (the whole process's CPU is
that of the ``mrtgn`` process and its workers). The tables written are checked against
``--digests`` (the per-table digests of the code before the throughput work, so "results
unchanged" is checked on every run), then the share of each phase in every mission team's
samples is printed (the evaluation is phase-wise, so every team should spend a fair share in
each phase). ``--breakdown`` adds a pass of the default dataset where each worker flies each
scenario twice back to back, by the bare loop and by ``simulate``'s own worker function with
every part of its time measured (construction, table building, parquet writes; the per-sample
Python is the rest once the bare stepping time of the same scenario is taken off), and the
process-level costs (interpreter + CLI imports, worker start-up, idle workers at the end).

    .venv/bin/python -m bench.bench_simulate [--scenario FILE] [--seconds 50] [--repeats 3]
    .venv/bin/python -m bench.bench_simulate --dataset [--workers 2] [--dataset-repeats 3] [--breakdown] [--skip-scenario]
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import math
import multiprocessing
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import pandas as pd

from mrtgn.sim.aircraft import Aircraft, InitialState
from mrtgn.sim.frames import GeoOrigin
from mrtgn.sim.scenario import Scenario, load_scenario

REPO = Path(__file__).resolve().parents[1]
DEFAULT_RECIPE = REPO / "scenarios" / "default.toml"
DIGESTS = REPO / "bench" / "simulate_digests.json"


def active_ticks(s: Scenario) -> dict[int, tuple[int, int]]:
    """agent -> (spawn tick, exit tick), as the world loop computes them."""
    return s.active_ticks()


def steps_of(s: Scenario) -> int:
    return s.aircraft_steps()


def _build(s: Scenario, a: Any, origin: GeoOrigin) -> Aircraft:
    return Aircraft(
        a.airframe, InitialState(a.x_m, a.y_m, a.alt_m, math.radians(a.heading_deg), a.speed_mps),
        origin, physics_hz=s.rates.physics_hz, terrain_elevation_m=s.terrain_elevation_m,
        min_agl_m=s.min_agl_m, control_hz=s.rates.control_hz,
    )


def bare_loop(s: Scenario) -> dict[str, float]:
    """The bare loop over ``s``: each aircraft built when it spawns (timed apart), then only
    ``fdm.run()`` while it is active. Wall and CPU seconds of the builds and of the whole loop."""
    o = s.origin
    origin = GeoOrigin(o.lat_deg, o.lon_deg, o.alt_m)
    ticks = s.active_ticks()
    per_tick = range(int(round(s.rates.physics_hz / s.rates.control_hz)))
    specs = {a.id: a for _, a in s.aircraft}
    build_wall = build_cpu = 0.0
    w0, c0 = time.perf_counter(), time.process_time()
    active: dict[int, Any] = {}
    for k in range(s.num_ticks):
        for agent_id, (start, stop) in ticks.items():
            if k == start:
                bw, bc = time.perf_counter(), time.process_time()
                active[agent_id] = _build(s, specs[agent_id], origin).fdm.run
                build_wall += time.perf_counter() - bw
                build_cpu += time.process_time() - bc
            elif k == stop:
                active.pop(agent_id, None)
        for run in active.values():
            for _ in per_tick:
                run()
    return {"wall": time.perf_counter() - w0, "cpu": time.process_time() - c0,
            "build_wall": build_wall, "build_cpu": build_cpu}


def time_simulate(s: Scenario) -> float:
    from mrtgn.sim.world import World

    t0 = time.process_time()
    recorder = World(s, 0).run()
    recorder.trajectory_table({"scenario": s.to_dict()})
    recorder.events_table()
    return time.process_time() - t0


def time_bare(s: Scenario) -> float:
    return bare_loop(s)["cpu"]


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


# --- part 2: the whole process on the default dataset ------------------------------------------


def _bare_task(doc: dict[str, Any]) -> dict[str, Any]:
    from mrtgn.sim.scenario import scenario_from_dict

    s = scenario_from_dict(doc, "<bench>")
    return {"id": s.id, "pid": os.getpid(), **bare_loop(s)}


def _queue(scenarios: list[Scenario]) -> list[Scenario]:
    from mrtgn.sim.batch import flight_cost

    return sorted(scenarios, key=flight_cost, reverse=True)  # simulate's own queue order


def bare_pass(scenarios: list[Scenario], workers: int) -> dict[str, Any]:
    """The bare loops over every scenario on ``workers`` spawned processes, simulate's queue."""
    ctx = multiprocessing.get_context("spawn")
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        tasks = list(pool.map(_bare_task, [s.to_dict() for s in _queue(scenarios)]))
    wall = time.perf_counter() - t0
    by_worker: dict[int, dict[str, float]] = {}
    for t in tasks:
        w = by_worker.setdefault(t["pid"], {"step": 0.0, "built": 0.0})
        w["step"] += t["wall"] - t["build_wall"]
        w["built"] += t["wall"]
    return {
        "pool_wall": wall,
        "step_wall": max(w["step"] for w in by_worker.values()),
        "built_wall": max(w["built"] for w in by_worker.values()),
        "step_cpu": sum(t["cpu"] - t["build_cpu"] for t in tasks),
        "built_cpu": sum(t["cpu"] for t in tasks),
        "tasks": {t["id"]: t for t in tasks},
    }


def _mrtgn_command() -> list[str]:
    script = Path(sys.executable).with_name("mrtgn")
    return [str(script)] if script.exists() else [sys.executable, "-m", "mrtgn.cli"]


def whole_process(out_dir: Path, workers: int) -> dict[str, float]:
    """``mrtgn simulate scenarios/default.toml --out OUT --workers W`` from a fresh folder."""
    shutil.rmtree(out_dir, ignore_errors=True)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run([*_mrtgn_command(), "simulate", str(DEFAULT_RECIPE), "--out", str(out_dir),
                    "--workers", str(workers)], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return {"wall": wall, "cpu": (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)}


def table_digests(out_dir: Path) -> dict[str, str]:
    """File name -> digest of each trajectory and events table: its columns (Arrow IPC bytes) and
    its ``mrtgn`` metadata without the package versions (so a version bump alone does not count)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    digests = {}
    for path in sorted(out_dir.glob("*.parquet")):
        table = pq.read_table(path)
        meta = json.loads((table.schema.metadata or {}).get(b"mrtgn", b"{}"))
        meta.pop("versions", None)
        sink = pa.BufferOutputStream()
        with pa.ipc.new_stream(sink, table.schema.remove_metadata()) as writer:
            writer.write_table(table.replace_schema_metadata(None))
        h = hashlib.sha256(sink.getvalue().to_pybytes())
        h.update(json.dumps(meta, sort_keys=True).encode())
        digests[path.name] = h.hexdigest()[:20]
    return digests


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


def _instrumented_task(doc: dict[str, Any], out_dir: str, hash_: str) -> dict[str, Any]:
    """One scenario's bare loop, then batch.run_one with its parts timed (CPU): construction,
    table building, parquet writes. Back to back in one process, so both see the same load."""
    from mrtgn.sim import aircraft, batch, recorder
    from mrtgn.sim.scenario import scenario_from_dict

    bare = bare_loop(scenario_from_dict(doc, "<bench>"))

    parts = {"construct": 0.0, "tables": 0.0, "write": 0.0}

    def timed(fn, key):
        def wrapper(*args, **kwargs):
            t = time.process_time()
            try:
                return fn(*args, **kwargs)
            finally:
                parts[key] += time.process_time() - t
        return wrapper

    init, table, events, write = (aircraft.Aircraft.__init__, recorder.Recorder.trajectory_table,
                                  recorder.Recorder.events_table, recorder.write_tables)
    aircraft.Aircraft.__init__ = timed(init, "construct")
    recorder.Recorder.trajectory_table = timed(table, "tables")
    recorder.Recorder.events_table = timed(events, "tables")
    recorder.write_tables = timed(write, "write")
    try:
        w0, c0 = time.perf_counter(), time.process_time()
        entry = batch.run_one(doc, out_dir, hash_)
        cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    finally:
        aircraft.Aircraft.__init__, recorder.Recorder.trajectory_table = init, table
        recorder.Recorder.events_table, recorder.write_tables = events, write
    return {"id": entry["scenario_id"], "pid": os.getpid(), "cpu": cpu, "wall": wall, "end": w0 + wall,
            "bare_step": bare["cpu"] - bare["build_cpu"], "bare_build": bare["build_cpu"], **parts}


def _started(_: int) -> float:
    import mrtgn.sim.world  # noqa: F401  (what a simulate worker imports before its first flight)

    ready = time.perf_counter()
    time.sleep(0.5)  # hold this worker, so each worker takes one of these calls
    return ready


def breakdown(scenarios: list[Scenario], workers: int, tmp: Path) -> None:
    """Where the whole process's time goes (see the module docstring)."""
    from mrtgn.sim.batch import scenario_hash

    t0 = time.perf_counter()
    subprocess.run([*_mrtgn_command(), "--version"], check=True, stdout=subprocess.DEVNULL)
    cli_start = time.perf_counter() - t0
    ctx = multiprocessing.get_context("spawn")
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        ready = list(pool.map(_started, range(workers)))
    worker_start = max(ready) - t0
    out = tmp / "breakdown"
    out.mkdir()
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        queue = _queue(scenarios)
        tasks = list(pool.map(_instrumented_task, [s.to_dict() for s in queue], [str(out)] * len(queue),
                              [scenario_hash(s) for s in queue]))
    pool_wall = time.perf_counter() - t0
    ends: dict[int, float] = {}
    for t in tasks:
        ends[t["pid"]] = max(ends.get(t["pid"], 0.0), t["end"])
    tail = sum(max(ends.values()) - e for e in ends.values())
    total = sum(t["cpu"] for t in tasks)
    step = sum(t["bare_step"] for t in tasks)
    construct = sum(t["construct"] for t in tasks)
    tables = sum(t["tables"] for t in tasks)
    write = sum(t["write"] for t in tasks)
    python = total - step - construct - tables - write
    print(f"breakdown: {len(tasks)} scenarios on {workers} workers, each flown by the bare loop and then by "
          f"simulate's worker, {pool_wall:.1f} s wall; CPU seconds summed over the workers (share of the "
          f"flights' CPU, multiple of bare stepping); the bare loop's own builds took "
          f"{sum(t['bare_build'] for t in tasks):.2f} s:")
    for name, value in (("JSBSim stepping (the bare loops' steps, same scenarios)", step),
                        ("aircraft construction: model load + trim", construct),
                        ("per-sample Python: missions, guidance, autopilot, state reads, recording", python),
                        ("building the parquet tables (+ metadata)", tables),
                        ("writing the parquet files (atomic, fsync)", write)):
        print(f"  {name:72s} {value:7.2f} s  {value / total:6.1%}  {value / step:5.3f}")
    print(f"  {'total of the flights (run_one)':72s} {total:7.2f} s")
    print(f"process level: interpreter + CLI imports (mrtgn --version) {cli_start:.2f} s wall; "
          f"{workers} spawned workers importing mrtgn.sim.world {worker_start:.2f} s wall; "
          f"idle workers at the end of the queue {tail:.2f} worker-s")


def bench_dataset(workers: int, repeats: int, digests_file: Path | None, write_digests: bool, show_breakdown: bool,
                  keep: Path | None) -> None:
    from mrtgn.sim.recipe import load_spec

    scenarios = load_spec(DEFAULT_RECIPE)
    steps = sum(s.aircraft_steps() for s in scenarios)
    aircraft = sum(len(s.aircraft) for s in scenarios)
    print(f"default dataset: {len(scenarios)} scenarios, {aircraft} aircraft, {steps:,} aircraft-steps; "
          f"{workers} workers; best of {repeats} alternating passes")
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        out_dir = keep if keep is not None else tmp / "default"
        bares, wholes = [], []
        for r in range(repeats):
            bares.append(bare_pass(scenarios, workers))
            wholes.append(whole_process(out_dir, workers))
            b, w = bares[-1], wholes[-1]
            print(f"  pass {r + 1}: bare stepping {b['step_wall']:.1f} s, stepping + construction "
                  f"{b['built_wall']:.1f} s (pool {b['pool_wall']:.1f} s); whole process {w['wall']:.1f} s wall, "
                  f"{w['cpu']:.1f} s CPU; load average {os.getloadavg()[0]:.1f}")
        best = {k: min(b[k] for b in bares) for k in ("step_wall", "built_wall", "step_cpu", "built_cpu")}
        whole = {k: min(w[k] for w in wholes) for k in ("wall", "cpu")}
        print(f"  {'':34s} {'wall s':>8s} {'ratio':>7s} {'CPU s':>8s} {'ratio':>7s}")
        print(f"  {'whole process (mrtgn simulate)':34s} {whole['wall']:8.1f} {'':>7s} {whole['cpu']:8.1f}")
        for name, wall_key, cpu_key in (("bare loops, stepping", "step_wall", "step_cpu"),
                                        ("bare loops, stepping + building", "built_wall", "built_cpu")):
            print(f"  {name:34s} {best[wall_key]:8.1f} {best[wall_key] / whole['wall']:7.3f} "
                  f"{best[cpu_key]:8.1f} {best[cpu_key] / whole['cpu']:7.3f}")
        print(f"  whole-process ratio (bare stepping / whole, wall) = {best['step_wall'] / whole['wall']:.3f}  "
              f"(goal >= 0.8); {steps / whole['wall']:,.0f} aircraft-steps/s")

        digests = table_digests(out_dir)
        if write_digests and digests_file is not None:
            digests_file.write_text(json.dumps(digests, indent=0, sort_keys=True) + "\n")
            print(f"  wrote {len(digests)} table digests to {digests_file}")
        elif digests_file is not None and digests_file.exists():
            reference = json.loads(digests_file.read_text())
            same = sum(digests.get(k) == v for k, v in reference.items())
            print(f"  tables identical to {digests_file.name}: {same} of {len(reference)}"
                  + ("" if same == len(reference) == len(digests) else "  <-- RESULTS CHANGED"))

        shares = phase_shares(out_dir)
        agg = shares.groupby("intent")[["P1", "P2", "P3"]].agg(["mean", "min"])
        print(f"phase shares of the {len(shares)} mission teams (share of each team's samples):")
        print(agg.round(3).to_string())
        low = shares[shares[["P1", "P2", "P3"]].min(axis=1) < 0.2]
        smallest = shares[["P1", "P2", "P3"]].min().min()
        print(f"teams with a phase under 20 %: {len(low)}; smallest share of any team {smallest:.3f}")
        if show_breakdown:
            breakdown(scenarios, workers, tmp)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", type=Path, default=REPO / "scenarios" / "examples" / "all_missions.toml")
    parser.add_argument("--seconds", type=float, default=50.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--skip-scenario", action="store_true", help="skip part 1 (one scenario in-process)")
    parser.add_argument("--dataset", action="store_true", help="the whole process on the default dataset")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--dataset-repeats", type=int, default=3)
    parser.add_argument("--breakdown", action="store_true", help="with --dataset: where the time goes")
    parser.add_argument("--digests", type=Path, default=DIGESTS, help="table digests to check the output against")
    parser.add_argument("--write-digests", action="store_true", help="write --digests from this run instead")
    parser.add_argument("--out", type=Path, default=None, help="a new folder to keep the whole process's output in")
    args = parser.parse_args()
    if args.out is not None and args.out.exists():
        parser.error(f"--out {args.out} exists: give a new folder (each pass starts it afresh)")
    if not args.skip_scenario:
        bench_ratio(args.scenario, args.seconds, args.repeats)
    if args.dataset:
        bench_dataset(args.workers, args.dataset_repeats, args.digests, args.write_digests, args.breakdown, args.out)


if __name__ == "__main__":
    main()
