"""Planning a study: expand an :class:`~mrtgn.study.spec.ExperimentSpec` into its ordered jobs
(data -> train -> evaluate), each with its own folder and a content hash.

A job's hash covers its parameters and the hashes of the jobs it depends on, so a changed spec
re-runs exactly what changed; the same spec gives the same hashes (``spec_hash`` of the
parameters' JSON). Variants that resolve to the same model configuration (the K sweep's
``K = 8`` and the full MR-TGN) are trained once and shared between the report's tables; a
named ``[[variants]]`` entry always trains under its own name.

Observation specs (issue 23): each spec a variant trains on or an evaluation set observes is one
build job over the study's simulated trajectories (``data/observed/<stem>``, the study's split
settings, the spec's resolved fields in its parameters); a spec-less study plans exactly the
jobs and hashes it did before. Every evaluation job carries what its graphs are observed as,
and the plan what each variant trained on (``perfect`` or a spec's stem), for ``results.csv``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from mrtgn.dataset.folder import PERFECT, observation_name
from mrtgn.errors import MrtgnError
from mrtgn.eval.evaluate import METRICS_VERSION
from mrtgn.io import file_hash, spec_hash
from mrtgn.study.spec import (ABLATIONS, BASE_MODEL, EVAL_SET_SPLIT, EvalSetSpec, ExperimentSpec,
                              model_config_class, train_config_class)


@dataclass(frozen=True)
class Variant:
    """One trained configuration: a model name plus ModelConfig overrides (and, for a named
    ``[[variants]]`` entry, TrainConfig overrides).

    ``tables`` says which report tables use it: ``"models"`` (model comparison; named variants
    too), ``"ablations"`` (with ``ablation`` = an :data:`ABLATIONS` key, or ``"full"`` for the
    unablated model) and ``"k_sweep"`` (``k`` = its number of prototypes).
    """

    name: str
    model: str
    overrides: Mapping[str, Any]
    tables: frozenset[str]
    ablation: str | None = None
    k: int | None = None
    train: Mapping[str, Any] = field(default_factory=dict)
    observation: Path | None = None  # the observation spec it trains on (None: the study's graphs)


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
    eval_set: str | None = None  # the extra evaluation set an evaluation scores (None: a split)
    graphs: str | None = None  # the graph folder it reads, when not the study's or its eval set's
    observation: str | None = None  # an evaluation's graphs are observed as (``perfect``, a spec's stem)


@dataclass(frozen=True)
class StudyPlan:
    spec: ExperimentSpec
    variants: tuple[Variant, ...]
    jobs: tuple[Job, ...]
    graph_dir: Path  # absolute, or relative to the study folder (data simulated by the study)
    eval_graph_dirs: Mapping[str, Path] = field(default_factory=dict)  # eval set -> its graph folder
    trained_on: Mapping[str, str] = field(default_factory=dict)  # variant -> ``perfect`` or a spec's stem
    observed: bool = False  # an observation spec or observed graphs anywhere in the study

    def job(self, job_id: str) -> Job:
        return next(j for j in self.jobs if j.job_id == job_id)

    def eval_jobs(self) -> list[Job]:
        """The evaluations on the spec's splits (an extra evaluation set's: :meth:`eval_set_jobs`)."""
        return [j for j in self.jobs if j.kind == "evaluate" and j.eval_set is None]

    def eval_set_jobs(self) -> list[Job]:
        return [j for j in self.jobs if j.kind == "evaluate" and j.eval_set is not None]

    def train_jobs(self) -> list[Job]:
        return [j for j in self.jobs if j.kind == "train"]

    def graphs_for(self, job: Job) -> Path:
        """The graph folder ``job`` reads (absolute, or relative to the study folder)."""
        if job.graphs is not None:
            return Path(job.graphs)
        return self.eval_graph_dirs[job.eval_set] if job.eval_set is not None else self.graph_dir


def _resolved_model_config(spec: ExperimentSpec, overrides: Mapping[str, Any]) -> dict[str, Any]:
    cls = model_config_class()
    return dataclasses.asdict(cls(**{**spec.model, **overrides}))


def plan_variants(spec: ExperimentSpec) -> tuple[Variant, ...]:
    """Models, then ablations of :data:`BASE_MODEL`, then its K sweep, then the named variants;
    the first three kinds merge where their resolved ModelConfig is identical (trained once,
    used by several tables)."""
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
    taken = {v.name for v in variants}
    for i, named in enumerate(spec.variants):
        if named.name in taken:
            raise MrtgnError(f"variant name {named.name!r} is already used by another variant of the study",
                             path=spec.path, field=f"variants[{i}].name")
        taken.add(named.name)
        resolved = _resolved_model_config(spec, named.model_overrides)
        k = resolved.get("num_prototypes") if named.model == BASE_MODEL else None
        variants.append(Variant(named.name, named.model, dict(named.model_overrides), frozenset({"models"}),
                                None, k, dict(named.train_overrides), named.observation))
    return tuple(variants)


def _with_hash(job: Job, hashes: Mapping[str, str]) -> Job:
    """The job's hash (parameters + the hashes of the jobs it depends on) and its resume key:
    the same hash with the parameters its kind can change while continuing left out."""
    from mrtgn.study.runner import JOB_KINDS

    depends = [hashes[d] for d in job.depends]
    h = spec_hash({"kind": job.kind, "params": job.params, "depends": depends})
    kept = JOB_KINDS[job.kind].resume_params(job.params)
    return dataclasses.replace(job, hash=h, resume_key=spec_hash({"kind": job.kind, "params": kept, "depends": depends}))


GRAPH_FOLDER_FILES = ("manifest.json", "splits.json")


def graph_fingerprint(graph_dir: Path, spec_path: Path, key: str = "data.graphs") -> str:
    """Content hash of a graph folder's manifest, splits and statistics: a rebuilt dataset at
    the same path changes every job's hash that reads it, so the study redoes those."""
    for name in GRAPH_FOLDER_FILES:
        if not (graph_dir / name).is_file():
            raise MrtgnError(f"not a graph folder ({name} missing in {graph_dir})", path=spec_path, field=key)
    return spec_hash([file_hash(graph_dir / name) for name in GRAPH_FOLDER_FILES])


