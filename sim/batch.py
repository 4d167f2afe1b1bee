"""``mrtgn simulate``: a batch of scenarios flown by an executor (this process, a local process
pool or a Ray cluster: :mod:`mrtgn.executor`), with a resumable manifest.

Design:
- Everything is validated first (:func:`mrtgn.sim.recipe.load_spec` expands a recipe into
  explicit scenarios and validates each); only then is the output folder touched.
- Each scenario is a pure function of its explicit spec (seed included), so results are the
  same whatever the executor and ``workers`` are; they only change *when* a scenario finishes,
  and the manifest is written in scenario order. A task writes its scenario's two parquet files
  into its output folder (on Ray a scratch folder whose files the driver writes here); only this
  process writes the manifest and removes stale files.
- ``DIR/scenarios/<id>.toml`` holds each explicit scenario (re-runnable alone).
- Resume: a scenario is skipped when the manifest has it with the same spec hash (ok or
  failed) and, for ok, its trajectory file exists; a trajectory file whose embedded spec hash
  matches but which the manifest misses (killed between the two writes) is adopted. Every file
  is written atomically, the manifest after every finished scenario.
- Scheduling: scenarios go to a pool longest first (:func:`flight_cost`: physics steps plus a
  fixed cost per aircraft for loading and trimming its model), so the last ones to finish are
  short and no worker idles long at the end (the executor hands tasks out in that order).
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mrtgn.errors import MrtgnError
from mrtgn.executor import Executor, ExecutorConfig, OutputRef, Resources, folder_path, open_executor
from mrtgn.io import atomic_write_json, atomic_write_text, spec_hash
from mrtgn.progress import NullProgress, Progress
from mrtgn.sim.recorder import events_path, read_metadata, trajectory_path
from mrtgn.sim.scenario import Scenario, scenario_from_dict, scenario_to_toml

MANIFEST_NAME = "manifest.json"
SCENARIO_DIR = "scenarios"


@dataclass(frozen=True)
class SimulateSummary:
    out_dir: Path
    total: int
    """Scenarios asked for (all of them are in the manifest afterwards)."""
    ran: int
    skipped: int
    failed: int
    rows: int
    recipe_count: int | None = None
    """The recipe's own ``count`` (None for an explicit scenario or a list of scenarios)."""

    def line(self) -> str:
        """One line for the end of ``mrtgn simulate``: asked for, flown, already done, failed."""
        asked = f"{self.total} scenario{'' if self.total == 1 else 's'} asked for"
        if self.recipe_count is not None and self.recipe_count != self.total:
            asked += f" (the recipe's own count is {self.recipe_count})"
        return (f"{asked}: {self.ran} flown, {self.skipped} already done, {self.failed} failed "
                f"-> {self.out_dir}")


CONSTRUCTION_STEPS = 1000
"""What building one aircraft (model load + trim, ~10 ms) costs, in physics steps (~10 us each)."""


def scenario_hash(scenario: Scenario) -> str:
    """Spec hash of an explicit scenario: what a resumed run compares."""
    return spec_hash(scenario.to_dict())


def flight_cost(scenario: Scenario) -> int:
    """Estimated work of flying ``scenario``, in physics steps: the order of the pool's queue."""
    return scenario.aircraft_steps() + CONSTRUCTION_STEPS * len(scenario.aircraft)


def simulate(
    spec_path: str | Path,
    out_dir: str | Path,
    *,
    count: int | None = None,
    seed: int | None = None,
    workers: int = 1,
    executor: ExecutorConfig | Executor | None = None,
    progress: Progress = NullProgress(),
) -> SimulateSummary:
    """Fly every scenario of ``spec_path`` (a recipe or an explicit scenario) into ``out_dir``.

    ``executor`` says where (:mod:`mrtgn.executor`); without it, ``workers`` local processes."""
    from mrtgn.sim.recipe import expand_spec

    if executor is None:
        if workers < 1:
            raise MrtgnError(f"must be >= 1, got {workers}", field="--workers")
        executor = ExecutorConfig("local", workers=workers)
    spec = expand_spec(spec_path, count=count, seed=seed)
    summary = simulate_scenarios(spec.scenarios, out_dir, executor=executor, progress=progress)
    return dataclasses.replace(summary, recipe_count=spec.recipe_count)


def simulate_scenarios(
    scenarios: list[Scenario], out_dir: str | Path, *, workers: int = 1,
    executor: ExecutorConfig | Executor | None = None, progress: Progress = NullProgress(),
) -> SimulateSummary:
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise MrtgnError("output path exists and is not a folder", path=out)
    with open_executor(executor or ExecutorConfig("local", workers=workers)) as ex:  # before writing anything
        return _simulate(scenarios, out, ex, progress)


