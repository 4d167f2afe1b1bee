"""Guidance laws on hand-computed geometry (no JSBSim), plus two short closed-loop flights."""

from __future__ import annotations

import math

import pytest

from mrtgn.sim.aircraft import Aircraft, AircraftState, InitialState
from mrtgn.sim.frames import GeoOrigin, wrap_pi
from mrtgn.sim.guidance import (
    GUIDANCE_LAWS,
    FlyTo,
    Formation,
    GuidanceConfig,
    HoldHeading,
    Orbit,
    Pursue,
    Weave,
    formation_slot,
    guide,
    intercept_time_s,
)

CONFIG = GuidanceConfig()


def state(x=0.0, y=0.0, z=5000.0, yaw=0.0, speed=250.0, time_s=0.0, turn_rate=0.0) -> AircraftState:
    return AircraftState(
        time_s=time_s, x_m=x, y_m=y, z_m=z, vx_mps=speed * math.sin(yaw),
        vy_mps=speed * math.cos(yaw), vz_mps=0.0, roll_rad=0.0, pitch_rad=0.0, yaw_rad=yaw,
        speed_mps=speed, alt_agl_m=z, turn_rate_rad_s=turn_rate,
    )  # fmt: skip


def test_every_goal_type_has_one_law():
    assert set(GUIDANCE_LAWS) == {FlyTo, HoldHeading, Formation, Pursue, Orbit, Weave}


@pytest.mark.parametrize(
    ("to_xy", "heading"),
    [((1000.0, 1000.0), math.pi / 4), ((-1000.0, 0.0), -math.pi / 2), ((0.0, -1000.0), math.pi)],
)
def test_fly_to_heads_for_the_point(to_xy, heading):
    cmd = guide(FlyTo(*to_xy, alt_m=3000.0, speed_mps=220.0), state(), {}, min_alt_m=100.0)
    assert cmd.heading_rad == pytest.approx(heading)
    assert (cmd.alt_m, cmd.speed_mps) == (3000.0, 220.0)


def test_hold_heading_wraps():
    cmd = guide(HoldHeading(math.radians(350.0), 4000.0, 230.0), state(), {}, min_alt_m=0.0)
    assert cmd.heading_rad == pytest.approx(math.radians(-10.0))


def test_formation_slot_in_leader_heading_frame():
    goal = Formation(leader_id=1, forward_m=-300.0, right_m=-200.0, up_m=100.0, base_speed_mps=250)
    # leader north-bound: behind = south, left = west
    assert formation_slot(goal, state(yaw=0.0)) == pytest.approx((-200.0, -300.0, 5100.0))
    # leader east-bound: behind = west, left = north
    assert formation_slot(goal, state(yaw=math.pi / 2)) == pytest.approx((-300.0, 200.0, 5100.0))


def test_formation_follower_behind_left_of_leader():
    goal = Formation(leader_id=1, forward_m=-300.0, right_m=-200.0, up_m=0.0, base_speed_mps=250)
    leader = state(yaw=0.0)
    # exactly in the slot: fly the leader's heading at the base speed
    on_slot = state(x=-200.0, y=-300.0)
    cmd = guide(goal, on_slot, {1: leader, 2: on_slot}, min_alt_m=0.0)
    assert cmd.heading_rad == pytest.approx(0.0)
    assert cmd.speed_mps == pytest.approx(250.0)
    assert cmd.alt_m == pytest.approx(5000.0)
    # 200 m behind the slot: speed up by k * 200 = 10 m/s, same heading
    lagging = state(x=-200.0, y=-500.0)
    cmd = guide(goal, lagging, {1: leader}, min_alt_m=0.0)
    assert cmd.speed_mps == pytest.approx(250.0 + CONFIG.formation_speed_gain_per_s * 200.0)
    assert cmd.heading_rad == pytest.approx(0.0)
    # 300 m right of the slot track (x = +100): steer left onto it, aim 1500 m ahead of the slot
    wide = state(x=100.0, y=-300.0)
    cmd = guide(goal, wide, {1: leader}, min_alt_m=0.0)
    assert cmd.heading_rad == pytest.approx(math.atan2(-300.0, CONFIG.formation_lookahead_m))
    # far ahead of the slot: the speed cut is clipped
    ahead = state(x=-200.0, y=5000.0)
    cmd = guide(goal, ahead, {1: leader}, min_alt_m=0.0)
    assert cmd.speed_mps == pytest.approx(250.0 - CONFIG.formation_max_speed_delta_mps)


