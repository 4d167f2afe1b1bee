"""Explicit scenario files: TOML -> typed, validated dataclasses (and back).

An explicit scenario fixes everything a run needs: the geodetic origin of the local ENU frame,
duration and rates, the targets, and every team with its mission parameters and aircraft (role,
airframe, initial state, spawn/exit times). The format is documented field by field in
``scenarios/README.md``.

Validation happens here, before anything flies: every problem raises
:class:`mrtgn.errors.MrtgnError` naming the file and the dotted field (``teams[1].aircraft[0].
speed_mps``). Parsing is driven by the dataclass fields themselves (:func:`build_dataclass`), so
a field exists in exactly one place: its dataclass.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Mapping

from mrtgn import tomlio
from mrtgn.errors import MrtgnError
from mrtgn.labels import MISSION_ROLES

# --- mission parameters: one typed dataclass per intent -------------------------------------------


@dataclass(frozen=True)
class StrikeParams:
    """SSS (Sky Sentinel Strike): striker, two flankers, decoy.

    Phase events are ranges from the striker (the team's lead) to the target:
    P1 -> P2 at ``separate_range_m``, P2 -> P3 at ``attack_range_m``; an aircraft engages
    (event ``engage``) when it comes within ``wez_range_m`` of the target in P3.
    """

    separate_range_m: float = 12000.0
    attack_range_m: float = 6000.0
    wez_range_m: float = 3000.0
    formation_spacing_m: float = 250.0
    """P1 echelon spacing between wingmen and the lead (m)."""
    flank_offset_m: float = 3000.0
    """Lateral offset of each flanker from the striker's approach axis in P2/P3 (m)."""
    decoy_divert_deg: float = 50.0
    """Heading offset of the decoy from the approach axis in P2/P3 (deg)."""
    decoy_weave_deg: float = 30.0
    """Amplitude of the decoy's heading weave around its divert heading (deg)."""
    decoy_weave_period_s: float = 16.0
    egress_turn_deg: float = 120.0
    """Heading change of an aircraft after it engaged (break away from the target, deg)."""

    lead_role: ClassVar[str] = "striker"


@dataclass(frozen=True)
class AntiShipParams(StrikeParams):
    """ASS (Anti-Ship Strike): like SSS, but the attacker descends to ``low_alt_m`` in P2 and runs
    in at sea-skimming height in P3."""

    low_alt_m: float = 150.0

    lead_role: ClassVar[str] = "attacker"


@dataclass(frozen=True)
class EscortParams:
    """EPS (Escort Penetration Strike): one penetrator, escorts.

    P1 -> P2 at ``separate_range_m`` (penetrator to target), P2 -> P3 at ``attack_range_m``; the
    penetrator engages within ``wez_range_m``. In P2/P3 the escorts fly stations
    ``station_distance_m`` from the penetrator (left, right, behind-high); in P3 they stop their
    approach ``standoff_m`` from the target and orbit there facing the penetrator's run.
    """

    separate_range_m: float = 12000.0
    attack_range_m: float = 6000.0
    wez_range_m: float = 3000.0
    formation_spacing_m: float = 250.0
    station_distance_m: float = 1500.0
    standoff_m: float = 6000.0
    egress_turn_deg: float = 120.0

    lead_role: ClassVar[str] = "penetrator"


@dataclass(frozen=True)
class ReconParams:
    """Recon: identical aircraft search, converge, track.

    P1: each aircraft flies its own heading of a fan ``spread_deg`` wide. P1 -> P2 when any
    aircraft comes within ``sensor_range_m`` of the moving target (event ``detect``). P2: each
    flies to its own slot ``standoff_m`` from the target (slots spread over ``slot_arc_deg``
    facing the team). P2 -> P3 when the team's mean distance to the target is below
    ``track_range_m``. P3: orbit the moving target, the two halves of the team in opposite
    directions, each aircraft on its own lane (``standoff_m`` + a multiple of ``lane_spacing_m``).
    """

    spread_deg: float = 60.0
    sensor_range_m: float = 6500.0
    track_range_m: float = 4800.0
    standoff_m: float = 3300.0
    lane_spacing_m: float = 900.0
    slot_arc_deg: float = 120.0

    def mean_slot_radius_m(self, n: int) -> float:
        """Mean radius of the slots of an ``n``-aircraft team (lanes as in ReconMission)."""
        lanes = [math.floor(abs(k - (n - 1) / 2.0)) for k in range(n)]
        return self.standoff_m + self.lane_spacing_m * sum(lanes) / n

    def outer_slot_radius_m(self, n: int) -> float:
        return self.standoff_m + self.lane_spacing_m * math.floor((n - 1) / 2.0)

    lead_role: ClassVar[str] = "recon"


NM_PATTERNS: tuple[str, ...] = ("transit", "wander", "loiter")


@dataclass(frozen=True)
class NoMissionParams:
    """NM: one aircraft flying an uncoordinated pattern.

    ``transit``: a straight route along the initial heading with slow heading drift;
    ``wander``: random waypoints within ``area_radius_m`` of its start, a new one on reaching
    ``waypoint_capture_m``; ``loiter``: an orbit of ``loiter_radius_m`` around a random point near
    its start. Waypoints come from the scenario seed.
    """

    pattern: str = "wander"
    area_radius_m: float = 8000.0
    waypoint_capture_m: float = 1500.0
    loiter_radius_m: float = 3000.0

    lead_role: ClassVar[str] = "nm"


MISSION_PARAMS: dict[str, type] = {
    "SSS": StrikeParams,
    "EPS": EscortParams,
    "ASS": AntiShipParams,
    "Recon": ReconParams,
    "NM": NoMissionParams,
}
"""Mission name -> its parameter dataclass (the ``[teams.params]`` table)."""

TARGET_KINDS: dict[str, float] = {"ground": 0.0, "ship": 20.0, "moving": 40.0}
"""Target kind -> its maximum speed (m/s): a static ground target, a slow ship, a moving target."""

MISSION_TARGET_KIND: dict[str, str | None] = {
    "SSS": "ground",
    "EPS": "ground",
    "ASS": "ship",
    "Recon": "moving",
    "NM": None,
}
"""Which kind of target each mission attacks or observes (NM has none)."""


# --- the scenario ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Origin:
    """Geodetic origin of the scenario's local ENU frame (x east, y north, z up)."""

    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0


@dataclass(frozen=True)
class Rates:
    """Simulation rates: physics (JSBSim), control (missions + guidance + autopilot), recording.

    ``physics_hz`` must be a whole multiple of ``control_hz``, and ``control_hz`` of
    ``record_hz``, so every recorded sample falls on a control tick.
    """

    physics_hz: float = 60.0
    control_hz: float = 10.0
    record_hz: float = 10.0


@dataclass(frozen=True)
class TargetSpec:
    """A target moving in a straight line at constant speed (``speed_mps = 0`` for static)."""

    id: str
    kind: str
    x_m: float
    y_m: float
    heading_deg: float = 0.0
    speed_mps: float = 0.0


@dataclass(frozen=True)
class AircraftSpec:
    """One aircraft: identity, role, airframe, initial state, active interval.

    Initial state is given at ``spawn_s`` (the aircraft appears there then); it leaves at
    ``exit_s`` (None: stays to the end).
    """

    id: int
    role: str
    x_m: float
    y_m: float
    alt_m: float
    heading_deg: float
    speed_mps: float
    airframe: str = "f16"
    spawn_s: float = 0.0
    exit_s: float | None = None


@dataclass(frozen=True)
class TeamSpec:
    id: int
    mission: str
    aircraft: tuple[AircraftSpec, ...]
    params: Any
    target: str | None = None


@dataclass(frozen=True)
class Scenario:
    """A fully explicit, validated scenario."""

    id: str
    seed: int
    duration_s: float
    origin: Origin
    rates: Rates
    targets: tuple[TargetSpec, ...]
    teams: tuple[TeamSpec, ...]
    terrain_elevation_m: float = 0.0
    min_agl_m: float = 30.0
    """Minimum height above terrain: guidance guards it, going below it is a divergence."""
    max_retries: int = 3
    """Flights retried with a new sub-seed after a divergence before the scenario is failed."""

    @property
    def num_samples(self) -> int:
        return int(round(self.duration_s * self.rates.record_hz))

    @property
    def aircraft(self) -> list[tuple[TeamSpec, AircraftSpec]]:
        return [(team, ac) for team in self.teams for ac in team.aircraft]

    def target(self, target_id: str) -> TargetSpec:
        return next(t for t in self.targets if t.id == target_id)

    @property
    def num_ticks(self) -> int:
        """Control ticks of the run (``duration_s * control_hz``)."""
        return int(round(self.duration_s * self.rates.control_hz))

    def active_ticks(self) -> dict[int, tuple[int, int]]:
        """Aircraft id -> (spawn tick, exit tick): present on the control ticks spawn <= k < exit
        (the world loop's own arithmetic; exit = :attr:`num_ticks` for an aircraft that stays)."""
        hz = self.rates.control_hz
        return {a.id: (int(round(a.spawn_s * hz)), self.num_ticks if a.exit_s is None else int(round(a.exit_s * hz)))
                for _, a in self.aircraft}

    def aircraft_steps(self) -> int:
        """Physics steps of every aircraft over its active ticks (``physics_hz / control_hz`` a tick)."""
        per_tick = int(round(self.rates.physics_hz / self.rates.control_hz))
        n = self.num_ticks
        return per_tick * sum(max(0, min(stop, n) - start) for start, stop in self.active_ticks().values())

    def to_dict(self) -> dict[str, Any]:
        """Plain dict in the file layout (``scenario_from_dict(to_dict(s)) == s``)."""
        head = {
            "id": self.id,
            "seed": self.seed,
            "duration_s": self.duration_s,
            "terrain_elevation_m": self.terrain_elevation_m,
            "min_agl_m": self.min_agl_m,
            "max_retries": self.max_retries,
        }
        return {
            "scenario": head,
            "origin": dataclasses.asdict(self.origin),
            "rates": dataclasses.asdict(self.rates),
            "targets": [dataclasses.asdict(t) for t in self.targets],
            "teams": [
                _drop_none(
                    {
                        "id": team.id,
                        "mission": team.mission,
                        "target": team.target,
                        "params": dataclasses.asdict(team.params),
                        "aircraft": [_drop_none(dataclasses.asdict(a)) for a in team.aircraft],
                    }
                )
                for team in self.teams
            ],
        }


def _drop_none(d: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in d.items() if v is not None}


# --- generic typed parsing ---------------------------------------------------------------------


def build_dataclass(cls: type, table: Any, path: str | Path, where: str) -> Any:
    """Build dataclass ``cls`` from a TOML table with :func:`mrtgn.tomlio.dataclass_from_table`
    (unknown keys, missing required fields, wrong types name ``where.key``); ranges are
    ``[low, high]`` pairs and floats must be finite."""
    return tomlio.dataclass_from_table(cls, table, path=path, section=where, converters=_CONVERTERS)


_join = tomlio.join


@dataclass(frozen=True)
class Range:
    """A closed interval ``[lo, hi]`` written as a two-number array in TOML (recipe ranges)."""

    lo: float
    hi: float

    def to_list(self) -> list[float]:
        return [self.lo, self.hi]


def _range(value: Any, path: str | Path | None, key: str) -> Range:
    ok = (
        isinstance(value, list)
        and len(value) == 2
        and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value)
    )
    if not ok:
        raise MrtgnError(f"expected a range [low, high] of two numbers, got {value!r}", path=path, field=key)
    if value[0] > value[1]:
        raise MrtgnError(f"range low {value[0]} is above high {value[1]}", path=path, field=key)
    return Range(float(value[0]), float(value[1]))


