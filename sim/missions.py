"""Mission behaviours: one class per intent; role + phase -> guidance goal.

Each team is driven by one :class:`Mission` instance. Every control tick the world calls
:meth:`Mission.update` (advances the team's phase state machine on *events*: the lead's range to
the target, an aircraft entering the weapon-engagement zone (WEZ), the target detected) and then
:meth:`Mission.goal` for each active member. Phases never advance on clock time, so their timing
follows the geometry of each scenario.

Geometry conventions: local ENU metres, headings clockwise from north. A team's *approach axis*
is the bearing from its lead's initial position to the target's initial position; its right-hand
normal points to the right of that axis (``left_flanker`` goes to -normal, ``right_flanker`` to
+normal).

Registry: :data:`MISSIONS` maps intent name -> class; the world never dispatches on names itself.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, ClassVar, Mapping

import numpy as np

from mrtgn.labels import PHASE_NONE
from mrtgn.sim.airframes import airframe_spec
from mrtgn.sim.frames import wrap_pi
from mrtgn.sim.guidance import FlyTo, Formation, HoldHeading, Orbit, Pursue, Weave
from mrtgn.sim.scenario import AircraftSpec, NoMissionParams, TargetSpec, TeamSpec

# --- targets ----------------------------------------------------------------------------------


class TargetTrack:
    """A target on a straight line at constant speed: ``p(t) = p0 + v t`` (z = 0, sea/ground)."""

    def __init__(self, spec: TargetSpec):
        self.spec = spec
        heading = math.radians(spec.heading_deg)
        self.vx_mps = spec.speed_mps * math.sin(heading)
        self.vy_mps = spec.speed_mps * math.cos(heading)

    def position(self, time_s: float) -> tuple[float, float]:
        return self.spec.x_m + self.vx_mps * time_s, self.spec.y_m + self.vy_mps * time_s


@dataclass(frozen=True)
class MissionEvent:
    time_s: float
    agent_id: int
    kind: str  # phase | detect | engage
    target: str = ""
    detail: str = ""


# --- geometry helpers -------------------------------------------------------------------------


def bearing_rad(x0: float, y0: float, x1: float, y1: float) -> float:
    """True bearing (clockwise from north) from (x0, y0) to (x1, y1)."""
    return math.atan2(x1 - x0, y1 - y0)


def offset_point(x: float, y: float, heading_rad: float, forward_m: float, right_m: float) -> tuple[float, float]:
    """The point ``forward_m`` ahead and ``right_m`` to the right of (x, y) facing ``heading_rad``."""
    s, c = math.sin(heading_rad), math.cos(heading_rad)
    return x + forward_m * s + right_m * c, y + forward_m * c - right_m * s


def _dist(state: Any, point: tuple[float, float]) -> float:
    return math.hypot(state.x_m - point[0], state.y_m - point[1])


# --- the base class ---------------------------------------------------------------------------


class Mission:
    """Phase state machine + role goals of one team.

    Subclasses set ``intent``, map roles to goal methods in ``_goal_methods`` and implement
    ``_next_phase``; the base class does the bookkeeping (phase events, engagements).
    """

    intent: ClassVar[str]
    engaging_roles: ClassVar[tuple[str, ...]] = ()
    first_phase: ClassVar[int] = 1
    last_phase: ClassVar[int] = 3

    def __init__(self, team: TeamSpec, target: TargetTrack | None, rng: np.random.Generator):
        self.team = team
        self.params = team.params
        self.target = target
        self.rng = rng
        self.roles: dict[int, str] = {a.id: a.role for a in team.aircraft}
        self.specs: dict[int, AircraftSpec] = {a.id: a for a in team.aircraft}
        lead = next(a for a in team.aircraft if a.role == self.params.lead_role)
        self.lead_id = lead.id
        self.cruise_alt_m = lead.alt_m
        self.cruise_speed_mps = lead.speed_mps
        self.phase = self.first_phase
        self.phase_start_s: dict[int, float] = {self.first_phase: 0.0}
        self.engaged: dict[int, tuple[float, float]] = {}  # agent -> (time, heading at engagement)
        envelope = airframe_spec(lead.airframe)
        self._speed_range = (envelope.min_speed_mps, envelope.max_speed_mps)
        self._alt_range = (envelope.min_alt_m + 200.0, envelope.max_alt_m)
        self._goal_methods: dict[str, Callable[[int, Any, float, Mapping[int, Any]], Any]] = {}

    # ---- events
    def update(self, time_s: float, states: Mapping[int, Any]) -> list[MissionEvent]:
        """Advance the phase machine (at most one phase per tick) and record engagements."""
        events: list[MissionEvent] = []
        members = {i: s for i, s in states.items() if i in self.roles}
        if not members:
            return events
        new_phase = self._next_phase(time_s, members, events) if self.phase < self.last_phase else self.phase
        if new_phase != self.phase:
            for agent_id in sorted(members):
                events.append(MissionEvent(time_s, agent_id, "phase", self._target_id, f"{self.phase}->{new_phase}"))
            self.phase = new_phase
            self.phase_start_s[new_phase] = time_s
        if self.phase == 3 and self.target is not None:
            target_xy = self.target.position(time_s)
            for agent_id in sorted(members):
                if agent_id in self.engaged or self.roles[agent_id] not in self.engaging_roles:
                    continue
                r = _dist(members[agent_id], target_xy)
                if r <= self.params.wez_range_m:
                    self.engaged[agent_id] = (time_s, members[agent_id].yaw_rad)
                    events.append(MissionEvent(time_s, agent_id, "engage", self._target_id,
                                               f"role={self.roles[agent_id]} range_m={r:.0f}"))
        return events

    def _next_phase(self, time_s: float, members: Mapping[int, Any], events: list[MissionEvent]) -> int:
        raise NotImplementedError

    @property
    def _target_id(self) -> str:
        return "" if self.target is None else self.target.spec.id

    # ---- goals
    def goal(self, agent_id: int, time_s: float, states: Mapping[int, Any]) -> Any:
        """The guidance goal of ``agent_id`` for the current phase."""
        return self._goal_methods[self.roles[agent_id]](agent_id, states[agent_id], time_s, states)

    # ---- shared pieces
    def _lead_range_m(self, time_s: float, members: Mapping[int, Any]) -> float:
        """Range from the lead to the target; the team centroid's when the lead is not active."""
        tx, ty = self.target.position(time_s)
        if self.lead_id in members:
            return _dist(members[self.lead_id], (tx, ty))
        cx = sum(s.x_m for s in members.values()) / len(members)
        cy = sum(s.y_m for s in members.values()) / len(members)
        return math.hypot(cx - tx, cy - ty)

    def _speed(self, speed_mps: float) -> float:
        lo, hi = self._speed_range
        return min(max(speed_mps, lo), hi)

    def _attack_or_egress(self, agent_id: int, time_s: float, alt_m: float, side: float) -> Any:
        """Fly at the target until engaged, then break away by ``egress_turn_deg`` to ``side``."""
        if agent_id in self.engaged:
            _, heading = self.engaged[agent_id]
            return HoldHeading(heading_rad=wrap_pi(heading + side * math.radians(self.params.egress_turn_deg)),
                               alt_m=alt_m, speed_mps=self.cruise_speed_mps)
        return self._pursue_target(time_s, alt_m, self.cruise_speed_mps)

    def _pursue_target(self, time_s: float, alt_m: float, speed_mps: float) -> Any:
        """Lead pursuit of the target (pure direct-to for a static one)."""
        tx, ty = self.target.position(time_s)
        return Pursue(target_x_m=tx, target_y_m=ty, target_vx_mps=self.target.vx_mps,
                      target_vy_mps=self.target.vy_mps, alt_m=alt_m, speed_mps=speed_mps)

    def _target_orbit(self, time_s: float, radius_m: float, alt_m: float, speed_mps: float, clockwise: bool) -> Any:
        tx, ty = self.target.position(time_s)
        return Orbit(center_x_m=tx, center_y_m=ty, center_vx_mps=self.target.vx_mps,
                     center_vy_mps=self.target.vy_mps, radius_m=radius_m, alt_m=alt_m,
                     speed_mps=speed_mps, clockwise=clockwise)


