"""Guidance: goals -> :class:`AutopilotCommand`, as pure functions of aircraft states.

A mission behaviour hands each aircraft one *goal* per control step; :func:`guide` turns it into
a heading / altitude / speed command through one dispatch table (goal type -> law), then applies
the minimum-altitude guard to every command. Nothing here touches JSBSim, so each law is tested on
hand-computed geometry.

Conventions: local ENU metres (x east, y north, z altitude MSL); headings are true headings,
clockwise from north, ``heading = atan2(dx, dy)``. The unit vector of heading ``psi`` is
``h = (sin psi, cos psi)`` and the unit vector to its right is ``(cos psi, -sin psi)``.

Notes for choosing goal parameters (measured on the f16 with its gain table):
- turn radius ``R = V^2 / (g tan(bank))`` is ~3.7 km at 250 m/s and 60 deg bank in theory and
  ~4.6 km in practice (the turn carries ~1.6 deg of sideslip), so orbit radii below ~5 km at
  250 m/s are flown as a larger circle;
- a formation leader should turn with a bank margin (``guide(..., max_bank_rad=45 deg)``): a
  wingman on the outside of the turn needs more bank and speed than the leader; with it, 300 m
  slots stay within ~20 m through a 90 deg turn. Slots kilometres to the side cannot be held
  through a turn (the inside one would need a speed far below the envelope).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Mapping, NamedTuple, Union

from mrtgn.sim.aircraft import AircraftState
from mrtgn.sim.autopilot import AutopilotCommand
from mrtgn.sim.frames import wrap_pi

_sin, _cos, _atan2, _hypot = math.sin, math.cos, math.atan2, math.hypot


@dataclass(frozen=True)
class GuidanceConfig:
    """Gains of the guidance laws (shared by every aircraft)."""

    formation_lookahead_m: float = 1500.0  # steer at the slot's track this far ahead of the slot
    formation_speed_gain_per_s: float = 0.05  # speed += k * along-track error (m)
    formation_max_speed_delta_mps: float = 60.0
    orbit_convergence_gain: float = 2.0  # radial correction atan(k (d - R) / R)
    pursuit_max_lead_s: float = 120.0  # cap on the predicted intercept time


class FlyTo(NamedTuple):
    """Fly straight at a point (direct-to steering) at an altitude and speed."""

    x_m: float
    y_m: float
    alt_m: float
    speed_mps: float


class HoldHeading(NamedTuple):
    """Hold a true heading, altitude and speed."""

    heading_rad: float
    alt_m: float
    speed_mps: float


class Formation(NamedTuple):
    """Keep a slot at an offset in the leader's heading frame (forward, right, up; metres).

    The slot moves with the leader: ``v_slot = v_L + omega (forward * r - right * h)`` where
    ``omega`` is the leader's turn rate, ``h`` its heading and ``r`` its right unit vector.
    Steering: head for the point ``formation_lookahead_m`` ahead of the slot along ``v_slot``
    (converges onto the slot's track without overshooting it), with the leader's turn rate fed
    forward near the slot. Speed: the base speed, minus ``omega * right`` (the inside of a turn
    flies slower), plus ``k * along-track error`` (positive when the slot is ahead), clipped, so
    a follower that lags catches up and one that is ahead falls back. Altitude: the leader's
    altitude + ``up_m``.
    """

    leader_id: int
    forward_m: float
    right_m: float
    up_m: float
    base_speed_mps: float


class Pursue(NamedTuple):
    """Lead pursuit of a point moving at constant velocity: head for the predicted intercept
    ``p + v t`` where ``|p + v t - own| = speed t``; pure pursuit when no intercept exists."""

    target_x_m: float
    target_y_m: float
    target_vx_mps: float
    target_vy_mps: float
    alt_m: float
    speed_mps: float


class _OrbitFields(NamedTuple):
    center_x_m: float
    center_y_m: float
    center_vx_mps: float
    center_vy_mps: float
    radius_m: float
    alt_m: float
    speed_mps: float
    clockwise: bool


class Orbit(_OrbitFields):
    """Circle a (moving) centre at a radius, clockwise or counter-clockwise seen from above.

    Vector field: at bearing ``theta`` from the centre and distance ``d``, the desired direction
    relative to the centre is ``theta + s (pi/2 + atan(k (d - R) / R))`` with ``s = +1`` clockwise,
    ``-1`` counter-clockwise (tangent on the circle, inward outside, outward inside). The centre's
    velocity is added so the circle is flown relative to the moving point at ground speed
    ``speed_mps``. Fields: ``center_x_m, center_y_m, center_vx_mps, center_vy_mps, radius_m,
    alt_m, speed_mps, clockwise``.
    """

    __slots__ = ()

    def __new__(cls, *args: Any, **kwargs: Any) -> "Orbit":
        self = super().__new__(cls, *args, **kwargs)
        if not self.radius_m > 0.0:
            raise ValueError(f"orbit radius must be positive, got {self.radius_m}")
        return self


class _WeaveFields(NamedTuple):
    heading_rad: float
    amplitude_rad: float
    period_s: float
    alt_m: float
    speed_mps: float
    phase_rad: float = 0.0


class Weave(_WeaveFields):
    """A decoy / defensive weave: ``heading = base + amplitude sin(2 pi t / period + phase)``,
    with ``t`` the aircraft's own clock, so the manoeuvre is a pure function of the state.
    Fields: ``heading_rad, amplitude_rad, period_s, alt_m, speed_mps, phase_rad = 0``."""

    __slots__ = ()

    def __new__(cls, *args: Any, **kwargs: Any) -> "Weave":
        self = super().__new__(cls, *args, **kwargs)
        if not self.period_s > 0.0:
            raise ValueError(f"weave period must be positive, got {self.period_s}")
        return self


Goal = Union[FlyTo, HoldHeading, Formation, Pursue, Orbit, Weave]
"""Goals are NamedTuples, like :class:`AutopilotCommand`: one is built per aircraft per control
step, and a frozen dataclass costs three times as much to build. A goal equals only a goal of
the same type with the same fields (not a plain tuple, nor another type's same numbers)."""


def _same_goal(self: tuple, other: object) -> bool:
    return type(self) is type(other) and tuple.__eq__(self, other)


def _other_goal(self: tuple, other: object) -> bool:
    return not _same_goal(self, other)


for _goal_type in (FlyTo, HoldHeading, Formation, Pursue, Orbit, Weave):
    _goal_type.__eq__ = _same_goal  # type: ignore[method-assign, assignment]
    _goal_type.__ne__ = _other_goal  # type: ignore[method-assign, assignment]
    _goal_type.__hash__ = tuple.__hash__  # type: ignore[method-assign, assignment]

DEFAULT_CONFIG = GuidanceConfig()


def bearing_rad(from_x_m: float, from_y_m: float, to_x_m: float, to_y_m: float) -> float:
    """True bearing (clockwise from north) from one point to another."""
    return math.atan2(to_x_m - from_x_m, to_y_m - from_y_m)


def _fly_to(goal: FlyTo, own: AircraftState, others, config: GuidanceConfig) -> AutopilotCommand:
    heading = _atan2(goal.x_m - own.x_m, goal.y_m - own.y_m)  # bearing_rad(own -> goal)
    return AutopilotCommand(heading, goal.alt_m, goal.speed_mps)


def _hold_heading(goal: HoldHeading, own, others, config) -> AutopilotCommand:
    return AutopilotCommand(
        heading_rad=wrap_pi(goal.heading_rad), alt_m=goal.alt_m, speed_mps=goal.speed_mps
    )


def formation_slot(goal: Formation, leader: AircraftState) -> tuple[float, float, float]:
    """(x, y, z) of the slot: leader + forward * h + right * r + up, h = leader heading."""
    s, c = math.sin(leader.yaw_rad), math.cos(leader.yaw_rad)
    x = leader.x_m + goal.forward_m * s + goal.right_m * c
    y = leader.y_m + goal.forward_m * c - goal.right_m * s
    return x, y, leader.z_m + goal.up_m


def _formation(
    goal: Formation, own: AircraftState, others: Mapping[int, AircraftState], config
) -> AutopilotCommand:
    try:
        leader = others[goal.leader_id]
    except KeyError:
        raise LookupError(f"formation leader {goal.leader_id} is not an active aircraft") from None
    _, forward, right, up, base_speed = goal
    # formation_slot written out: its sin / cos of the leader's heading are the heading's unit
    # vector below (one per control step and follower, so computed once)
    yaw = leader.yaw_rad
    hx, hy = _sin(yaw), _cos(yaw)  # leader heading unit vector
    slot_x = leader.x_m + forward * hx + right * hy
    slot_y = leader.y_m + forward * hy - right * hx
    slot_z = leader.z_m + up
    rx, ry = hy, -hx  # its right
    # the slot turns with the leader: v_slot = v_leader + omega (forward * right - right * h)
    omega = leader.turn_rate_rad_s
    slot_vx = leader.vx_mps + omega * (forward * rx - right * hx)
    slot_vy = leader.vy_mps + omega * (forward * ry - right * hy)
    slot_heading = _atan2(slot_vx, slot_vy)
    lookahead = config.formation_lookahead_m
    aim_x = slot_x + lookahead * _sin(slot_heading)
    aim_y = slot_y + lookahead * _cos(slot_heading)
    own_x, own_y = own.x_m, own.y_m
    along_track_m = (slot_x - own_x) * hx + (slot_y - own_y) * hy  # > 0: slot is ahead
    delta = config.formation_speed_gain_per_s * along_track_m - omega * right
    limit = config.formation_max_speed_delta_mps
    delta = max(-limit, min(limit, delta))
    # feed the leader's turn rate forward near the slot; far away the heading error dominates
    distance_m = _hypot(slot_x - own_x, slot_y - own_y)
    fade = 1.0 / (1.0 + (distance_m / lookahead) ** 2)
    return AutopilotCommand(_atan2(aim_x - own_x, aim_y - own_y), slot_z, base_speed + delta, None, omega * fade)


def intercept_time_s(rx_m: float, ry_m: float, vx_mps: float, vy_mps: float, speed_mps: float):
    """Smallest t > 0 with |r + v t| = speed t (r: target relative position), or None.

    (v.v - s^2) t^2 + 2 (r.v) t + r.r = 0.
    """
    a = vx_mps * vx_mps + vy_mps * vy_mps - speed_mps * speed_mps
    b = 2.0 * (rx_m * vx_mps + ry_m * vy_mps)
    cc = rx_m * rx_m + ry_m * ry_m
    if abs(a) < 1e-9:  # target as fast as the pursuer: linear equation
        return -cc / b if b < 0 else None
    disc = b * b - 4.0 * a * cc
    if disc < 0:
        return None
    root = math.sqrt(disc)
    candidates = [t for t in ((-b - root) / (2 * a), (-b + root) / (2 * a)) if t > 0]
    return min(candidates) if candidates else None


def _pursue(goal: Pursue, own: AircraftState, others, config: GuidanceConfig) -> AutopilotCommand:
    rx, ry = goal.target_x_m - own.x_m, goal.target_y_m - own.y_m
    t = intercept_time_s(rx, ry, goal.target_vx_mps, goal.target_vy_mps, max(own.speed_mps, 1.0))
    if t is None:
        t = 0.0  # no intercept: pure pursuit
    t = min(t, config.pursuit_max_lead_s)
    heading = _atan2(rx + goal.target_vx_mps * t, ry + goal.target_vy_mps * t)
    return AutopilotCommand(heading, goal.alt_m, goal.speed_mps)


def orbit_command_terms(goal: Orbit, own: AircraftState, config: GuidanceConfig):
    """(heading, turn-rate feed-forward) of the orbit vector field at ``own`` (see :class:`Orbit`).

    The feed-forward is the angular rate of flying the circle relative to the centre, ``s a / R``
    (``a`` the speed relative to the centre), faded by ``cos^2`` of the radial correction angle so
    it only acts near the circle.
    """
    dx, dy = own.x_m - goal.center_x_m, own.y_m - goal.center_y_m
    d = math.hypot(dx, dy)
    theta = math.atan2(dx, dy)  # bearing of own from the centre
    sense = 1.0 if goal.clockwise else -1.0
    correction = math.atan(config.orbit_convergence_gain * (d - goal.radius_m) / goal.radius_m)
    rel = theta + sense * (0.5 * math.pi + correction)
    ux, uy = math.sin(rel), math.cos(rel)
    # ground velocity v_c + a u with |v_c + a u| = speed (a >= 0): fly the circle relative to
    # the moving centre at the commanded ground speed
    vcx, vcy = goal.center_vx_mps, goal.center_vy_mps
    u_dot_v = ux * vcx + uy * vcy
    disc = u_dot_v * u_dot_v - (vcx * vcx + vcy * vcy) + goal.speed_mps * goal.speed_mps
    a = -u_dot_v + math.sqrt(disc) if disc > 0 else goal.speed_mps
    heading = math.atan2(vcx + a * ux, vcy + a * uy)
    turn_rate = sense * a / goal.radius_m * math.cos(correction) ** 2
    return heading, turn_rate


def _orbit(goal: Orbit, own: AircraftState, others, config: GuidanceConfig) -> AutopilotCommand:
    heading, turn_rate = orbit_command_terms(goal, own, config)
    return AutopilotCommand(
        heading_rad=heading, alt_m=goal.alt_m, speed_mps=goal.speed_mps, turn_rate_rad_s=turn_rate
    )


def _weave(goal: Weave, own: AircraftState, others, config) -> AutopilotCommand:
    phase = 2.0 * math.pi * own.time_s / goal.period_s + goal.phase_rad
    offset = goal.amplitude_rad * math.sin(phase)
    return AutopilotCommand(
        heading_rad=wrap_pi(goal.heading_rad + offset), alt_m=goal.alt_m, speed_mps=goal.speed_mps
    )


GuidanceLaw = Callable[
    [Goal, AircraftState, Mapping[int, AircraftState], GuidanceConfig], AutopilotCommand
]

GUIDANCE_LAWS: dict[type, GuidanceLaw] = {
    FlyTo: _fly_to,
    HoldHeading: _hold_heading,
    Formation: _formation,
    Pursue: _pursue,
    Orbit: _orbit,
    Weave: _weave,
}


def guide(
    goal: Goal,
    own: AircraftState,
    others: Mapping[int, AircraftState],
    *,
    min_alt_m: float,
    max_bank_rad: float | None = None,
    config: GuidanceConfig = DEFAULT_CONFIG,
) -> AutopilotCommand:
    """The autopilot command for ``goal``; ``others`` maps agent id -> state (may include own).

    Minimum-altitude guard, applied to every command: the commanded altitude is raised to
    ``min_alt_m`` (altitude MSL; the caller passes terrain elevation + clearance).
    ``max_bank_rad`` tightens the airframe's bank limit for this command, e.g. for the leader of
    a formation, whose followers on the outside of a turn need more bank than the leader to keep
    their slots (same turn rate at a larger radius and speed).
    Raises ``LookupError`` when a :class:`Formation` leader is not in ``others``.
    """
    try:
        law = GUIDANCE_LAWS[type(goal)]
    except KeyError:
        raise TypeError(f"no guidance law for goal type {type(goal).__name__}") from None
    command = law(goal, own, others, config)
    if command.alt_m < min_alt_m or max_bank_rad is not None:
        command = AutopilotCommand(
            heading_rad=command.heading_rad,
            alt_m=max(command.alt_m, min_alt_m),
            speed_mps=command.speed_mps,
            max_bank_rad=max_bank_rad,
            turn_rate_rad_s=command.turn_rate_rad_s,
        )
    return command
