"""A whole study from one TOML spec: train every model / ablation / K value over several seeds,
evaluate each run under every observation protocol, then write REPORT.md.

Design:

- :class:`ExperimentSpec` is loaded from TOML with strict validation: an unknown key, a wrong type
  or an unknown model, ablation, protocol or split raises :class:`MrtgnError` naming the file and
  the key. ``[train]`` and ``[model]`` tables are checked against the fields of the model stage's
  ``TrainConfig`` and ``ModelConfig``.
- :func:`plan_study` expands a spec into an ordered list of :class:`Job` (data -> train ->
  evaluate). Each job has its own folder under the study directory and a content hash of its
  parameters and of the jobs it depends on, so a changed spec re-runs exactly what changed.
- :func:`run_study` runs the jobs in order. A job counts as done only when its outputs are all
  written *and* the journal (``journal.json``, rewritten atomically after each job) records it
  with the same hash; a killed study re-run into the same folder skips finished jobs, continues
  an interrupted training from its last checkpoint and restarts other unfinished jobs from a
  clean folder. The aggregate table ``results.csv`` and ``REPORT.md`` are
  rebuilt from the finished jobs' ``metrics.json`` files each time, so rows are never duplicated.
- Variants that resolve to the same model configuration (the K sweep's ``K = 8`` and the full
  MR-TGN) are trained once and shared between the report's tables.
- An executor (:mod:`mrtgn.executor`: this process, ``workers`` local processes, or a Ray
  cluster) runs the trainings and evaluations, one task each with its resource request (a
  training on ``cuda`` asks for a GPU); the data jobs run in the study's process and spread
  their scenarios over the same executor. Only the study's process writes the journal and the
  job folders (a Ray task's files come back to it), and each job's result does not depend on
  the schedule.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import functools
import io
import json
import os
import platform
import shutil
import time
import tomllib
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping, Sequence

from mrtgn.dataset.protocols import PROTOCOLS as PROTOCOL_REGISTRY
from mrtgn.errors import MrtgnError
from mrtgn.eval import plots
from mrtgn.eval.evaluate import METRICS_VERSION, SPLITS, evaluate_run, validation_curve
from mrtgn.eval.report import ReportContext, ResultRow, display_name, metric_value, write_report
from mrtgn.executor import (Executor, ExecutorConfig, FolderRef, OutputRef, Resources, Task, open_executor)
from mrtgn.io import atomic_write_json, atomic_write_text, file_hash, spec_hash
from mrtgn.progress import NullProgress, Progress

BASE_MODEL = "mr-tgn"
"""The model the ablations and the K sweep modify (the paper's proposed model)."""

PROTOCOLS: tuple[str, ...] = tuple(PROTOCOL_REGISTRY)
"""Observation protocols (the dataset stage's registry); a study evaluates each run under each."""


ABLATIONS: dict[str, Mapping[str, Any]] = {
    "no-role-memory": {"use_role_memory": False},
    "no-node-memory": {"use_node_memory": False},
    "no-attention": {"use_attention": False},
    "no-team-head": {"use_team_head": False},
}
"""Ablations of :data:`BASE_MODEL` (the ModelConfig switches each flips), in the paper's table
order; their display names live with the paper's figures in :mod:`mrtgn.eval.report`."""


# ----------------------------------------------------------------------------------------------
# spec


@dataclass(frozen=True)
class DataSpec:
    """Where the study's graphs come from: an existing graph folder, or a simulation recipe that
    the study simulates and builds into ``DIR/data/`` first (both steps are jobs, resumable)."""

    graphs: Path | None = None
    recipe: Path | None = None
    count: int | None = None  # scenarios to simulate; None = the recipe's own count
    sim_seed: int | None = None  # None = the recipe's own seed
    workers: int = 1  # simulation / graph-building processes
    split_seed: int | None = None  # scenario-level split seed; None = the dataset stage default


@dataclass(frozen=True)
class OutputSpec:
    report: str = "REPORT.md"  # file name inside the study folder
    plots: bool = True  # draw the report's figures (PNG, ``DIR/plots/``)


@dataclass(frozen=True)
class ExperimentSpec:
    """A study: every model and ablation over several seeds, the K sweep, both protocols."""

    name: str
    path: Path  # the TOML file (relative paths inside it resolve against its folder)
    data: DataSpec
    models: tuple[str, ...]
    ablations: tuple[str, ...] = ()
    seeds: tuple[int, ...] = (0,)
    k_sweep: tuple[int, ...] = ()
    protocols: tuple[str, ...] = PROTOCOLS
    splits: tuple[str, ...] = ("test",)
    train: Mapping[str, Any] = field(default_factory=dict)  # TrainConfig overrides
    model: Mapping[str, Any] = field(default_factory=dict)  # ModelConfig overrides, every variant
    output: OutputSpec = OutputSpec()

    def with_train_overrides(self, **overrides: Any) -> "ExperimentSpec":
        """A copy with ``[train]`` fields replaced (the CLI's ``--epochs``); ``None`` values are
        ignored. Checked like the file's own ``[train]`` table."""
        given = {k: v for k, v in overrides.items() if v is not None}
        if not given:
            return self
        merged = _check_config_table({**self.train, **given}, _train_config_class(), self.path, "train")
        return dataclasses.replace(self, train=merged)

    def with_graphs(self, graphs: str | Path | None) -> "ExperimentSpec":
        """A copy reading an existing graph folder instead of the spec's ``[data]`` (the CLI's
        ``--graphs``: reuse the default dataset already built by ``mrtgn pipeline``)."""
        if graphs is None:
            return self
        return dataclasses.replace(self, data=DataSpec(graphs=Path(graphs).expanduser().resolve()))


def _fail(path: Path, key: str, message: str) -> MrtgnError:
    return MrtgnError(message, path=path, field=key)


_TOP_KEYS = ("name", "models", "ablations", "seeds", "k_sweep", "protocols", "splits", "data",
             "train", "model", "output")
_STUDY_OWNED: dict[str, dict[str, str]] = {
    "train": {"seed": "set by the study: use the top-level 'seeds' list"},
    "model": {},
}
"""Config fields the study itself sets for each job (a [train] / [model] value would be ignored)."""
_DATA_KEYS = tuple(f.name for f in dataclasses.fields(DataSpec))
_OUTPUT_KEYS = tuple(f.name for f in dataclasses.fields(OutputSpec))


def _unknown(table: Mapping[str, Any], known: Sequence[str], path: Path, prefix: str) -> None:
    for key in table:
        if key not in known:
            raise _fail(path, f"{prefix}{key}", f"unknown key (known: {', '.join(known)})")


def _typed(value: Any, kind: type, path: Path, key: str) -> Any:
    """Check one scalar TOML value (``true`` is not an int, although Python says so)."""
    if not isinstance(value, kind) or (isinstance(value, bool) and kind is not bool):
        raise _fail(path, key, f"expected {kind.__name__}, got {type(value).__name__} {value!r}")
    return value


def _typed_list(value: Any, kind: type, path: Path, key: str, allowed: Sequence[Any] | None = None,
                nonempty: bool = True) -> tuple[Any, ...]:
    if not isinstance(value, list):
        raise _fail(path, key, f"expected a list of {kind.__name__}, got {type(value).__name__}")
    items = tuple(_typed(v, kind, path, f"{key}[{i}]") for i, v in enumerate(value))
    if nonempty and not items:
        raise _fail(path, key, "must not be empty")
    if len(set(items)) != len(items):
        raise _fail(path, key, "contains duplicates")
    if allowed is not None:
        for item in items:
            if item not in allowed:
                raise _fail(path, key, f"unknown value {item!r} (known: {', '.join(map(str, allowed))})")
    return items


def _resolve_path(base: Path, value: str) -> Path:
    p = Path(value).expanduser()
    return p if p.is_absolute() else (base / p).resolve()


def _load_data(table: Any, path: Path) -> DataSpec:
    if not isinstance(table, dict):
        raise _fail(path, "data", "expected a table [data]")
    _unknown(table, _DATA_KEYS, path, "data.")
    base = path.parent
    kw: dict[str, Any] = {}
    for key in ("graphs", "recipe"):
        if key in table:
            kw[key] = _resolve_path(base, _typed(table[key], str, path, f"data.{key}"))
    for key in ("count", "sim_seed", "workers", "split_seed"):
        if key in table:
            kw[key] = _typed(table[key], int, path, f"data.{key}")
    if ("graphs" in kw) == ("recipe" in kw):
        raise _fail(path, "data", "give exactly one of 'graphs' (a graph folder) or 'recipe' (a simulation recipe)")
    if "graphs" in kw:
        for key in ("count", "sim_seed", "split_seed"):
            if key in kw:
                raise _fail(path, f"data.{key}", "only applies with 'recipe' (the graphs already exist)")
    if kw.get("count", 1) < 1 or kw.get("workers", 1) < 1:
        raise _fail(path, "data", "count and workers must be >= 1")
    return DataSpec(**kw)


def _load_output(table: Any, path: Path) -> OutputSpec:
    if not isinstance(table, dict):
        raise _fail(path, "output", "expected a table [output]")
    _unknown(table, _OUTPUT_KEYS, path, "output.")
    kw: dict[str, Any] = {}
    if "report" in table:
        name = _typed(table["report"], str, path, "output.report")
        if not name or Path(name).name != name:
            raise _fail(path, "output.report", "must be a plain file name")
        kw["report"] = name
    if "plots" in table:
        kw["plots"] = _typed(table["plots"], bool, path, "output.plots")
    return OutputSpec(**kw)


def load_spec(path: str | Path) -> ExperimentSpec:
    """Read and validate an experiment spec (see ``scenarios/experiments/README.md``)."""
    path = Path(path)
    if not path.is_file():
        raise MrtgnError("experiment spec not found", path=path)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as err:
        raise MrtgnError(f"not valid TOML: {err}", path=path) from None
    except UnicodeDecodeError:
        raise MrtgnError("not a UTF-8 text file", path=path) from None
    _unknown(raw, _TOP_KEYS, path, "")
    for key in ("name", "models", "data"):
        if key not in raw:
            raise _fail(path, key, "missing required key")
    models = _typed_list(raw["models"], str, path, "models", _model_names())
    kw: dict[str, Any] = {
        "name": _typed(raw["name"], str, path, "name"),
        "path": path,
        "data": _load_data(raw["data"], path),
        "models": models,
    }
    if "ablations" in raw:
        kw["ablations"] = _typed_list(raw["ablations"], str, path, "ablations", tuple(ABLATIONS), nonempty=False)
    if "seeds" in raw:
        kw["seeds"] = _typed_list(raw["seeds"], int, path, "seeds")
    if "k_sweep" in raw:
        ks = _typed_list(raw["k_sweep"], int, path, "k_sweep", nonempty=False)
        if any(k < 1 for k in ks):
            raise _fail(path, "k_sweep", "every K must be >= 1")
        kw["k_sweep"] = ks
    if "protocols" in raw:
        kw["protocols"] = _typed_list(raw["protocols"], str, path, "protocols", PROTOCOLS)
    if "splits" in raw:
        kw["splits"] = _typed_list(raw["splits"], str, path, "splits", SPLITS)
    for key, cls_getter in (("train", _train_config_class), ("model", _model_config_class)):
        if key in raw:
            table = raw[key]
            if not isinstance(table, dict):
                raise _fail(path, key, f"expected a table [{key}]")
            for owned in _STUDY_OWNED[key]:
                if owned in table:
                    raise _fail(path, f"{key}.{owned}", _STUDY_OWNED[key][owned])
            kw[key] = _check_config_table(table, cls_getter(), path, key)
    if "output" in raw:
        kw["output"] = _load_output(raw["output"], path)
    return ExperimentSpec(**kw)


# ----------------------------------------------------------------------------------------------
# model-stage classes, imported on use so that importing this module (and the CLI) stays cheap


def _model_names() -> tuple[str, ...]:
    from mrtgn.model.registry import MODELS

    return tuple(MODELS)


def _train_config_class() -> type:
    from mrtgn.model.trainconfig import TrainConfig

    return TrainConfig


def _model_config_class() -> type:
    from mrtgn.model.config import ModelConfig

    return ModelConfig


def _check_config_table(table: Mapping[str, Any], cls: type, path: Path, section: str) -> dict[str, Any]:
    """Validate ``[section]`` against the fields of dataclass ``cls`` with the model stage's own
    TOML rules (unknown keys and wrong types raise, naming ``section.key``; the dataclass's own
    checks run too); returns the given keys with their converted values (list -> tuple, ...)."""
    from mrtgn.model.tomlconfig import dataclass_from_table

    obj = dataclass_from_table(cls, dict(table), path=path, section=section)
    return {key: getattr(obj, key) for key in table}


# ----------------------------------------------------------------------------------------------
# plan


@dataclass(frozen=True)
class Variant:
    """One trained configuration: a model name plus ModelConfig overrides.

    ``tables`` says which report tables use it: ``"models"`` (model comparison), ``"ablations"``
    (with ``ablation`` = an :data:`ABLATIONS` key, or ``"full"`` for the unablated model) and
    ``"k_sweep"`` (``k`` = its number of prototypes).
    """

    name: str
    model: str
    overrides: Mapping[str, Any]
    tables: frozenset[str]
    ablation: str | None = None
    k: int | None = None


@dataclass(frozen=True)
class Job:
    """One unit of resumable work with its own output folder (relative to the study folder)."""

    job_id: str
    kind: str  # key into JOB_KINDS
    folder: str
    params: Mapping[str, Any]
    depends: tuple[str, ...] = ()
    variant: str | None = None  # the Variant a train / evaluate job belongs to
    hash: str = ""
    resume_key: str = ""  # hash of what partial output may be continued under (see JobKind)


@dataclass(frozen=True)
class StudyPlan:
    spec: ExperimentSpec
    variants: tuple[Variant, ...]
    jobs: tuple[Job, ...]
    graph_dir: Path  # absolute, or relative to the study folder (data simulated by the study)

    def job(self, job_id: str) -> Job:
        return next(j for j in self.jobs if j.job_id == job_id)

    def eval_jobs(self) -> list[Job]:
        return [j for j in self.jobs if j.kind == "evaluate"]

    def train_jobs(self) -> list[Job]:
        return [j for j in self.jobs if j.kind == "train"]


def _resolved_model_config(spec: ExperimentSpec, overrides: Mapping[str, Any]) -> dict[str, Any]:
    cls = _model_config_class()
    return dataclasses.asdict(cls(**{**spec.model, **overrides}))


def plan_variants(spec: ExperimentSpec) -> tuple[Variant, ...]:
    """Models, then ablations of :data:`BASE_MODEL`, then its K sweep; variants whose resolved
    ModelConfig is identical are merged (trained once, used by several tables)."""
    wanted: list[tuple[str, str, dict[str, Any], str, str | None, int | None]] = []
    for model in spec.models:
        wanted.append((model, model, {}, "models", None, None))
    if spec.ablations:
        wanted.append((BASE_MODEL, BASE_MODEL, {}, "ablations", "full", None))
        for name in spec.ablations:
            wanted.append((f"{BASE_MODEL}-{name}", BASE_MODEL, dict(ABLATIONS[name]), "ablations", name, None))
    for k in spec.k_sweep:
        wanted.append((f"{BASE_MODEL}-k{k}", BASE_MODEL, {"num_prototypes": k}, "k_sweep", None, k))

    def config_key(model: str, overrides: Mapping[str, Any]) -> str:
        return spec_hash({"model": model, "config": _resolved_model_config(spec, overrides)})

    base_key = config_key(BASE_MODEL, {})
    merged: dict[str, dict[str, Any]] = {}  # resolved-config hash -> variant fields
    for name, model, overrides, table, ablation, k in wanted:
        key = config_key(model, overrides)
        if key == base_key:  # the unmodified base model keeps its plain name in every table
            name, overrides = BASE_MODEL, {}
        if key not in merged:
            merged[key] = {"name": name, "model": model, "overrides": overrides, "tables": set(),
                           "ablation": None, "k": None}
        entry = merged[key]
        entry["tables"].add(table)
        entry["ablation"] = entry["ablation"] or ablation
        entry["k"] = entry["k"] if k is None else k
    variants = []
    for entry in merged.values():
        k = entry["k"]
        if k is None and entry["model"] == BASE_MODEL:
            k = _resolved_model_config(spec, entry["overrides"])["num_prototypes"]
        variants.append(Variant(entry["name"], entry["model"], dict(entry["overrides"]),
                                frozenset(entry["tables"]), entry["ablation"], k))
    return tuple(variants)


def _with_hash(job: Job, hashes: Mapping[str, str]) -> Job:
    """The job's hash (parameters + the hashes of the jobs it depends on) and its resume key:
    the same hash with the parameters its kind can change while continuing left out."""
    depends = [hashes[d] for d in job.depends]
    h = spec_hash({"kind": job.kind, "params": job.params, "depends": depends})
    kept = JOB_KINDS[job.kind].resume_params(job.params)
    return dataclasses.replace(job, hash=h, resume_key=spec_hash({"kind": job.kind, "params": kept, "depends": depends}))


GRAPH_FOLDER_FILES = ("manifest.json", "splits.json")


def graph_fingerprint(graph_dir: Path, spec_path: Path) -> str:
    """Content hash of a graph folder's manifest, splits and statistics: a rebuilt dataset at
    the same path changes every training job's hash, so the study retrains on it."""
    for name in GRAPH_FOLDER_FILES:
        if not (graph_dir / name).is_file():
            raise MrtgnError(f"not a graph folder ({name} missing in {graph_dir})", path=spec_path, field="data.graphs")
    return spec_hash([file_hash(graph_dir / name) for name in GRAPH_FOLDER_FILES])


def plan_study(spec: ExperimentSpec) -> StudyPlan:
    """Expand a spec into its jobs, in run order (data, then every training, then every
    evaluation, so a partial study already has comparable runs of every model)."""
    jobs: list[Job] = []
    data_dep: tuple[str, ...] = ()
    if spec.data.recipe is not None:
        d = spec.data
        # workers are not parameters: they change the wall time, not the result
        jobs.append(Job("data/simulate", "simulate", "data/raw",
                        {"recipe": str(d.recipe), "recipe_hash": file_hash(d.recipe) if d.recipe.is_file() else None,
                         "count": d.count, "seed": d.sim_seed}))
        jobs.append(Job("data/graphs", "build-graphs", "data/graphs", {"split_seed": d.split_seed},
                        depends=("data/simulate",)))
        data_dep = ("data/graphs",)
        graph_dir = Path("data/graphs")
    else:
        graph_dir = spec.data.graphs  # type: ignore[assignment]
        data_fingerprint = graph_fingerprint(graph_dir, spec.path)
    variants = plan_variants(spec)
    for v in variants:
        for seed in spec.seeds:
            # resolved configs (every field): a changed default in the code is a changed job
            train_config = dataclasses.asdict(_train_config_class()(**{**spec.train, "seed": seed}))
            jobs.append(Job(f"train/{v.name}/seed-{seed}", "train", f"runs/{v.name}/seed-{seed}",
                            {"model": v.model, "model_config": _resolved_model_config(spec, v.overrides),
                             "train_config": train_config, "seed": seed,
                             "graphs": None if data_dep else {"dir": str(graph_dir), "fingerprint": data_fingerprint}},
                            depends=data_dep, variant=v.name))
    for v in variants:
        for seed in spec.seeds:
            for split in spec.splits:
                for protocol in spec.protocols:
                    train_id = f"train/{v.name}/seed-{seed}"
                    # metrics: new scores re-run the evaluations (never the trainings)
                    jobs.append(Job(f"eval/{v.name}/seed-{seed}/{split}-{protocol}", "evaluate",
                                    f"runs/{v.name}/seed-{seed}/eval/{split}-{protocol}",
                                    {"seed": seed, "split": split, "observe": protocol, "metrics": METRICS_VERSION},
                                    depends=(train_id, *data_dep), variant=v.name))
    hashes: dict[str, str] = {}
    hashed = []
    for job in jobs:
        job = _with_hash(job, hashes)
        hashes[job.job_id] = job.hash
        hashed.append(job)
    return StudyPlan(spec, variants, tuple(hashed), Path(graph_dir))


# ----------------------------------------------------------------------------------------------
# journal


JOURNAL = "journal.json"


class Journal:
    """``journal.json``: job id -> {hash, status, outputs, started, finished, wall_s}.

    A job is recorded ``started`` (with its resume key, so that a kind that can continue partial
    output knows the folder holds its own) before it runs, ``done`` once every output file
    exists, or ``failed`` with its ``reason`` when it raised. The file is rewritten atomically after each change: a kill never half-writes it.
    """

    def __init__(self, study_dir: Path):
        self.path = study_dir / JOURNAL
        self.study_dir = study_dir
        self.entries: dict[str, dict[str, Any]] = {}
        if self.path.exists():
            try:
                data = json.loads(self.path.read_text(encoding="utf-8"))
                self.entries = dict(data["jobs"])
            except (ValueError, KeyError, TypeError) as err:
                raise MrtgnError(f"not a study journal ({err.__class__.__name__})", path=self.path) from None

    def _save(self) -> None:
        atomic_write_json(self.path, {"jobs": self.entries})

    def is_done(self, job: Job) -> bool:
        entry = self.entries.get(job.job_id)
        if not entry or entry.get("status") != "done" or entry.get("hash") != job.hash:
            return False
        folder = self.study_dir / job.folder
        return all((folder / name).is_file() for name in entry.get("outputs", ()))

    def may_continue(self, job: Job) -> bool:
        """The job's folder holds work this job may continue: recorded (started or done) under
        the same resume key (e.g. a training killed mid-way, or one asked for more epochs)."""
        entry = self.entries.get(job.job_id)
        return bool(entry) and entry.get("resume_key") == job.resume_key

    def mark_started(self, job: Job) -> None:
        self.entries[job.job_id] = {"hash": job.hash, "resume_key": job.resume_key, "status": "started",
                                    "started": _now()}
        self._save()

    def mark_done(self, job: Job, outputs: Sequence[str], wall_s: float) -> None:
        entry = self.entries[job.job_id]
        entry.update(status="done", outputs=list(outputs), finished=_now(), wall_s=round(wall_s, 3))
        self._save()

    def mark_failed(self, job: Job, reason: str) -> None:
        """The job raised: ``failed`` with the reason (a re-run retries it; its resume key is
        kept, so a training continues from its last checkpoint)."""
        entry = self.entries.setdefault(job.job_id, {"hash": job.hash, "resume_key": job.resume_key})
        entry.update(status="failed", reason=reason, finished=_now())
        self._save()


def _now() -> str:
    return datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


# ----------------------------------------------------------------------------------------------
# job kinds: each calls one library function of another stage and names the files that prove
# it finished (relative to the job's folder)


@dataclass
class JobContext:
    """What a job's ``run`` sees. ``out``, ``graphs`` and ``inputs`` are local folders: the
    study's own where the job runs on the driver's disk, copies where an executor ran it on
    another machine (:mod:`mrtgn.executor`)."""

    plan: StudyPlan
    progress: Progress  # the job's own progress (the study's bar reports over jobs)
    resume: bool  # continue the partial output in the job's folder (see JobKind.can_continue)
    out: Path  # the job's folder
    graphs: Path | None = None  # the study's graph folder (None for the data jobs)
    inputs: Path | None = None  # the folder of the job it depends on first (evaluate: the run)
    executor: "Executor | ExecutorConfig | None" = None  # where a data job runs its own tasks

    def folder(self, job: Job) -> Path:
        return self.out

    def graph_dir(self) -> Path:
        if self.graphs is None:
            raise MrtgnError("this job has no graph folder")
        return self.graphs


@dataclass(frozen=True)
class JobKind:
    """How to run one kind of job.

    ``run`` calls one library function of another stage and returns the files (relative to the
    job's folder) that prove it finished. ``can_continue(job, folder)`` says whether partial
    output left in the folder by an interrupted run of the same resume key can be continued
    (else the folder is cleared first); ``resume_params`` drops the parameters that continuing
    may change (a training may be continued to more epochs). ``on_driver`` kinds (the data
    jobs) run in the study's process and spread their own tasks over the study's executor; the
    others are one task each, with ``resources(job)``, reading the files ``reads`` of the folder
    of the job they depend on first.
    """

    run: Callable[[Job, JobContext], Sequence[str]]
    can_continue: Callable[[Job, Path], bool] = lambda job, folder: False
    resume_params: Callable[[Mapping[str, Any]], Mapping[str, Any]] = lambda params: params
    on_driver: bool = False
    resources: Callable[[Job], Resources] = lambda job: Resources(cpus=1)
    reads: tuple[str, ...] = ()
    reads_if_present: tuple[str, ...] = ()
    """Files of that folder sent along when they exist (a run's ``calibration.json``)."""


def _kind_simulate(job: Job, ctx: JobContext) -> Sequence[str]:
    from mrtgn.sim.batch import simulate

    p = job.params
    simulate(Path(p["recipe"]), ctx.folder(job), count=p["count"], seed=p["seed"], executor=ctx.executor,
             progress=ctx.progress)
    return ("manifest.json",)


def _kind_build_graphs(job: Job, ctx: JobContext) -> Sequence[str]:
    from mrtgn.dataset.build import BuildConfig, build_graphs
    from mrtgn.dataset.splits import SplitConfig

    p = job.params
    assert ctx.inputs is not None  # the simulated raw folder
    splits = SplitConfig() if p["split_seed"] is None else SplitConfig(seed=p["split_seed"])
    build_graphs(ctx.inputs, ctx.folder(job), BuildConfig(splits=splits), progress=ctx.progress,
                 executor=ctx.executor)
    return GRAPH_FOLDER_FILES


def _kind_train(job: Job, ctx: JobContext) -> Sequence[str]:
    from mrtgn.model.train import train

    p = job.params
    model_config = _model_config_class()(**p["model_config"])
    train_config = _train_config_class()(**p["train_config"])
    train(ctx.graph_dir(), ctx.folder(job), model_name=p["model"], model_config=model_config,
          train_config=train_config, resume=ctx.resume, progress=ctx.progress)
    outputs = ("config.toml", "run.json", "metrics.csv", "checkpoints/best.pt", "checkpoints/last.pt")
    calibrated = ("calibration.json",) if (ctx.folder(job) / "calibration.json").is_file() else ()
    return outputs + calibrated


def _train_resources(job: Job) -> Resources:
    """A training's request: its torch threads as CPUs, and one GPU when it trains on CUDA."""
    config = job.params["train_config"]
    on_gpu = str(config["device"]).split(":")[0] == "cuda"
    return Resources(cpus=max(1, int(config["num_threads"])), gpus=1.0 if on_gpu else 0.0)


def _kind_evaluate(job: Job, ctx: JobContext) -> Sequence[str]:
    p = job.params
    assert ctx.inputs is not None  # the run folder
    evaluate_run(ctx.inputs, ctx.graph_dir(), split=p["split"], observe=p["observe"], out_dir=ctx.folder(job),
                 progress=ctx.progress)
    return ("metrics.json",)


RUN_FILES = ("config.toml", "run.json", "normalization.json", "checkpoints/best.pt")
"""What an evaluation reads of its run folder (``load_run`` with the best checkpoint)."""


def _always(job: Job, folder: Path) -> bool:
    return True  # simulate / build-graphs skip what their manifest lists as done


def _train_can_continue(job: Job, folder: Path) -> bool:
    """A run folder whose metadata was written and that has not trained past the epochs asked
    for (``train(resume=True)`` continues from ``checkpoints/last.pt``)."""
    from mrtgn.model.runfolder import read_metrics_csv

    if not ((folder / "run.json").is_file() and (folder / "config.toml").is_file()):
        return False
    done = len(read_metrics_csv(folder / "metrics.csv")) if (folder / "metrics.csv").is_file() else 0
    return done <= job.params["train_config"]["epochs"]


def _train_resume_params(params: Mapping[str, Any]) -> Mapping[str, Any]:
    train_config = {k: v for k, v in params["train_config"].items() if k != "epochs"}
    return {**params, "train_config": train_config}


JOB_KINDS: dict[str, JobKind] = {
    "simulate": JobKind(_kind_simulate, can_continue=_always, on_driver=True),
    "build-graphs": JobKind(_kind_build_graphs, can_continue=_always, on_driver=True),
    "train": JobKind(_kind_train, can_continue=_train_can_continue, resume_params=_train_resume_params,
                     resources=_train_resources),
    "evaluate": JobKind(_kind_evaluate, reads=RUN_FILES, reads_if_present=("calibration.json",)),
}
"""Job kinds by name; an evaluation always restarts from an empty folder (it is short)."""


# ----------------------------------------------------------------------------------------------
# running


@dataclass(frozen=True)
class StudyResult:
    study_dir: Path
    report: Path
    results_csv: Path
    ran: tuple[str, ...]  # job ids run by this call
    skipped: tuple[str, ...]  # job ids already done


LOCK = ".lock"


@contextlib.contextmanager
def study_lock(study_dir: Path) -> Iterator[None]:
    """One ``mrtgn experiment`` per study folder at a time: ``DIR/.lock`` holds the owner's pid.
    A lock left by a killed run (its pid no longer alive) is taken over, so resuming just works."""
    path = study_dir / LOCK
    for _attempt in range(2):
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            break
        except FileExistsError:
            try:
                pid = int(path.read_text().strip() or 0)
            except (OSError, ValueError):
                pid = 0
            if pid > 0 and _alive(pid):
                raise MrtgnError(f"another experiment (pid {pid}) is running in this folder", path=study_dir) from None
            path.unlink(missing_ok=True)  # stale: its owner was killed
    else:
        raise MrtgnError("cannot take the study lock", path=path)
    try:
        os.write(fd, str(os.getpid()).encode())
        os.close(fd)
        yield
    finally:
        path.unlink(missing_ok=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _clear(folder: Path, study_dir: Path) -> None:
    """Remove a job folder's stale partial output (only ever inside the study folder)."""
    folder = folder.resolve()
    if study_dir.resolve() not in folder.parents:
        raise MrtgnError("refusing to clear a folder outside the study", path=folder)
    if folder.exists():
        shutil.rmtree(folder)


def run_study(spec: ExperimentSpec, study_dir: str | Path, *, workers: int = 1, command: str = "",
              progress: Progress = NullProgress(), job_progress: Progress = NullProgress(),
              executor: ExecutorConfig | Executor | None = None) -> StudyResult:
    """Run (or resume) every job of ``spec`` into ``study_dir``, then write results and report.

    ``progress`` gets one step per job; ``job_progress`` is handed to each job's library call
    when jobs run in this process (one local worker) and to the data jobs. Jobs already finished
    with the same parameters (journal + outputs) are skipped. ``executor`` (default: ``workers``
    local processes) runs the trainings and evaluations, each as soon as the jobs it depends on
    are done, as many at once as it has slots; every job's result is the same as in a sequential
    run (jobs are independent and seeded; set ``[train] num_threads`` so they share the cores).
    A job that raises is recorded ``failed`` with its reason in the journal; the jobs already
    running are finished and recorded, then the error is raised. A re-run retries it.
    """
    if executor is None:
        if workers < 1:
            raise MrtgnError(f"must be >= 1, got {workers}", field="workers")
        executor = ExecutorConfig("local", workers=workers)
    plan = plan_study(spec)  # validates the data before anything is written
    study_dir = Path(study_dir).resolve()
    with open_executor(executor) as ex:  # an unreachable cluster fails here, before any write
        study_dir.mkdir(parents=True, exist_ok=True)
        with study_lock(study_dir):
            return _run_study(plan, study_dir, ex, command, progress, job_progress)


def _run_study(plan: StudyPlan, study_dir: Path, executor: Executor, command: str, progress: Progress,
               job_progress: Progress) -> StudyResult:
    spec = plan.spec
    _write_study_files(plan, study_dir)
    journal = Journal(study_dir)
    progress.start(len(plan.jobs), f"study {spec.name}")
    skipped = [job.job_id for job in plan.jobs if journal.is_done(job)]
    if skipped:
        progress.advance(len(skipped), status=f"{len(skipped)} done earlier")
    pending = [job for job in plan.jobs if job.job_id not in skipped]
    ran = _run_jobs(plan, study_dir, journal, pending, progress, job_progress, executor)
    report, results_csv = write_study_report(plan, study_dir, command=command)
    return StudyResult(study_dir, report, results_csv, tuple(ran), tuple(skipped))


def _prepare(job: Job, study_dir: Path, journal: Journal, progress: Progress) -> bool:
    """Clear a job's stale folder unless its kind can continue it; record it started.
    Returns whether the job continues partial output."""
    kind = JOB_KINDS[job.kind]
    folder = study_dir / job.folder
    resume = journal.may_continue(job) and folder.is_dir() and kind.can_continue(job, folder)
    if not resume:
        _clear(folder, study_dir)
    journal.mark_started(job)
    progress.log(f"{'continuing' if resume else 'running'} {job.job_id}")
    return resume


def _finish(job: Job, outputs: Sequence[str], wall_s: float, study_dir: Path, journal: Journal,
            progress: Progress) -> None:
    missing = [name for name in outputs if not (study_dir / job.folder / name).is_file()]
    if missing:
        raise MrtgnError(f"job {job.job_id} finished without writing {', '.join(missing)}", path=study_dir / job.folder)
    journal.mark_done(job, outputs, wall_s)
    progress.advance(1, job=job.job_id, status="done")


def _run_job_task(job: Job, plan: StudyPlan, resume: bool, out: OutputRef, graphs: FolderRef,
                  inputs: FolderRef | None, threads: int | None, progress: Progress) -> tuple[list[str], float]:
    """One training or evaluation, as an executor task (in this process, a local worker or on
    a Ray node)."""
    from mrtgn.model.device import torch_threads

    t0 = time.perf_counter()
    ctx = JobContext(plan, progress, resume, out=out.path(), graphs=graphs.path(),
                     inputs=inputs.path() if inputs is not None else None)
    with torch_threads(threads or 0):
        outputs = JOB_KINDS[job.kind].run(job, ctx)
    return list(outputs), time.perf_counter() - t0


def _run_jobs(plan: StudyPlan, study_dir: Path, journal: Journal, pending: Sequence[Job], progress: Progress,
              job_progress: Progress, executor: Executor) -> list[str]:
    """Every pending job, in plan order as its dependencies finish, up to ``executor.slots`` at
    once. Data jobs run here (their scenarios are the executor's tasks); the others are one
    task each. Only this process writes the journal. A failing job is recorded failed and stops
    new submissions; the jobs already running are finished and recorded, then the error is
    raised."""
    done = {job.job_id for job in plan.jobs if journal.is_done(job)}
    waiting = list(pending)
    running: dict[Task, Job] = {}
    ran: list[str] = []
    error: BaseException | None = None
    graphs: FolderRef | None = None  # the graph folder, sent once its data jobs are done

    def record(job: Job, outcome: Callable[[], tuple[Sequence[str], float]]) -> None:
        nonlocal error
        try:
            outputs, wall_s = outcome()
            _finish(job, outputs, wall_s, study_dir, journal, progress)
        except Exception as err:  # noqa: BLE001 - re-raised once the running jobs end
            journal.mark_failed(job, _reason(err))
            progress.log(f"failed {job.job_id}: {_reason(err)}")
            error = error or err
            return
        done.add(job.job_id)
        ran.append(job.job_id)

    try:
        while (waiting and error is None) or running:
            while error is None and len(running) < executor.slots:
                ready = next((j for j in waiting if all(d in done for d in j.depends)), None)
                if ready is None:
                    break
                waiting.remove(ready)
                resume = _prepare(ready, study_dir, journal, progress)
                kind = JOB_KINDS[ready.kind]
                if kind.on_driver:
                    record(ready, functools.partial(_run_on_driver, ready, plan, study_dir, resume, job_progress,
                                                    executor))
                    continue
                if graphs is None:
                    graphs = executor.send(_graph_dir(plan, study_dir), cache=True)
                running[_submit(ready, kind, plan, study_dir, resume, graphs, executor, job_progress)] = ready
            if not running:
                if waiting and error is None:
                    raise MrtgnError(f"jobs wait on unfinished dependencies: {', '.join(j.job_id for j in waiting)}")
                break
            for task in executor.wait(list(running)):
                record(running.pop(task), task.result)
    finally:
        if running:
            executor.cancel(list(running))
    if error is not None:
        raise error
    return ran


def _reason(err: BaseException) -> str:
    return str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__


def _graph_dir(plan: StudyPlan, study_dir: Path) -> Path:
    return plan.graph_dir if plan.graph_dir.is_absolute() else study_dir / plan.graph_dir


def _run_on_driver(job: Job, plan: StudyPlan, study_dir: Path, resume: bool, progress: Progress,
                   executor: Executor) -> tuple[Sequence[str], float]:
    """A data job in this process; its scenarios run on the study's executor (locally: the
    spec's ``[data] workers`` processes)."""
    t0 = time.perf_counter()
    inputs = study_dir / plan.job(job.depends[0]).folder if job.depends else None
    ctx = JobContext(plan, progress, resume, out=study_dir / job.folder, inputs=inputs,
                     executor=executor.sized(plan.spec.data.workers))
    outputs = JOB_KINDS[job.kind].run(job, ctx)
    return outputs, time.perf_counter() - t0


def _submit(job: Job, kind: JobKind, plan: StudyPlan, study_dir: Path, resume: bool, graphs: FolderRef,
            executor: Executor, job_progress: Progress) -> Task:
    resources = kind.resources(job)
    out = executor.receive(study_dir / job.folder, keep=resume)
    inputs = None
    if kind.reads:
        source = study_dir / plan.job(job.depends[0]).folder
        reads = [*kind.reads, *(name for name in kind.reads_if_present if (source / name).is_file())]
        inputs = executor.send(source, reads)
    progress = job_progress if executor.in_process else NullProgress()  # bars live in this process
    return executor.submit(_run_job_task, job, plan, resume, out, graphs, inputs, executor.threads(resources),
                           progress, resources=resources)


def run_experiment(spec_path: str | Path, out_dir: str | Path, *, epochs: int | None = None,
                   device: str | None = None, graphs: str | Path | None = None, workers: int = 1,
                   executor: ExecutorConfig | None = None, command: str = "", progress: Progress = NullProgress(),
                   job_progress: Progress = NullProgress()) -> StudyResult:
    """``mrtgn experiment SPEC --out DIR``: load the spec, apply the command-line overrides
    (``[train]`` ``epochs`` and ``device``; ``graphs`` replaces ``[data]``), run or resume on
    ``executor`` (default: ``workers`` local processes)."""
    spec = load_spec(spec_path).with_train_overrides(epochs=epochs, device=device).with_graphs(graphs)
    return run_study(spec, out_dir, workers=workers, executor=executor, command=command, progress=progress,
                     job_progress=job_progress)


def _write_study_files(plan: StudyPlan, study_dir: Path) -> None:
    """``study.json``: the resolved spec and the job list, for people and for the report."""
    spec = plan.spec
    atomic_write_json(study_dir / "study.json", {
        "name": spec.name,
        "spec_file": str(spec.path),
        "spec": _spec_to_json(spec),
        "variants": [{"name": v.name, "model": v.model, "overrides": dict(v.overrides),
                      "tables": sorted(v.tables), "ablation": v.ablation, "k": v.k} for v in plan.variants],
        "jobs": [{"id": j.job_id, "kind": j.kind, "folder": j.folder, "hash": j.hash,
                  "depends": list(j.depends)} for j in plan.jobs],
    })


def _spec_to_json(spec: ExperimentSpec) -> dict[str, Any]:
    out = dataclasses.asdict(spec)
    out["path"] = str(spec.path)
    return out


# ----------------------------------------------------------------------------------------------
# results and report


RESULT_COLUMNS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("ta_accuracy", ("ta_accuracy",)),
    ("ip_accuracy", ("ip_accuracy",)),
    ("ip_macro_f1", ("ip_macro_f1",)),
    ("ta_pair_precision", ("ta", "precision")),
    ("ta_pair_recall", ("ta", "recall")),
    ("ta_pair_f1", ("ta", "f1")),
    ("ta_ari", ("ta", "ari")),
    ("ip_mission_accuracy", ("ip_mission_accuracy",)),
    ("ip_unambiguous_accuracy", ("ip_unambiguous_accuracy",)),
    *((f"{p}/{m}", ("by_phase", p, m)) for p in ("1", "2", "3", "NM")
      for m in ("ta_accuracy", "ip_accuracy", "ta_pair_f1")),
    *((f"{e}/{c}", ("early", e, c)) for e in ("ecs", "ttss@3")
      for c in ("within_5", "within_10", "within_15", "within_20", "median", "never", "agents")),
)
"""Flattened metrics.json columns of ``results.csv`` (one row per finished evaluation job)."""


def collect_results(plan: StudyPlan, study_dir: Path, journal: Journal) -> list[ResultRow]:
    """One row per *finished* evaluation job, read from its metrics.json (so re-running a study
    never duplicates or loses a row: the set of rows is a function of the journal)."""
    by_name = {v.name: v for v in plan.variants}
    rows = []
    for job in plan.eval_jobs():
        if not journal.is_done(job):
            continue
        metrics = _read_json(study_dir / job.folder / "metrics.json")
        v = by_name[job.variant]
        rows.append(ResultRow(variant=v.name, model=v.model, seed=job.params["seed"], split=job.params["split"],
                              observe=job.params["observe"], metrics=metrics, tables=v.tables,
                              ablation=v.ablation, k=v.k))
    return rows


def results_csv_text(rows: Sequence[ResultRow]) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["variant", "model", "ablation", "k", "seed", "split", "observe",
                     *(name for name, _ in RESULT_COLUMNS)])
    for r in rows:
        values = [metric_value(r.metrics, path) for _, path in RESULT_COLUMNS]
        writer.writerow([r.variant, r.model, r.ablation or "", "" if r.k is None else r.k, r.seed, r.split,
                         r.observe, *("" if v is None else repr(v) for v in values)])
    return buf.getvalue()


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise MrtgnError(f"cannot read JSON ({err.__class__.__name__})", path=path) from None


