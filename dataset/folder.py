"""A built graph folder: scenarios listed in ``manifest.json``, and ``splits.json``.

The statistics that normalise a model's inputs belong to the run, which fits them on the training
split (:mod:`mrtgn.dataset.pipeline`); a ``normalization.json`` left by older builds is not read.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

from mrtgn.dataset.graphs import ScenarioGraph, load_scenario
from mrtgn.dataset.splits import Splits, read_splits
from mrtgn.errors import MrtgnError

MANIFEST = "manifest.json"
SPLITS = "splits.json"
LEGACY_NORMALIZATION = "normalization.json"
"""Statistics older builds wrote; runs fit their own (rebuilding a folder removes it)."""


@dataclass
class GraphDataset:
    """List-like collection of :class:`ScenarioGraph` (sorted by scenario id) with splits."""

    scenarios: list[ScenarioGraph]
    splits: Splits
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
    if not (root / SPLITS).exists():
        raise MrtgnError(f"missing {SPLITS}: the last build-graphs run did not finish", path=root / SPLITS)
    scenarios = [load_scenario(root / e["file"]) for e in entries]
    return GraphDataset(scenarios, read_splits(root / SPLITS), root)


PERFECT = "perfect"
"""What a graph folder built from the simulator's exact states is observed as."""


def observation_name(root: Path) -> str:
    """The observation a graph folder was built under (its manifest's ``observation.name``,
    ``build-graphs --observation``), or :data:`PERFECT`."""
    observation = read_manifest(Path(root)).get("observation")
    return PERFECT if observation is None else str(observation["name"])
