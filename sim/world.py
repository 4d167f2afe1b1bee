"""The world loop of one scenario: targets, aircraft, missions, recorder.

Time runs on control ticks ``k = 0, 1, ...`` (``dt = 1 / control_hz``, 10 Hz by default); each
tick, in this order:

1. aircraft whose spawn time falls on this tick appear (trimmed at their initial state), those
   whose exit time does leave (events ``spawn`` / ``exit``);
2. each team's mission advances its phase machine on the current states (events ``phase``,
   ``detect``, ``engage``);
3. on recording ticks (every ``control_hz / record_hz`` ticks) one row per active aircraft;
4. every active aircraft gets its goal -> guidance -> autopilot -> ``physics_hz / control_hz``
   JSBSim steps (``Aircraft.fly``).

So the sample at time ``t`` holds the state at ``t`` and the phase the team is in at ``t``.
Time stamps are computed from the tick index (``k / control_hz``), never accumulated.

A divergence (:class:`~mrtgn.sim.aircraft.FlightDiverged`) aborts the attempt; the scenario is
retried up to ``max_retries`` times with a new sub-seed, which jitters every initial state a
little (positions +-50 m, headings +-1 deg, speeds +-2 m/s, inside the envelope) and redraws the
NM waypoints. Attempt 0 flies the scenario exactly as written.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import pyarrow as pa

from mrtgn.sim.aircraft import Aircraft, AircraftState, FlightDiverged, InitialState
from mrtgn.sim.airframes import airframe_spec
from mrtgn.sim.frames import GeoOrigin
from mrtgn.sim.guidance import guide
from mrtgn.sim.missions import MISSIONS, Mission, TargetTrack
from mrtgn.sim.recorder import Recorder, package_versions
from mrtgn.sim.scenario import AircraftSpec, Scenario, TeamSpec

GUARD_MARGIN_M = 60.0
"""Guidance holds aircraft this far above the divergence floor (terrain + min_agl_m)."""


@dataclass(frozen=True)
class RunOutcome:
    """Result of :func:`run_scenario`: ok with tables, or failed with the last reason."""

    status: str  # "ok" | "failed"
    reason: str
    attempts: int
    num_agents: int
    trajectory: pa.Table | None = None
    events: pa.Table | None = None


def attempt_rng(scenario: Scenario, attempt: int, *ids: int) -> np.random.Generator:
    """Generator of one attempt for one team (or aircraft): a pure function of (scenario seed,
    attempt, ids), so a team's randomness does not depend on which other teams exist."""
    return np.random.default_rng(np.random.SeedSequence([scenario.seed, attempt, *ids]))


def run_scenario(scenario: Scenario, *, spec_hash: str = "") -> RunOutcome:
    """Fly ``scenario``, retrying diverged flights; never raises for a divergence."""
    reason = ""
    n_agents = len(scenario.aircraft)
    for attempt in range(scenario.max_retries + 1):
        try:
            recorder = fly(scenario, attempt)
        except FlightDiverged as err:
            reason = f"attempt {attempt}: {err.reason}"
            continue
        summary = {
            "rows": recorder.num_rows,
            "agents": n_agents,
            "samples": scenario.num_samples,
            "events": len(recorder.events),
            "attempts": attempt + 1,
        }
        metadata = {
            "scenario": scenario.to_dict(),
            "seed": scenario.seed,
            "attempt": attempt,
            "rates": dataclasses.asdict(scenario.rates),
            "versions": package_versions(),
            "spec_hash": spec_hash,
            "summary": summary,
        }
        return RunOutcome("ok", "", attempt + 1, n_agents, recorder.trajectory_table(metadata), recorder.events_table())
    return RunOutcome("failed", reason, scenario.max_retries + 1, n_agents)