_CONVERTERS: dict[Any, tomlio.Converter] = {Range: _range, float: tomlio.finite_float}


def _array(table: Mapping[str, Any], key: str, path: str | Path, where: str, required: bool = True) -> list:
    if key not in table:
        if required:
            raise MrtgnError("missing required field", path=path, field=_join(where, key))
        return []
    value = table[key]
    if not isinstance(value, list):
        raise MrtgnError(f"expected an array of tables, got {type(value).__name__}", path=path, field=_join(where, key))
    return value


# --- reading and validation ---------------------------------------------------------------------


def read_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file; an unreadable or malformed file raises MrtgnError naming it."""
    return tomlio.read_toml(path)


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate one explicit scenario file."""
    return scenario_from_dict(read_toml(path), path)


_SCENARIO_TOP = ("scenario", "origin", "rates", "targets", "teams")


def scenario_from_dict(doc: Mapping[str, Any], path: str | Path) -> Scenario:
    """Parse and validate an explicit scenario document (see ``scenarios/README.md``)."""
    for key in doc:
        if key not in _SCENARIO_TOP:
            raise MrtgnError(f"unknown table (expected one of: {', '.join(_SCENARIO_TOP)})", path=path, field=key)
    head = doc.get("scenario")
    if head is None:
        raise MrtgnError("missing required table", path=path, field="scenario")
    head = build_dataclass(_ScenarioHead, head, path, "scenario")
    if "origin" not in doc:
        raise MrtgnError("missing required table", path=path, field="origin")
    origin = build_dataclass(Origin, doc["origin"], path, "origin")
    rates = build_dataclass(Rates, doc.get("rates", {}), path, "rates")
    targets = tuple(
        build_dataclass(TargetSpec, t, path, f"targets[{i}]")
        for i, t in enumerate(_array(doc, "targets", path, "", False))
    )
    teams = tuple(_team(t, path, f"teams[{i}]") for i, t in enumerate(_array(doc, "teams", path, "")))
    scenario = Scenario(
        id=head.id,
        seed=head.seed,
        duration_s=head.duration_s,
        origin=origin,
        rates=rates,
        targets=targets,
        teams=teams,
        terrain_elevation_m=head.terrain_elevation_m,
        min_agl_m=head.min_agl_m,
        max_retries=head.max_retries,
    )
    validate(scenario, path)
    return scenario