def _finished_runs(plan: StudyPlan, study_dir: Path, journal: Journal) -> dict[tuple[str, int], Path]:
    """(variant, seed) -> run folder of every finished training job."""
    runs = {}
    for job in plan.train_jobs():
        if journal.is_done(job):
            runs[(job.variant, job.params["seed"])] = study_dir / job.folder
    return runs


def _epochs_trained(runs: Mapping[tuple[str, int], Path]) -> dict[str, list[int]]:
    """Epochs each finished run actually trained (rows of its metrics.csv), by variant."""
    from mrtgn.model.runfolder import read_metrics_csv

    out: dict[str, list[int]] = {}
    for (variant, _seed), run_dir in sorted(runs.items()):
        out.setdefault(variant, []).append(len(read_metrics_csv(run_dir / "metrics.csv")))
    return out


def describe_device(train_config: Any) -> str:
    """Plain words for the device the runs were configured to train on (CPU runs say so)."""
    import torch

    dev = torch.device(train_config.device)
    if dev.type == "cuda":
        name = torch.cuda.get_device_name(dev) if torch.cuda.is_available() else "not visible to this process"
        return f"GPU `{train_config.device}` ({name}; torch {torch.__version__})"
    threads = train_config.num_threads or torch.get_num_threads()
    cpu = platform.processor() or platform.machine()
    return (f"CPU ({cpu}, {os.cpu_count()} core(s), {threads} torch thread(s) per run, torch "
            f"{torch.__version__}); no GPU was used")


