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
from typing import NamedTuple

from mrtgn.sim.airframes import AirframeSpec

G_MPS2 = 9.80665
TWO_PI = 2.0 * math.pi
_remainder, _atan, _asin, _sin, _cos = math.remainder, math.atan, math.asin, math.sin, math.cos


class AutopilotCommand(NamedTuple):
    """What guidance asks for: a true heading (rad, clockwise from north), an altitude (m MSL),
    a true airspeed (m/s), optionally a tighter bank limit than the airframe's, and optionally a
    turn-rate feed-forward (rad/s, positive = turning right/clockwise) for laws whose heading
    keeps moving (an orbit): without it the heading loop must lag by ``psi_dot / k_psi`` to turn.
    A NamedTuple, like :class:`FcsCommand`: one is built per aircraft per control step.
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


class Autopilot:
    """The heading/altitude/speed cascade for one aircraft (state: three integrators and the
    previous roll sample).

    :meth:`update` runs once per aircraft per control step, so it reads the gains from one tuple
    of locals and writes each clip out as a conditional expression; every arithmetic expression
    is the one the docstring's laws name, in the same order (the recorded tables are unchanged to
    the last bit by this layout).
    """

    def __init__(self, spec: AirframeSpec):
        self.spec = spec
        self.gains = spec.gains
        # a level turn at the load-factor limit banks at most acos(1 / n_max)
        self._load_bank_limit_rad = math.acos(1.0 / spec.max_load_factor_g)
        self._bank_limit_rad = min(spec.max_bank_rad, self._load_bank_limit_rad)
        g = self.gains
        self._constants = (
            g.heading_to_turn_rate_per_s, g.max_turn_rate_rad_s, g.roll_lead_s, g.bank_integral_window_rad,
            g.bank_to_roll_rate_per_s, g.bank_integral_per_s, g.max_roll_rate_rad_s, g.roll_rate_to_aileron_norm,
            spec.min_alt_m, spec.max_alt_m, spec.min_speed_mps, spec.max_speed_mps,
            g.alt_to_climb_rate_per_s, g.max_descent_rate_mps, g.max_climb_rate_mps, g.max_flight_path_rad,
            g.gamma_to_pitch_rate_per_s, g.gamma_integral_per_s, spec.max_load_factor_g,
            g.pitch_rate_to_elevator_norm, g.speed_to_throttle_per_mps, g.speed_integral_per_mps_s,
            g.throttle_min_norm, g.throttle_max_norm, g.turn_yaw_rate_to_rudder_norm,
        )
        self.reset()

    def reset(self, trim_throttle_norm: float = 0.5) -> None:
        """Clear the integrators; the throttle PI is centred on the trimmed throttle."""
        self._trim_throttle_norm = trim_throttle_norm
        self._gamma_integral_rad_s = 0.0
        self._bank_integral_rad_s = 0.0
        self._previous_roll_rad: float | None = None
        self._speed_integral_mps_s = 0.0

    def bank_limit_rad(self, command: AutopilotCommand) -> float:
        limit = self._bank_limit_rad  # min(airframe bank limit, load-factor bank limit)
        if command.max_bank_rad is not None:
            limit = min(limit, command.max_bank_rad)
        return limit

    def update(self, state, command: AutopilotCommand, dt_s: float) -> FcsCommand:
        """One control step: ``state`` is an :class:`~mrtgn.sim.aircraft.AircraftState`."""
        (k_turn, max_turn, roll_lead, window, k_bank, k_bank_i, max_roll_rate, k_aileron,
         min_alt, max_alt, min_speed, max_speed, k_climb, max_descent, max_climb, max_gamma,
         k_gamma, k_gamma_i, max_load, k_elevator, k_throttle, k_throttle_i, min_throttle, max_throttle,
         k_rudder) = self._constants
        speed = state.speed_mps
        if speed < 1.0:  # max(speed, 1.0), NaN kept
            speed = 1.0
        roll = state.roll_rad

        # lateral: heading -> turn rate -> bank -> roll rate -> aileron
        heading_error = _remainder(command.heading_rad - state.yaw_rad, TWO_PI)  # [-pi, pi]
        turn_rate = command.turn_rate_rad_s + k_turn * heading_error
        turn_rate = -max_turn if turn_rate < -max_turn else max_turn if turn_rate > max_turn else turn_rate
        bank_limit = self._bank_limit_rad
        max_bank = command.max_bank_rad
        if max_bank is not None and max_bank < bank_limit:  # min(limit, command limit)
            bank_limit = max_bank
        bank_cmd = _atan(speed * turn_rate / G_MPS2)
        bank_cmd = -bank_limit if bank_cmd < -bank_limit else bank_limit if bank_cmd > bank_limit else bank_cmd
        # lead: compare the bank command with the bank ``roll_lead_s`` ahead (roll rate from the
        # last control step), so the roll-in stops before the lagging roll response overshoots
        previous_roll = self._previous_roll_rad
        if previous_roll is None:
            roll_rate_est = 0.0
        else:
            roll_rate_est = _remainder(roll - previous_roll, TWO_PI) / dt_s
        self._previous_roll_rad = roll
        bank_error = bank_cmd - (roll + roll_lead * roll_rate_est)
        if abs(bank_error) < window:
            self._bank_integral_rad_s += bank_error * dt_s
        else:
            # a roll-in or reversal: the aileron bias that held the old bank (the f16 over-banks
            # in a turn) is the wrong one for the new bank, so start the integral afresh
            self._bank_integral_rad_s = 0.0
        roll_rate = k_bank * bank_error + k_bank_i * self._bank_integral_rad_s
        roll_rate = (-max_roll_rate if roll_rate < -max_roll_rate
                     else max_roll_rate if roll_rate > max_roll_rate else roll_rate)
        aileron = k_aileron * roll_rate
        aileron = -1.0 if aileron < -1.0 else 1.0 if aileron > 1.0 else aileron

        # vertical: altitude -> climb rate -> flight path -> load factor -> pitch rate -> elevator
        # envelope protection: targets outside the airframe's envelope are flown at its edge
        alt_target = command.alt_m
        alt_target = min_alt if alt_target < min_alt else max_alt if alt_target > max_alt else alt_target
        speed_target = command.speed_mps
        speed_target = (min_speed if speed_target < min_speed
                        else max_speed if speed_target > max_speed else speed_target)
        climb_rate = k_climb * (alt_target - state.z_m)
        climb_rate = (-max_descent if climb_rate < -max_descent
                      else max_climb if climb_rate > max_climb else climb_rate)
        sine = climb_rate / speed
        gamma_cmd = _asin(-1.0 if sine < -1.0 else 1.0 if sine > 1.0 else sine)
        gamma_cmd = -max_gamma if gamma_cmd < -max_gamma else max_gamma if gamma_cmd > max_gamma else gamma_cmd
        sine = state.vz_mps / speed
        gamma = _asin(-1.0 if sine < -1.0 else 1.0 if sine > 1.0 else sine)
        gamma_error = gamma_cmd - gamma
        gamma_rate = k_gamma * gamma_error + k_gamma_i * (self._gamma_integral_rad_s)
        cos_gamma = _cos(gamma)
        cos_roll = _cos(roll)
        if cos_roll < 0.2:  # past ~78 deg bank the 1/cos term is meaningless; max(cos, 0.2)
            cos_roll = 0.2
        load = (cos_gamma + speed * gamma_rate / G_MPS2) / cos_roll
        load_limited = -1.0 if load < -1.0 else max_load if load > max_load else load
        if load_limited == load:  # anti-windup: integrate only while the load is unsaturated
            self._gamma_integral_rad_s += gamma_error * dt_s
        pitch_rate = G_MPS2 / speed * (load_limited - cos_gamma * cos_roll)
        elevator = -k_elevator * pitch_rate
        elevator = -1.0 if elevator < -1.0 else 1.0 if elevator > 1.0 else elevator

        # speed: PI around the trimmed throttle
        speed_error = speed_target - state.speed_mps
        throttle_raw = (
            self._trim_throttle_norm
            + k_throttle * speed_error
            + k_throttle_i * self._speed_integral_mps_s
        )
        throttle = (min_throttle if throttle_raw < min_throttle
                    else max_throttle if throttle_raw > max_throttle else throttle_raw)
        if throttle == throttle_raw:
            self._speed_integral_mps_s += speed_error * dt_s

        # turn coordination: feed the steady-turn yaw rate r = g sin(phi) / V forward, so the
        # FCS yaw damper does not fight the turn (computed from the bank, not the measured r, so
        # the damper still damps the dutch roll)
        turn_yaw_rate = G_MPS2 * _sin(roll) / speed
        rudder = -k_rudder * turn_yaw_rate
        rudder = -1.0 if rudder < -1.0 else 1.0 if rudder > 1.0 else rudder

        return FcsCommand(aileron, elevator, rudder, throttle)