@dataclass(frozen=True)
class _ScenarioHead:
    id: str
    seed: int
    duration_s: float
    terrain_elevation_m: float = 0.0
    min_agl_m: float = 30.0
    max_retries: int = 3


def _team(table: Any, path: str | Path, where: str) -> TeamSpec:
    if not isinstance(table, Mapping):
        raise MrtgnError("expected a table", path=path, field=where)
    mission = table.get("mission")
    if mission is None:
        raise MrtgnError("missing required field", path=path, field=f"{where}.mission")
    if mission not in MISSION_PARAMS:
        raise MrtgnError(
            f"unknown mission {mission!r} (expected one of: {', '.join(MISSION_PARAMS)})",
            path=path,
            field=f"{where}.mission",
        )
    params = build_dataclass(MISSION_PARAMS[mission], table.get("params", {}), path, f"{where}.params")
    head = build_dataclass(
        _TeamHead, {k: v for k, v in table.items() if k not in ("params", "aircraft")}, path, where
    )
    aircraft = tuple(
        build_dataclass(AircraftSpec, a, path, f"{where}.aircraft[{j}]")
        for j, a in enumerate(_array(table, "aircraft", path, where))
    )
    return TeamSpec(id=head.id, mission=head.mission, aircraft=aircraft, params=params, target=head.target)