def test_formation_slot_velocity_follows_a_turning_leader():
    leader = state(yaw=0.0, turn_rate=0.04)  # north-bound, turning right at 0.04 rad/s
    # right wing, 300 m inside the turn: slot velocity (0, 250 - 0.04 * 300) -> 12 m/s slower,
    # leader's turn rate fed forward in full on the slot
    goal = Formation(1, forward_m=0.0, right_m=300.0, up_m=0.0, base_speed_mps=250.0)
    cmd = guide(goal, state(x=300.0), {1: leader}, min_alt_m=0.0)
    assert cmd.speed_mps == pytest.approx(238.0)
    assert cmd.heading_rad == pytest.approx(0.0)
    assert cmd.turn_rate_rad_s == pytest.approx(0.04)
    # trail, 600 m behind: the slot swings left at 0.04 * 600 = 24 m/s; aim 1500 m along it
    goal = Formation(1, forward_m=-600.0, right_m=0.0, up_m=0.0, base_speed_mps=250.0)
    cmd = guide(goal, state(y=-600.0), {1: leader}, min_alt_m=0.0)
    slot_heading = math.atan2(-24.0, 250.0)
    aim = (1500.0 * math.sin(slot_heading), 1500.0 * math.cos(slot_heading))
    assert cmd.heading_rad == pytest.approx(math.atan2(aim[0], aim[1]))
    assert cmd.speed_mps == pytest.approx(250.0)
    # 1500 m off the slot: the feed-forward fades to 1 / (1 + 1) of the leader's rate
    cmd = guide(goal, state(x=1500.0, y=-600.0), {1: leader}, min_alt_m=0.0)
    assert cmd.turn_rate_rad_s == pytest.approx(0.02)


def test_guide_bank_limit_passes_through():
    cmd = guide(HoldHeading(1.0, 3000.0, 250.0), state(), {}, min_alt_m=0.0, max_bank_rad=0.7)
    assert cmd.max_bank_rad == 0.7
    assert guide(HoldHeading(1.0, 3000.0, 250.0), state(), {}, min_alt_m=0.0).max_bank_rad is None


def test_formation_without_leader_raises_lookup_error():
    goal = Formation(leader_id=7, forward_m=-300.0, right_m=0.0, up_m=0.0, base_speed_mps=250)
    with pytest.raises(LookupError, match="leader 7"):
        guide(goal, state(), {1: state()}, min_alt_m=0.0)


@pytest.mark.parametrize(
    ("own_xy", "clockwise", "heading"),
    [
        ((5000.0, 0.0), True, math.pi),  # east of the centre, clockwise: southbound
        ((5000.0, 0.0), False, 0.0),  # counter-clockwise: northbound
        ((0.0, 5000.0), True, math.pi / 2),  # north of the centre, clockwise: eastbound
        ((0.0, -5000.0), False, math.pi / 2),  # south, counter-clockwise: eastbound
    ],
)
def test_orbit_on_circle_flies_the_tangent(own_xy, clockwise, heading):
    goal = Orbit(0.0, 0.0, 0.0, 0.0, radius_m=5000.0, alt_m=4000.0, speed_mps=240.0,
                 clockwise=clockwise)  # fmt: skip
    cmd = guide(goal, state(*own_xy), {}, min_alt_m=0.0)
    assert wrap_pi(cmd.heading_rad - heading) == pytest.approx(0.0, abs=1e-9)


def test_orbit_off_circle_corrects_radially():
    goal = Orbit(0.0, 0.0, 0.0, 0.0, 5000.0, 4000.0, 240.0, clockwise=True)
    # 10 km east (d = 2R): tangent south (pi) turned inward (west) by atan(k * 1)
    cmd = guide(goal, state(10000.0, 0.0), {}, min_alt_m=0.0)
    assert cmd.heading_rad == pytest.approx(wrap_pi(math.pi + math.atan(2.0)))
    # at the centre: tangent turned outward by atan(k * -1)
    cmd = guide(goal, state(1e-9, 0.0), {}, min_alt_m=0.0)
    assert cmd.heading_rad == pytest.approx(math.pi - math.atan(2.0))


