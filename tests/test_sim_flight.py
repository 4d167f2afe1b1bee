"""Flight layer: frames, airframe registry, autopilot laws, and real JSBSim f16 flights.

The flights are short (at most ~70 s of simulated time, ~4k physics steps each) so the whole file
runs in a few seconds. Tolerances are stated next to each assertion.
"""

from __future__ import annotations

import math
import random

import pytest

from mrtgn.errors import MrtgnError
from mrtgn.sim.aircraft import Aircraft, AircraftState, FlightDiverged, InitialState
from mrtgn.sim.airframes import AIRFRAMES, airframe_spec
from mrtgn.sim.autopilot import Autopilot, AutopilotCommand, FcsCommand
from mrtgn.sim.frames import (
    WGS84_A_M,
    WGS84_E2,
    EnuProjector,
    GeoOrigin,
    ecef_from_geodetic,
    enu_from_geodetic,
    geodetic_from_enu,
    wrap_pi,
)

ORIGIN = GeoOrigin(lat_deg=30.0, lon_deg=10.0)
BANK_MARGIN_RAD = math.radians(5.0)  # measured overshoot at roll-in is ~3.5 deg past 60 deg


def make_f16(alt_m=5000.0, heading_rad=0.0, speed_mps=250.0, **kwargs) -> Aircraft:
    return Aircraft("f16", InitialState(0.0, 0.0, alt_m, heading_rad, speed_mps), ORIGIN, **kwargs)


def fly_for(aircraft: Aircraft, command: AutopilotCommand, seconds: float):
    """Fly at the 10 Hz control rate; return every control-step state."""
    return [aircraft.fly(command, 0.1) for _ in range(int(round(seconds * 10)))]


def heading_error_rad(state: AircraftState, heading_rad: float) -> float:
    return abs(wrap_pi(state.yaw_rad - heading_rad))


# --------------------------------------------------------------------------- frames
def test_enu_round_trip():
    for lat, lon, alt in [(30.5, 10.7, 9000.0), (29.1, 9.2, 100.0), (30.0, 10.0, 0.0)]:
        x, y, z = enu_from_geodetic(ORIGIN, lat, lon, alt)
        back = geodetic_from_enu(ORIGIN, x, y, z)
        assert back == pytest.approx((lat, lon, alt), abs=1e-9)
    assert enu_from_geodetic(ORIGIN, 30.0, 10.0, 1234.0) == pytest.approx((0.0, 0.0, 1234.0))


def test_per_step_surface_conversion_is_the_ecef_route_to_the_last_bit():
    """EnuProjector.to_en (written out for the per-step state read) equals the ECEF route it
    replaced, exactly: ECEF of the surface point, offset from the origin, rotated into ENU."""
    projector = EnuProjector(ORIGIN)
    x0, y0, z0 = ecef_from_geodetic(ORIGIN.lat_deg, ORIGIN.lon_deg, 0.0)
    lat0, lon0 = math.radians(ORIGIN.lat_deg), math.radians(ORIGIN.lon_deg)
    sl, cl, so, co = math.sin(lat0), math.cos(lat0), math.sin(lon0), math.cos(lon0)
    rng = random.Random(3)
    for _ in range(2000):
        lat, lon = ORIGIN.lat_deg + rng.uniform(-0.5, 0.5), ORIGIN.lon_deg + rng.uniform(-0.5, 0.5)
        x, y, z = ecef_from_geodetic(lat, lon, 0.0)
        dx, dy, dz = x - x0, y - y0, z - z0
        expected = (-so * dx + co * dy, -sl * co * dx - sl * so * dy + cl * dz)
        assert projector.to_en(lat, lon) == expected
        assert projector.to_enu(lat, lon, 1234.5) == (*expected, 1234.5)