@dataclass(frozen=True)
class _TeamHead:
    id: int
    mission: str
    target: str | None = None


def validate(s: Scenario, path: str | Path) -> None:
    """Check every value a flight depends on; raise MrtgnError naming the first bad field."""
    from mrtgn.sim.airframes import airframe_spec  # the flight layer's envelope table

    def bad(field_name: str, message: str) -> MrtgnError:
        return MrtgnError(message, path=path, field=field_name)

    if not s.id or any(c in s.id for c in '/\\:*?"<>| '):
        raise bad("scenario.id", f"must be a non-empty name usable as a file name, got {s.id!r}")
    if s.seed < 0:
        raise bad("scenario.seed", f"must be >= 0, got {s.seed}")
    if s.duration_s <= 0:
        raise bad("scenario.duration_s", f"must be positive, got {s.duration_s}")
    if s.min_agl_m < 0:
        raise bad("scenario.min_agl_m", f"must be >= 0, got {s.min_agl_m}")
    if s.max_retries < 0:
        raise bad("scenario.max_retries", f"must be >= 0, got {s.max_retries}")
    if not -90.0 < s.origin.lat_deg < 90.0:
        raise bad("origin.lat_deg", f"must be within (-90, 90), got {s.origin.lat_deg}")
    if not -180.0 <= s.origin.lon_deg <= 180.0:
        raise bad("origin.lon_deg", f"must be within [-180, 180], got {s.origin.lon_deg}")
    for name in ("physics_hz", "control_hz", "record_hz"):
        if getattr(s.rates, name) <= 0:
            raise bad(f"rates.{name}", f"must be positive, got {getattr(s.rates, name)}")
    if not _whole_ratio(s.rates.physics_hz, s.rates.control_hz):
        raise bad("rates.physics_hz", "must be a whole multiple of rates.control_hz")
    if not _whole_ratio(s.rates.control_hz, s.rates.record_hz):
        raise bad("rates.control_hz", "must be a whole multiple of rates.record_hz")
    if not _whole_ratio(s.duration_s * s.rates.record_hz, 1.0):
        raise bad("scenario.duration_s", "must be a whole number of recording periods (1 / rates.record_hz)")

    target_ids: set[str] = set()
    for i, t in enumerate(s.targets):
        where = f"targets[{i}]"
        if t.id in target_ids:
            raise bad(f"{where}.id", f"duplicate target id {t.id!r}")
        target_ids.add(t.id)
        if t.kind not in TARGET_KINDS:
            raise bad(f"{where}.kind", f"unknown target kind {t.kind!r} (expected one of: {', '.join(TARGET_KINDS)})")
        if not 0.0 <= t.speed_mps <= TARGET_KINDS[t.kind]:
            raise bad(f"{where}.speed_mps",
                      f"a {t.kind} target moves at 0..{TARGET_KINDS[t.kind]:g} m/s, got {t.speed_mps}")

    if not s.teams:
        raise bad("teams", "a scenario needs at least one team")
    team_ids: set[int] = set()
    agent_ids: set[int] = set()
    for i, team in enumerate(s.teams):
        where = f"teams[{i}]"
        if team.id in team_ids:
            raise bad(f"{where}.id", f"duplicate team id {team.id}")
        if team.id < 0:
            raise bad(f"{where}.id", f"must be >= 0, got {team.id}")
        team_ids.add(team.id)
        _validate_team_target(s, team, where, bad)
        _validate_params(team, where, bad)
        for j, ac in enumerate(team.aircraft):
            aw = f"{where}.aircraft[{j}]"
            if ac.id in agent_ids:
                raise bad(f"{aw}.id", f"duplicate aircraft id {ac.id}")
            agent_ids.add(ac.id)
            if ac.id < 0:
                raise bad(f"{aw}.id", f"must be >= 0, got {ac.id}")
            if ac.role not in MISSION_ROLES[team.mission]:
                raise bad(
                    f"{aw}.role",
                    f"unknown role {ac.role!r} for {team.mission} "
                    f"(expected one of: {', '.join(MISSION_ROLES[team.mission])})",
                )
            spec = airframe_spec(ac.airframe, path=path, field=f"{aw}.airframe")
            floor_m = s.terrain_elevation_m + s.min_agl_m
            if ac.alt_m < floor_m:
                raise bad(
                    f"{aw}.alt_m",
                    f"{ac.alt_m:g} m is below terrain ({s.terrain_elevation_m:g} m) + min_agl_m ({s.min_agl_m:g} m)",
                )
            if not spec.min_alt_m <= ac.alt_m <= spec.max_alt_m:
                raise bad(f"{aw}.alt_m", f"outside the {ac.airframe} envelope "
                          f"{spec.min_alt_m:g}..{spec.max_alt_m:g} m, got {ac.alt_m:g}")
            if not spec.min_speed_mps <= ac.speed_mps <= spec.max_speed_mps:
                raise bad(
                    f"{aw}.speed_mps",
                    f"outside the {ac.airframe} envelope {spec.min_speed_mps:g}..{spec.max_speed_mps:g} m/s, "
                    f"got {ac.speed_mps:g}",
                )
            if not 0.0 <= ac.spawn_s < s.duration_s:
                raise bad(f"{aw}.spawn_s", f"must be within [0, duration_s), got {ac.spawn_s}")
            if ac.exit_s is not None and not ac.spawn_s < ac.exit_s <= s.duration_s:
                raise bad(f"{aw}.exit_s", f"must be within (spawn_s, duration_s], got {ac.exit_s}")
        _validate_composition(team, where, bad)


