"""Mission behaviours: phase machines on hand-placed states, then role geometry in flown data.

The flown tests share one JSBSim recording of ``scenarios/examples/all_missions.toml`` (one team
of each intent, 18 aircraft, 50 s), so every check below is about the real data the dataset
stage will read.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from mrtgn.sim.aircraft import AircraftState
from mrtgn.sim.missions import (
    MISSIONS,
    EscortMission,
    ReconMission,
    StrikeMission,
    TargetTrack,
    bearing_rad,
    offset_point,
)
from mrtgn.sim.scenario import load_scenario
from mrtgn.sim.world import run_scenario

ALL_MISSIONS = Path(__file__).resolve().parents[1] / "scenarios" / "examples" / "all_missions.toml"


def state(x: float, y: float, z: float = 3000.0, yaw: float = 0.0, t: float = 0.0) -> AircraftState:
    return AircraftState(t, x, y, z, 0.0, 0.0, 0.0, 0.0, 0.0, yaw, 220.0, z)


@pytest.fixture(scope="module")
def scenario():
    return load_scenario(ALL_MISSIONS)


def team_of(scenario, mission):
    return next(t for t in scenario.teams if t.mission == mission)


# --- geometry helpers, hand-computed ------------------------------------------------------------


def test_bearing_and_offset_point():
    assert bearing_rad(0, 0, 0, 10) == pytest.approx(0.0)
    assert bearing_rad(0, 0, 10, 0) == pytest.approx(math.pi / 2)  # east is +90 deg clockwise
    assert bearing_rad(0, 0, -10, -10) == pytest.approx(-3 * math.pi / 4)
    # facing east, 100 m ahead and 50 m to the right (= south)
    x, y = offset_point(0.0, 0.0, math.pi / 2, 100.0, 50.0)
    assert (x, y) == pytest.approx((100.0, -50.0))


def test_target_track_moves_in_a_straight_line(scenario):
    ship = next(t for t in scenario.targets if t.kind == "ship")
    track = TargetTrack(ship)
    x0, y0 = track.position(0.0)
    x1, y1 = track.position(10.0)
    assert (x0, y0) == (ship.x_m, ship.y_m)
    assert math.hypot(x1 - x0, y1 - y0) == pytest.approx(10.0 * ship.speed_mps)
    expected = math.radians(ship.heading_deg) - 2 * math.pi * (ship.heading_deg > 180)  # in (-pi, pi]
    assert bearing_rad(x0, y0, x1, y1) == pytest.approx(expected)


# --- phase machines on hand-placed states ----------------------------------------------------------


def _along_axis(mission, team, range_m):
    """States of every member ``range_m`` from the target on the approach axis."""
    tx, ty = mission.target.position(0.0)
    back = mission.axis_rad + math.pi
    return {a.id: state(tx + range_m * math.sin(back) + 10 * k, ty + range_m * math.cos(back))
            for k, a in enumerate(team.aircraft)}


def test_strike_phases_advance_on_lead_range_and_engage_in_the_wez(scenario):
    team = team_of(scenario, "SSS")
    p = team.params
    m = StrikeMission(team, TargetTrack(scenario.target(team.target)), np.random.default_rng(0))
    assert m.phase == 1
    assert m.update(0.0, _along_axis(m, team, p.separate_range_m + 100)) == [] and m.phase == 1
    events = m.update(1.0, _along_axis(m, team, p.separate_range_m - 100))
    assert m.phase == 2 and m.phase_start_s[2] == 1.0
    members = sorted(a.id for a in team.aircraft)
    assert [(e.kind, e.agent_id, e.detail) for e in events] == [("phase", i, "1->2") for i in members]
    # one phase per tick even when both thresholds are crossed at once
    events = m.update(2.0, _along_axis(m, team, p.wez_range_m - 100))
    assert m.phase == 3  # engagement is checked right after the P3 transition, same tick
    engage = [e for e in events if e.kind == "engage"]
    engaging = {a.id for a in team.aircraft if a.role in ("striker", "left_flanker", "right_flanker")}
    assert {e.agent_id for e in engage} == engaging  # the decoy never engages
    assert [e for e in m.update(4.0, _along_axis(m, team, 10.0)) if e.kind == "engage"] == []  # once each


def test_strike_goals_by_role_and_phase(scenario):
    from mrtgn.sim.guidance import Formation, Pursue, Weave

    team = team_of(scenario, "SSS")
    m = StrikeMission(team, TargetTrack(scenario.target(team.target)), np.random.default_rng(0))
    states = _along_axis(m, team, team.params.separate_range_m + 500)
    by_role = {a.role: a.id for a in team.aircraft}
    assert isinstance(m.goal(by_role["striker"], 0.0, states), Pursue)
    assert isinstance(m.goal(by_role["left_flanker"], 0.0, states), Formation)
    m.phase = 2
    m.phase_start_s[2] = 0.0
    left = m.goal(by_role["left_flanker"], 0.0, states)
    right = m.goal(by_role["right_flanker"], 0.0, states)
    # the flank points lie on opposite sides of the axis, 2 x flank_offset_m apart
    assert math.hypot(left.x_m - right.x_m, left.y_m - right.y_m) == pytest.approx(2 * team.params.flank_offset_m)
    assert isinstance(m.goal(by_role["decoy"], 0.0, states), Weave)


def test_recon_detects_within_sensor_range_and_spreads_slots(scenario):
    team = team_of(scenario, "Recon")
    p = team.params
    target = TargetTrack(scenario.target(team.target))
    m = ReconMission(team, target, np.random.default_rng(0))
    tx, ty = target.position(0.0)
    ids = sorted(a.id for a in team.aircraft)
    far = {i: state(tx + 300.0 * k, ty - p.sensor_range_m - 500) for k, i in enumerate(ids)}
    assert m.update(0.0, far) == [] and m.phase == 1
    near = dict(far)
    near[ids[1]] = state(tx, ty - p.sensor_range_m + 50)
    events = m.update(0.1, near)
    detect = [e for e in events if e.kind == "detect"]
    assert m.phase == 2 and len(detect) == 1 and detect[0].agent_id == ids[1] and detect[0].target == team.target
    # slots centred on the team's bearing from the target, +- half the arc, evenly spaced
    from mrtgn.sim.frames import wrap_pi

    cx = sum(s.x_m for s in near.values()) / len(near)
    cy = sum(s.y_m for s in near.values()) / len(near)
    tx, ty = target.position(0.1)  # the target moved since t = 0
    base = bearing_rad(tx, ty, cx, cy)
    rel = sorted(wrap_pi(a - base) for a in m.slot_angle.values())
    step = math.radians(p.slot_arc_deg) / (len(ids) - 1)
    assert rel == pytest.approx([-math.radians(p.slot_arc_deg) / 2 + k * step for k in range(len(ids))])
    # slots follow the aircraft's order around the target: the west-most aircraft (smallest x)
    # gets the west-most slot, so converging paths do not cross
    assert m._slot_point(ids[0], 0.1)[0] < m._slot_point(ids[-1], 0.1)[0]
    # lanes: the middle slot on the standoff circle, the outer ones one lane further out; the
    # counter-clockwise-most slot orbits counter-clockwise, the rest clockwise (n = 3)
    assert len(ids) == 3
    by_angle = sorted(ids, key=lambda i: wrap_pi(m.slot_angle[i] - base))
    radii = [math.hypot(m._slot_point(i, 0.1)[0] - tx, m._slot_point(i, 0.1)[1] - ty) for i in by_angle]
    assert radii == pytest.approx([p.standoff_m + p.lane_spacing_m, p.standoff_m, p.standoff_m + p.lane_spacing_m])
    assert [m.orbit_clockwise[i] for i in by_angle] == [False, True, True]


def test_nm_never_leaves_phase_zero(scenario):
    team = next(t for t in scenario.teams if t.mission == "NM")
    m = MISSIONS["NM"](team, None, np.random.default_rng(0))
    a = team.aircraft[0]
    assert m.update(0.0, {a.id: state(a.x_m, a.y_m)}) == [] and m.phase == 0


# --- flown: one JSBSim recording of the all-missions example ----------------------------------------


@pytest.fixture(scope="module")
def flown(scenario):
    out = run_scenario(scenario)
    assert out.status == "ok", out.reason
    return out.trajectory.to_pandas(), out.events.to_pandas()


def wide(df: pd.DataFrame, team_id: int, column: str) -> pd.DataFrame:
    """(time, agent) table of one column for one team."""
    return df[df.team_id == team_id].pivot(index="time", columns="agent_id", values=column)


def team_phase(df: pd.DataFrame, team_id: int) -> pd.Series:
    return df[df.team_id == team_id].groupby("time").phase.agg(["min", "max"])


def role_id(team, role):
    return next(a.id for a in team.aircraft if a.role == role)


def dist(df, team_id, a, b):
    x, y = wide(df, team_id, "x"), wide(df, team_id, "y")
    return np.hypot(x[a] - x[b], y[a] - y[b])


def target_range(df, team, agent, scenario):
    x, y = wide(df, team.id, "x")[agent], wide(df, team.id, "y")[agent]
    track = TargetTrack(scenario.target(team.target))
    txy = np.array([track.position(t) for t in x.index])
    return pd.Series(np.hypot(x.values - txy[:, 0], y.values - txy[:, 1]), index=x.index)


def phase_mask(df, team_id, p):
    ph = team_phase(df, team_id)
    return (ph["max"] == p).values


def test_table_follows_the_raw_contract(flown, scenario):
    df, events = flown
    assert list(df.columns) == ["scenario_id", "time", "agent_id", "x", "y", "z", "vx", "vy", "vz", "roll",
                                "pitch", "yaw", "team_id", "intent", "role", "phase", "airframe"]
    assert df.time.min() == 0.0 and df.time.nunique() == 500
    assert np.allclose(np.diff(np.sort(df.time.unique())), 0.1)
    assert (df.sort_values(["time", "agent_id"]).index == df.index).all()
    assert df.yaw.between(-math.pi, math.pi).all()
    # the active set changes: the late entrant and the early leaver
    late = next(a for _, a in scenario.aircraft if a.spawn_s > 0)
    gone = next(a for _, a in scenario.aircraft if a.exit_s is not None)
    assert df[df.agent_id == late.id].time.min() == pytest.approx(late.spawn_s)
    assert df[df.agent_id == gone.id].time.max() == pytest.approx(gone.exit_s - 0.1)
    assert set(events.kind) >= {"spawn", "exit", "phase", "detect", "engage"}
    # ground speed from the recorded velocity matches the recorded positions
    one = df[df.agent_id == 1]
    vx_fd = np.diff(one.x.values) / 0.1
    assert np.median(np.abs(vx_fd - 0.5 * (one.vx.values[1:] + one.vx.values[:-1]))) < 1.0


def test_each_mission_passes_all_three_phases_in_order_with_fair_shares(flown, scenario):
    df, events = flown
    for team in scenario.teams:
        ph = team_phase(df, team.id)
        if team.mission == "NM":
            assert (ph["max"] == 0).all() and (ph["min"] == 0).all()
            continue
        assert (ph["min"] == ph["max"]).all()  # one phase per team per sample
        seq = ph["max"].values
        assert seq[0] == 1 and (np.diff(seq) >= 0).all() and set(seq) == {1, 2, 3}
        shares = pd.Series(seq).value_counts(normalize=True)
        assert shares.min() >= 0.2, (team.mission, shares.to_dict())
        # the phase events are exactly the transitions
        member = team.aircraft[0].id
        ev = events[(events.kind == "phase") & (events.agent_id == member)]
        change_times = ph.index[1:][np.diff(seq) != 0]
        assert list(ev.time) == pytest.approx(list(change_times))


def test_sss_flankers_split_decoy_weaves_striker_engages(flown, scenario):
    df, events = flown
    team = team_of(scenario, "SSS")
    lf, rf = role_id(team, "left_flanker"), role_id(team, "right_flanker")
    striker, decoy = role_id(team, "striker"), role_id(team, "decoy")
    sep = dist(df, team.id, lf, rf)
    p1, p2, p3 = (phase_mask(df, team.id, p) for p in (1, 2, 3))
    assert sep[p1].max() < 1000.0  # formation
    assert sep[p2].iloc[-1] > 2500.0 and sep[p3].min() > 2500.0  # kilometres apart
    # left flanker left of the approach axis, right flanker right of it (signed lateral offset)
    tx, ty = scenario.target(team.target).x_m, scenario.target(team.target).y_m
    s0 = next(a for a in team.aircraft if a.role == "striker")
    axis = bearing_rad(s0.x_m, s0.y_m, tx, ty)
    x, y = wide(df, team.id, "x"), wide(df, team.id, "y")
    lateral = lambda a: ((x[a] - tx) * math.cos(axis) - (y[a] - ty) * math.sin(axis))[p3]
    assert lateral(lf).max() < -1000.0 and lateral(rf).min() > 1000.0
    # the decoy weaves: its turn rate changes sign repeatedly after P1, the striker's hardly
    yaw = wide(df, team.id, "yaw")
    rate = lambda a: np.diff(np.unwrap(yaw[a].values[~p1]))
    sign_changes = lambda r: int(np.sum(np.diff(np.sign(r[np.abs(r) > 0.002])) != 0))
    others = [sign_changes(rate(a)) for a in (striker, lf, rf)]
    assert sign_changes(rate(decoy)) >= 6 and sign_changes(rate(decoy)) > max(others) + 3
    assert dist(df, team.id, decoy, striker)[p3].min() > 1500.0
    engaged = events[(events.kind == "engage") & (events.agent_id == striker)]
    assert len(engaged) == 1 and engaged.time.iloc[0] >= team_phase(df, team.id).index[p3][0]
    assert float(engaged.detail.iloc[0].split("range_m=")[1]) <= team.params.wez_range_m


def test_ass_attacker_runs_in_low_flankers_stay_high(flown, scenario):
    df, _ = flown
    team = team_of(scenario, "ASS")
    z = wide(df, team.id, "z")
    attacker = role_id(team, "attacker")
    p1, p3 = phase_mask(df, team.id, 1), phase_mask(df, team.id, 3)
    cruise = next(a.alt_m for a in team.aircraft if a.role == "attacker")
    assert z[attacker][p1].min() > cruise - 100.0
    assert z[attacker][p3].max() < 400.0  # sea skimming: a few hundred metres at most
    for role in ("left_flanker", "right_flanker"):
        assert z[role_id(team, role)][p3].min() > cruise - 150.0
    lf, rf = role_id(team, "left_flanker"), role_id(team, "right_flanker")
    assert dist(df, team.id, lf, rf)[p3].min() > 2500.0


def test_eps_escorts_move_to_stations_then_hold_a_standoff(flown, scenario):
    df, events = flown
    team = team_of(scenario, "EPS")
    pen = role_id(team, "penetrator")
    escorts = [a.id for a in team.aircraft if a.role == "escort"]
    p1, p2, p3 = (phase_mask(df, team.id, p) for p in (1, 2, 3))
    for e in escorts:
        d = dist(df, team.id, e, pen)
        assert d[p1].max() < 800.0  # close formation
        assert d[p2].iloc[-1] > max(1000.0, 2.0 * d[p1].max())  # moved out to a protective station
        assert target_range(df, team, e, scenario)[p3].min() > 0.85 * team.params.standoff_m
    assert target_range(df, team, pen, scenario)[p3].min() < team.params.wez_range_m
    assert ((events.kind == "engage") & (events.agent_id == pen)).sum() == 1
    assert not ((events.kind == "engage") & events.agent_id.isin(escorts)).any()


def test_recon_spreads_converges_and_tracks_spaced(flown, scenario):
    df, events = flown
    team = team_of(scenario, "Recon")
    ids = [a.id for a in team.aircraft]
    p1, p2, p3 = (phase_mask(df, team.id, p) for p in (1, 2, 3))
    pairs = [(a, b) for i, a in enumerate(ids) for b in ids[i + 1:]]
    spread = sum(dist(df, team.id, a, b) for a, b in pairs) / len(pairs)
    assert spread[p1].iloc[-1] > 2.0 * spread[p1].iloc[0]  # search: trajectories diverge
    ranges = pd.concat([target_range(df, team, a, scenario) for a in ids], axis=1)
    mean_range = ranges.mean(axis=1)
    assert mean_range[p2].iloc[-1] < mean_range[p2].iloc[0] - 1500.0  # converge
    assert (ranges[p3].max(axis=1) <= team.params.sensor_range_m).all()  # keep the target in view
    assert min(dist(df, team.id, a, b)[p3].min() for a, b in pairs) > 1000.0  # spaced
    detect = events[events.kind == "detect"]
    assert len(detect) == 1 and detect.agent_id.iloc[0] in ids
    assert detect.time.iloc[0] == pytest.approx(team_phase(df, team.id).index[p2][0])


def test_nm_aircraft_are_single_teams_that_ignore_everyone(flown, scenario):
    df, _ = flown
    nm_teams = [t for t in scenario.teams if t.mission == "NM"]
    nm = df[df.intent == "NM"]
    assert nm.groupby("team_id").agent_id.nunique().eq(1).all()
    assert nm.team_id.nunique() == len(nm_teams) == 3
    # fly the NM aircraft alone, without any mission team or each other's company: their
    # trajectories are identical, so nothing they do depends on anyone else
    alone = dataclasses.replace(scenario, teams=tuple(nm_teams[:2]), targets=())
    solo = run_scenario(alone).trajectory.to_pandas()
    for t in nm_teams[:2]:
        a = t.aircraft[0].id
        cols = ["time", "x", "y", "z", "yaw"]
        pd.testing.assert_frame_equal(nm[nm.agent_id == a][cols].reset_index(drop=True),
                                      solo[solo.agent_id == a][cols].reset_index(drop=True))
