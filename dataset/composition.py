"""What a set of scenarios holds: teams per mission, agents and agent-samples.

The mission split (:mod:`mrtgn.dataset.splits`) stratifies on each scenario's teams per mission,
and a study's REPORT.md says how many scenarios, teams of each mission and agent-samples each of
its evaluation sets holds; both count them here, from the graph files' label arrays.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from mrtgn.dataset.folder import built_entries
from mrtgn.dataset.graphs import load_scenario
from mrtgn.labels import INTENT_INDEX, MISSION_INTENTS


def mission_team_counts(team: np.ndarray, intent: np.ndarray) -> tuple[int, ...]:
    """Number of distinct teams of each mission (:data:`mrtgn.labels.MISSION_INTENTS` order) in
    one scenario's (T, N) label arrays (-1 where inactive or unknown); NM aircraft are no team."""
    known = (team >= 0) & (intent >= 0)
    pairs = np.unique(np.stack([team[known], intent[known]], axis=1), axis=0) if known.any() else np.empty((0, 2))
    return tuple(int((pairs[:, 1] == INTENT_INDEX[m]).sum()) for m in MISSION_INTENTS)


@dataclass(frozen=True)
class Composition:
    """Scenarios, teams of each mission (``MISSION_INTENTS`` order), aircraft and agent-samples
    (active samples of aircraft with a known intent: what full-history IP scores)."""

    scenarios: int
    mission_teams: tuple[int, ...]
    agents: int
    agent_samples: int


def scenario_mission_teams(graph_dir: str | Path, scenario_ids: Sequence[str] | None = None) -> dict[str, tuple[int, ...]]:
    """Scenario id -> its teams per mission, for the built scenarios of a graph folder (all of
    them, or ``scenario_ids``)."""
    return {sid: mission_team_counts(g.team, g.intent) for sid, g in _graphs(graph_dir, scenario_ids)}


def composition(graph_dir: str | Path, scenario_ids: Sequence[str] | None = None) -> Composition:
    """What the built scenarios of a graph folder (all, or ``scenario_ids``) hold."""
    teams = np.zeros(len(MISSION_INTENTS), dtype=np.int64)
    n = agents = samples = 0
    for _sid, g in _graphs(graph_dir, scenario_ids):
        n += 1
        teams += mission_team_counts(g.team, g.intent)
        scored = g.active & (g.intent >= 0)
        agents += int(scored.any(axis=0).sum())
        samples += int(scored.sum())
    return Composition(n, tuple(int(t) for t in teams), agents, samples)


def _graphs(graph_dir: str | Path, scenario_ids: Sequence[str] | None):
    root = Path(graph_dir)
    wanted = None if scenario_ids is None else set(scenario_ids)
    for entry in built_entries(root):
        if wanted is None or entry["scenario_id"] in wanted:
            yield entry["scenario_id"], load_scenario(root / entry["file"])