def _whole_ratio(a: float, b: float) -> bool:
    r = a / b
    return r >= 1.0 - 1e-9 and abs(r - round(r)) < 1e-6


def _validate_team_target(s: Scenario, team: TeamSpec, where: str, bad: Any) -> None:
    kind = MISSION_TARGET_KIND[team.mission]
    if kind is None:
        if team.target is not None:
            raise bad(f"{where}.target", "NM teams have no target")
        return
    if team.target is None:
        raise bad(f"{where}.target", f"missing required field ({team.mission} needs a {kind} target)")
    found = [t for t in s.targets if t.id == team.target]
    if not found:
        raise bad(f"{where}.target", f"unknown target {team.target!r}")
    if found[0].kind != kind:
        raise bad(f"{where}.target", f"{team.mission} needs a {kind} target, {team.target!r} is {found[0].kind}")


TEAM_COMPOSITION: dict[str, tuple[dict[str, tuple[int, int]], tuple[int, int]]] = {
    "SSS": ({"striker": (1, 1), "left_flanker": (1, 1), "right_flanker": (1, 1), "decoy": (1, 1)}, (4, 4)),
    "ASS": ({"attacker": (1, 1), "left_flanker": (1, 1), "right_flanker": (1, 1), "decoy": (1, 1)}, (4, 4)),
    "EPS": ({"penetrator": (1, 1), "escort": (1, 3)}, (2, 4)),
    "Recon": ({"recon": (2, 6)}, (2, 6)),
    "NM": ({"nm": (1, 1)}, (1, 1)),
}
"""Mission -> (role -> (min, max) count, (min, max) team size)."""


