"""TOML config files for training runs: ``[model]`` -> ModelConfig, ``[train]`` -> TrainConfig.

A config file has at most two tables::

    [model]          # fields of mrtgn.model.config.ModelConfig
    embed_dim = 32
    [train]          # fields of mrtgn.model.train.TrainConfig
    epochs = 50

Every key must name a field of the dataclass and every value must have the field's type (an
integer is accepted for a float field; a bool is never accepted for an int). Anything else raises
:class:`MrtgnError` naming the file and the key (``cfg.toml: train.epochs: expected int, got str``).
``dump_toml`` writes the resolved config back (the run folder's ``config.toml``); the writer only
needs scalars and flat lists, which is all the config dataclasses hold. Reading goes through the
project's one typed-TOML reader, :mod:`mrtgn.tomlio`.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

from mrtgn import tomlio
from mrtgn.errors import MrtgnError
from mrtgn.tomlio import check_type, dataclass_from_table  # noqa: F401 - the run configs' typed reader

SECTIONS = ("model", "train")


def read_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file; missing file or bad syntax -> MrtgnError naming the file."""
    return tomlio.read_toml(path, what="config file")


def config_sections(data: dict[str, Any], path: str | Path) -> dict[str, dict[str, Any]]:
    """Split a parsed file into its ``model`` and ``train`` tables (each possibly empty)."""
    for key, value in data.items():
        if key not in SECTIONS:
            raise MrtgnError(f"unknown key (allowed tables: {', '.join(SECTIONS)})", path=path, field=key)
        if not isinstance(value, dict):
            raise MrtgnError("expected a table", path=path, field=key)
    return {name: dict(data.get(name, {})) for name in SECTIONS}


def dataclass_to_table(obj: Any) -> dict[str, Any]:
    """The init fields of a config dataclass as a TOML-ready dict."""
    return {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj) if f.init}


def dump_toml(sections: dict[str, dict[str, Any]]) -> str:
    """Write tables of scalars / flat lists as TOML (enough for the config dataclasses)."""
    lines: list[str] = []
    for name, table in sections.items():
        if lines:
            lines.append("")
        lines.append(f"[{name}]")
        for key, value in table.items():
            lines.append(f"{key} = {_toml_value(value, f'{name}.{key}')}")
    return "\n".join(lines) + "\n"


def _toml_value(value: Any, field: str) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        escaped = value.replace("\\", "\\\\").replace('"', '\\"')
        return f'"{escaped}"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v, field) for v in value) + "]"
    raise TypeError(f"{field}: cannot write {type(value).__name__} to TOML")
