"""Dataset recipes: a seed and ranges -> a list of explicit, validated scenarios.

A recipe (``[recipe]`` table, see ``scenarios/README.md``) says how many scenarios, which mix
of missions per scenario, how many aircraft, and the ranges the initial geometry is drawn from.
Scenario ``i`` is drawn from its own generator ``SeedSequence([recipe seed, i])``, so the first N
scenarios are the same whatever ``count`` is (``--count`` may go past the recipe's own count: more
scenarios from the same distribution), and any one can be re-run alone from its explicit TOML.
Ids are ``<name>_<i>`` with ``i`` zero-padded to 3 digits, or to as many as the largest index of
the batch needs (:func:`scenario_id`), so they sort in index order for any count.

Phase timing is designed, not hoped for. Phase transitions are range events (see
:mod:`mrtgn.sim.missions`); the recipe draws, per team, a cruise speed ``v`` and *planned*
phase durations ``p1, p2`` and sets

    attack_range  = drawn from attack_range_m
    separate_range = attack_range + v * p2
    initial range  = separate_range + v * p1

so that a lead flying at the target reaches the P1 -> P2 event after about ``p1`` seconds and
the P2 -> P3 event ``p2`` seconds later; P3 takes the rest of the scenario. For Recon the target
is placed ``sensor_range + v * p1`` ahead inside the search fan, and ``track_range`` is the
detection range minus the distance closed in about ``p2`` seconds. The actual timing still
follows the flown geometry (initial heading error, formation joins, turns, the target's motion).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from mrtgn.errors import MrtgnError
from mrtgn.labels import MISSION_INTENTS
from mrtgn.sim.missions import EscortMission, offset_point
from mrtgn.sim.scenario import (
    AircraftSpec,
    AntiShipParams,
    EscortParams,
    NM_PATTERNS,
    NoMissionParams,
    Origin,
    Range,
    Rates,
    ReconParams,
    Scenario,
    StrikeParams,
    TargetSpec,
    TeamSpec,
    build_dataclass,
    read_toml,
    scenario_from_dict,
    validate,
)


@dataclass(frozen=True)
class MixConfig:
    """How many missions and aircraft a scenario has."""

    missions_min: int = 1
    missions_max: int = 4
    aircraft_min: int = 8
    aircraft_max: int = 24
    nm_min: int = 1
    """At least this many NM aircraft per scenario (each its own team)."""
    nm_max: int = 10
    weight_sss: float = 1.0
    weight_eps: float = 1.0
    weight_ass: float = 1.0
    weight_recon: float = 1.0
    eps_escorts_min: int = 3
    eps_escorts_max: int = 3
    recon_size_min: int = 3
    recon_size_max: int = 4
    nm_late_entry_probability: float = 0.3
    nm_early_exit_probability: float = 0.3
    mission_early_exit_probability: float = 0.0
    """Chance that one mission aircraft leaves during P3 (kept 0 in the default: phase shares)."""


@dataclass(frozen=True)
class GeometryConfig:
    """Ranges (``[low, high]``) the initial geometry is drawn from; units in the names."""

    area_radius_m: float = 25000.0
    """Targets and NM aircraft are placed uniformly within this radius of the origin."""
    heading_error_deg: float = 8.0
    """Initial heading of a strike team: the bearing to its target +- this."""
    strike_speed_mps: Range = Range(210.0, 250.0)
    strike_alt_m: Range = Range(2500.0, 6500.0)
    ass_alt_m: Range = Range(600.0, 900.0)
    ass_low_alt_m: Range = Range(120.0, 180.0)
    phase1_s: Range = Range(14.0, 18.0)
    phase2_s: Range = Range(14.0, 17.0)
    attack_range_m: Range = Range(5800.0, 6800.0)
    wez_range_m: Range = Range(4200.0, 5000.0)
    flank_offset_m: Range = Range(2500.0, 3500.0)
    formation_spacing_m: Range = Range(200.0, 350.0)
    station_distance_m: Range = Range(1200.0, 1800.0)
    standoff_fraction: Range = Range(0.75, 0.9)
    """EPS escorts' standoff from the target, as a fraction of the attack range."""
    ship_speed_mps: Range = Range(5.0, 12.0)
    recon_speed_mps: Range = Range(175.0, 200.0)
    recon_alt_m: Range = Range(2000.0, 5000.0)
    recon_spread_deg: Range = Range(60.0, 80.0)
    recon_sensor_range_m: Range = Range(6000.0, 7000.0)
    recon_track_closure: float = 0.65
    """track_range = detection range - closure * v * p2 (the converge leg is not straight)."""
    recon_standoff_m: Range = Range(3000.0, 3500.0)
    recon_lane_spacing_m: Range = Range(800.0, 1000.0)
    recon_track_margin_m: float = 400.0
    """track_range is at least the team's mean slot radius + this (so P3 is reached)."""
    recon_spacing_m: float = 400.0
    """Line-abreast spacing of a Recon team at the start."""
    moving_target_speed_mps: Range = Range(8.0, 20.0)
    nm_speed_mps: Range = Range(180.0, 260.0)
    nm_alt_m: Range = Range(1500.0, 7000.0)
    nm_spawn_s: Range = Range(5.0, 25.0)
    nm_exit_s: Range = Range(30.0, 48.0)


