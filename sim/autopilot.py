"""Heading / altitude / speed holds onto the f16 fly-by-wire FCS commands.

The f16 model has no autopilot; its FCS turns ``fcs/aileron-cmd-norm`` into a roll-rate demand
(``p = aileron / 0.31821`` rad/s) and ``fcs/elevator-cmd-norm`` into a pitch-rate demand
(``q = -elevator / 6.2`` rad/s; negative is nose up), each closed by the FCS's own PID. This
module is the cascade on top, one loop per axis:

- lateral: heading error -> turn rate ``psi_dot = ff + k_psi * err`` -> coordinated bank
  ``phi_cmd = atan(V psi_dot / g)`` (clipped to the bank limit and to the load-factor limit
  ``acos(1 / n_max)``) -> roll rate ``p = k_phi e + k_i int(e)`` -> aileron, with the bank
  error taken against the bank predicted ``roll_lead_s`` ahead, ``e = phi_cmd - (phi + T p)``
  (lead/damping: the roll response lags the FCS demand, and without the lead roll-ins overshot
  to ~70 deg at 10-12 km). The integral is needed because the f16 over-banks in a turn (the
  FCS yaw damper leaves ~2 deg of sideslip) and a P loop settles ~5 deg past the bank limit; it
  is reset whenever ``|e|`` leaves a 10 deg window, since the bias that held one bank is the
  wrong one after a reversal.
- vertical: altitude error -> climb rate ``vz = k_h err`` -> flight-path angle
  ``gamma_cmd = asin(vz / V)`` -> flight-path rate ``gamma_dot = k_g e + k_i int(e)`` -> load
  factor ``n = (cos gamma + V gamma_dot / g) / cos phi`` (clipped to ``[-1, n_max]``) ->
  body pitch rate ``q = g / V (n - cos gamma cos phi)`` -> elevator. The ``1 / cos phi`` term is
  the turn compensation: a level turn at bank phi needs ``n = 1 / cos phi`` and
  ``q = g / V sin phi tan phi`` without any altitude error building up first.
- speed: PI on true-airspeed error around the trimmed throttle.
- envelope: altitude and speed targets are clipped to the airframe's envelope.
- coordination: rudder feed-forward of the steady-turn yaw rate ``r = g sin(phi) / V``.

Rate choice: the cascade runs at the 10 Hz control rate, not the 60 Hz physics rate. The FCS
already closes the fast roll-rate and pitch-rate loops at the physics rate, so the outer loops
here only have time constants of ~0.5 s (bank) and slower. Measured on the f16 (pinned by
``test_control_rate_10hz_flies_like_60hz``): a 90 deg turn, a 170 deg turn, a 1 km climb and
descent and +-50 m/s speed changes flown at 10 Hz and at 60 Hz stay within 0.2 deg and 1 m of each
other, while at 10 Hz the whole control stack costs ~45 % of the physics time
(``bench/README.md``) instead of six times that.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from mrtgn.sim.airframes import AirframeSpec

G_MPS2 = 9.80665
TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class AutopilotCommand:
    """What guidance asks for: a true heading (rad, clockwise from north), an altitude (m MSL),
    a true airspeed (m/s), optionally a tighter bank limit than the airframe's, and optionally a
    turn-rate feed-forward (rad/s, positive = turning right/clockwise) for laws whose heading
    keeps moving (an orbit): without it the heading loop must lag by ``psi_dot / k_psi`` to turn.
    """

    heading_rad: float
    alt_m: float
    speed_mps: float
    max_bank_rad: float | None = None
    turn_rate_rad_s: float = 0.0


class FcsCommand(NamedTuple):
    """Normalised FCS inputs written to JSBSim (``fcs/*-cmd-norm``); a NamedTuple because one is
    built per aircraft per control step."""

    aileron_norm: float
    elevator_norm: float
    rudder_norm: float
    throttle_norm: float


def _clip(value: float, low: float, high: float) -> float:
    return low if value < low else high if value > high else value


class Autopilot:
    """The heading/altitude/speed cascade for one aircraft (state: three integrators and the
    previous roll sample)."""

    def __init__(self, spec: AirframeSpec):
        self.spec = spec
        self.gains = spec.gains
        # a level turn at the load-factor limit banks at most acos(1 / n_max)
        self._load_bank_limit_rad = math.acos(1.0 / spec.max_load_factor_g)
        self.reset()

    def reset(self, trim_throttle_norm: float = 0.5) -> None:
        """Clear the integrators; the throttle PI is centred on the trimmed throttle."""
        self._trim_throttle_norm = trim_throttle_norm
        self._gamma_integral_rad_s = 0.0
        self._bank_integral_rad_s = 0.0
        self._previous_roll_rad: float | None = None
        self._speed_integral_mps_s = 0.0

    def bank_limit_rad(self, command: AutopilotCommand) -> float:
        limit = min(self.spec.max_bank_rad, self._load_bank_limit_rad)
        if command.max_bank_rad is not None:
            limit = min(limit, command.max_bank_rad)
        return limit

    def update(self, state, command: AutopilotCommand, dt_s: float) -> FcsCommand:
        """One control step: ``state`` is an :class:`~mrtgn.sim.aircraft.AircraftState`."""
        g = self.gains
        speed = max(state.speed_mps, 1.0)
        roll = state.roll_rad

        # lateral: heading -> turn rate -> bank -> roll rate -> aileron
        heading_error = math.remainder(command.heading_rad - state.yaw_rad, TWO_PI)  # [-pi, pi]
        turn_rate = _clip(
            command.turn_rate_rad_s + g.heading_to_turn_rate_per_s * heading_error,
            -g.max_turn_rate_rad_s,
            g.max_turn_rate_rad_s,
        )
        bank_limit = self.bank_limit_rad(command)
        bank_cmd = _clip(math.atan(speed * turn_rate / G_MPS2), -bank_limit, bank_limit)
        # lead: compare the bank command with the bank ``roll_lead_s`` ahead (roll rate from the
        # last control step), so the roll-in stops before the lagging roll response overshoots
        if self._previous_roll_rad is None:
            roll_rate_est = 0.0
        else:
            roll_rate_est = math.remainder(roll - self._previous_roll_rad, TWO_PI) / dt_s
        self._previous_roll_rad = roll
        bank_error = bank_cmd - (roll + g.roll_lead_s * roll_rate_est)
        if abs(bank_error) < g.bank_integral_window_rad:
            self._bank_integral_rad_s += bank_error * dt_s
        else:
            # a roll-in or reversal: the aileron bias that held the old bank (the f16 over-banks
            # in a turn) is the wrong one for the new bank, so start the integral afresh
            self._bank_integral_rad_s = 0.0
        roll_rate = _clip(
            g.bank_to_roll_rate_per_s * bank_error
            + g.bank_integral_per_s * self._bank_integral_rad_s,
            -g.max_roll_rate_rad_s,
            g.max_roll_rate_rad_s,
        )
        aileron = _clip(g.roll_rate_to_aileron_norm * roll_rate, -1.0, 1.0)

        # vertical: altitude -> climb rate -> flight path -> load factor -> pitch rate -> elevator
        # envelope protection: targets outside the airframe's envelope are flown at its edge
        spec = self.spec
        alt_target = _clip(command.alt_m, spec.min_alt_m, spec.max_alt_m)
        speed_target = _clip(command.speed_mps, spec.min_speed_mps, spec.max_speed_mps)
        climb_rate = _clip(
            g.alt_to_climb_rate_per_s * (alt_target - state.z_m),
            -g.max_descent_rate_mps,
            g.max_climb_rate_mps,
        )
        gamma_cmd = _clip(
            math.asin(_clip(climb_rate / speed, -1.0, 1.0)),
            -g.max_flight_path_rad,
            g.max_flight_path_rad,
        )
        gamma = math.asin(_clip(state.vz_mps / speed, -1.0, 1.0))
        gamma_error = gamma_cmd - gamma
        gamma_rate = g.gamma_to_pitch_rate_per_s * gamma_error + g.gamma_integral_per_s * (
            self._gamma_integral_rad_s
        )
        cos_gamma = math.cos(gamma)
        cos_roll = max(math.cos(roll), 0.2)  # past ~78 deg bank the 1/cos term is meaningless
        load = (cos_gamma + speed * gamma_rate / G_MPS2) / cos_roll
        load_limited = _clip(load, -1.0, self.spec.max_load_factor_g)
        if load_limited == load:  # anti-windup: integrate only while the load is unsaturated
            self._gamma_integral_rad_s += gamma_error * dt_s
        pitch_rate = G_MPS2 / speed * (load_limited - cos_gamma * cos_roll)
        elevator = _clip(-g.pitch_rate_to_elevator_norm * pitch_rate, -1.0, 1.0)

        # speed: PI around the trimmed throttle
        speed_error = speed_target - state.speed_mps
        throttle_raw = (
            self._trim_throttle_norm
            + g.speed_to_throttle_per_mps * speed_error
            + g.speed_integral_per_mps_s * self._speed_integral_mps_s
        )
        throttle = _clip(throttle_raw, g.throttle_min_norm, g.throttle_max_norm)
        if throttle == throttle_raw:
            self._speed_integral_mps_s += speed_error * dt_s

        # turn coordination: feed the steady-turn yaw rate r = g sin(phi) / V forward, so the
        # FCS yaw damper does not fight the turn (computed from the bank, not the measured r, so
        # the damper still damps the dutch roll)
        turn_yaw_rate = G_MPS2 * math.sin(roll) / speed
        rudder = _clip(-g.turn_yaw_rate_to_rudder_norm * turn_yaw_rate, -1.0, 1.0)

        return FcsCommand(aileron, elevator, rudder, throttle)
