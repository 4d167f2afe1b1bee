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
needs scalars and flat lists, which is all the config dataclasses hold.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import types
import typing
from pathlib import Path
from typing import Any, Literal, TypeVar

from mrtgn.errors import MrtgnError

T = TypeVar("T")

SECTIONS = ("model", "train")


def read_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file; missing file or bad syntax -> MrtgnError naming the file."""
    path = Path(path)
    if not path.is_file():
        raise MrtgnError("config file not found", path=path)
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise MrtgnError(f"not a valid TOML file ({err})", path=path) from None


def config_sections(data: dict[str, Any], path: str | Path) -> dict[str, dict[str, Any]]:
    """Split a parsed file into its ``model`` and ``train`` tables (each possibly empty)."""
    for key, value in data.items():
        if key not in SECTIONS:
            raise MrtgnError(f"unknown key (allowed tables: {', '.join(SECTIONS)})", path=path, field=key)
        if not isinstance(value, dict):
            raise MrtgnError("expected a table", path=path, field=key)
    return {name: dict(data.get(name, {})) for name in SECTIONS}


def dataclass_from_table(cls: type[T], table: dict[str, Any], *, path: str | Path | None,
                         section: str, base: T | None = None) -> T:
    """Build ``cls`` from ``base`` (or the defaults) with the keys of ``table`` replaced.

    Validation errors raised by the dataclass itself (``MrtgnError(field=...)`` in
    ``__post_init__``) are re-raised naming the file and ``section.field``.
    """
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls) if f.init}
    values: dict[str, Any] = {}
    for key, value in table.items():
        where = f"{section}.{key}"
        if key not in names:
            raise MrtgnError(f"unknown key (known: {', '.join(sorted(names))})", path=path, field=where)
        values[key] = check_type(value, hints[key], path=path, field=where)
    try:
        if base is None:
            return cls(**values)
        return dataclasses.replace(base, **values)
    except MrtgnError as err:
        field = f"{section}.{err.field}" if err.field else section
        raise MrtgnError(err.message, path=path, field=field) from None


def check_type(value: Any, annotation: Any, *, path: str | Path | None, field: str) -> Any:
    """Return ``value`` converted to ``annotation`` (int -> float, list -> tuple) or raise."""
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if origin is Literal:
        if value not in args:
            raise MrtgnError(f"expected one of {', '.join(map(repr, args))}, got {value!r}", path=path, field=field)
        return value
    if origin in (typing.Union, types.UnionType):
        for arg in args:
            if arg is type(None):
                continue
            try:
                return check_type(value, arg, path=path, field=field)
            except MrtgnError:
                pass
        names = " or ".join(_type_name(a) for a in args if a is not type(None))
        raise MrtgnError(f"expected {names}, got {_type_name(type(value))}", path=path, field=field)
    if origin in (tuple, list):
        if not isinstance(value, (list, tuple)):  # a tuple: a legacy value merged into a stored table
            raise MrtgnError(f"expected a list, got {_type_name(type(value))}", path=path, field=field)
        item_type = args[0] if args else Any
        items = [check_type(v, item_type, path=path, field=f"{field}[{i}]") for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if annotation is Any:
        return value
    if annotation is bool:
        ok = isinstance(value, bool)
    elif annotation is int:
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif annotation is float:
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        value = float(value) if ok else value
    elif annotation is str:
        ok = isinstance(value, str)
    else:
        ok = isinstance(value, annotation)
    if not ok:
        raise MrtgnError(f"expected {_type_name(annotation)}, got {_type_name(type(value))}", path=path, field=field)
    return value


def _type_name(t: Any) -> str:
    return getattr(t, "__name__", str(t))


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