@dataclass(frozen=True)
class Recipe:
    name: str
    count: int
    seed: int
    duration_s: float
    origin: Origin
    rates: Rates = Rates()
    terrain_elevation_m: float = 0.0
    min_agl_m: float = 30.0
    max_retries: int = 3
    airframe: str = "f16"
    mix: MixConfig = MixConfig()
    geometry: GeometryConfig = GeometryConfig()


@dataclass(frozen=True)
class _RecipeHead:
    name: str
    count: int
    seed: int
    duration_s: float
    terrain_elevation_m: float = 0.0
    min_agl_m: float = 30.0
    max_retries: int = 3
    airframe: str = "f16"


_SUBTABLES = ("origin", "rates", "mix", "geometry")


def recipe_from_dict(doc: Mapping[str, Any], path: str | Path) -> Recipe:
    for key in doc:
        if key != "recipe":
            raise MrtgnError("unknown table (a recipe file holds only [recipe] and its sub-tables)",
                             path=path, field=key)
    table = doc["recipe"]
    if not isinstance(table, Mapping):
        raise MrtgnError("expected a table", path=path, field="recipe")
    head = build_dataclass(_RecipeHead, {k: v for k, v in table.items() if k not in _SUBTABLES}, path, "recipe")
    if "origin" not in table:
        raise MrtgnError("missing required table", path=path, field="recipe.origin")
    recipe = Recipe(
        name=head.name,
        count=head.count,
        seed=head.seed,
        duration_s=head.duration_s,
        origin=build_dataclass(Origin, table["origin"], path, "recipe.origin"),
        rates=build_dataclass(Rates, table.get("rates", {}), path, "recipe.rates"),
        terrain_elevation_m=head.terrain_elevation_m,
        min_agl_m=head.min_agl_m,
        max_retries=head.max_retries,
        airframe=head.airframe,
        mix=build_dataclass(MixConfig, table.get("mix", {}), path, "recipe.mix"),
        geometry=build_dataclass(GeometryConfig, table.get("geometry", {}), path, "recipe.geometry"),
    )
    _validate_recipe(recipe, path)
    return recipe