class RangePhasedMission(Mission):
    """Phases driven by the lead's range to the target: P1 -> P2 at ``separate_range_m``,
    P2 -> P3 at ``attack_range_m`` (SSS, ASS, EPS)."""

    def _next_phase(self, time_s: float, members: Mapping[int, Any], events: list[MissionEvent]) -> int:
        r = self._lead_range_m(time_s, members)
        if self.phase == 1 and r <= self.params.separate_range_m:
            return 2
        if self.phase == 2 and r <= self.params.attack_range_m:
            return 3
        return self.phase


# --- SSS ----------------------------------------------------------------------------------------


class StrikeMission(RangePhasedMission):
    """SSS. P1: formation on the striker toward the target. P2: the striker holds the approach
    axis, the flankers fly to points ``flank_offset_m`` either side of the axis, 0.75 x the
    attack range short of the target (far enough along that they reach the WEZ in P3), the
    decoy weaves around a heading ``decoy_divert_deg`` off the axis. P3: striker and
    flankers fly at the target, engage in the WEZ, then break away; the decoy keeps weaving.

    P1 -> P2 when the striker is within ``separate_range_m`` of the target, P2 -> P3 within
    ``attack_range_m``.
    """

    intent = "SSS"
    flank_point_fraction = 0.75  # flankers aim abeam the axis at this fraction of the attack range
    engaging_roles = ("striker", "left_flanker", "right_flanker")
    _formation_slots: ClassVar[dict[str, tuple[float, float, float]]] = {
        # role -> (right, back, up) in units of formation_spacing_m
        "left_flanker": (-1.0, 1.0, 0.0),
        "right_flanker": (1.0, 1.0, 0.0),
        "decoy": (0.0, 2.0, 0.4),
    }

    def __init__(self, team: TeamSpec, target: TargetTrack | None, rng: np.random.Generator):
        super().__init__(team, target, rng)
        lead = self.specs[self.lead_id]
        tx, ty = target.position(0.0)
        self.axis_rad = bearing_rad(lead.x_m, lead.y_m, tx, ty)
        self.decoy_side = 1.0 if rng.random() < 0.5 else -1.0
        self._goal_methods = {
            self.params.lead_role: self._lead_goal,
            "left_flanker": self._flanker_goal,
            "right_flanker": self._flanker_goal,
            "decoy": self._decoy_goal,
        }


    def _lead_alt_m(self) -> float:
        return self.cruise_alt_m

    def _lead_goal(self, agent_id: int, state: Any, time_s: float, states: Mapping[int, Any]) -> Any:
        return self._attack_or_egress(agent_id, time_s, self._lead_alt_m(), side=1.0)

    def _flanker_side(self, agent_id: int) -> float:
        return -1.0 if self.roles[agent_id] == "left_flanker" else 1.0

    def _formation(self, agent_id: int, time_s: float) -> Any:
        right, back, up = self._formation_slots[self.roles[agent_id]]
        spacing = self.params.formation_spacing_m
        return Formation(leader_id=self.lead_id, forward_m=-back * spacing, right_m=right * spacing,
                         up_m=up * spacing, base_speed_mps=self.cruise_speed_mps)

    def _flanker_goal(self, agent_id: int, state: Any, time_s: float, states: Mapping[int, Any]) -> Any:
        side = self._flanker_side(agent_id)
        if self.phase == 1:
            if self.lead_id in states:
                return self._formation(agent_id, time_s)
            tx, ty = self.target.position(time_s)
            return FlyTo(x_m=tx, y_m=ty, alt_m=self.cruise_alt_m, speed_mps=self.cruise_speed_mps)
        if self.phase == 2:
            tx, ty = self.target.position(time_s)
            fx, fy = offset_point(tx, ty, self.axis_rad, -self.flank_point_fraction * self.params.attack_range_m,
                                  side * self.params.flank_offset_m)
            return FlyTo(x_m=fx, y_m=fy, alt_m=self.cruise_alt_m, speed_mps=self._speed(self.cruise_speed_mps * 1.05))
        return self._attack_or_egress(agent_id, time_s, self.cruise_alt_m, side=side)

    def _decoy_goal(self, agent_id: int, state: Any, time_s: float, states: Mapping[int, Any]) -> Any:
        if self.phase == 1 and self.lead_id in states:
            return self._formation(agent_id, time_s)
        p = self.params
        return Weave(heading_rad=wrap_pi(self.axis_rad + self.decoy_side * math.radians(p.decoy_divert_deg)),
                     amplitude_rad=math.radians(p.decoy_weave_deg), period_s=p.decoy_weave_period_s,
                     alt_m=self.cruise_alt_m, speed_mps=self._speed(self.cruise_speed_mps * 1.1))


