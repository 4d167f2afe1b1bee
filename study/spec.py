"""Study specs (``mrtgn experiment SPEC.toml``): read and validate one TOML file into an
:class:`ExperimentSpec`.

Strict, through the one typed-TOML reader :mod:`mrtgn.tomlio`: an unknown key, a wrong type or
an unknown model, ablation, protocol or split raises :class:`MrtgnError` naming the file and
the key. ``[train]`` and ``[model]`` tables (the study's and each ``[[variants]]`` entry's) are
checked against the model stage's ``TrainConfig`` and ``ModelConfig``. Keys:
``scenarios/experiments/README.md``.
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from mrtgn import tomlio
from mrtgn.dataset.protocols import PROTOCOLS as PROTOCOL_REGISTRY
from mrtgn.errors import MrtgnError
from mrtgn.eval.evaluate import SPLITS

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

EVAL_SET_SPLIT = "all"
"""The split an extra evaluation set is scored on (every scenario of its graph folder)."""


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
    observation: Path | None = None  # observation spec: the study's graphs are what it observes
    split_by: str | None = None  # split method (mrtgn.dataset.splits.SPLIT_METHODS); None = random


@dataclass(frozen=True)
class OutputSpec:
    report: str = "REPORT.md"  # file name inside the study folder
    plots: bool = True  # draw the report's figures (PNG, ``DIR/plots/``)


@dataclass(frozen=True)
class VariantSpec:
    """A named configuration of one model (``[[variants]]``): ModelConfig / TrainConfig
    overrides from a run-config file (``config``, the ``mrtgn train --config`` format) and then
    from its own ``[variants.model_config]`` / ``[variants.train_config]`` tables, over the
    study's ``[model]`` / ``[train]``."""

    name: str
    model: str
    config: Path | None = None
    model_overrides: Mapping[str, Any] = field(default_factory=dict)
    train_overrides: Mapping[str, Any] = field(default_factory=dict)
    observation: Path | None = None
    """Observation spec this variant trains on (the study builds the observed graphs once per
    spec, ``DIR/data/observed/<stem>/``, from its simulated trajectories)."""


@dataclass(frozen=True)
class EvalSetSpec:
    """An extra evaluation set (``[[eval_sets]]``): every finished run is scored on it, split
    ``all``, under each protocol. Its graphs are an existing folder, or simulated from a recipe
    and built by the study (``DIR/eval-sets/NAME/``), or the study's own trajectories seen
    through an observation spec (``DIR/data/observed/<stem>/``), scored on the study's
    ``splits`` since they are the same scenarios. A recipe with an observation spec is built
    through that spec (a held-out set as a sensor sees it)."""

    name: str
    graphs: Path | None = None
    recipe: Path | None = None
    count: int | None = None  # scenarios to simulate; None = the recipe's own count
    seed: int | None = None  # simulation seed; None = the recipe's own seed
    observation: Path | None = None  # observation spec: of the recipe's scenarios, or of the study's own data
    variants: tuple[str, ...] = ()  # the trained variants scored on it (their names); () = every one

    @property
    def of_study_data(self) -> bool:
        """The study's own scenarios seen through ``observation`` (scored on its splits)."""
        return self.observation is not None and self.recipe is None


@dataclass(frozen=True)
class ExperimentSpec:
    """A study: models, ablations, the K sweep and named variants over several seeds, scored
    under every protocol on the chosen splits and on the extra evaluation sets."""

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
    variants: tuple[VariantSpec, ...] = ()
    eval_sets: tuple[EvalSetSpec, ...] = ()

    def with_train_overrides(self, **overrides: Any) -> "ExperimentSpec":
        """A copy with ``[train]`` fields replaced (the CLI's ``--epochs``), for every variant
        too; ``None`` values are ignored. Checked like the file's own ``[train]`` table."""
        given = {k: v for k, v in overrides.items() if v is not None}
        if not given:
            return self
        merged = check_config_table({**self.train, **given}, train_config_class(), self.path, "train")
        variants = tuple(dataclasses.replace(v, train_overrides={**v.train_overrides, **given})
                         if set(given) & set(v.train_overrides) else v for v in self.variants)
        return dataclasses.replace(self, train=merged, variants=variants)

    def with_graphs(self, graphs: str | Path | None) -> "ExperimentSpec":
        """A copy reading an existing graph folder instead of the spec's ``[data]`` (the CLI's
        ``--graphs``: reuse a dataset built earlier by ``mrtgn build-graphs``)."""
        if graphs is None:
            return self
        for key, fix in (("observation", "build them with `mrtgn build-graphs --observation`"),
                         ("split_by", "build them with `mrtgn build-graphs --split-by`")):
            if getattr(self.data, key) is not None:  # refused, not dropped: the study would not be what it says
                raise _fail(self.path, f"data.{key}", f"does not apply to the graphs given with --graphs, which "
                                                      f"already exist: {fix}, or leave --graphs out")
        return dataclasses.replace(self, data=DataSpec(graphs=Path(graphs).expanduser().resolve()))


