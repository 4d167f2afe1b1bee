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
        self.n_ticks = scenario.num_ticks
        self.origin = GeoOrigin(scenario.origin.lat_deg, scenario.origin.lon_deg, scenario.origin.alt_m)
        self.floor_m = scenario.terrain_elevation_m + scenario.min_agl_m + GUARD_MARGIN_M
        self.targets = {t.id: TargetTrack(t) for t in scenario.targets}
        self.recorder = Recorder(scenario.id)
        self.missions: dict[int, Mission] = {}
        self.team_of: dict[int, TeamSpec] = {}
        self.spec_of: dict[int, AircraftSpec] = {}
        self.mission_of: dict[int, Mission] = {}
        ticks = scenario.active_ticks()
        self.spawn_tick: dict[int, int] = {i: start for i, (start, _) in ticks.items()}
        self.exit_tick: dict[int, int] = {i: stop for i, (_, stop) in ticks.items()}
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
        n_ticks = self.n_ticks
        control_hz = self.scenario.rates.control_hz
        record_every = self.record_every
        floor_m = self.floor_m
        dt_s = self.dt_s
        active = self.active
        # spawns and exits by tick, each tick's in agent-id order (the order of their events)
        changes: dict[int, list[tuple[int, bool]]] = {}
        for agent_id in sorted(self.spec_of):
            spawn, exit_ = self.spawn_tick[agent_id], self.exit_tick[agent_id]
            changes.setdefault(spawn, []).append((agent_id, True))
            if exit_ != spawn:
                changes.setdefault(exit_, []).append((agent_id, False))
        # each mission's members in the order they sit in ``active`` (spawn tick, then id), so a
        # mission sees its members in the order it would filter them out of all states
        members_of = [
            (mission, sorted((a.id for a in mission.team.aircraft), key=lambda i: (self.spawn_tick[i], i)))
            for mission in self.missions.values()
        ]
        # what each recorded row repeats: team id, intent, role, airframe
        labels = {i: (self.team_of[i].id, self.team_of[i].mission, self.spec_of[i].role, self.spec_of[i].airframe)
                  for i in self.spec_of}
        goal_of = {i: self.mission_of[i].goal for i in self.spec_of}
        mission_of = self.mission_of
        sample = rec.sample_labelled
        for k in range(n_ticks):
            time_s = k / control_hz
            for agent_id, spawn in changes.get(k, ()):
                if spawn:
                    active[agent_id] = self._spawn(agent_id)
                    rec.event(time_s, agent_id, "spawn")
                elif agent_id in active:
                    del active[agent_id]
                    rec.event(time_s, agent_id, "exit")
            states: dict[int, AircraftState] = {i: a.state() for i, a in active.items()}
            for mission, member_ids in members_of:
                members = {i: states[i] for i in member_ids if i in states}
                for ev in mission.update(time_s, members):
                    rec.event(ev.time_s, ev.agent_id, ev.kind, ev.target, ev.detail)
            if k % record_every == 0:
                for agent_id in sorted(states):
                    sample(time_s, agent_id, states[agent_id], labels[agent_id], mission_of[agent_id].phase)
            for agent_id, aircraft in active.items():
                own = states[agent_id]
                aircraft.fly(guide(goal_of[agent_id](agent_id, time_s, states), own, states, min_alt_m=floor_m), dt_s)
        return rec

def fly(scenario: Scenario, attempt: int = 0) -> Recorder:
    """One attempt; raises FlightDiverged."""
    return World(scenario, attempt).run()