def test_enu_uses_geodetic_latitude_and_wgs84_radii():
    # small offsets: north = meridian radius M * dlat, east = prime-vertical radius N cos(lat) dlon
    lat = math.radians(30.0)
    w = 1.0 - WGS84_E2 * math.sin(lat) ** 2
    meridian_m = WGS84_A_M * (1.0 - WGS84_E2) / w**1.5
    prime_m = WGS84_A_M / math.sqrt(w)
    d = 1e-3  # deg
    x, y, _ = enu_from_geodetic(ORIGIN, 30.0 + d, 10.0, 0.0)
    assert x == pytest.approx(0.0, abs=1e-6)
    assert y == pytest.approx(meridian_m * math.radians(d), abs=1e-3)
    x, y, _ = enu_from_geodetic(ORIGIN, 30.0, 10.0 + d, 0.0)
    assert x == pytest.approx(prime_m * math.cos(lat) * math.radians(d), abs=1e-3)


def test_enu_horizontal_position_does_not_depend_on_altitude():
    low = enu_from_geodetic(ORIGIN, 30.8, 10.9, 0.0)
    high = enu_from_geodetic(ORIGIN, 30.8, 10.9, 12000.0)
    assert high[:2] == pytest.approx(low[:2], abs=1e-6)
    assert high[2] == 12000.0


def test_wrap_pi_edges():
    assert wrap_pi(math.pi) == math.pi
    assert wrap_pi(-math.pi) == math.pi  # (-pi, pi]: -pi maps to +pi
    assert wrap_pi(3 * math.pi) == pytest.approx(math.pi)
    assert wrap_pi(2 * math.pi) == pytest.approx(0.0)
    assert wrap_pi(-0.5) == -0.5
    assert wrap_pi(math.radians(350.0)) == pytest.approx(math.radians(-10.0))
    import numpy as np

    out = wrap_pi(np.array([-math.pi, math.pi, 3 * math.pi / 2, 0.25]))
    assert out == pytest.approx([math.pi, math.pi, -math.pi / 2, 0.25])


def test_aircraft_starts_at_its_local_position_on_the_geodetic_latitude():
    aircraft = Aircraft("f16", InitialState(2000.0, -3000.0, 4000.0, 1.0, 240.0), ORIGIN)
    s = aircraft.state()
    assert (s.x_m, s.y_m, s.z_m) == pytest.approx((2000.0, -3000.0, 4000.0), abs=0.5)
    lat_geod = aircraft.fdm["position/lat-geod-deg"]
    lat_gc = aircraft.fdm["position/lat-gc-deg"]
    expected_lat = geodetic_from_enu(ORIGIN, 2000.0, -3000.0, 4000.0)[0]
    assert lat_geod == pytest.approx(expected_lat, abs=1e-7)
    assert abs(lat_geod - lat_gc) > 0.1  # ~0.17 deg at 30 N: the geocentric one would be wrong
    assert s.yaw_rad == pytest.approx(1.0, abs=1e-3)
    assert s.speed_mps == pytest.approx(240.0, abs=0.5)


# --------------------------------------------------------------------------- registry
def test_untuned_airframe_is_refused_naming_it():
    with pytest.raises(MrtgnError) as info:
        Aircraft("f15", InitialState(0.0, 0.0, 5000.0, 0.0, 250.0), ORIGIN)
    assert "airframe 'f15' has no tuned gain table; known: f16" in str(info.value)
    assert info.value.field == "airframe"
    assert set(AIRFRAMES) == {"f16"}
    assert airframe_spec("f16").name == "f16"
    with pytest.raises(MrtgnError) as info:
        airframe_spec("T38", path="s.toml", field="teams[0].aircraft[1].airframe")
    assert str(info.value) == (
        "s.toml: teams[0].aircraft[1].airframe: airframe 'T38' has no tuned gain table; known: f16"
    )


# --------------------------------------------------------------------------- autopilot laws
def level_state(roll_rad=0.0, yaw_rad=0.0, z_m=5000.0, speed_mps=250.0) -> AircraftState:
    return AircraftState(
        time_s=0.0, x_m=0.0, y_m=0.0, z_m=z_m, vx_mps=speed_mps * math.sin(yaw_rad),
        vy_mps=speed_mps * math.cos(yaw_rad), vz_mps=0.0, roll_rad=roll_rad, pitch_rad=0.0,
        yaw_rad=yaw_rad, speed_mps=speed_mps, alt_agl_m=z_m,
    )  # fmt: skip