def _fail(path: Path, key: str, message: str) -> MrtgnError:
    return MrtgnError(message, path=path, field=key)


_TOP_KEYS = ("name", "models", "ablations", "seeds", "k_sweep", "protocols", "splits", "data",
             "train", "model", "output", "variants", "eval_sets")
_STUDY_OWNED: dict[str, dict[str, str]] = {
    "train": {"seed": "set by the study: use the top-level 'seeds' list"},
    "model": {},
}
"""Config fields the study itself sets for each job (a [train] / [model] value would be ignored)."""
_DATA_KEYS = tuple(f.name for f in dataclasses.fields(DataSpec))
_OUTPUT_KEYS = tuple(f.name for f in dataclasses.fields(OutputSpec))
_VARIANT_KEYS = ("name", "model", "config", "model_config", "train_config", "observation")
_EVAL_SET_KEYS = ("name", "graphs", "recipe", "count", "seed", "observation", "variants")
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")


def _resolve_path(base: Path, value: str) -> Path:
    p = Path(value).expanduser()
    return p if p.is_absolute() else (base / p).resolve()


def _folder_name(value: Any, path: Path, key: str) -> str:
    name = tomlio.typed(value, str, path, key)
    if not _NAME.match(name):
        raise _fail(path, key, f"{name!r} is not a plain name (letters, digits, '.', '_', '-')")
    return name


def _observation_file(value: Any, path: Path, key: str) -> Path:
    """An observation spec file named at ``key``, resolved against the spec and checked now, so
    a bad one fails before anything runs (its own errors name its file and key)."""
    from mrtgn.dataset.observation import load_observation

    file = _resolve_path(path.parent, tomlio.typed(value, str, path, key))
    if not file.is_file():
        raise _fail(path, key, f"observation spec not found: {file}")
    _folder_name(file.stem, path, key)
    load_observation(file)
    return file


def _load_data(table: Any, path: Path) -> DataSpec:
    if not isinstance(table, dict):
        raise _fail(path, "data", "expected a table [data]")
    tomlio.check_keys(table, _DATA_KEYS, path, "data")
    base = path.parent
    kw: dict[str, Any] = {}
    for key in ("graphs", "recipe"):
        if key in table:
            kw[key] = _resolve_path(base, tomlio.typed(table[key], str, path, f"data.{key}"))
    for key in ("count", "sim_seed", "workers", "split_seed"):
        if key in table:
            kw[key] = tomlio.typed(table[key], int, path, f"data.{key}")
    if "observation" in table:
        kw["observation"] = _observation_file(table["observation"], path, "data.observation")
    if "split_by" in table:
        kw["split_by"] = _split_by(table["split_by"], path)
    if ("graphs" in kw) == ("recipe" in kw):
        raise _fail(path, "data", "give exactly one of 'graphs' (a graph folder) or 'recipe' (a simulation recipe)")
    if "graphs" in kw:
        for key in ("count", "sim_seed", "split_seed", "observation", "split_by"):
            if key in kw:
                raise _fail(path, f"data.{key}", "only applies with 'recipe' (the graphs already exist)")
    if kw.get("count", 1) < 1 or kw.get("workers", 1) < 1:
        raise _fail(path, "data", "count and workers must be >= 1")
    return DataSpec(**kw)


def _split_by(value: Any, path: Path) -> str:
    from mrtgn.dataset.splits import SPLIT_METHODS

    name = tomlio.typed(value, str, path, "data.split_by")
    if name not in SPLIT_METHODS:
        raise _fail(path, "data.split_by", f"unknown split method {name!r} (known: {', '.join(SPLIT_METHODS)})")
    return name