class AntiShipMission(StrikeMission):
    """ASS: the SSS geometry against a ship, but the attacker (the lead) descends to the
    sea-skimming ``low_alt_m`` from P2 on and runs in low in P3."""

    intent = "ASS"
    engaging_roles = ("attacker", "left_flanker", "right_flanker")

    def _lead_alt_m(self) -> float:
        return self.params.low_alt_m if self.phase >= 2 else self.cruise_alt_m



# --- EPS ----------------------------------------------------------------------------------------


class EscortMission(RangePhasedMission):
    """EPS. P1: escorts in close formation on the penetrator. P2: escorts move out to protective
    stations ``station_distance_m`` from it (left abeam, right abeam, behind and above). P3: the
    penetrator flies at the target and engages in the WEZ, then breaks away; the escorts stop
    their approach and orbit the target at ``standoff_m``, each staying on its own side of the
    penetrator's run (left escort clockwise, right and rear escorts counter-clockwise, seen from
    above). They start the orbit at the P3 event, still outside the standoff, because an f16
    needs ~3 km to turn: switching on reaching the standoff would carry them deep inside it.

    P1 -> P2 when the penetrator is within ``separate_range_m`` of the target, P2 -> P3 within
    ``attack_range_m``.
    """

    intent = "EPS"
    engaging_roles = ("penetrator",)
    # escort slot -> (right, back, up) offsets; close formation in units of formation_spacing_m,
    # stations in units of station_distance_m
    _close_slots = ((-1.0, 1.0, 0.0), (1.0, 1.0, 0.0), (0.0, 2.0, 0.4))
    _station_slots = ((-1.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.3))
    _orbit_clockwise = (True, False, False)

    def __init__(self, team: TeamSpec, target: TargetTrack | None, rng: np.random.Generator):
        super().__init__(team, target, rng)
        escorts = sorted(a.id for a in team.aircraft if a.role == "escort")
        self.slot = {agent_id: k for k, agent_id in enumerate(escorts)}
        self._goal_methods = {"penetrator": self._penetrator_goal, "escort": self._escort_goal}


    def _penetrator_goal(self, agent_id: int, state: Any, time_s: float, states: Mapping[int, Any]) -> Any:
        return self._attack_or_egress(agent_id, time_s, self.cruise_alt_m, side=1.0)

    def _escort_goal(self, agent_id: int, state: Any, time_s: float, states: Mapping[int, Any]) -> Any:
        p = self.params
        k = self.slot[agent_id]
        tx, ty = self.target.position(time_s)
        if self.phase == 3:
            return self._target_orbit(time_s, p.standoff_m, self.cruise_alt_m, self.cruise_speed_mps,
                                      self._orbit_clockwise[k])
        if self.lead_id not in states:
            return FlyTo(x_m=tx, y_m=ty, alt_m=self.cruise_alt_m, speed_mps=self.cruise_speed_mps)
        if self.phase == 1:
            slots, scale = self._close_slots, p.formation_spacing_m
        else:
            slots, scale = self._station_slots, p.station_distance_m
        right, back, up = slots[k]
        return Formation(leader_id=self.lead_id, forward_m=-back * scale, right_m=right * scale, up_m=up * scale,
                         base_speed_mps=self.cruise_speed_mps)