def test_autopilot_hand_computed_commands():
    spec = airframe_spec("f16")
    g = spec.gains
    pilot = Autopilot(spec)
    pilot.reset(trim_throttle_norm=0.43)
    # trimmed and on target: nothing to do but hold the trimmed throttle
    out = pilot.update(level_state(), AutopilotCommand(0.0, 5000.0, 250.0), 0.1)
    assert out == FcsCommand(0.0, 0.0, 0.0, 0.43)
    # 90 deg right: turn rate saturates -> bank 60 deg -> roll rate 2 * 60 deg clipped to 60 deg/s
    pilot.reset(trim_throttle_norm=0.43)
    out = pilot.update(level_state(), AutopilotCommand(math.pi / 2, 5000.0, 250.0), 0.1)
    assert g.max_roll_rate_rad_s == pytest.approx(math.radians(60.0))
    assert out.aileron_norm == pytest.approx(g.roll_rate_to_aileron_norm * math.radians(60.0))
    # 2 deg right, wings level: turn rate 0.6 * 2 deg/s -> bank atan(V psi_dot / g) ~ 18.7 deg,
    # roll rate 2 * bank (no lead on the first step)
    pilot.reset(trim_throttle_norm=0.43)
    out = pilot.update(level_state(), AutopilotCommand(math.radians(2.0), 5000.0, 250.0), 0.1)
    bank = math.atan(250.0 * 0.6 * math.radians(2.0) / 9.80665)
    assert out.aileron_norm == pytest.approx(g.roll_rate_to_aileron_norm * 2.0 * bank)
    # a turn-rate feed-forward adds to the heading term: on heading, ff -1 deg/s banks left as
    # for psi_dot = -1 deg/s
    pilot.reset(trim_throttle_norm=0.43)
    cmd = AutopilotCommand(0.0, 5000.0, 250.0, turn_rate_rad_s=math.radians(-1.0))
    out = pilot.update(level_state(), cmd, 0.1)
    bank = math.atan(250.0 * math.radians(-1.0) / 9.80665)
    assert out.aileron_norm == pytest.approx(g.roll_rate_to_aileron_norm * 2.0 * bank)
    # level turn at 60 deg bank: n = 2, q = g/V (n - cos(phi)) = 9.80665/250 * 1.5
    pilot.reset(trim_throttle_norm=0.43)
    banked = level_state(roll_rad=math.radians(60.0))
    out = pilot.update(banked, AutopilotCommand(0.0, 5000.0, 250.0), 0.1)
    assert out.elevator_norm == pytest.approx(-6.2 * 9.80665 / 250.0 * 1.5)
    # turn coordination rudder: -k g sin(phi) / V
    assert out.rudder_norm == pytest.approx(-20.0 * 9.80665 * math.sin(math.radians(60)) / 250.0)
    # 10 m/s slow -> throttle up by kp * 10
    pilot.reset(trim_throttle_norm=0.43)
    out = pilot.update(level_state(speed_mps=240.0), AutopilotCommand(0.0, 5000.0, 250.0), 0.1)
    assert out.throttle_norm == pytest.approx(0.43 + g.speed_to_throttle_per_mps * 10.0)


def test_targets_outside_the_envelope_are_flown_at_its_edge():
    spec = airframe_spec("f16")
    pilot = Autopilot(spec)
    pilot.reset(trim_throttle_norm=0.43)
    at_edge = pilot.update(level_state(z_m=spec.max_alt_m, speed_mps=spec.max_speed_mps),
                           AutopilotCommand(0.0, spec.max_alt_m + 5000.0, 900.0), 0.1)  # fmt: skip
    assert at_edge == FcsCommand(0.0, 0.0, 0.0, 0.43)


def test_command_bank_limit_tightens_the_airframe_limit():
    pilot = Autopilot(airframe_spec("f16"))
    cmd = AutopilotCommand(math.pi / 2, 5000.0, 250.0, max_bank_rad=math.radians(30.0))
    assert pilot.bank_limit_rad(cmd) == pytest.approx(math.radians(30.0))
    loose = AutopilotCommand(math.pi / 2, 5000.0, 250.0, max_bank_rad=math.radians(80.0))
    assert pilot.bank_limit_rad(loose) == pytest.approx(math.radians(60.0))


