"""The run folder layout (docs/architecture.md section 5), its metadata files, and creating it.

::

    RUN_DIR/config.toml            resolved [model] and [train] tables
    RUN_DIR/run.json               model name, seed, code version, dataset fingerprint, graph folder
                                   (relative to RUN_DIR: recorded_graph_dir reads it)
    RUN_DIR/normalization.json     copy of the graph folder's statistics (the Predictor needs them)
    RUN_DIR/input_profile.json     the training split's kinematic ranges (mrtgn.dataset.profile:
                                   predict and evaluate warn outside them)
    RUN_DIR/checkpoints/best.pt    best epoch on validation
    RUN_DIR/checkpoints/last.pt    last completed epoch (what --resume continues from)
    RUN_DIR/metrics.csv            one row per completed epoch, namespaced columns
    RUN_DIR/train.log              human-readable log

Every file is written atomically; ``metrics.csv`` is rewritten whole from the rows stored in the
last checkpoint, so a run killed between two writes never shows an epoch twice.
"""

from __future__ import annotations

import csv
import datetime as _dt
import io
import json
import math
import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from mrtgn import __version__
from mrtgn.dataset.pipeline import write_pipeline
from mrtgn.dataset.profile import PROFILE_FILE, profile_graphs, write_profile
from mrtgn.errors import MrtgnError
from mrtgn.io import atomic_write_json, atomic_write_text, relative_path, resolve_stored
from mrtgn.model.config import ModelConfig
from mrtgn.model.storedconfig import stored_model_table, stored_train_table
from mrtgn.model.tomlconfig import config_sections, dataclass_from_table, dataclass_to_table, dump_toml, read_toml
from mrtgn.model.trainconfig import TrainConfig
from mrtgn.model.trainingdata import TrainingData

RUN_FORMAT = "mrtgn-run/1"


@dataclass(frozen=True)
class RunPaths:
    """Where each file of a run lives."""

    root: Path

    @property
    def config(self) -> Path:
        return self.root / "config.toml"

    @property
    def run_json(self) -> Path:
        return self.root / "run.json"

    @property
    def normalization(self) -> Path:
        return self.root / "normalization.json"

    @property
    def best(self) -> Path:
        return self.root / "checkpoints" / "best.pt"

    @property
    def last(self) -> Path:
        return self.root / "checkpoints" / "last.pt"

    @property
    def metrics(self) -> Path:
        return self.root / "metrics.csv"

    @property
    def log(self) -> Path:
        return self.root / "train.log"

    @property
    def calibration(self) -> Path:
        return self.root / "calibration.json"

    @property
    def input_profile(self) -> Path:
        return self.root / PROFILE_FILE


def code_version() -> str:
    """``git describe --always --dirty`` of the source tree, else the installed package version."""
    src = Path(__file__).resolve().parent.parent
    try:
        out = subprocess.run(
            ["git", "describe", "--always", "--dirty", "--tags"],
            cwd=src, capture_output=True, text=True, timeout=5, check=True,
        )
        return f"{__version__}+git.{out.stdout.strip()}"
    except (OSError, subprocess.SubprocessError):
        return __version__