def _load_output(table: Any, path: Path) -> OutputSpec:
    if not isinstance(table, dict):
        raise _fail(path, "output", "expected a table [output]")
    tomlio.check_keys(table, _OUTPUT_KEYS, path, "output")
    kw: dict[str, Any] = {}
    if "report" in table:
        name = tomlio.typed(table["report"], str, path, "output.report")
        if not name or Path(name).name != name:
            raise _fail(path, "output.report", "must be a plain file name")
        kw["report"] = name
    if "plots" in table:
        kw["plots"] = tomlio.typed(table["plots"], bool, path, "output.plots")
    return OutputSpec(**kw)


def _array_of_tables(value: Any, path: Path, key: str) -> list[dict[str, Any]]:
    if not isinstance(value, list):
        raise _fail(path, key, f"expected an array of tables [[{key}]]")
    return [tomlio.table(item, path, f"{key}[{i}]") for i, item in enumerate(value)]


_CONFIG_TABLES = {"train": "train", "model": "model"}
_VARIANT_CONFIG_TABLES = {"train_config": "train", "model_config": "model"}


def _config_tables(where: str, table: Mapping[str, Any], path: Path,
                   keys: Mapping[str, str] = _CONFIG_TABLES) -> dict[str, dict[str, Any]]:
    """The checked ``model`` / ``train`` overrides of a table (the study's, a run-config
    file's or a variant's, whose tables ``keys`` names), by section."""
    out: dict[str, dict[str, Any]] = {}
    for key, section in keys.items():
        if key in table:
            sub = table[key]
            name = tomlio.join(where, key)
            if not isinstance(sub, dict):
                raise _fail(path, name, f"expected a table [{name}]")
            for owned in _STUDY_OWNED[section]:
                if owned in sub:
                    raise _fail(path, f"{name}.{owned}", _STUDY_OWNED[section][owned])
            cls = train_config_class() if section == "train" else model_config_class()
            out[section] = check_config_table(sub, cls, path, name)
    return out


def _load_variants(value: Any, path: Path) -> tuple[VariantSpec, ...]:
    """``[[variants]]``: ``name``, ``model``, optional ``config`` (a run-config file, relative to
    the spec) and ``[variants.model_config]`` / ``[variants.train_config]`` overrides applied
    after it."""
    from mrtgn.model.tomlconfig import config_sections, read_toml

    variants = []
    for i, table in enumerate(_array_of_tables(value, path, "variants")):
        where = f"variants[{i}]"
        tomlio.check_keys(table, _VARIANT_KEYS, path, where)
        for key in ("name", "model"):
            if key not in table:
                raise _fail(path, f"{where}.{key}", "missing required key")
        name = _folder_name(table["name"], path, f"{where}.name")
        model = tomlio.typed(table["model"], str, path, f"{where}.model", choices=model_names())
        config, preset = None, {"model": {}, "train": {}}
        if "config" in table:
            config = _resolve_path(path.parent, tomlio.typed(table["config"], str, path, f"{where}.config"))
            if not config.is_file():
                raise _fail(path, f"{where}.config", f"run-config file not found: {config}")
            preset = _config_tables("", config_sections(read_toml(config), config), config)
        inline = _config_tables(where, table, path, _VARIANT_CONFIG_TABLES)
        observation = (_observation_file(table["observation"], path, f"{where}.observation")
                       if "observation" in table else None)
        variants.append(VariantSpec(
            name, model, config,
            model_overrides={**preset.get("model", {}), **inline.get("model", {})},
            train_overrides={**preset.get("train", {}), **inline.get("train", {})}, observation=observation))
    return tuple(variants)