class World:
    """One attempt at one scenario (see the module docstring for the tick order)."""

    def __init__(self, scenario: Scenario, attempt: int = 0):
        self.scenario = scenario
        self.jitter = attempt > 0
        rates = scenario.rates
        self.dt_s = 1.0 / rates.control_hz
        self.record_every = int(round(rates.control_hz / rates.record_hz))
        self.n_ticks = int(round(scenario.duration_s * rates.control_hz))
        self.origin = GeoOrigin(scenario.origin.lat_deg, scenario.origin.lon_deg, scenario.origin.alt_m)
        self.floor_m = scenario.terrain_elevation_m + scenario.min_agl_m + GUARD_MARGIN_M
        self.targets = {t.id: TargetTrack(t) for t in scenario.targets}
        self.recorder = Recorder(scenario.id)
        self.missions: dict[int, Mission] = {}
        self.team_of: dict[int, TeamSpec] = {}
        self.spec_of: dict[int, AircraftSpec] = {}
        self.mission_of: dict[int, Mission] = {}
        self.spawn_tick: dict[int, int] = {}
        self.exit_tick: dict[int, int] = {}
        for team in scenario.teams:
            target = self.targets.get(team.target) if team.target is not None else None
            mission = MISSIONS[team.mission](team, target, attempt_rng(scenario, attempt, team.id))
            self.missions[team.id] = mission
            for ac in team.aircraft:
                self.team_of[ac.id] = team
                self.spec_of[ac.id] = (
                    self._jittered(ac, attempt_rng(scenario, attempt, team.id, ac.id)) if self.jitter else ac
                )
                self.mission_of[ac.id] = mission
                self.spawn_tick[ac.id] = int(round(ac.spawn_s * rates.control_hz))
                self.exit_tick[ac.id] = (
                    self.n_ticks if ac.exit_s is None else int(round(ac.exit_s * rates.control_hz))
                )
        self.active: dict[int, Aircraft] = {}

    def _jittered(self, ac: AircraftSpec, rng: np.random.Generator) -> AircraftSpec:
        spec = airframe_spec(ac.airframe)
        speed = min(max(ac.speed_mps + rng.uniform(-2.0, 2.0), spec.min_speed_mps), spec.max_speed_mps)
        return dataclasses.replace(
            ac,
            x_m=ac.x_m + float(rng.uniform(-50.0, 50.0)),
            y_m=ac.y_m + float(rng.uniform(-50.0, 50.0)),
            heading_deg=ac.heading_deg + float(rng.uniform(-1.0, 1.0)),
            speed_mps=float(speed),
        )

    def _spawn(self, agent_id: int) -> Aircraft:
        ac = self.spec_of[agent_id]
        s = self.scenario
        return Aircraft(
            ac.airframe,
            InitialState(ac.x_m, ac.y_m, ac.alt_m, math.radians(ac.heading_deg), ac.speed_mps),
            self.origin,
            physics_hz=s.rates.physics_hz,
            terrain_elevation_m=s.terrain_elevation_m,
            min_agl_m=s.min_agl_m,
            control_hz=s.rates.control_hz,
        )

    def run(self) -> Recorder:
        rec = self.recorder
        order = sorted(self.spec_of)
        missions = list(self.missions.values())
        floor_m = self.floor_m
        dt_s = self.dt_s
        for k in range(self.n_ticks):
            time_s = k / self.scenario.rates.control_hz
            for agent_id in order:
                if self.spawn_tick[agent_id] == k:
                    self.active[agent_id] = self._spawn(agent_id)
                    rec.event(time_s, agent_id, "spawn")
                elif self.exit_tick[agent_id] == k and agent_id in self.active:
                    del self.active[agent_id]
                    rec.event(time_s, agent_id, "exit")
            states: dict[int, AircraftState] = {i: a.state() for i, a in self.active.items()}
            for mission in missions:
                for ev in mission.update(time_s, states):
                    rec.event(ev.time_s, ev.agent_id, ev.kind, ev.target, ev.detail)
            if k % self.record_every == 0:
                for agent_id in sorted(states):
                    team = self.team_of[agent_id]
                    rec.sample(time_s, agent_id, states[agent_id], team.id, team.mission,
                               self.spec_of[agent_id].role, self.mission_of[agent_id].phase,
                               self.spec_of[agent_id].airframe)
            for agent_id, aircraft in self.active.items():
                goal = self.mission_of[agent_id].goal(agent_id, time_s, states)
                aircraft.fly(guide(goal, states[agent_id], states, min_alt_m=floor_m), dt_s)
        return rec


def fly(scenario: Scenario, attempt: int = 0) -> Recorder:
    """One attempt; raises FlightDiverged."""
    return World(scenario, attempt).run()