def _validate_recipe(r: Recipe, path: str | Path) -> None:
    def bad(field_name: str, message: str) -> MrtgnError:
        return MrtgnError(message, path=path, field=f"recipe.{field_name}")

    if r.seed < 0:
        raise bad("seed", f"must be >= 0, got {r.seed}")
    if r.count < 1:
        raise bad("count", f"must be >= 1, got {r.count}")
    if r.duration_s <= 0:
        raise bad("duration_s", f"must be positive, got {r.duration_s}")
    g = r.geometry
    if not (0.0 <= g.nm_spawn_s.lo and g.nm_spawn_s.hi < r.duration_s):
        raise bad("geometry.nm_spawn_s", f"must lie within [0, duration_s = {r.duration_s:g})")
    if not (0.0 < g.nm_exit_s.lo and g.nm_exit_s.hi <= r.duration_s):
        raise bad("geometry.nm_exit_s", f"must lie within (0, duration_s = {r.duration_s:g}]")
    m = r.mix
    if not 1 <= m.missions_min <= m.missions_max:
        raise bad("mix.missions_max", "need 1 <= missions_min <= missions_max")
    if not 0 <= m.nm_min <= m.nm_max:
        raise bad("mix.nm_max", "need 0 <= nm_min <= nm_max")
    if not 1 <= m.aircraft_min <= m.aircraft_max:
        raise bad("mix.aircraft_max", "need 1 <= aircraft_min <= aircraft_max")
    weights = (m.weight_sss, m.weight_eps, m.weight_ass, m.weight_recon)
    if min(weights) < 0 or sum(weights) <= 0:
        raise bad("mix.weight_sss", "mission weights must be >= 0 with a positive sum")
    if not 1 <= m.eps_escorts_min <= m.eps_escorts_max <= 3:
        raise bad("mix.eps_escorts_max", "need 1 <= eps_escorts_min <= eps_escorts_max <= 3")
    if not 2 <= m.recon_size_min <= m.recon_size_max <= 6:
        raise bad("mix.recon_size_max", "need 2 <= recon_size_min <= recon_size_max <= 6")
    for name in ("nm_late_entry_probability", "nm_early_exit_probability", "mission_early_exit_probability"):
        if not 0.0 <= getattr(m, name) <= 1.0:
            raise bad(f"mix.{name}", "must be within [0, 1]")
    # larger mixes are clipped to aircraft_max by dropping missions (see _draw_mix)
    if m.aircraft_max < m.missions_min * 4 + m.nm_min:
        raise bad("mix.aircraft_max", "too small for missions_min teams of 4 plus nm_min NM aircraft")


def load_recipe(path: str | Path) -> Recipe:
    return recipe_from_dict(read_toml(path), path)


def is_recipe(doc: Mapping[str, Any]) -> bool:
    return "recipe" in doc


@dataclass(frozen=True)
class SpecScenarios:
    """What a SPEC file expands to: its explicit scenarios, and the recipe's own ``count``
    (None for an explicit scenario file)."""

    scenarios: list[Scenario]
    recipe_count: int | None


def expand_spec(path: str | Path, *, count: int | None = None, seed: int | None = None) -> SpecScenarios:
    """Explicit scenarios of a SPEC file (recipe or explicit scenario), all validated.

    ``count`` draws the first N scenarios of a recipe, for any N: fewer than the recipe's own
    ``count`` or more (scenario ``i`` does not depend on N). ``seed`` replaces the recipe's (or
    the explicit scenario's) seed. An explicit scenario file is one scenario (``count`` 1 or None).
    """
    if count is not None and count < 1:
        raise MrtgnError(f"must be >= 1, got {count}", field="--count")
    if seed is not None and seed < 0:
        raise MrtgnError(f"must be >= 0, got {seed}", field="--seed")
    doc = read_toml(path)
    if is_recipe(doc):
        recipe = recipe_from_dict(doc, path)
        if seed is not None:
            recipe = replace(recipe, seed=seed)
        n = recipe.count if count is None else count
        return SpecScenarios([generate_scenario(recipe, i, path, total=n) for i in range(n)], recipe.count)
    if "scenario" in doc:
        if count is not None and count != 1:
            raise MrtgnError(f"an explicit scenario file holds one scenario, got {count} (--count draws from "
                             "a [recipe])", path=path, field="--count")
        scenario = scenario_from_dict(doc, path)
        return SpecScenarios([replace(scenario, seed=seed) if seed is not None else scenario], None)
    raise MrtgnError("neither a recipe ([recipe]) nor an explicit scenario ([scenario])", path=path)


def load_spec(path: str | Path, *, count: int | None = None, seed: int | None = None) -> list[Scenario]:
    """The scenarios of :func:`expand_spec`."""
    return expand_spec(path, count=count, seed=seed).scenarios


def scenario_id(name: str, index: int, total: int) -> str:
    """Id of scenario ``index`` of a batch of ``total`` drawn from recipe ``name``.

    The index is zero-padded to 3 digits (``default_000``: the ids every batch of up to 1000
    scenarios has always had, so such folders resume), or to as many digits as ``total - 1`` has,
    so the ids of one batch have one width and plain string order is index order. Past 1000 scenarios every id of
    the batch is one digit wider (``default_0000``), so such a batch is a new set of files.
    """
    width = max(3, len(str(max(total, 1) - 1)))
    return f"{name}_{index:0{width}d}"


