"""Scenario-level train/val/test splits (``splits.json``), fixed by a seed.

Two methods (:data:`SPLIT_METHODS`, ``SplitConfig.by``):

- ``random`` (the default): the sorted ids shuffled by the seed, cut 70/15/15.
- ``mission``: greedy iterative stratification (Sechidis, Tsoumakas and Vlahavas, "On the
  stratification of multi-label data", ECML PKDD 2011) on each scenario's number of teams of each
  mission (SSS, EPS, ASS, Recon). A scenario holds one to four missions, so this is a multi-label
  problem; stratifying it gives every split about the same share of each mission's teams, so the
  validation split (where thresholds and checkpoints are chosen) looks like the test split.
  The algorithm, with team counts as label weights: each split j wants ``fraction_j x`` the
  teams of every mission and ``fraction_j x n`` scenarios. Repeatedly take the mission held by
  the fewest unassigned scenarios; give each of those scenarios (in seeded random order) to the
  split that still wants the most teams of that mission, ties to the split that still wants the
  most scenarios, then to a seeded random one; subtract the scenario's teams of every mission
  and one scenario from that split's wants. Scenarios without a mission team go last, each to
  the split that wants the most scenarios.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Mapping, Sequence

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
    by: str = "random"
    """The method, a key of :data:`SPLIT_METHODS`: ``random`` (seeded shuffle) or ``mission``
    (stratified on the teams of each mission)."""

    def __post_init__(self) -> None:
        if self.by not in SPLIT_METHODS:  # checked before anything is built
            raise MrtgnError(f"unknown split method {self.by!r} (known: {', '.join(SPLIT_METHODS)})",
                             field="split_by")


@dataclass(frozen=True)
class Splits:
    seed: int
    train: tuple[str, ...]
    val: tuple[str, ...]
    test: tuple[str, ...]
    by: str = "random"

    def __getitem__(self, name: str) -> tuple[str, ...]:
        if name not in SPLIT_NAMES:
            raise KeyError(f"unknown split {name!r} (known: {', '.join(SPLIT_NAMES)})")
        return getattr(self, name)

    def to_json(self) -> dict:
        """``{"seed", "train", "val", "test"}``, plus ``"by"`` for a method other than
        ``random`` (so a default split's file is what it always was)."""
        out = {"seed": self.seed, "train": list(self.train), "val": list(self.val), "test": list(self.test)}
        if self.by != "random":
            out["by"] = self.by
        return out


def make_splits(scenario_ids: list[str], config: SplitConfig | None = None,
                mission_teams: Mapping[str, Sequence[int]] | None = None) -> Splits:
    """The splits of ``scenario_ids`` by ``config.by`` (:data:`SPLIT_METHODS`); independent of
    the order the ids are given in, each split listed sorted (``config`` None: the default
    :class:`SplitConfig`). ``mission_teams``: scenario id ->
    its number of teams of each mission (``mrtgn.labels.MISSION_INTENTS`` order), which the
    ``mission`` method needs (:func:`mrtgn.dataset.composition.mission_team_counts`)."""
    config = SplitConfig() if config is None else config
    return SPLIT_METHODS[config.by](sorted(scenario_ids), config, mission_teams)


def random_splits(ids: list[str], config: SplitConfig, _mission_teams: object = None) -> Splits:
    """Shuffle the sorted ids with ``default_rng(seed)``; train = round(0.70 n), val = round(0.15 n).
    With at least 3 scenarios, val and test get at least one each."""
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


def mission_splits(ids: list[str], config: SplitConfig,
                   mission_teams: Mapping[str, Sequence[int]] | None = None) -> Splits:
    """Greedy iterative stratification on the per-scenario team counts of each mission (the
    module docstring); deterministic for a seed, every scenario in exactly one split."""
    if mission_teams is None:
        raise MrtgnError("the mission split needs each scenario's teams per mission", field="split_by")
    missing = [sid for sid in ids if sid not in mission_teams]
    if missing:
        raise MrtgnError(f"no mission team counts for scenario {missing[0]!r}", field="split_by")
    fractions = np.array([config.train_fraction, config.val_fraction,
                          1.0 - config.train_fraction - config.val_fraction])
    counts = np.array([list(mission_teams[sid]) for sid in ids], dtype=np.float64).reshape(len(ids), -1)
    assignment = stratify(counts, fractions, np.random.default_rng(config.seed))
    groups = [tuple(sorted(ids[i] for i in np.flatnonzero(assignment == j))) for j in range(3)]
    return Splits(seed=config.seed, train=groups[0], val=groups[1], test=groups[2], by="mission")


def stratify(counts: np.ndarray, fractions: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Iterative stratification: ``counts`` (n, labels) non-negative label weights per example,
    ``fractions`` (k,) the splits' shares (summing to 1); returns (n,) the split of each example."""
    n, k = counts.shape[0], len(fractions)
    want_labels = fractions[:, None] * counts.sum(axis=0)[None, :]  # (k, labels)
    want_examples = fractions * n  # (k,)
    out = np.full(n, -1, dtype=np.int64)
    left = np.ones(n, dtype=bool)

    def place(i: int, label: int | None) -> None:
        score = [want_examples] if label is None else [want_labels[:, label], want_examples]
        best = np.arange(k)
        for s in score:  # lexicographic: most wanted label weight, then most wanted examples
            best = best[s[best] == s[best].max()]
        j = int(best[0] if len(best) == 1 else rng.choice(best))
        out[i] = j
        want_labels[j] -= counts[i]
        want_examples[j] -= 1
        left[i] = False

    while True:
        holders = (counts[left] > 0).sum(axis=0)  # unassigned examples holding each label
        present = np.flatnonzero(holders)
        if not len(present):
            break
        label = int(present[np.argmin(holders[present])])  # the rarest label first (ties: lowest index)
        for i in rng.permutation(np.flatnonzero(left & (counts[:, label] > 0))):
            place(int(i), label)
    for i in rng.permutation(np.flatnonzero(left)):
        place(int(i), None)
    return out


SPLIT_METHODS: dict[str, Callable[..., Splits]] = {"random": random_splits, "mission": mission_splits}
"""Split method name -> function(sorted ids, config, mission team counts or None)."""


def write_splits(path: str | Path, splits: Splits) -> None:
    atomic_write_json(path, splits.to_json())


def read_splits(path: str | Path) -> Splits:
    path = Path(path)
    try:
        obj = json.loads(path.read_text())
        return Splits(seed=int(obj["seed"]), **{k: tuple(obj[k]) for k in SPLIT_NAMES}, by=str(obj.get("by", "random")))
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise MrtgnError(f"not a readable splits file ({err})", path=path) from None