def test_orbit_moving_centre_adds_its_velocity():
    # on the circle east of a centre moving north at 100 m/s, tangent south at 200 m/s ground
    # speed: v = (0, 100) + a (0, -1) with |v| = 200 -> a = 300, still southbound
    goal = Orbit(0.0, 0.0, 0.0, 100.0, 5000.0, 4000.0, 200.0, clockwise=True)
    assert guide(goal, state(5000.0, 0.0), {}, min_alt_m=0.0).heading_rad == pytest.approx(math.pi)
    # centre moving east at 100 m/s: v = (100, -a), |v| = 200 -> a = sqrt(3) * 100
    goal = Orbit(0.0, 0.0, 100.0, 0.0, 5000.0, 4000.0, 200.0, clockwise=True)
    cmd = guide(goal, state(5000.0, 0.0), {}, min_alt_m=0.0)
    assert cmd.heading_rad == pytest.approx(math.atan2(100.0, -math.sqrt(3) * 100.0))


def test_pursue_leads_a_crossing_target():
    # target 10 km north moving east at 100 m/s, pursuer at 200 m/s:
    # |(100 t, 10000)| = 200 t -> t = 10000 / sqrt(30000), lead angle asin(1/2) = 30 deg
    assert intercept_time_s(0.0, 10000.0, 100.0, 0.0, 200.0) == pytest.approx(
        10000.0 / math.sqrt(30000.0)
    )
    goal = Pursue(0.0, 10000.0, 100.0, 0.0, alt_m=3000.0, speed_mps=300.0)
    cmd = guide(goal, state(speed=200.0), {}, min_alt_m=0.0)
    assert cmd.heading_rad == pytest.approx(math.radians(30.0))
    # stationary target: pure bearing
    goal = Pursue(-5000.0, 0.0, 0.0, 0.0, alt_m=3000.0, speed_mps=300.0)
    assert guide(goal, state(), {}, min_alt_m=0.0).heading_rad == pytest.approx(-math.pi / 2)


def test_pursue_falls_back_to_pure_pursuit_when_target_outruns():
    # target directly east running away east faster than the pursuer: no intercept
    assert intercept_time_s(1000.0, 0.0, 300.0, 0.0, 200.0) is None
    goal = Pursue(1000.0, 1000.0, 300.0, 0.0, alt_m=3000.0, speed_mps=250.0)
    cmd = guide(goal, state(speed=200.0), {}, min_alt_m=0.0)
    assert cmd.heading_rad == pytest.approx(math.pi / 4)


def test_weave_oscillates_about_the_base_heading():
    goal = Weave(heading_rad=1.0, amplitude_rad=0.5, period_s=40.0, alt_m=3000.0, speed_mps=250)
    at = lambda t: guide(goal, state(time_s=t), {}, min_alt_m=0.0).heading_rad  # noqa: E731
    assert at(0.0) == pytest.approx(1.0)
    assert at(10.0) == pytest.approx(1.5)
    assert at(30.0) == pytest.approx(0.5)


def test_minimum_altitude_guard_raises_low_commands_only():
    low = guide(FlyTo(0.0, 1000.0, alt_m=100.0, speed_mps=250.0), state(), {}, min_alt_m=500.0)
    assert low.alt_m == 500.0
    assert low.heading_rad == pytest.approx(0.0)
    high = guide(FlyTo(0.0, 1000.0, alt_m=1000.0, speed_mps=250.0), state(), {}, min_alt_m=500.0)
    assert high.alt_m == 1000.0
    goal = Formation(1, -300.0, 0.0, -900.0, 250.0)  # slot 900 m below a 1000 m leader
    cmd = guide(goal, state(z=1000.0), {1: state(z=1000.0)}, min_alt_m=400.0)
    assert cmd.alt_m == 400.0


def test_degenerate_goals_are_refused():
    with pytest.raises(ValueError, match="radius"):
        Orbit(0.0, 0.0, 0.0, 0.0, 0.0, 3000.0, 250.0, clockwise=True)
    with pytest.raises(ValueError, match="period"):
        Weave(0.0, 0.3, 0.0, 3000.0, 250.0)


def test_goals_equal_only_goals_of_their_own_type():
    """Goals are NamedTuples (cheap to build per step), but not interchangeable with tuples."""
    a = Pursue(1.0, 2.0, 3.0, 4.0, 5.0, 6.0)
    assert a == Pursue(target_x_m=1.0, target_y_m=2.0, target_vx_mps=3.0, target_vy_mps=4.0, alt_m=5.0,
                       speed_mps=6.0)
    assert hash(a) == hash(Pursue(1.0, 2.0, 3.0, 4.0, 5.0, 6.0))
    assert a != Weave(1.0, 2.0, 3.0, 4.0, 5.0, 6.0) and a != (1.0, 2.0, 3.0, 4.0, 5.0, 6.0)
    assert FlyTo(1.0, 2.0, 3.0, 4.0) != FlyTo(1.0, 2.0, 3.0, 4.5)
    assert Weave(0.0, 0.3, 8.0, 3000.0, 250.0).phase_rad == 0.0
    assert len({FlyTo(0.0, 0.0, 1.0, 2.0), FlyTo(0.0, 0.0, 1.0, 2.0), HoldHeading(0.0, 1.0, 2.0)}) == 2