# --- Recon ---------------------------------------------------------------------------------------


def recon_lane(k: int, n: int) -> int:
    """Orbit lane of slot ``k`` of ``n``: 0 in the middle of the arc, +1 per step outwards."""
    return int(math.floor(abs(k - (n - 1) / 2.0)))


class ReconMission(Mission):
    """Recon. P1: search, each aircraft on its own heading of a fan ``spread_deg`` wide around
    the team's mean initial heading (trajectories diverge). P1 -> P2 when one aircraft has the
    target within ``sensor_range_m`` (event ``detect``). P2: all converge on the target, each
    on its own *slot*: a point of the circle of radius ``standoff_m`` around the moving target,
    the slots spread evenly over the arc of ``slot_arc_deg`` facing the team (assigned in the
    order the aircraft sit around the target, so no paths cross). P2 -> P3 when the team's mean
    range to the target is below ``track_range_m``. P3: coordinated tracking: the aircraft whose
    slots lie on the counter-clockwise half of the arc orbit the target counter-clockwise, the
    others clockwise, so the two halves fan out around it from the spaced points where they
    joined; within a half, each aircraft flies its own *lane*, a concentric circle
    ``lane_spacing_m`` further out per step away from the middle of the arc, so aircraft orbiting
    the same way never share a circle. Slot ``k`` of ``n`` (in order around the target) is at
    radius ``standoff_m + lane_spacing_m * floor(|k - (n - 1) / 2|)``.

    Why not one orbit per aircraft or one shared circle: an f16 at ~190 m/s needs ~110 s to
    circle a 3.5 km orbit and ~2 km to turn, so small per-aircraft orbits overlap and cross, and
    on one shared circle a single-sense orbit bunches the team where it joins; split senses and
    lanes keep neighbours apart by construction.
    """

    intent = "Recon"

    def __init__(self, team: TeamSpec, target: TargetTrack | None, rng: np.random.Generator):
        super().__init__(team, target, rng)
        ids = sorted(self.roles)
        mean_heading = math.atan2(
            sum(math.sin(math.radians(self.specs[i].heading_deg)) for i in ids),
            sum(math.cos(math.radians(self.specs[i].heading_deg)) for i in ids),
        )
        n = len(ids)
        spread = math.radians(self.params.spread_deg)
        # fan order follows the aircraft's lateral position (left to right across the mean
        # heading), so nobody crosses a teammate's path when the team spreads out
        right = (math.cos(mean_heading), -math.sin(mean_heading))
        left_to_right = sorted(ids, key=lambda i: (self.specs[i].x_m * right[0] + self.specs[i].y_m * right[1], i))
        self.search_heading = {
            agent_id: wrap_pi(mean_heading + spread * (k / (n - 1) - 0.5)) for k, agent_id in enumerate(left_to_right)
        }
        self.slot_angle: dict[int, float] = {}
        self.slot_radius: dict[int, float] = {}
        self.orbit_clockwise: dict[int, bool] = {}
        self.detector: int | None = None
        self._goal_methods = {"recon": self._recon_goal}

    def _next_phase(self, time_s: float, members: Mapping[int, Any], events: list[MissionEvent]) -> int:
        txy = self.target.position(time_s)
        ranges = {i: _dist(s, txy) for i, s in members.items()}
        if self.phase == 1:
            in_range = sorted((r, i) for i, r in ranges.items() if r <= self.params.sensor_range_m)
            if in_range:
                r, self.detector = in_range[0]
                events.append(MissionEvent(time_s, self.detector, "detect", self._target_id, f"range_m={r:.0f}"))
                self._assign_slots(time_s, members)
                return 2
            return 1
        if sum(ranges.values()) / len(ranges) <= self.params.track_range_m:
            return 3
        return 2

    def _assign_slots(self, time_s: float, members: Mapping[int, Any]) -> None:
        """Slots over the arc facing the team, in the aircraft's order around the target."""
        tx, ty = self.target.position(time_s)
        sx = sum(s.x_m for s in members.values()) / len(members)
        sy = sum(s.y_m for s in members.values()) / len(members)
        base = bearing_rad(tx, ty, sx, sy)  # the team's side of the target
        rel = {i: wrap_pi(bearing_rad(tx, ty, s.x_m, s.y_m) - base) for i, s in members.items()}
        order = sorted(self.roles, key=lambda i: (rel.get(i, 0.0), i))
        n = len(order)
        arc = math.radians(self.params.slot_arc_deg)
        self.slot_angle = {i: wrap_pi(base + arc * (k / (n - 1) - 0.5)) for k, i in enumerate(order)}
        self.slot_radius = {i: self.params.standoff_m + self.params.lane_spacing_m * recon_lane(k, n)
                            for k, i in enumerate(order)}
        # the middle slot of an odd team follows the clockwise half
        self.orbit_clockwise = {i: k >= (n - 1) / 2.0 for k, i in enumerate(order)}

    def _slot_point(self, agent_id: int, time_s: float) -> tuple[float, float]:
        tx, ty = self.target.position(time_s)
        a = self.slot_angle[agent_id]
        r = self.slot_radius[agent_id]
        return tx + r * math.sin(a), ty + r * math.cos(a)

    def _recon_goal(self, agent_id: int, state: Any, time_s: float, states: Mapping[int, Any]) -> Any:
        if self.phase == 1:
            return HoldHeading(heading_rad=self.search_heading[agent_id], alt_m=self.cruise_alt_m,
                               speed_mps=self.cruise_speed_mps)
        sx, sy = self._slot_point(agent_id, time_s)
        vx, vy = self.target.vx_mps, self.target.vy_mps
        if self.phase == 3:
            return self._target_orbit(time_s, self.slot_radius[agent_id], self.cruise_alt_m, self.cruise_speed_mps,
                                      clockwise=self.orbit_clockwise[agent_id])
        return Pursue(target_x_m=sx, target_y_m=sy, target_vx_mps=vx, target_vy_mps=vy,
                      alt_m=self.cruise_alt_m, speed_mps=self.cruise_speed_mps)


