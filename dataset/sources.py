"""Raw source formats that ``build-graphs`` reads, as a registry: name -> :class:`SourceFormat`.

A format finds its scenarios in a folder (:attr:`SourceFormat.discover`) and reads one of them
into a :class:`~mrtgn.dataset.raw.DenseScenario` (:attr:`SourceFormat.read`); a format with
per-sample truth can also read what a sensor observes of it (:attr:`SourceFormat.read_observed`,
``build-graphs --observation``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from mrtgn.dataset.htid import discover_htid, node_feature_path, read_htid_csv
from mrtgn.dataset.raw import DenseScenario, read_mrtgn_parquet
from mrtgn.errors import MrtgnError


@dataclass(frozen=True)
class Source:
    """One scenario's raw input: ``path`` (named ``<scenario_id>.<ext>``) plus companion files."""

    scenario_id: str
    path: Path
    files: tuple[Path, ...]
    """Every file whose bytes the graph depends on (hashed to skip unchanged sources)."""


@dataclass(frozen=True)
class SourceFormat:
    discover: Callable[[Path], list[Source]]
    read: Callable[[Source], DenseScenario]
    read_observed: Callable[[Source, Any, int], DenseScenario] | None = None
    """``(source, observation spec, scenario seed)`` -> the observed scenario; None: the format
    cannot be observed (its tables are not the simulator's truth)."""


def _discover_mrtgn(raw_dir: Path) -> list[Source]:
    files = sorted(p for p in raw_dir.glob("*.parquet") if not p.name.endswith(".events.parquet"))
    return [Source(p.stem, p, (p,)) for p in files]


def _read_mrtgn(source: Source) -> DenseScenario:
    return _read_mrtgn_observed(source, None, 0)


def _read_mrtgn_observed(source: Source, observation: Any, scenario_seed: int) -> DenseScenario:
    dense = read_mrtgn_parquet(source.path, observation, scenario_seed)
    if dense.scenario_id != source.scenario_id:
        raise MrtgnError(
            f"scenario_id {dense.scenario_id!r} differs from the file name {source.scenario_id!r}",
            path=source.path, field="scenario_id",
        )
    return dense


def _discover_htid(raw_dir: Path) -> list[Source]:
    out = []
    for p in discover_htid(raw_dir):
        companion = node_feature_path(p)
        out.append(Source(p.stem, p, (p, companion) if companion.exists() else (p,)))
    return out


def _read_htid(source: Source) -> DenseScenario:
    return read_htid_csv(source.path)


SOURCE_FORMATS: dict[str, SourceFormat] = {
    "mrtgn": SourceFormat(_discover_mrtgn, _read_mrtgn, _read_mrtgn_observed),
    "htid": SourceFormat(_discover_htid, _read_htid),
}


def source_format(name: str) -> SourceFormat:
    try:
        return SOURCE_FORMATS[name]
    except KeyError:
        raise MrtgnError(f"unknown source format {name!r} (known: {', '.join(SOURCE_FORMATS)})", field="format") from None