def test_unknown_goal_type_is_a_type_error():
    with pytest.raises(TypeError, match="no guidance law"):
        guide(object(), state(), {}, min_alt_m=0.0)


# --------------------------------------------------------------------------- closed loop
ORIGIN = GeoOrigin(30.0, 10.0)


def test_formation_follower_closes_on_its_slot():
    leader = Aircraft("f16", InitialState(0.0, 0.0, 5000.0, 0.0, 250.0), ORIGIN)
    follower = Aircraft("f16", InitialState(-1500.0, -2000.0, 4800.0, 0.3, 230.0), ORIGIN)
    goal = Formation(1, forward_m=-300.0, right_m=-300.0, up_m=0.0, base_speed_mps=250.0)
    for _ in range(900):  # 90 s
        states = {1: leader.state(), 2: follower.state()}
        leader.fly(guide(HoldHeading(0.0, 5000.0, 250.0), states[1], states, min_alt_m=0.0), 0.1)
        follower.fly(guide(goal, states[2], states, min_alt_m=0.0), 0.1)
    slot = formation_slot(goal, leader.state())
    f = follower.state()
    assert math.dist((f.x_m, f.y_m), slot[:2]) < 60.0  # m, from 2.5 km off at the start
    assert abs(f.z_m - slot[2]) < 10.0


def test_formation_holds_slots_through_a_leader_turn():
    # leader turns 90 deg right at a 45 deg bank limit (leaving the outside wingman bank margin);
    # wingmen start on their slots and must stay close to them
    leader = Aircraft("f16", InitialState(0.0, 0.0, 5000.0, 0.0, 250.0), ORIGIN)
    goals = {
        2: Formation(1, forward_m=-300.0, right_m=-300.0, up_m=0.0, base_speed_mps=250.0),
        3: Formation(1, forward_m=-300.0, right_m=300.0, up_m=0.0, base_speed_mps=250.0),
        4: Formation(1, forward_m=-600.0, right_m=0.0, up_m=0.0, base_speed_mps=250.0),
    }
    wingmen = {}
    for agent_id, goal in goals.items():
        x, y, z = formation_slot(goal, leader.state())
        wingmen[agent_id] = Aircraft("f16", InitialState(x, y, z, 0.0, 250.0), ORIGIN)
    worst = dict.fromkeys(goals, 0.0)
    for _ in range(500):  # 50 s: roll-in, ~40 s turn, roll-out
        states = {1: leader.state(), **{i: a.state() for i, a in wingmen.items()}}
        command = guide(HoldHeading(math.pi / 2, 5000.0, 250.0), states[1], states,
                        min_alt_m=0.0, max_bank_rad=math.radians(45.0))  # fmt: skip
        leader.fly(command, 0.1)
        for agent_id, aircraft in wingmen.items():
            aircraft.fly(guide(goals[agent_id], states[agent_id], states, min_alt_m=0.0), 0.1)
        for agent_id, aircraft in wingmen.items():
            slot = formation_slot(goals[agent_id], leader.state())
            s = aircraft.state()
            worst[agent_id] = max(worst[agent_id], math.dist((s.x_m, s.y_m), slot[:2]))
    assert heading_error(leader.state().yaw_rad, math.pi / 2) < math.radians(3.0)
    assert max(worst.values()) < 50.0, worst  # m; ~20 m measured, ~300 m without feed-forward


def heading_error(a: float, b: float) -> float:
    return abs(wrap_pi(a - b))


def test_orbit_converges_to_the_radius_of_a_moving_centre():
    aircraft = Aircraft("f16", InitialState(0.0, 0.0, 5000.0, 0.0, 250.0), ORIGIN)
    distances = []
    for k in range(1800):  # 180 s, the centre moving north at 10 m/s
        centre_y = 10.0 * k * 0.1
        goal = Orbit(10000.0, centre_y, 0.0, 10.0, 6000.0, 5000.0, 250.0, clockwise=True)
        s = aircraft.fly(guide(goal, aircraft.state(), {}, min_alt_m=0.0), 0.1)
        distances.append(math.hypot(s.x_m - 10000.0, s.y_m - centre_y - 1.0))
    settled = distances[-600:]  # last 60 s
    assert max(abs(d - 6000.0) for d in settled) < 0.01 * 6000.0
