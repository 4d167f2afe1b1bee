"""Scenario-level train/val/test splits (``splits.json``), fixed by a seed."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mrtgn.errors import MrtgnError
from mrtgn.io import atomic_write_json

SPLIT_NAMES: tuple[str, ...] = ("train", "val", "test")


@dataclass(frozen=True)
class SplitConfig:
    seed: int = 0
    train_fraction: float = 0.70
    val_fraction: float = 0.15
    """The test split takes the rest (0.15 by default)."""


@dataclass(frozen=True)
class Splits:
    seed: int
    train: tuple[str, ...]
    val: tuple[str, ...]
    test: tuple[str, ...]

    def __getitem__(self, name: str) -> tuple[str, ...]:
        if name not in SPLIT_NAMES:
            raise KeyError(f"unknown split {name!r} (known: {', '.join(SPLIT_NAMES)})")
        return getattr(self, name)

    def to_json(self) -> dict:
        return {"seed": self.seed, "train": list(self.train), "val": list(self.val), "test": list(self.test)}


def make_splits(scenario_ids: list[str], config: SplitConfig = SplitConfig()) -> Splits:
    """Shuffle the sorted ids with ``default_rng(seed)``; train = round(0.70 n), val = round(0.15 n).

    Independent of the order the ids are given in; each split is listed sorted.
    With at least 3 scenarios, val and test get at least one each.
    """
    ids = sorted(scenario_ids)
    n = len(ids)
    order = np.random.default_rng(config.seed).permutation(n)
    n_train = int(round(config.train_fraction * n))
    n_val = int(round(config.val_fraction * n))
    if n >= 3:
        n_val = max(n_val, 1)
        n_train = min(n_train, n - n_val - 1)
    shuffled = [ids[i] for i in order]
    return Splits(
        seed=config.seed,
        train=tuple(sorted(shuffled[:n_train])),
        val=tuple(sorted(shuffled[n_train:n_train + n_val])),
        test=tuple(sorted(shuffled[n_train + n_val:])),
    )


def write_splits(path: str | Path, splits: Splits) -> None:
    atomic_write_json(path, splits.to_json())


def read_splits(path: str | Path) -> Splits:
    path = Path(path)
    try:
        obj = json.loads(path.read_text())
        return Splits(seed=int(obj["seed"]), **{k: tuple(obj[k]) for k in SPLIT_NAMES})
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise MrtgnError(f"not a readable splits file ({err})", path=path) from None