def _simulate(scenarios: list[Scenario], out: Path, executor: Executor, progress: Progress) -> SimulateSummary:
    manifest_file = out / MANIFEST_NAME
    entries = _read_manifest(manifest_file)
    hashes = {s.id: scenario_hash(s) for s in scenarios}

    out.mkdir(parents=True, exist_ok=True)
    todo: list[Scenario] = []
    for s in scenarios:
        recovered = _finished_entry(out, s, hashes[s.id], entries.get(s.id))
        if recovered is None:
            todo.append(s)
        else:
            entries[s.id] = recovered
    skipped = len(scenarios) - len(todo)
    _write_manifest(manifest_file, entries)

    def write_scenario_files() -> None:
        for s in scenarios:
            text = scenario_to_toml(s)
            toml_path = out / SCENARIO_DIR / f"{s.id}.toml"
            if not toml_path.exists() or toml_path.read_text() != text:
                atomic_write_text(toml_path, text)

    progress.start(len(scenarios), "simulate")
    if skipped:
        progress.advance(skipped, skipped=skipped)
    rows = 0
    write_scenario_files()
    target = executor.receive(out)
    longest_first = sorted(todo, key=flight_cost, reverse=True)  # stable: ties in id order
    tasks = ((s.to_dict(), target, hashes[s.id]) for s in longest_first)
    for entry in executor.map_unordered(run_one, tasks, resources=Resources(cpus=1), count=len(todo)):
        if entry["status"] != "ok":
            # never leave a trajectory of an older spec under the name of a failed one
            for stale in (trajectory_path(out, entry["scenario_id"]), events_path(out, entry["scenario_id"])):
                stale.unlink(missing_ok=True)
        entries[entry["scenario_id"]] = entry
        _write_manifest(manifest_file, entries)
        rows += entry["rows"]
        progress.advance(1, scenario=entry["scenario_id"], status=entry["status"])
    failed = sum(entries[s.id]["status"] == "failed" for s in scenarios)
    return SimulateSummary(out_dir=out, total=len(scenarios), ran=len(todo), skipped=skipped, failed=failed, rows=rows)


def run_one(scenario_doc: dict[str, Any], out_dir: OutputRef | str, hash_: str) -> dict[str, Any]:
    """Task: fly one scenario, write its files into ``out_dir`` (an executor's output folder or
    a plain path), return its manifest entry (the driver writes the manifest)."""
    from mrtgn.sim.recorder import write_tables
    from mrtgn.sim.world import run_scenario

    scenario = scenario_from_dict(scenario_doc, f"<scenario {scenario_doc['scenario']['id']}>")
    outcome = run_scenario(scenario, spec_hash=hash_)
    entry: dict[str, Any] = {
        "scenario_id": scenario.id,
        "spec_hash": hash_,
        "attempts": outcome.attempts,
    }
    if outcome.status == "ok":
        folder = folder_path(out_dir)
        write_tables(folder, scenario.id, outcome.trajectory, outcome.events)
        entry.update(
            status="ok",
            reason="",
            rows=outcome.trajectory.num_rows,
            agents=outcome.num_agents,
            samples=scenario.num_samples,
            events=outcome.events.num_rows,
            file=trajectory_path(folder, scenario.id).name,
        )
    else:
        entry.update(status="failed", reason=outcome.reason, rows=0, agents=outcome.num_agents,
                     samples=0, events=0, file=None)
    return entry


def _finished_entry(out: Path, s: Scenario, hash_: str, entry: dict[str, Any] | None) -> dict[str, Any] | None:
    """The manifest entry if ``s`` is already done with this spec hash, else None."""
    traj = trajectory_path(out, s.id)
    if entry is not None and entry.get("spec_hash") == hash_:
        if entry.get("status") == "failed":
            return entry
        if entry.get("status") == "ok" and traj.exists():
            return entry
    if traj.exists():
        meta = read_metadata(traj)
        if meta.get("spec_hash") == hash_ and "summary" in meta:
            return {"scenario_id": s.id, "spec_hash": hash_, "status": "ok", "reason": "",
                    "file": traj.name, **meta["summary"]}
    return None


def _read_manifest(path: Path) -> dict[str, dict[str, Any]]:
    if not path.exists():
        return {}
    try:
        doc = json.loads(path.read_text())
        return {e["scenario_id"]: e for e in doc["scenarios"]}
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise MrtgnError(f"unreadable manifest ({err}); delete it to start over", path=path) from None


def _write_manifest(path: Path, entries: dict[str, dict[str, Any]]) -> None:
    atomic_write_json(path, {"scenarios": [entries[k] for k in sorted(entries)]})


def read_manifest(out_dir: str | Path) -> list[dict[str, Any]]:
    """The manifest entries of a simulate output folder, in scenario order."""
    path = Path(out_dir) / MANIFEST_NAME
    if not path.exists():
        raise MrtgnError("no manifest.json here: not a simulate output folder", path=out_dir)
    return list(_read_manifest(path).values())