# --- generation ------------------------------------------------------------------------------


def generate_scenario(recipe: Recipe, index: int, path: str | Path = "<recipe>", *, total: int | None = None) -> Scenario:
    """Scenario ``index`` of ``recipe`` (independent of every other index); ``total``, the size of
    the batch it belongs to (default: the recipe's count), only sets the width of its id."""
    rng = np.random.default_rng(np.random.SeedSequence([recipe.seed, index]))
    missions = _draw_mix(recipe, rng)
    n_mission_aircraft = sum(size for _, size in missions)
    lo = max(recipe.mix.aircraft_min, n_mission_aircraft + recipe.mix.nm_min)
    hi = max(lo, min(recipe.mix.aircraft_max, n_mission_aircraft + recipe.mix.nm_max))
    n_total = int(rng.integers(lo, hi + 1))
    builder = _Builder(recipe, rng)
    for mission, size in missions:
        builder.mission_team(mission, size)
    for _ in range(n_total - n_mission_aircraft):
        builder.nm_team()
    scenario = Scenario(
        id=scenario_id(recipe.name, index, recipe.count if total is None else total),
        seed=int(rng.integers(0, 2**31 - 1)),
        duration_s=recipe.duration_s,
        origin=recipe.origin,
        rates=recipe.rates,
        targets=tuple(builder.targets),
        teams=tuple(builder.teams),
        terrain_elevation_m=recipe.terrain_elevation_m,
        min_agl_m=recipe.min_agl_m,
        max_retries=recipe.max_retries,
    )
    validate(scenario, path)
    return scenario


def _draw_mix(recipe: Recipe, rng: np.random.Generator) -> list[tuple[str, int]]:
    """(mission, team size) for each mission team; dropped from the end until the aircraft fit."""
    m = recipe.mix
    weights = np.array([m.weight_sss, m.weight_eps, m.weight_ass, m.weight_recon], dtype=float)
    n = int(rng.integers(m.missions_min, m.missions_max + 1))
    names = [MISSION_INTENTS[int(k)] for k in rng.choice(4, size=n, p=weights / weights.sum())]
    sizes = {
        "SSS": lambda: 4,
        "ASS": lambda: 4,
        "EPS": lambda: 1 + int(rng.integers(m.eps_escorts_min, m.eps_escorts_max + 1)),
        "Recon": lambda: int(rng.integers(m.recon_size_min, m.recon_size_max + 1)),
    }
    teams = [(name, sizes[name]()) for name in names]
    while len(teams) > m.missions_min and sum(s for _, s in teams) + m.nm_min > m.aircraft_max:
        teams.pop()
    return teams


def _u(rng: np.random.Generator, r: Range) -> float:
    return float(rng.uniform(r.lo, r.hi))


def _disk(rng: np.random.Generator, radius_m: float) -> tuple[float, float]:
    r = radius_m * math.sqrt(float(rng.random()))
    a = float(rng.uniform(-math.pi, math.pi))
    return r * math.sin(a), r * math.cos(a)