# --------------------------------------------------------------------------- JSBSim flights
def test_trimmed_straight_flight_holds_altitude_and_heading():
    aircraft = make_f16(heading_rad=math.radians(45.0))
    states = fly_for(aircraft, AutopilotCommand(math.radians(45.0), 5000.0, 250.0), 30.0)
    assert states[-1].time_s == pytest.approx(30.0)
    assert max(abs(s.z_m - 5000.0) for s in states) < 2.0  # m
    assert max(heading_error_rad(s, math.radians(45.0)) for s in states) < math.radians(0.2)
    assert max(abs(s.speed_mps - 250.0) for s in states) < 1.0  # m/s
    last = states[-1]
    # 30 s on 045 at 250 m/s: 7.5 km along the diagonal
    assert (last.x_m, last.y_m) == pytest.approx((7500 / math.sqrt(2), 7500 / math.sqrt(2)), abs=50)


@pytest.mark.parametrize(
    ("turn_deg", "within_s"),
    [(90.0, 40.0), (-170.0, 65.0)],
)
def test_heading_change_reaches_command_within_bank_limit(turn_deg, within_s):
    target = math.radians(turn_deg)
    aircraft = make_f16()
    states = fly_for(aircraft, AutopilotCommand(target, 5000.0, 250.0), within_s)
    bank_limit = airframe_spec("f16").max_bank_rad
    assert max(abs(s.roll_rad) for s in states) < bank_limit + BANK_MARGIN_RAD
    # turns the short way round
    assert math.copysign(1.0, states[20].roll_rad) == math.copysign(1.0, turn_deg)
    assert heading_error_rad(states[-1], target) < math.radians(2.0)
    assert max(abs(s.z_m - 5000.0) for s in states) < 30.0  # m during the turn
    settled = fly_for(aircraft, AutopilotCommand(target, 5000.0, 250.0), 10.0)
    assert heading_error_rad(settled[-1], target) < math.radians(0.5)


@pytest.mark.parametrize("target_alt_m", [6000.0, 4000.0])
def test_altitude_change_reaches_target(target_alt_m):
    aircraft = make_f16()
    states = fly_for(aircraft, AutopilotCommand(0.0, target_alt_m, 250.0), 40.0)
    assert abs(states[-1].z_m - target_alt_m) < 15.0  # m after 40 s for a 1 km change
    overshoot = max(s.z_m - target_alt_m for s in states) * math.copysign(1.0, target_alt_m - 5000)
    assert overshoot < 15.0
    assert heading_error_rad(states[-1], 0.0) < math.radians(0.5)


@pytest.mark.parametrize("target_speed_mps", [300.0, 200.0])
def test_speed_change_reaches_target(target_speed_mps):
    aircraft = make_f16()
    states = fly_for(aircraft, AutopilotCommand(0.0, 5000.0, target_speed_mps), 40.0)
    assert abs(states[-1].speed_mps - target_speed_mps) < 2.0  # m/s after 40 s
    assert max(abs(s.z_m - 5000.0) for s in states) < 10.0


def test_control_rate_10hz_flies_like_60hz():
    # the design choice in mrtgn.sim.autopilot: the cascade at 10 Hz flies like it does at 60 Hz
    def flight(control_hz):
        aircraft = make_f16(control_hz=control_hz)
        fly_for(aircraft, AutopilotCommand(math.pi / 2, 5600.0, 270.0), 30.0)
        return aircraft.state()

    slow, fast = flight(10.0), flight(60.0)
    # measured: 0.01 deg, 0.03 m, 7 m along a 7.9 km path, 0.02 m/s
    assert heading_error_rad(slow, fast.yaw_rad) < math.radians(0.2)
    assert abs(slow.z_m - fast.z_m) < 1.0
    assert math.dist((slow.x_m, slow.y_m), (fast.x_m, fast.y_m)) < 15.0
    assert abs(slow.speed_mps - fast.speed_mps) < 0.2
    assert slow != fast  # two genuinely different controllers