def _validate_composition(team: TeamSpec, where: str, bad: Any) -> None:
    roles, (lo, hi) = TEAM_COMPOSITION[team.mission]
    if not lo <= len(team.aircraft) <= hi:
        raise bad(f"{where}.aircraft", f"{team.mission} teams have {lo}..{hi} aircraft, got {len(team.aircraft)}")
    for role, (rlo, rhi) in roles.items():
        n = sum(a.role == role for a in team.aircraft)
        if not rlo <= n <= rhi:
            raise bad(f"{where}.aircraft", f"{team.mission} teams have {rlo}..{rhi} {role}, got {n}")


def _validate_params(team: TeamSpec, where: str, bad: Any) -> None:
    p = team.params
    pw = f"{where}.params"
    for f in dataclasses.fields(p):
        value = getattr(p, f.name)
        if isinstance(value, float) and f.name.endswith(("_m", "_s")) and value <= 0:
            raise bad(f"{pw}.{f.name}", f"must be positive, got {value}")
    if isinstance(p, (StrikeParams, EscortParams)):
        if not p.wez_range_m < p.attack_range_m < p.separate_range_m:
            raise bad(f"{pw}.attack_range_m", "ranges must satisfy wez_range_m < attack_range_m < separate_range_m")
    if isinstance(p, ReconParams):
        n = len(team.aircraft)
        if not p.track_range_m <= p.sensor_range_m:
            raise bad(f"{pw}.track_range_m", "must not exceed sensor_range_m")
        if not p.track_range_m > p.mean_slot_radius_m(n):
            raise bad(f"{pw}.track_range_m", f"must exceed the mean slot radius {p.mean_slot_radius_m(n):g} m "
                      "(standoff_m + lanes), or P3 never starts")
        if not p.outer_slot_radius_m(n) < p.sensor_range_m:
            raise bad(f"{pw}.lane_spacing_m",
                      f"the outer lane ({p.outer_slot_radius_m(n):g} m) must stay inside sensor_range_m")
        if not 0.0 < p.slot_arc_deg <= 360.0:
            raise bad(f"{pw}.slot_arc_deg", f"must be within (0, 360], got {p.slot_arc_deg}")
    if isinstance(p, NoMissionParams) and p.pattern not in NM_PATTERNS:
        raise bad(f"{pw}.pattern", f"unknown pattern {p.pattern!r} (expected one of: {', '.join(NM_PATTERNS)})")


# --- writing -------------------------------------------------------------------------------------


def scenario_to_toml(s: Scenario) -> str:
    """The explicit scenario as TOML text (what ``load_scenario`` reads back identically)."""
    return f"# mrtgn explicit scenario {s.id}\n" + dumps_toml(s.to_dict())


def dumps_toml(doc: Mapping[str, Any]) -> str:
    """Minimal TOML writer for nested tables, arrays of tables and scalars (no None values)."""
    lines: list[str] = []
    _emit_table(doc, [], lines, is_array_item=False)
    return "\n".join(lines).strip() + "\n"


def _emit_table(table: Mapping[str, Any], prefix: list[str], lines: list[str], is_array_item: bool) -> None:
    scalars = {k: v for k, v in table.items() if not isinstance(v, (dict, list)) or _is_scalar_list(v)}
    if prefix:
        header = ".".join(prefix)
        lines.append("")
        lines.append(f"[[{header}]]" if is_array_item else f"[{header}]")
    for k, v in scalars.items():
        lines.append(f"{k} = {_toml_value(v)}")
    for k, v in table.items():
        if isinstance(v, dict):
            _emit_table(v, prefix + [k], lines, is_array_item=False)
        elif isinstance(v, list) and not _is_scalar_list(v):
            for item in v:
                _emit_table(item, prefix + [k], lines, is_array_item=True)


def _is_scalar_list(v: Any) -> bool:
    return isinstance(v, list) and all(not isinstance(x, (dict, list)) for x in v) and bool(v)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")