def _data_description(plan: StudyPlan, study_dir: Path, split: str) -> str:
    graph_dir = plan.graph_dir if plan.graph_dir.is_absolute() else study_dir / plan.graph_dir
    where = f"graphs `{graph_dir}`"
    if plan.spec.data.recipe is not None:
        where = f"simulated from `{plan.spec.data.recipe}` into `{graph_dir}`"
    splits_file = graph_dir / "splits.json"
    if splits_file.is_file():
        splits = _read_json(splits_file)
        counts = ", ".join(f"{len(splits.get(name, []))} {name}" for name in ("train", "val", "test"))
        where += f" ({counts} scenarios)"
    return where


def _per_agent(row: ResultRow) -> list[Mapping[str, Any]]:
    early = row.metrics.get("early")
    per = early.get("per_agent") if isinstance(early, Mapping) else None
    return list(per) if isinstance(per, list) else []


def _study_plots(plan: StudyPlan, study_dir: Path, rows: Sequence[ResultRow],
                 runs: Mapping[tuple[str, int], Path], split: str) -> list[tuple[str, str]]:
    """Draw the report's figures into ``DIR/plots``; returns (caption, path relative to DIR).

    Validation curves and per-agent figures use the first seed (one curve / one cell per agent);
    the K-sweep scatter pools every seed's agents. A figure whose inputs are not finished yet is
    left out (the report lists the pending jobs).
    """
    out_dir = study_dir / "plots"
    spec = plan.spec
    seed0 = spec.seeds[0]
    observe = "full" if "full" in spec.protocols else spec.protocols[0]
    figures: list[tuple[str, str]] = []

    def label(v: Variant) -> str:
        return display_name(v.model, v.name)

    models = [v for v in plan.variants if "models" in v.tables]
    curves = {}
    for v in models:
        run_dir = runs.get((v.name, seed0))
        if run_dir is not None:
            curves[label(v)] = validation_curve(run_dir, "val/ip_accuracy")
    if curves:
        plots.plot_validation_curves(curves, out_dir / "validation_accuracy.png")
        figures.append((f"Validation intent accuracy per epoch (seed {seed0})", "plots/validation_accuracy.png"))

    by_variant = {(r.variant, r.seed): r for r in rows if r.split == split and r.observe == observe}
    accuracy_curves = {label(v): by_variant[(v.name, seed0)].metrics["accuracy_by_observed_index"]
                       for v in models if (v.name, seed0) in by_variant
                       and "accuracy_by_observed_index" in by_variant[(v.name, seed0)].metrics}
    if accuracy_curves:
        plots.plot_accuracy_vs_samples(accuracy_curves, out_dir / "accuracy_vs_samples.png")
        figures.append((f"Intent accuracy versus observed samples ({split}, {observe}, seed {seed0})",
                        "plots/accuracy_vs_samples.png"))
    ecs_values, ttss_values = {}, {}
    for v in models:
        row = by_variant.get((v.name, seed0))
        agents = _per_agent(row) if row else []
        if agents:
            ecs_values[label(v)] = [a["ecs"] for a in agents]
            ttss_values[label(v)] = {f"{a['scenario_id']}:{a['agent_id']}": a["ttss@3"] for a in agents}
    if ecs_values:
        plots.plot_cumulative_ecs(ecs_values, out_dir / "cumulative_ecs.png")
        figures.append((f"Cumulative ECS per model ({split}, {observe}, seed {seed0})", "plots/cumulative_ecs.png"))
        plots.plot_ttss_heatmap(ttss_values, out_dir / "ttss3_heatmap.png")
        figures.append((f"TTSS@3 per agent and model ({split}, {observe}, seed {seed0})", "plots/ttss3_heatmap.png"))

    base = by_variant.get((BASE_MODEL, seed0))
    roles = base.metrics.get("roles") if base else None
    if isinstance(roles, Mapping):
        plots.plot_role_usage(roles["contingency"], roles["role_names"], out_dir / "role_usage.png",
                              title=f"MR-TGN role prototypes (K = {base.k})")
        figures.append((f"MR-TGN argmax prototype x true role ({split}, {observe}, seed {seed0})",
                        "plots/role_usage.png"))

    points = {}
    for v in sorted((v for v in plan.variants if "k_sweep" in v.tables), key=lambda v: v.k or 0):
        pts = [(a["ecs"], a["ttss@3"]) for seed in spec.seeds
               for a in (_per_agent(by_variant[(v.name, seed)]) if (v.name, seed) in by_variant else [])]
        if pts:
            points[f"K={v.k}"] = pts
    if points:
        plots.plot_ecs_vs_ttss(points, out_dir / "k_sweep_ecs_ttss.png")
        figures.append((f"ECS vs TTSS@3 per agent for each K ({split}, {observe}, all seeds)",
                        "plots/k_sweep_ecs_ttss.png"))
    return figures


