"""The one typed-TOML reader: scenario files and recipes (:mod:`mrtgn.sim.scenario`), run
configs (:mod:`mrtgn.model.tomlconfig`) and study specs (:mod:`mrtgn.study.spec`).

Every error is one :class:`MrtgnError` line naming the file and the dotted key
(``spec.toml: train.epochs: expected int, got str '3'``). Types follow TOML, not Python: a
bool is never a number; an int is accepted where a float is expected. Torch-free (``sim/``
imports it).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import types
import typing
from pathlib import Path
from typing import Any, Callable, Literal, Mapping, Sequence, TypeVar

from mrtgn.errors import MrtgnError

T = TypeVar("T")

Converter = Callable[[Any, "str | Path | None", str], Any]
"""``(value, path, key) -> converted value``, raising MrtgnError: a reader's own field types
(the recipes' ``Range``, finite floats)."""


def read_toml(path: str | Path, what: str = "file") -> dict[str, Any]:
    """Parse a TOML file; a missing, unreadable or malformed file raises MrtgnError naming it
    (``what`` names the file's role in the "not found" message: "config file", ...)."""
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except (FileNotFoundError, IsADirectoryError):
        raise MrtgnError(f"{what} not found", path=path) from None
    except UnicodeDecodeError:
        raise MrtgnError("cannot read file: not UTF-8 text", path=path) from None
    except OSError as err:
        raise MrtgnError(f"cannot read file: {err}", path=path) from None
    except tomllib.TOMLDecodeError as err:
        raise MrtgnError(f"not valid TOML: {err}", path=path) from None


def join(where: str, key: str) -> str:
    """The dotted key of ``key`` inside table ``where`` ("" = the file's top level)."""
    return f"{where}.{key}" if where else key


def check_keys(table: Mapping[str, Any], known: Sequence[str], path: str | Path | None, where: str = "",
               noun: str = "key") -> None:
    """Raise on the first key of ``table`` not in ``known`` (``where.key: unknown key (known: ...)``)."""
    for key in table:
        if key not in known:
            raise MrtgnError(f"unknown {noun} (known: {', '.join(known)})", path=path, field=join(where, key))


def table(value: Any, path: str | Path | None, key: str) -> dict[str, Any]:
    """``value`` as a TOML table, or an error naming ``key``."""
    if not isinstance(value, Mapping):
        raise MrtgnError(f"expected a table, got {_type_name(type(value))}", path=path, field=key or None)
    return dict(value)


def typed(value: Any, kind: type, path: str | Path | None, key: str, *, choices: Sequence[Any] | None = None,
          minimum: float | None = None, maximum: float | None = None) -> Any:
    """One scalar of type ``kind`` (int, float, bool, str), optionally one of ``choices`` or
    within ``[minimum, maximum]``; an int given for a float comes back as a float."""
    value = check_type(value, kind, path=path, field=key)
    if choices is not None and value not in choices:
        raise MrtgnError(f"unknown value {value!r} (known: {', '.join(map(str, choices))})", path=path, field=key)
    if minimum is not None and value < minimum:
        raise MrtgnError(f"must be >= {minimum}, got {value!r}", path=path, field=key)
    if maximum is not None and value > maximum:
        raise MrtgnError(f"must be <= {maximum}, got {value!r}", path=path, field=key)
    return value


def typed_list(value: Any, kind: type, path: str | Path | None, key: str, *, choices: Sequence[Any] | None = None,
               minimum: float | None = None, nonempty: bool = True, unique: bool = True) -> tuple[Any, ...]:
    """A list of ``kind`` scalars (each checked like :func:`typed`, named ``key[i]``) as a tuple."""
    if not isinstance(value, list):
        raise MrtgnError(f"expected a list of {kind.__name__}, got {_type_name(type(value))}", path=path, field=key)
    items = tuple(typed(v, kind, path, f"{key}[{i}]", minimum=minimum) for i, v in enumerate(value))
    if nonempty and not items:
        raise MrtgnError("must not be empty", path=path, field=key)
    if unique and len(set(items)) != len(items):
        raise MrtgnError("contains duplicates", path=path, field=key)
    if choices is not None:
        for item in items:
            if item not in choices:
                raise MrtgnError(f"unknown value {item!r} (known: {', '.join(map(str, choices))})", path=path,
                                 field=key)
    return items


def check_type(value: Any, annotation: Any, *, path: str | Path | None, field: str,
               converters: Mapping[Any, Converter] | None = None) -> Any:
    """Return ``value`` converted to ``annotation`` (int -> float, list -> tuple) or raise.

    Handles ``Literal``, unions (``X | None``: None itself is never a TOML value), ``tuple`` /
    ``list`` of one item type, ``Any``, the scalars and, first, ``converters``.
    """
    if converters and annotation in converters:
        return converters[annotation](value, path, field)
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if origin is Literal:
        if value not in args:
            raise MrtgnError(f"expected one of {', '.join(map(repr, args))}, got {value!r}", path=path, field=field)
        return value
    if origin in (typing.Union, types.UnionType):
        options = [a for a in args if a is not type(None)]
        if len(options) == 1:  # X | None: X's own message
            return check_type(value, options[0], path=path, field=field, converters=converters)
        for arg in options:
            try:
                return check_type(value, arg, path=path, field=field, converters=converters)
            except MrtgnError:
                pass
        names = " or ".join(_type_name(a) for a in options)
        raise MrtgnError(f"expected {names}, got {_type_name(type(value))} {value!r}", path=path, field=field)
    if origin in (tuple, list):
        if not isinstance(value, (list, tuple)):  # a tuple: a legacy value merged into a stored table
            raise MrtgnError(f"expected a list, got {_type_name(type(value))}", path=path, field=field)
        item_type = args[0] if args else Any
        items = [check_type(v, item_type, path=path, field=f"{field}[{i}]", converters=converters)
                 for i, v in enumerate(value)]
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
        raise MrtgnError(f"expected {_type_name(annotation)}, got {_type_name(type(value))} {value!r}", path=path,
                         field=field)
    return value


def finite_float(value: Any, path: str | Path | None, key: str) -> float:
    """A :data:`Converter` for float fields that must be finite (no ``inf`` / ``nan``)."""
    value = check_type(value, float, path=path, field=key)
    if not math.isfinite(value):
        raise MrtgnError(f"must be a finite number, got {value}", path=path, field=key)
    return value


def dataclass_from_table(cls: type[T], table_: Any, *, path: str | Path | None, section: str,
                         base: T | None = None, converters: Mapping[Any, Converter] | None = None) -> T:
    """Build dataclass ``cls`` from ``base`` (or the defaults) with the keys of ``table_`` set.

    Unknown keys, missing required fields (without ``base``) and wrong types raise naming
    ``section.key``; an MrtgnError the dataclass raises itself (``field=...`` in
    ``__post_init__``) is re-raised naming the file and ``section.field``.
    """
    table_ = table(table_, path, section)
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    check_keys(table_, sorted(fields), path, section)
    values: dict[str, Any] = {}
    for name, f in fields.items():
        where = join(section, name)
        if name not in table_:
            if base is None and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise MrtgnError("missing required field", path=path, field=where)
            continue
        values[name] = check_type(table_[name], hints[name], path=path, field=where, converters=converters)
    try:
        return cls(**values) if base is None else dataclasses.replace(base, **values)
    except MrtgnError as err:
        if err.path is not None and path is not None and err.path != str(path):
            raise
        field = join(section, err.field) if err.field else (section or None)
        raise MrtgnError(err.message, path=path, field=field) from None


def _type_name(t: Any) -> str:
    return getattr(t, "__name__", str(t))
