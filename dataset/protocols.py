"""Observation protocols: which (sample, agent) entries a model may see.

Applied as masks at load time (:func:`observation_mask`) so that every model is scored under the
same protocol. An entry is observed when the agent is active *and* visible under the protocol.

- ``full``: every active agent from its first sample.
- ``from-phase-2``: a mission aircraft becomes visible at its own team's phase-2 start (the
  first sample at which any member of the team has phase >= 2) and stays visible from then on;
  an NM aircraft becomes visible at the earliest phase-2 start of the scenario. A team that never
  reaches phase 2 is never visible, nor are the NM aircraft of a scenario in which no team does.
  Models start from empty memory at that point because nothing earlier is observed. The first
  observed sample's turn rate and acceleration still difference against the aircraft's previous
  (unobserved) sample, like a sensor reporting instantaneous rates; nothing later is used.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from mrtgn.dataset.graphs import ScenarioGraph
from mrtgn.errors import MrtgnError
from mrtgn.labels import INTENT_INDEX


def _full(scenario: ScenarioGraph) -> np.ndarray:
    return scenario.active.copy()


def _from_phase_2(scenario: ScenarioGraph) -> np.ndarray:
    if not scenario.has_phases:
        raise MrtgnError(
            "observation protocol 'from-phase-2' needs phase labels, and this source has none "
            f"({scenario.source_format} data); use 'full'",
            path=scenario.path or scenario.scenario_id, field="phase",
        )
    active, team, phase = scenario.active, scenario.team, scenario.phase
    t_count = scenario.num_samples
    nm = active & (scenario.intent == INTENT_INDEX["NM"])
    start = np.full(scenario.num_agents, t_count, dtype=np.int64)  # first visible sample per agent
    mission_teams = np.unique(team[active & ~nm])
    team_starts = []
    for tid in mission_teams:
        reached = np.any((team == tid) & (phase >= 2) & active, axis=1)  # (T,)
        t0 = int(np.argmax(reached)) if reached.any() else t_count
        team_starts.append(t0)
        members = np.any((team == tid) & active & ~nm, axis=0)
        start[members] = np.minimum(start[members], t0)
    nm_agents = np.any(nm, axis=0)
    start[nm_agents] = min(team_starts, default=t_count)
    visible = np.arange(t_count)[:, None] >= start[None, :]
    return active & visible


PROTOCOLS: dict[str, Callable[[ScenarioGraph], np.ndarray]] = {
    "full": _full,
    "from-phase-2": _from_phase_2,
}


def observation_mask(scenario: ScenarioGraph, protocol: str = "full") -> np.ndarray:
    """``(T, N)`` bool: agent observed at t under ``protocol`` (a key of :data:`PROTOCOLS`)."""
    try:
        fn = PROTOCOLS[protocol]
    except KeyError:
        raise MrtgnError(f"unknown observation protocol {protocol!r} (known: {', '.join(PROTOCOLS)})",
                         field="observe") from None
    return fn(scenario)