def _data_jobs(prefix: str, raw: str, graphs: str, recipe: Path, count: int | None, seed: int | None,
               split_seed: int | None, observation: Mapping[str, Any] | None = None,
               split_by: str | None = None) -> list[Job]:
    """Simulate ``recipe`` into ``raw`` and build it into ``graphs`` (workers are not
    parameters: they change the wall time, not the result); ``observation``: the record of the
    observation spec the graphs are built under; ``split_by``: the split method. Each is a key
    only when given, so plans without them keep their hashes."""
    build = {"split_seed": split_seed, **({"observation": observation} if observation is not None else {}),
             **({"split_by": split_by} if split_by is not None else {})}
    return [Job(f"{prefix}/simulate", "simulate", raw,
                {"recipe": str(recipe), "recipe_hash": file_hash(recipe) if recipe.is_file() else None,
                 "count": count, "seed": seed}),
            Job(f"{prefix}/graphs", "build-graphs", graphs, build, depends=(f"{prefix}/simulate",))]


OBSERVED_DIR = "data/observed"
"""Where a study builds its trajectories as each observation spec sees them (``<stem>/``)."""


def _observation_record(file: Path) -> dict[str, Any]:
    from mrtgn.dataset.observation import load_named_observation

    return load_named_observation(file).record()