def write_study_report(plan: StudyPlan, study_dir: str | Path, *, command: str = "") -> tuple[Path, Path]:
    """Rebuild ``results.csv``, the figures and the report from the study's finished jobs."""
    from mrtgn.model.runfolder import code_version

    study_dir = Path(study_dir)
    journal = Journal(study_dir)
    rows = collect_results(plan, study_dir, journal)
    results_csv = study_dir / "results.csv"
    atomic_write_text(results_csv, results_csv_text(rows))
    spec = plan.spec
    split = "test" if "test" in spec.splits else spec.splits[0]
    runs = _finished_runs(plan, study_dir, journal)
    figures = _study_plots(plan, study_dir, rows, runs, split) if spec.output.plots else []
    train_config = _train_config_class()(**spec.train)
    ctx = ReportContext(
        title=f"{spec.name}: results",
        command=command or f"mrtgn experiment {spec.path} --out {study_dir}",
        code_version=code_version(),
        date=_now(),
        device=describe_device(train_config),
        epochs=_epochs_trained(runs),
        configured_epochs=train_config.epochs,
        seeds=spec.seeds,
        data=_data_description(plan, study_dir, split),
        split=split,
        plots=figures,
        pending_jobs=sum(not journal.is_done(j) for j in plan.jobs),
    )
    report = write_report(study_dir / spec.output.report, rows, ctx)
    return report, results_csv