def _load_eval_sets(value: Any, path: Path) -> tuple[EvalSetSpec, ...]:
    """``[[eval_sets]]``: ``name`` and exactly one of ``graphs`` (a graph folder), ``recipe``
    (with optional ``count``, ``seed`` and ``observation``) or ``observation`` (of the study's
    own data), paths relative to the spec."""
    sets = []
    for i, table in enumerate(_array_of_tables(value, path, "eval_sets")):
        where = f"eval_sets[{i}]"
        tomlio.check_keys(table, _EVAL_SET_KEYS, path, where)
        if "name" not in table:
            raise _fail(path, f"{where}.name", "missing required key")
        name = _folder_name(table["name"], path, f"{where}.name")
        if name in SPLITS:
            raise _fail(path, f"{where}.name", f"{name!r} is a split name (rows of the splits carry it)")
        kw: dict[str, Any] = {}
        for key in ("graphs", "recipe"):
            if key in table:
                kw[key] = _resolve_path(path.parent, tomlio.typed(table[key], str, path, f"{where}.{key}"))
        if "observation" in table:
            kw["observation"] = _observation_file(table["observation"], path, f"{where}.observation")
        if sum(key in kw for key in ("graphs", "recipe", "observation")) - ({"recipe", "observation"} <= set(kw)) != 1:
            raise _fail(path, where, "give exactly one of 'graphs' (a graph folder), 'recipe' (a simulation recipe, "
                                     "optionally seen through an 'observation') or 'observation' (an observation "
                                     "spec of the study's own data)")
        if "count" in table:
            kw["count"] = tomlio.typed(table["count"], int, path, f"{where}.count", minimum=1)
        if "seed" in table:
            kw["seed"] = tomlio.typed(table["seed"], int, path, f"{where}.seed")
        if "variants" in table:
            kw["variants"] = tuple(tomlio.typed_list(table["variants"], str, path, f"{where}.variants"))
        if "recipe" not in kw and ({"count", "seed"} & set(kw)):
            raise _fail(path, f"{where}.{min({'count', 'seed'} & set(kw))}",
                        "only applies with 'recipe' (the graphs already exist)")
        sets.append(EvalSetSpec(name, **kw))
    names = [s.name for s in sets]
    for i, name in enumerate(names):
        if name in names[:i]:
            raise _fail(path, f"eval_sets[{i}].name", f"duplicate eval set name {name!r}")
    return tuple(sets)


def load_spec(path: str | Path) -> ExperimentSpec:
    """Read and validate an experiment spec (see ``scenarios/experiments/README.md``)."""
    path = Path(path)
    raw = tomlio.read_toml(path, what="experiment spec")
    tomlio.check_keys(raw, _TOP_KEYS, path)
    for key in ("name", "models", "data"):
        if key not in raw:
            raise _fail(path, key, "missing required key")
    # empty when the study trains only its [[variants]] or ablations (checked below)
    models = tomlio.typed_list(raw["models"], str, path, "models", choices=model_names(), nonempty=False)
    kw: dict[str, Any] = {
        "name": tomlio.typed(raw["name"], str, path, "name"),
        "path": path,
        "data": _load_data(raw["data"], path),
        "models": models,
    }
    if "ablations" in raw:
        kw["ablations"] = tomlio.typed_list(raw["ablations"], str, path, "ablations", choices=tuple(ABLATIONS),
                                            nonempty=False)
    if "seeds" in raw:
        kw["seeds"] = tomlio.typed_list(raw["seeds"], int, path, "seeds")
    if "k_sweep" in raw:
        ks = tomlio.typed_list(raw["k_sweep"], int, path, "k_sweep", nonempty=False)
        if any(k < 1 for k in ks):
            raise _fail(path, "k_sweep", "every K must be >= 1")
        kw["k_sweep"] = ks
    if "protocols" in raw:
        kw["protocols"] = tomlio.typed_list(raw["protocols"], str, path, "protocols", choices=PROTOCOLS)
    if "splits" in raw:
        kw["splits"] = tomlio.typed_list(raw["splits"], str, path, "splits", choices=SPLITS)
    kw.update(_config_tables("", raw, path))
    if "output" in raw:
        kw["output"] = _load_output(raw["output"], path)
    if "variants" in raw:
        kw["variants"] = _load_variants(raw["variants"], path)
    if "eval_sets" in raw:
        kw["eval_sets"] = _load_eval_sets(raw["eval_sets"], path)
    if not (models or kw.get("ablations") or kw.get("k_sweep") or kw.get("variants")):
        raise _fail(path, "models", "must not be empty (unless ablations, k_sweep or [[variants]] give runs)")
    return ExperimentSpec(**kw)


# ----------------------------------------------------------------------------------------------
# model-stage classes, imported on use so that importing this module (and the CLI) stays cheap


def model_names() -> tuple[str, ...]:
    from mrtgn.model.registry import MODELS

    return tuple(MODELS)


def train_config_class() -> type:
    from mrtgn.model.trainconfig import TrainConfig

    return TrainConfig


def model_config_class() -> type:
    from mrtgn.model.config import ModelConfig

    return ModelConfig


def check_config_table(table: Mapping[str, Any], cls: type, path: Path, section: str) -> dict[str, Any]:
    """Validate ``[section]`` against the fields of dataclass ``cls`` (unknown keys and wrong
    types raise, naming ``section.key``; the dataclass's own checks run too); returns the given
    keys with their converted values (list -> tuple, ...)."""
    obj = tomlio.dataclass_from_table(cls, dict(table), path=path, section=section)
    return {key: getattr(obj, key) for key in table}