class _ObservedBuilds:
    """The study's observed-graph build jobs, one per observation spec (by file stem)."""

    def __init__(self, spec: ExperimentSpec, data_params: Mapping[str, Any] | None):
        self.spec = spec
        self.data_params = data_params  # the study's own build job's parameters (None: no recipe)
        self.records: dict[str, dict[str, Any]] = {}
        self.jobs: list[Job] = []

    def folder(self, file: Path, key: str) -> str:
        """The observed graph folder of ``file`` (planning its build job on first use)."""
        if self.data_params is None:
            raise MrtgnError("needs [data] recipe: the study observes the trajectories it simulates "
                             "(or build observed graphs with `mrtgn build-graphs --observation`)",
                             path=self.spec.path, field=key)
        record = _observation_record(file)
        stem = record["name"]
        folder = f"{OBSERVED_DIR}/{stem}"
        if stem in self.records:
            if self.records[stem] != record:
                raise MrtgnError(f"another observation spec named {stem!r} with other fields is used in this study",
                                 path=self.spec.path, field=key)
            return folder
        self.records[stem] = record
        params = {**{k: v for k, v in self.data_params.items() if k != "observation"}, "observation": record}
        self.jobs.append(Job(folder, "build-graphs", folder, params, depends=("data/simulate",)))
        return folder


def _eval_set_data(spec: ExperimentSpec, i: int, es: EvalSetSpec) -> tuple[list[Job], Path, Any, tuple[str, ...]]:
    """An extra evaluation set's data jobs, graph folder, parameter naming it and dependency."""
    if es.recipe is not None:
        root = f"eval-sets/{es.name}"
        seen_through = es.observation if es.observation is not None else spec.data.observation
        observation = None if seen_through is None else _observation_record(seen_through)
        return (_data_jobs(root, f"{root}/raw", f"{root}/graphs", es.recipe, es.count, es.seed, None, observation),
                Path(root) / "graphs", None, (f"{root}/graphs",))
    assert es.graphs is not None
    fingerprint = graph_fingerprint(es.graphs, spec.path, f"eval_sets[{i}].graphs")
    return [], es.graphs, {"dir": str(es.graphs), "fingerprint": fingerprint}, ()