def read_run_json(paths: RunPaths) -> dict[str, Any]:
    """Parse ``run.json``; a missing or foreign file raises MrtgnError naming it."""
    if not paths.run_json.is_file():
        raise MrtgnError("not a run folder (run.json missing)", path=paths.root)
    try:
        data = json.loads(paths.run_json.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise MrtgnError(f"not valid JSON ({err.__class__.__name__})", path=paths.run_json) from None
    if not isinstance(data, dict) or data.get("format") != RUN_FORMAT:
        raise MrtgnError(f"expected format {RUN_FORMAT!r}", path=paths.run_json, field="format")
    for key in ("model", "seed", "dataset"):
        if key not in data:
            raise MrtgnError("missing key", path=paths.run_json, field=key)
    return data


def recorded_graph_dir(paths: RunPaths, info: dict[str, Any]) -> Path:
    """The graph folder a run was trained on, from its ``run.json`` (stored relative to the run
    folder; an older run's absolute path stands as it is)."""
    return resolve_stored(paths.root, info["graph_dir"])


def write_metrics_csv(path: Path, rows: list[dict[str, float]]) -> None:
    """All epochs' rows as CSV; columns in first-seen order, missing or NaN values left empty."""
    columns: list[str] = []
    for row in rows:
        columns.extend(k for k in row if k not in columns)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(columns)
    for row in rows:
        writer.writerow([_csv_cell(row.get(c)) for c in columns])
    atomic_write_text(path, buf.getvalue())


def _csv_cell(value: Any) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    if isinstance(value, float):
        return repr(value)
    return str(value)


def read_metrics_csv(path: Path) -> list[dict[str, float]]:
    """Inverse of :func:`write_metrics_csv` (empty cells -> NaN)."""
    with open(path, newline="", encoding="utf-8") as fh:
        return [{k: (float(v) if v != "" else math.nan) for k, v in row.items()} for row in csv.DictReader(fh)]


def append_log(path: Path, line: str) -> None:
    """Append one line to the run log (rewritten atomically: the log is small)."""
    old = path.read_text(encoding="utf-8") if path.is_file() else ""
    atomic_write_text(path, old + line.rstrip("\n") + "\n")


@dataclass(frozen=True)
class RunConfig:
    """The resolved configuration of a run (``config.toml``)."""

    model: ModelConfig
    train: TrainConfig


def config_toml(model_config: ModelConfig, train_config: TrainConfig) -> str:
    return dump_toml({"model": dataclass_to_table(model_config), "train": dataclass_to_table(train_config)})


def load_run_config(path: Path, stored: bool = False) -> RunConfig:
    """Parse a config file into a RunConfig (unknown keys / wrong types -> MrtgnError).

    ``stored``: the file is a run folder's resolved config, read as today's configs read it
    (``storedconfig``: added fields take the value that reproduces the run, retired ones are
    accepted only at their built-in value).
    """
    sections = config_sections(read_toml(path), path)
    model_table, train_table = sections["model"], sections["train"]
    if stored:
        model_table = stored_model_table(model_table, path)
        train_table = stored_train_table(train_table, path)
    return RunConfig(
        model=dataclass_from_table(ModelConfig, model_table, path=path, section="model"),
        train=dataclass_from_table(TrainConfig, train_table, path=path, section="train"),
    )


def prepare_run_folder(paths: RunPaths, *, model_name: str, model_config: ModelConfig, train_config: TrainConfig,
                       data: TrainingData, resume: bool) -> None:
    """Create a new run folder, or check (writing nothing) that an existing one matches before
    resuming: resuming may raise ``train.epochs``; every other difference from the stored config
    or dataset is an error."""
    if not resume:
        if paths.root.exists() and any(paths.root.iterdir()):
            raise MrtgnError("run folder is not empty: pass --resume to continue it, or choose another --out",
                             path=paths.root)
        paths.root.mkdir(parents=True, exist_ok=True)
        write_pipeline(paths.normalization, data.pipeline)
        write_profile(paths.input_profile, profile_graphs(data.train))
        atomic_write_json(paths.run_json, {
            "format": RUN_FORMAT,
            "model": model_name,
            "seed": train_config.seed,
            "code_version": code_version(),
            "torch_version": torch.__version__,
            "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            "graph_dir": relative_path(data.dataset.root, paths.root),
            "dataset": data.fingerprint,
        })
        atomic_write_text(paths.config, config_toml(model_config, train_config))
        return
    info = read_run_json(paths)
    if info["model"] != model_name:
        raise MrtgnError(f"run folder holds model {info['model']!r}, not {model_name!r}", path=paths.run_json, field="model")
    if info["dataset"] != data.fingerprint:
        raise MrtgnError("run was trained on a graph folder with other features or normalisation",
                         path=paths.run_json, field="dataset")
    stored = load_run_config(paths.config, stored=True)
    if stored.model != model_config:
        diff = sorted(k for k, v in model_config.to_dict().items() if stored.model.to_dict()[k] != v)
        raise MrtgnError(f"model options differ from the run's ({', '.join(diff)})", path=paths.config, field="model")
    if stored.train.replace(epochs=train_config.epochs) != train_config:
        diff = sorted(k for k, v in train_config.to_dict().items() if stored.train.to_dict()[k] != v and k != "epochs")
        raise MrtgnError(f"train options differ from the run's ({', '.join(diff)})", path=paths.config, field="train")


def record_config(paths: RunPaths, model_config: ModelConfig, train_config: TrainConfig) -> None:
    """Rewrite the resolved ``config.toml`` (a resumed run may have raised ``train.epochs``)."""
    atomic_write_text(paths.config, config_toml(model_config, train_config))
