"""A built graph folder: scenarios listed in ``manifest.json``, ``splits.json``, ``normalization.json``."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

from mrtgn.dataset.graphs import ScenarioGraph, load_scenario
from mrtgn.dataset.normalization import Normalization, read_normalization
from mrtgn.dataset.splits import Splits, read_splits
from mrtgn.errors import MrtgnError

MANIFEST = "manifest.json"
SPLITS = "splits.json"
NORMALIZATION = "normalization.json"


@dataclass
class GraphDataset:
    """List-like collection of :class:`ScenarioGraph` (sorted by scenario id) with splits and stats."""

    scenarios: list[ScenarioGraph]
    splits: Splits
    normalization: Normalization
    root: Path

    def __len__(self) -> int:
        return len(self.scenarios)

    def __getitem__(self, index: int) -> ScenarioGraph:
        return self.scenarios[index]

    def __iter__(self) -> Iterator[ScenarioGraph]:
        return iter(self.scenarios)

    def by_id(self, scenario_id: str) -> ScenarioGraph:
        for sc in self.scenarios:
            if sc.scenario_id == scenario_id:
                return sc
        raise KeyError(scenario_id)

    def split(self, name: str) -> list[ScenarioGraph]:
        """Scenarios of split ``name`` (train / val / test), in sorted id order."""
        wanted = set(self.splits[name])
        return [sc for sc in self.scenarios if sc.scenario_id in wanted]


def read_manifest(root: Path) -> dict:
    path = root / MANIFEST
    if not path.exists():
        return {"scenarios": []}
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as err:
        raise MrtgnError(f"not a readable manifest ({err})", path=path) from None


def built_entries(root: str | Path) -> list[dict]:
    """The manifest entries of a graph folder's successfully built scenarios, by scenario id."""
    root = Path(root)
    if not (root / MANIFEST).exists():
        raise MrtgnError("not a graph folder (no manifest.json): run build-graphs first", path=root)
    manifest = read_manifest(root)
    return sorted((e for e in manifest["scenarios"] if e["status"] == "ok"), key=lambda e: e["scenario_id"])


def load_graphs(root: str | Path) -> GraphDataset:
    """Load every successfully built scenario of a graph folder written by ``build-graphs``."""
    root = Path(root)
    entries = built_entries(root)
    for name in (SPLITS, NORMALIZATION):
        if not (root / name).exists():
            raise MrtgnError(f"missing {name}: the last build-graphs run did not finish", path=root / name)
    scenarios = [load_scenario(root / e["file"]) for e in entries]
    return GraphDataset(scenarios, read_splits(root / SPLITS), read_normalization(root / NORMALIZATION), root)