@pytest.mark.parametrize(
    ("alt_m", "speed_mps"), [(100.0, 150.0), (100.0, 300.0), (10000.0, 150.0), (10000.0, 300.0)]
)
def test_envelope_corners_trim_and_turn(alt_m, speed_mps):
    spec = airframe_spec("f16")
    assert (spec.min_alt_m, spec.max_alt_m) == (100.0, 10000.0)
    assert (spec.min_speed_mps, spec.max_speed_mps) == (150.0, 300.0)
    aircraft = make_f16(alt_m=alt_m, speed_mps=speed_mps, min_agl_m=20.0)
    states = fly_for(aircraft, AutopilotCommand(math.pi / 2, alt_m, speed_mps), 20.0)
    assert max(abs(s.roll_rad) for s in states) < spec.max_bank_rad + BANK_MARGIN_RAD
    assert max(abs(s.z_m - alt_m) for s in states) < 20.0  # m (measured <= 18 m)
    assert max(abs(s.speed_mps - speed_mps) for s in states) < 10.0
    assert states[-1].yaw_rad > math.radians(30.0)  # well into the turn


def test_identical_flights_give_identical_states():
    def flight():
        aircraft = make_f16()
        fly_for(aircraft, AutopilotCommand(1.0, 5500.0, 270.0), 15.0)
        return aircraft.state()

    assert flight() == flight()


# --------------------------------------------------------------------------- divergence
def test_descending_below_minimum_altitude_raises():
    aircraft = make_f16(alt_m=800.0, min_agl_m=300.0, terrain_elevation_m=200.0)
    with pytest.raises(FlightDiverged) as info:
        fly_for(aircraft, AutopilotCommand(0.0, 0.0, 250.0), 60.0)
    assert info.value.reason.startswith("below minimum altitude")
    # caught within one control step of crossing: 300 m minus at most 0.1 s at 50 m/s descent
    assert aircraft.state().alt_agl_m > 300.0 - 6.0


def test_descending_into_terrain_without_minimum_raises_ground_contact():
    aircraft = make_f16(alt_m=600.0, min_agl_m=0.0, terrain_elevation_m=100.0)
    with pytest.raises(FlightDiverged) as info:
        fly_for(aircraft, AutopilotCommand(0.0, 0.0, 250.0), 60.0)
    assert info.value.reason.startswith("ground contact")


def test_start_below_minimum_height_raises():
    with pytest.raises(FlightDiverged, match="below minimum altitude"):
        make_f16(alt_m=1000.0, terrain_elevation_m=900.0, min_agl_m=200.0)


def test_nan_state_raises_at_once():
    aircraft = make_f16()
    aircraft.autopilot.update = lambda state, command, dt_s: FcsCommand(0.0, math.nan, 0.0, 0.5)
    with pytest.raises(FlightDiverged) as info:
        aircraft.fly(AutopilotCommand(0.0, 5000.0, 250.0), 0.1)
    assert info.value.reason.startswith("NaN")


def test_extreme_states_are_classified():
    aircraft = make_f16()
    s = aircraft.state()
    with pytest.raises(FlightDiverged, match=r"extreme state .*stall"):
        aircraft._check(s._replace(speed_mps=60.0))
    with pytest.raises(FlightDiverged, match=r"extreme state .*speed 1500 m/s"):
        aircraft._check(s._replace(speed_mps=1500.0))
    with pytest.raises(FlightDiverged, match="NaN"):
        aircraft._check(s._replace(vz_mps=math.inf))
    with pytest.raises(FlightDiverged, match="ground contact"):
        aircraft._check(s._replace(alt_agl_m=-1.0))
    aircraft._check(s)  # the trimmed state itself is fine


def test_untrimmable_initial_condition_raises_trim_failed():
    with pytest.raises(FlightDiverged, match="trim failed for f16"):
        make_f16(speed_mps=40.0)


def test_fly_duration_must_be_whole_control_periods():
    aircraft = make_f16()
    with pytest.raises(ValueError, match="control periods"):
        aircraft.fly(AutopilotCommand(0.0, 5000.0, 250.0), 0.05)
    states = fly_for(aircraft, AutopilotCommand(0.0, 5000.0, 250.0), 0.3)
    assert [round(s.time_s, 6) for s in states] == [0.1, 0.2, 0.3]