class _Builder:
    """Accumulates the targets and teams of one scenario; ids are handed out in order."""

    def __init__(self, recipe: Recipe, rng: np.random.Generator):
        self.recipe = recipe
        self.g = recipe.geometry
        self.rng = rng
        self.targets: list[TargetSpec] = []
        self.teams: list[TeamSpec] = []
        self._next_agent = 1
        self._team_builders = {
            "SSS": self._strike,
            "ASS": self._strike,
            "EPS": self._escort,
            "Recon": self._recon,
        }

    def _agent_id(self) -> int:
        agent_id = self._next_agent
        self._next_agent += 1
        return agent_id

    def _target(self, kind: str, speed_mps: float) -> TargetSpec:
        x, y = _disk(self.rng, self.g.area_radius_m)
        t = TargetSpec(id=f"T{len(self.targets) + 1}", kind=kind, x_m=round(x, 1), y_m=round(y, 1),
                       heading_deg=round(float(self.rng.uniform(0.0, 360.0)), 2), speed_mps=round(speed_mps, 2))
        self.targets.append(t)
        return t

    def _aircraft(self, role: str, x: float, y: float, alt: float, heading_rad: float, speed: float,
                  spawn_s: float = 0.0, exit_s: float | None = None) -> AircraftSpec:
        return AircraftSpec(
            id=self._agent_id(), role=role, x_m=round(x, 1), y_m=round(y, 1), alt_m=round(alt, 1),
            heading_deg=round(math.degrees(heading_rad) % 360.0, 3), speed_mps=round(speed, 2),
            airframe=self.recipe.airframe, spawn_s=spawn_s, exit_s=exit_s,
        )

    def mission_team(self, mission: str, size: int) -> None:
        team_id = len(self.teams) + 1
        self.teams.append(self._team_builders[mission](team_id, mission, size))

    def _plan(self) -> tuple[float, float, float, float]:
        """(speed, attack range, separate range, initial range) of a strike-like team."""
        g, rng = self.g, self.rng
        v = _u(rng, g.strike_speed_mps)
        attack = _u(rng, g.attack_range_m)
        separate = attack + v * _u(rng, g.phase2_s)
        start = separate + v * _u(rng, g.phase1_s)
        return v, attack, separate, start

    def _strike(self, team_id: int, mission: str, size: int) -> TeamSpec:
        g, rng = self.g, self.rng
        is_ass = mission == "ASS"
        target = self._target("ship", _u(rng, g.ship_speed_mps)) if is_ass else self._target("ground", 0.0)
        v, attack, separate, start = self._plan()
        alt = _u(rng, g.ass_alt_m if is_ass else g.strike_alt_m)
        spacing = _u(rng, g.formation_spacing_m)
        common = dict(
            separate_range_m=round(separate, 1), attack_range_m=round(attack, 1),
            wez_range_m=round(_u(rng, g.wez_range_m), 1), formation_spacing_m=round(spacing, 1),
            flank_offset_m=round(_u(rng, g.flank_offset_m), 1),
        )
        if is_ass:
            params = AntiShipParams(low_alt_m=round(_u(rng, g.ass_low_alt_m), 1), **common)
        else:
            params = StrikeParams(**common)
        lead_role = params.lead_role
        # the lead starts `start` metres from the target, on a random approach bearing
        approach = float(rng.uniform(-math.pi, math.pi))
        lx, ly = target.x_m - start * math.sin(approach), target.y_m - start * math.cos(approach)
        heading = approach + math.radians(float(rng.uniform(-g.heading_error_deg, g.heading_error_deg)))
        slots = {lead_role: (0.0, 0.0, 0.0), "left_flanker": (-1.0, 1.0, 0.0), "right_flanker": (1.0, 1.0, 0.0),
                 "decoy": (0.0, 2.0, 0.4)}
        aircraft = []
        for role, (right, back, up) in slots.items():
            x, y = offset_point(lx, ly, heading, -back * spacing, right * spacing)
            aircraft.append(self._aircraft(role, x, y, alt + up * spacing, heading, v))
        return TeamSpec(id=team_id, mission=mission, aircraft=self._maybe_exit(tuple(aircraft)), params=params,
                        target=target.id)

    def _escort(self, team_id: int, mission: str, size: int) -> TeamSpec:
        g, rng = self.g, self.rng
        target = self._target("ground", 0.0)
        v, attack, separate, start = self._plan()
        alt = _u(rng, g.strike_alt_m)
        spacing = _u(rng, g.formation_spacing_m)
        params = EscortParams(
            separate_range_m=round(separate, 1), attack_range_m=round(attack, 1),
            wez_range_m=round(_u(rng, g.wez_range_m), 1), formation_spacing_m=round(spacing, 1),
            station_distance_m=round(_u(rng, g.station_distance_m), 1),
            standoff_m=round(attack * _u(rng, g.standoff_fraction), 1),
        )
        approach = float(rng.uniform(-math.pi, math.pi))
        lx, ly = target.x_m - start * math.sin(approach), target.y_m - start * math.cos(approach)
        heading = approach + math.radians(float(rng.uniform(-g.heading_error_deg, g.heading_error_deg)))
        aircraft = [self._aircraft("penetrator", lx, ly, alt, heading, v)]
        for right, back, up in EscortMission._close_slots[: size - 1]:
            x, y = offset_point(lx, ly, heading, -back * spacing, right * spacing)
            aircraft.append(self._aircraft("escort", x, y, alt + up * spacing, heading, v))
        return TeamSpec(id=team_id, mission=mission, aircraft=self._maybe_exit(tuple(aircraft)), params=params,
                        target=target.id)

    def _recon(self, team_id: int, mission: str, size: int) -> TeamSpec:
        g, rng = self.g, self.rng
        v = _u(rng, g.recon_speed_mps)
        sensor = _u(rng, g.recon_sensor_range_m)
        spread = _u(rng, g.recon_spread_deg)
        p1, p2 = _u(rng, g.phase1_s), _u(rng, g.phase2_s)
        # the target sits inside the search fan, off its centre line, sensor + v p1 ahead
        target_x, target_y = _disk(rng, g.area_radius_m)
        axis = float(rng.uniform(-math.pi, math.pi))
        off_axis = math.radians(float(rng.uniform(-0.3, 0.3)) * spread)
        start = sensor + v * p1
        cx, cy = target_x - start * math.sin(axis + off_axis), target_y - start * math.cos(axis + off_axis)
        target = TargetSpec(id=f"T{len(self.targets) + 1}", kind="moving", x_m=round(target_x, 1),
                            y_m=round(target_y, 1), heading_deg=round(float(rng.uniform(0.0, 360.0)), 2),
                            speed_mps=round(_u(rng, g.moving_target_speed_mps), 2))
        self.targets.append(target)
        params = ReconParams(spread_deg=round(spread, 2), sensor_range_m=round(sensor, 1),
                             standoff_m=round(_u(rng, g.recon_standoff_m), 1),
                             lane_spacing_m=round(_u(rng, g.recon_lane_spacing_m), 1))
        floor_m = params.mean_slot_radius_m(size) + g.recon_track_margin_m
        track = min(max(sensor - g.recon_track_closure * v * p2, floor_m), sensor)
        params = replace(params, track_range_m=round(track, 1))
        alt = _u(rng, g.recon_alt_m)
        aircraft = []
        for k in range(size):
            right = (k - (size - 1) / 2.0) * g.recon_spacing_m
            x, y = offset_point(cx, cy, axis, 0.0, right)
            aircraft.append(self._aircraft("recon", x, y, alt + 60.0 * k, axis, v))
        return TeamSpec(id=team_id, mission=mission, aircraft=self._maybe_exit(tuple(aircraft)), params=params,
                        target=target.id)

    def _maybe_exit(self, aircraft: tuple[AircraftSpec, ...]) -> tuple[AircraftSpec, ...]:
        """With ``mission_early_exit_probability`` one non-lead aircraft leaves late in P3."""
        if self.rng.random() >= self.recipe.mix.mission_early_exit_probability:
            return aircraft
        k = int(self.rng.integers(1, len(aircraft)))
        exit_s = round(self.recipe.duration_s * float(self.rng.uniform(0.85, 0.95)), 1)
        return aircraft[:k] + (replace(aircraft[k], exit_s=exit_s),) + aircraft[k + 1:]

    def nm_team(self) -> None:
        g, rng, mix = self.g, self.rng, self.recipe.mix
        x, y = _disk(rng, g.area_radius_m * 1.1)
        heading = float(rng.uniform(-math.pi, math.pi))
        pattern = NM_PATTERNS[int(rng.integers(len(NM_PATTERNS)))]
        spawn = round(_u(rng, g.nm_spawn_s), 1) if rng.random() < mix.nm_late_entry_probability else 0.0
        exit_s = round(_u(rng, g.nm_exit_s), 1) if rng.random() < mix.nm_early_exit_probability else None
        if exit_s is not None and exit_s <= spawn + 0.2 * self.recipe.duration_s:
            exit_s = None  # present for at least a fifth of the scenario
        ac = self._aircraft("nm", x, y, _u(rng, g.nm_alt_m), heading, _u(rng, g.nm_speed_mps), spawn, exit_s)
        self.teams.append(TeamSpec(id=len(self.teams) + 1, mission="NM", aircraft=(ac,),
                                   params=NoMissionParams(pattern=pattern), target=None))