# --- NM ------------------------------------------------------------------------------------------


class NoMission(Mission):
    """NM: one aircraft, its own team, phase 0, a pattern that ignores everyone else.

    ``transit``: straight along its initial heading with one random dogleg (+-30 deg) at a
    random time; ``wander``: random waypoints (position, altitude, speed) within
    ``area_radius_m`` of its start; ``loiter``: an orbit of ``loiter_radius_m`` around a random
    point ahead of its start, random direction. All randomness comes from the scenario seed.
    """

    intent = "NM"
    first_phase = PHASE_NONE
    last_phase = PHASE_NONE

    def __init__(self, team: TeamSpec, target: TargetTrack | None, rng: np.random.Generator):
        super().__init__(team, target, rng)
        me = self.specs[self.lead_id]
        p: NoMissionParams = self.params
        self.home = (me.x_m, me.y_m)
        heading = math.radians(me.heading_deg)
        self.dogleg_s = float(rng.uniform(10.0, 40.0))
        self.dogleg_rad = math.radians(float(rng.uniform(-30.0, 30.0)))
        cx, cy = offset_point(me.x_m, me.y_m, heading, float(rng.uniform(0.5, 1.5)) * p.loiter_radius_m, 0.0)
        self.loiter = (cx, cy, bool(rng.random() < 0.5))
        self.waypoint = self._new_waypoint()
        self.heading_rad = heading
        self._goal_methods = {"nm": self._pattern_goal}
        self._patterns = {"transit": self._transit, "wander": self._wander, "loiter": self._loiter}

    def _next_phase(self, time_s: float, members: Mapping[int, Any], events: list[MissionEvent]) -> int:
        return self.phase

    def _new_waypoint(self) -> tuple[float, float, float, float]:
        p: NoMissionParams = self.params
        r = p.area_radius_m * math.sqrt(float(self.rng.random()))
        a = float(self.rng.uniform(-math.pi, math.pi))
        lo, hi = self._alt_range
        alt = min(max(self.cruise_alt_m + float(self.rng.uniform(-600.0, 600.0)), lo), hi)
        speed = self._speed(self.cruise_speed_mps + float(self.rng.uniform(-25.0, 25.0)))
        return self.home[0] + r * math.sin(a), self.home[1] + r * math.cos(a), alt, speed

    def _pattern_goal(self, agent_id: int, state: Any, time_s: float, states: Mapping[int, Any]) -> Any:
        return self._patterns[self.params.pattern](state, time_s)

    def _transit(self, state: Any, time_s: float) -> Any:
        heading = self.heading_rad + (self.dogleg_rad if time_s >= self.dogleg_s else 0.0)
        return HoldHeading(heading_rad=wrap_pi(heading), alt_m=self.cruise_alt_m, speed_mps=self.cruise_speed_mps)

    def _wander(self, state: Any, time_s: float) -> Any:
        x, y, alt, speed = self.waypoint
        if math.hypot(state.x_m - x, state.y_m - y) <= self.params.waypoint_capture_m:
            self.waypoint = x, y, alt, speed = self._new_waypoint()
        return FlyTo(x_m=x, y_m=y, alt_m=alt, speed_mps=speed)

    def _loiter(self, state: Any, time_s: float) -> Any:
        cx, cy, clockwise = self.loiter
        return Orbit(center_x_m=cx, center_y_m=cy, center_vx_mps=0.0, center_vy_mps=0.0,
                     radius_m=self.params.loiter_radius_m, alt_m=self.cruise_alt_m,
                     speed_mps=self.cruise_speed_mps, clockwise=clockwise)


MISSIONS: dict[str, type[Mission]] = {
    "SSS": StrikeMission,
    "EPS": EscortMission,
    "ASS": AntiShipMission,
    "Recon": ReconMission,
    "NM": NoMission,
}
"""Intent name -> behaviour class (keys == :data:`mrtgn.labels.INTENT_NAMES`)."""
