"""Stored configs (a run folder's ``config.toml``, a checkpoint's config dicts) as today's
``ModelConfig`` / ``TrainConfig`` read them: the one place that knows how the config fields
changed since checkpoint format 1.

- A field added since then, absent from an older run, takes the value that reproduces the run
  (:data:`LEGACY_MODEL_FIELDS`, :data:`LEGACY_TRAIN_FIELDS`), not today's default.
- A retired field (a switch that lost on validation: docs/results/levers/README.md) is accepted
  at the value now built in and dropped; any other value raises :class:`MrtgnError` naming the
  field, because today's code cannot rebuild that run.
- The boolean ``team_grad_to_encoder`` (replaced by ``team_grad_scale``) becomes scale 1 or 0.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from mrtgn.errors import MrtgnError
from mrtgn.model.config import ModelConfig
from mrtgn.model.trainconfig import TrainConfig

LEGACY_MODEL_FIELDS: dict[str, Any] = {"input_features": "paper", "role_loss_weight": 0.0, "team_head_hidden": 0,
                                       "team_grad_scale": 1.0, "team_edge_hidden": 0}
"""ModelConfig fields added after checkpoint format 1, with the value every older run had."""

LEGACY_TRAIN_FIELDS: dict[str, Any] = {
    "lr_schedule": "constant", "weight_decay": 0.0, "tbptt_window": 0, "calibrate_team_decoder": False,
    "ema_decay": 0.0,
}
"""TrainConfig fields added after checkpoint format 1, with the value every older run had."""

EMBED_DIM = object()
"""Marks a retired field whose built-in value is the config's ``embed_dim``."""

RETIRED_MODEL_FIELDS: dict[str, Any] = {
    "activity_window": 0, "behaviour_descriptor": "mean-diff", "team_pool_stats": "mean", "intent_input": "team",
    "intent_pooling": "soft", "ambiguous_phase1_intents": (), "role_head": "linear", "edge_encoder": "linear",
    "edge_embed_dim": EMBED_DIM, "pool_grad_to_team": False,
}
"""Retired ModelConfig fields and the value now built in (the linear edge encoder is as wide as
the embedding)."""

RETIRED_TRAIN_FIELDS: dict[str, Any] = {"augment_rotate": False, "augment_translate_m": 0.0, "augment_mirror": False,
                                        "input_noise": 0.0, "observation_redraw": False}
"""Retired TrainConfig fields and the value now built in."""


def _same(value: Any, builtin: Any) -> bool:
    """``value`` as stored (TOML or a checkpoint dict) is ``builtin``: lists compare as tuples, a
    bool only equals a bool, an int may stand for a float."""
    if isinstance(builtin, bool) or isinstance(value, bool):
        return isinstance(value, bool) and isinstance(builtin, bool) and value == builtin
    if isinstance(builtin, tuple):
        return isinstance(value, (list, tuple)) and tuple(value) == builtin
    if isinstance(builtin, float):
        return isinstance(value, (int, float)) and float(value) == builtin
    return type(value) is type(builtin) and value == builtin


def _map(table: dict[str, Any], cls: type, legacy: dict[str, Any], retired: dict[str, Any], section: str,
         path: str | Path | None) -> dict[str, Any]:
    fields = {f.name for f in dataclasses.fields(cls)}
    out: dict[str, Any] = {}
    for name, value in table.items():
        if name in retired and name not in fields:
            builtin = retired[name]
            if builtin is EMBED_DIM:
                builtin = table.get("embed_dim", ModelConfig().embed_dim)
            if not _same(value, builtin):
                raise MrtgnError(f"retired option: only {builtin!r} (now built in) can be read, got {value!r}",
                                 path=path, field=f"{section}.{name}")
            continue
        out[name] = value
    for name, value in legacy.items():
        if name in fields:
            out.setdefault(name, value)
    return out


def stored_model_table(table: dict[str, Any], path: str | Path | None = None) -> dict[str, Any]:
    """A stored run's ``[model]`` table (or checkpoint ``model_config``) as today's ModelConfig
    reads it; ``path`` names the file in an error."""
    table = dict(table)
    if "team_grad_to_encoder" in table:
        through = table.pop("team_grad_to_encoder")
        if through is False:
            table["team_grad_scale"] = 0.0
    return _map(table, ModelConfig, LEGACY_MODEL_FIELDS, RETIRED_MODEL_FIELDS, "model", path)


def stored_train_table(table: dict[str, Any], path: str | Path | None = None) -> dict[str, Any]:
    """A stored run's ``[train]`` table (or checkpoint ``train_config``) as today's TrainConfig
    reads it; ``path`` names the file in an error."""
    return _map(dict(table), TrainConfig, LEGACY_TRAIN_FIELDS, RETIRED_TRAIN_FIELDS, "train", path)
