"""Per-airframe flight envelope and autopilot gain table: the one registry of flyable models.

An airframe is flown only if it has a tuned entry here. JSBSim ships many jets, but the notes in
``shared/notes/jsbsim.md`` show that only the f16 and f15 trim across the envelope, and that gains
tuned on the f16's fly-by-wire FCS do not transfer to other models. So an unknown airframe is
refused with a clear error rather than flown badly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mrtgn.errors import MrtgnError


@dataclass(frozen=True)
class AutopilotGains:
    """Gains of the heading / altitude / speed cascade (see :mod:`mrtgn.sim.autopilot`).

    Units are in the names; "per_s" gains turn an error into a rate (1 / time constant).
    """

    # heading -> turn rate -> bank
    heading_to_turn_rate_per_s: float  # psi_dot_cmd = k * heading error
    max_turn_rate_rad_s: float
    # bank -> roll-rate command (the f16 FCS aileron input is a normalised roll-rate demand)
    bank_to_roll_rate_per_s: float
    roll_lead_s: float  # bank error taken at the bank predicted this far ahead (damping)
    bank_integral_per_s: float  # integral action: holds the bank against the turn's sideslip roll
    bank_integral_window_rad: float  # integrate only while |bank error| is below this
    max_roll_rate_rad_s: float
    roll_rate_to_aileron_norm: float  # FCS normalisation: aileron-cmd-norm = k * p (rad/s)
    # altitude -> climb rate -> flight-path angle -> load factor -> pitch rate -> elevator
    alt_to_climb_rate_per_s: float  # vz_cmd = k * altitude error
    max_climb_rate_mps: float
    max_descent_rate_mps: float
    max_flight_path_rad: float  # |gamma_cmd| limit
    gamma_to_pitch_rate_per_s: float  # gamma_dot_cmd = k * (gamma_cmd - gamma)
    gamma_integral_per_s: float  # integral action on the flight-path error (trim drift, turns)
    pitch_rate_to_elevator_norm: float  # FCS: elevator-cmd-norm = -k * q_cmd (nose up negative)
    # speed -> throttle (PI around the trimmed throttle)
    speed_to_throttle_per_mps: float
    speed_integral_per_mps_s: float
    throttle_min_norm: float
    throttle_max_norm: float
    # turn coordination: the f16 FCS yaw damper (rudder ~ 100 r, no washout) opposes the steady
    # yaw rate of a turn and holds ~2.5 deg of sideslip; rudder_cmd = -k * r_turn reduces it
    turn_yaw_rate_to_rudder_norm: float


@dataclass(frozen=True)
class AirframeSpec:
    """Flight envelope that scenarios are validated against, plus the airframe's gain table."""

    name: str  # JSBSim model name
    min_speed_mps: float  # true airspeed
    max_speed_mps: float
    min_alt_m: float  # MSL
    max_alt_m: float
    max_bank_rad: float
    max_load_factor_g: float
    gains: AutopilotGains


F16_GAINS = AutopilotGains(
    heading_to_turn_rate_per_s=0.6,
    max_turn_rate_rad_s=math.radians(12.0),
    bank_to_roll_rate_per_s=2.0,
    roll_lead_s=0.5,
    bank_integral_per_s=1.0,
    bank_integral_window_rad=math.radians(10.0),
    max_roll_rate_rad_s=math.radians(60.0),
    roll_rate_to_aileron_norm=0.31821,
    alt_to_climb_rate_per_s=0.15,
    max_climb_rate_mps=60.0,
    max_descent_rate_mps=50.0,
    max_flight_path_rad=math.radians(15.0),
    gamma_to_pitch_rate_per_s=1.0,
    gamma_integral_per_s=0.2,
    pitch_rate_to_elevator_norm=6.2,
    speed_to_throttle_per_mps=0.02,
    speed_integral_per_mps_s=0.004,
    throttle_min_norm=0.05,
    throttle_max_norm=1.0,
    # measured in a 60 deg, 250 m/s turn: k = 0 -> 2.4 deg sideslip, 20 -> 1.6 deg; from ~35 on
    # the rudder command saturates at -1 (1.4 deg), so 20 keeps it proportional
    turn_yaw_rate_to_rudder_norm=20.0,
)

AIRFRAMES: dict[str, AirframeSpec] = {
    # Envelope measured with this gain table (trim, then a 90 deg turn and a 180 deg reversal at
    # 60 deg bank, 60 s): on a grid of 100..12000 m x 150..400 m/s every point from 100 m to
    # 10 km at 150..300 m/s trims and holds altitude within 14 m with bank <= 65 deg; 350 m/s
    # and faster does not trim below 5 km (thrust-limited: "udot doesn't appear to be
    # trimmable"), and at 12 km 150 m/s sags ~280 m in the turn.
    "f16": AirframeSpec(
        name="f16",
        min_speed_mps=150.0,
        max_speed_mps=300.0,
        min_alt_m=100.0,
        max_alt_m=10000.0,
        max_bank_rad=math.radians(60.0),
        max_load_factor_g=5.0,
        gains=F16_GAINS,
    ),
}


def airframe_spec(name: str, *, path=None, field: str | None = "airframe") -> AirframeSpec:
    """The tuned spec of ``name``; any airframe without a gain table is refused."""
    try:
        return AIRFRAMES[name]
    except KeyError:
        known = ", ".join(sorted(AIRFRAMES))
        raise MrtgnError(
            f"airframe '{name}' has no tuned gain table; known: {known}", path=path, field=field
        ) from None