def plan_study(spec: ExperimentSpec) -> StudyPlan:
    """Expand a spec into its jobs, in run order (data, then every training, then every
    evaluation on the splits, then on the extra evaluation sets, so a partial study already has
    comparable runs of every model)."""
    jobs: list[Job] = []
    data_dep: tuple[str, ...] = ()
    if spec.data.recipe is not None:
        d = spec.data
        data_observation = None if d.observation is None else _observation_record(d.observation)
        jobs += _data_jobs("data", "data/raw", "data/graphs", d.recipe, d.count, d.sim_seed, d.split_seed,
                           data_observation, d.split_by)
        data_dep = ("data/graphs",)
        graph_dir = Path("data/graphs")
        data_label = PERFECT if data_observation is None else data_observation["name"]
    else:
        graph_dir = spec.data.graphs  # type: ignore[assignment]
        data_fingerprint = graph_fingerprint(graph_dir, spec.path)
        data_label = observation_name(graph_dir)
    observed = _ObservedBuilds(spec, jobs[-1].params if data_dep else None)
    eval_sets = []
    simulated: dict[tuple[Any, ...], str] = {}  # (recipe, its hash, count, seed) -> the simulate job
    for i, es in enumerate(spec.eval_sets):
        if es.of_study_data:
            folder = observed.folder(es.observation, f"eval_sets[{i}].observation")
            eval_sets.append((es.name, Path(folder), None, (folder,), Path(folder).name))
            continue
        es_jobs, es_dir, es_graphs, es_dep = _eval_set_data(spec, i, es)
        if es_jobs:  # a recipe: its build job's observation; one recipe is simulated once
            simulate, build = es_jobs
            label = build.params["observation"]["name"] if "observation" in build.params else PERFECT
            key = tuple(simulate.params[k] for k in ("recipe", "recipe_hash", "count", "seed"))
            if key in simulated:
                es_jobs = [dataclasses.replace(build, depends=(simulated[key],))]
            else:
                simulated[key] = simulate.job_id
        else:  # an existing folder: its manifest says
            label = observation_name(es_dir)
        jobs += es_jobs
        eval_sets.append((es.name, es_dir, es_graphs, es_dep, label))
    variants = plan_variants(spec)
    variant_graphs = {}
    for v in variants:
        if v.observation is not None:
            index = [named.name for named in spec.variants].index(v.name)
            variant_graphs[v.name] = observed.folder(v.observation, f"variants[{index}].observation")
    jobs += observed.jobs
    trained_on = {v.name: Path(variant_graphs[v.name]).name if v.name in variant_graphs else data_label
                  for v in variants}
    for v in variants:
        for seed in spec.seeds:
            # resolved configs (every field): a changed default in the code is a changed job
            train_config = dataclasses.asdict(train_config_class()(**{**spec.train, **v.train, "seed": seed}))
            own = variant_graphs.get(v.name)
            jobs.append(Job(f"train/{v.name}/seed-{seed}", "train", f"runs/{v.name}/seed-{seed}",
                            {"model": v.model, "model_config": _resolved_model_config(spec, v.overrides),
                             "train_config": train_config, "seed": seed,
                             "graphs": None if data_dep else {"dir": str(graph_dir), "fingerprint": data_fingerprint}},
                            depends=(own,) if own else data_dep, variant=v.name, graphs=own))
    for v in variants:
        for seed in spec.seeds:
            for split in spec.splits:
                for protocol in spec.protocols:
                    train_id = f"train/{v.name}/seed-{seed}"
                    # metrics: new scores re-run the evaluations (never the trainings)
                    jobs.append(Job(f"eval/{v.name}/seed-{seed}/{split}-{protocol}", "evaluate",
                                    f"runs/{v.name}/seed-{seed}/eval/{split}-{protocol}",
                                    {"seed": seed, "split": split, "observe": protocol, "metrics": METRICS_VERSION},
                                    depends=(train_id, *data_dep), variant=v.name, observation=data_label))
    for i, (name, _dir, es_graphs, es_dep, label) in enumerate(eval_sets):
        # an observation of the study's own data is scored on the study's splits, not on `all`
        splits = spec.splits if spec.eval_sets[i].of_study_data else (EVAL_SET_SPLIT,)
        chosen = spec.eval_sets[i].variants
        unknown = sorted(set(chosen) - {v.name for v in variants})
        if unknown:
            raise MrtgnError(f"unknown variant {unknown[0]!r} (trained: {', '.join(v.name for v in variants)})",
                             path=spec.path, field=f"eval_sets[{i}].variants")
        for v in variants:
            if chosen and v.name not in chosen:
                continue
            for seed in spec.seeds:
                for split in splits:
                    for protocol in spec.protocols:
                        at = f"{name}-{protocol}" if split == EVAL_SET_SPLIT else f"{name}-{split}-{protocol}"
                        jobs.append(Job(f"eval/{v.name}/seed-{seed}/{at}", "evaluate",
                                        f"runs/{v.name}/seed-{seed}/eval/{at}",
                                        {"seed": seed, "split": split, "observe": protocol,
                                         "metrics": METRICS_VERSION, "eval_set": name, "graphs": es_graphs},
                                        depends=(f"train/{v.name}/seed-{seed}", *es_dep), variant=v.name,
                                        eval_set=name, observation=label))
    hashes: dict[str, str] = {}
    hashed = []
    for job in jobs:
        job = _with_hash(job, hashes)
        hashes[job.job_id] = job.hash
        hashed.append(job)
    labels = {data_label, *trained_on.values(), *(label for *_, label in eval_sets)}
    return StudyPlan(spec, variants, tuple(hashed), Path(graph_dir),
                     {name: Path(es_dir) for name, es_dir, *_ in eval_sets}, trained_on,
                     observed=labels != {PERFECT})
