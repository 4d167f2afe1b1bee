"""``build_graphs``: raw trajectories -> graph folder (graphs, manifest, splits).

Each scenario is read, validated, featurised and written to ``<scenario_id>.npz`` atomically,
one task per scenario on an executor (:mod:`mrtgn.executor`: this process, ``workers`` local
processes, or a Ray cluster, to which each task's source files are sent and from which its graph
file comes back). ``manifest.json`` is rewritten after every scenario with
the source's content hash, so a killed run resumes where it stopped and a re-run skips every
scenario whose source files (and the graph format version) are unchanged. A bad source is
recorded as failed in the manifest, no graph file is written for it, and after the others are
built the run raises one :class:`MrtgnError` naming the file and the problem (the splits are
only written when every source built). The statistics that normalise a model's inputs are the
run's (:mod:`mrtgn.dataset.pipeline`), fitted on the training split at train time.

With an observation spec (:attr:`BuildConfig.observation`, ``build-graphs --observation``) each
truth table goes through :func:`mrtgn.dataset.observation.observe` before the features; the
labels stay the truth's. The spec's resolved fields are part of each source's hash (a changed
spec rebuilds, the same one skips) and ``manifest.json`` records it (``observation``: name and
fields). The draw's seed is the spec's ``seed`` with the source file's content hash, so the same
spec on the same raw folder gives the same graphs.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mrtgn.dataset.composition import scenario_mission_teams
from mrtgn.dataset.features import scenario_features
from mrtgn.dataset.folder import LEGACY_NORMALIZATION, MANIFEST, SPLITS, read_manifest
from mrtgn.dataset.graphs import GRAPH_FORMAT_VERSION, ScenarioGraph, save_scenario
from mrtgn.dataset.observation import NamedObservation
from mrtgn.dataset.raw import DenseScenario
from mrtgn.dataset.sources import Source, source_format
from mrtgn.dataset.splits import SplitConfig, make_splits, write_splits
from mrtgn.errors import MrtgnError
from mrtgn.executor import (Executor, ExecutorConfig, FolderRef, OutputRef, Resources, folder_path, open_executor,
                            relocate_error)
from mrtgn.io import atomic_write_json, file_hash, spec_hash
from mrtgn.progress import NullProgress, Progress


@dataclass(frozen=True)
class BuildConfig:
    source_format: str = "mrtgn"
    """Key of :data:`mrtgn.dataset.sources.SOURCE_FORMATS`: ``mrtgn`` parquet or ``htid`` CSV."""
    workers: int = 1
    """Processes building scenarios in parallel (1 = in this process), when ``build_graphs`` is
    given no executor."""
    splits: SplitConfig = field(default_factory=SplitConfig)
    observation: NamedObservation | None = None
    """What a sensor makes of the truth before the features (None: the perfect states)."""


@dataclass(frozen=True)
class BuildReport:
    built: tuple[str, ...]
    skipped: tuple[str, ...]
    scenarios: int
    edges: int
    seconds: float


def graph_from_dense(dense: DenseScenario, source_format_name: str) -> ScenarioGraph:
    """Featurise a dense scenario (labels -1 wherever the agent is inactive)."""
    feats = scenario_features(dense.time, dense.position, dense.velocity, dense.active, dense.yaw, dense.node_override)
    labels = {name: _masked(getattr(dense, name), dense.active) for name in ("team", "intent", "phase", "role")}
    return ScenarioGraph(
        scenario_id=dense.scenario_id, time=dense.time, agent_ids=dense.agent_ids,
        node_features=feats.node_features, edge_features=feats.edge_features, active=dense.active,
        first_sample=feats.first_sample, source_format=source_format_name, track_start=dense.track_start, **labels,
    )


def _masked(labels: np.ndarray, active: np.ndarray) -> np.ndarray:
    out = labels.copy()
    out[~active] = -1
    return out


def source_hash(source: Source, fmt: str, observation: NamedObservation | None = None) -> str:
    identity: dict[str, Any] = {"format": fmt, "version": GRAPH_FORMAT_VERSION,
                                "files": {p.name: file_hash(p) for p in source.files}}
    if observation is not None:  # absent for perfect states: their hashes predate observation
        identity["observation"] = observation.resolved_fields()
    return spec_hash(identity)


def scenario_seed(source: Source) -> int:
    """The observation draw's per-scenario seed: the content hash of the source's main file
    (scenarios with the same id in two raw folders get different draws)."""
    return file_seed(source.path)


def file_seed(path: Path) -> int:
    """:func:`scenario_seed` of a trajectory file."""
    return int(file_hash(path), 16) & 0xFFFFFFFF


def _read(source: Source, fmt: str, observation: NamedObservation | None) -> Any:
    if observation is None:
        return source_format(fmt).read(source)
    read_observed = source_format(fmt).read_observed
    assert read_observed is not None  # checked by build_graphs
    return read_observed(source, observation.spec, scenario_seed(source))


def _build_one(source: Source, fmt: str, out_dir: OutputRef | Path, digest: str,
               raw_dir: FolderRef | None = None, observation: NamedObservation | None = None) -> dict:
    """Task: build one scenario into ``out_dir``; returns its manifest entry (its graph file
    relative to ``out_dir``; status ``failed`` with the reason, naming the driver's file, on bad
    input). ``raw_dir``: where the source's files are (their paths are relative to its folder;
    default: where ``source`` says). ``observation``: observe the truth first."""
    entry = {"scenario_id": source.scenario_id, "source": source.path.name, "source_hash": digest}
    root = local = None
    if raw_dir is not None:
        root, local = raw_dir.folder, raw_dir.path()
        source = Source(source.scenario_id, local / source.path.relative_to(root),
                        tuple(local / p.relative_to(root) for p in source.files))
    try:
        graph = graph_from_dense(_read(source, fmt, observation), fmt)
    except MrtgnError as err:
        reason = err if local is None else relocate_error(err, local, root)  # the driver's file, not the copy
        return {**entry, "status": "failed", "reason": str(reason)}
    file = f"{source.scenario_id}.npz"
    save_scenario(graph, folder_path(out_dir) / file)
    return {**entry, "status": "ok", "file": file, "samples": graph.num_samples,
            "agents": graph.num_agents, "edges": graph.num_edges}


def build_graphs(
    raw_dir: str | Path,
    out_dir: str | Path,
    config: BuildConfig = BuildConfig(),
    progress: Progress = NullProgress(),
    executor: ExecutorConfig | Executor | None = None,
) -> BuildReport:
    """Build (or bring up to date) the graph folder ``out_dir`` from ``raw_dir``; ``executor``
    says where the scenarios are built (default: ``config.workers`` local processes)."""
    start_s = time.perf_counter()
    raw_dir, out_dir = Path(raw_dir), Path(out_dir)
    fmt = source_format(config.source_format)
    if not raw_dir.is_dir():
        raise MrtgnError("raw trajectory folder does not exist", path=raw_dir)
    sources = fmt.discover(raw_dir)
    if not sources:
        raise MrtgnError(f"no {config.source_format} trajectory files found", path=raw_dir)
    if config.observation is not None and fmt.read_observed is None:
        raise MrtgnError(f"an observation spec applies to simulator truth, not to {config.source_format!r} sources",
                         field="format")
    with open_executor(executor or ExecutorConfig("local", workers=config.workers)) as ex:  # before writing
        return _build_graphs(raw_dir, out_dir, sources, config, progress, ex, start_s)


def _build_graphs(raw_dir: Path, out_dir: Path, sources: list[Source], config: BuildConfig, progress: Progress,
                  executor: Executor, start_s: float) -> BuildReport:
    out_dir.mkdir(parents=True, exist_ok=True)

    old = {e["scenario_id"]: e for e in read_manifest(out_dir)["scenarios"]}
    current = {s.scenario_id for s in sources}
    for sid, e in old.items():  # outputs of sources that no longer exist
        if sid not in current and e.get("file") and (out_dir / e["file"]).exists():
            (out_dir / e["file"]).unlink()
    entries = {sid: e for sid, e in old.items() if sid in current}

    digests = {s.scenario_id: source_hash(s, config.source_format, config.observation) for s in sources}
    todo = [s for s in sources if not _up_to_date(entries.get(s.scenario_id), digests[s.scenario_id], out_dir)]
    skipped = tuple(sorted(current - {s.scenario_id for s in todo}))
    if todo:  # the folder is unfinished until the splits are rewritten at the end
        for name in (SPLITS, LEGACY_NORMALIZATION):
            (out_dir / name).unlink(missing_ok=True)
    progress.start(len(todo), "building graphs")
    target = executor.receive(out_dir)
    tasks = ((s, config.source_format, target, digests[s.scenario_id],
              executor.send(raw_dir, [p.relative_to(raw_dir).as_posix() for p in s.files]), config.observation)
             for s in todo)
    for entry in executor.map_unordered(_build_one, tasks, resources=Resources(cpus=1), count=len(todo)):
        entries[entry["scenario_id"]] = entry
        _write_manifest(out_dir, entries, config.observation)
        progress.advance(1, scenario=entry["scenario_id"], status=entry["status"])
    _write_manifest(out_dir, entries, config.observation)

    failed = [e for e in entries.values() if e["status"] != "ok"]
    if failed:
        more = f" (and {len(failed) - 1} more bad source(s), see {out_dir / MANIFEST})" if len(failed) > 1 else ""
        raise MrtgnError(failed[0]["reason"] + more)

    ok_ids = sorted(entries)
    teams = scenario_mission_teams(out_dir) if config.splits.by == "mission" else None  # read only when stratifying
    splits = make_splits(ok_ids, config.splits, teams)
    write_splits(out_dir / SPLITS, splits)
    progress.log(f"splits: {len(splits.train)} train / {len(splits.val)} val / {len(splits.test)} test")
    return BuildReport(
        built=tuple(sorted(s.scenario_id for s in todo)), skipped=skipped, scenarios=len(ok_ids),
        edges=sum(int(e["edges"]) for e in entries.values()), seconds=time.perf_counter() - start_s,
    )


def _up_to_date(entry: dict | None, digest: str, out_dir: Path) -> bool:
    return (entry is not None and entry.get("status") == "ok" and entry.get("source_hash") == digest
            and (out_dir / entry["file"]).exists())


def _write_manifest(out_dir: Path, entries: dict[str, dict], observation: NamedObservation | None = None) -> None:
    observed = {} if observation is None else {"observation": observation.record()}
    atomic_write_json(out_dir / MANIFEST, {
        "format_version": GRAPH_FORMAT_VERSION,
        **observed,
        "scenarios": [entries[k] for k in sorted(entries)],
    })
