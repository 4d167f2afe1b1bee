"""The ``radar`` observation level (issue 23, item 1): Stone Soup tracker over toy flights,
slots and ``track_start``, track-to-truth labels, determinism, the spec and the missing-extra
error."""

from __future__ import annotations

import dataclasses
import importlib.util
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from mrtgn.dataset import radar as R
from mrtgn.dataset.observation import load_observation, observe
from mrtgn.dataset.radar import RadarObservation
from mrtgn.errors import MrtgnError

SPECS = Path(__file__).resolve().parent.parent / "scenarios" / "observation"
needs_stonesoup = pytest.mark.skipif(importlib.util.find_spec("stonesoup") is None,
                                     reason="stonesoup not installed (pip install -e '.[radar]')")
TEAMS = (1, 1, 2, 3)
INTENTS = ("SSS", "SSS", "Recon", "NM")
ROLES = ("striker", "decoy", "recon", "nm")


def flights(duration_s: float = 20.0, dt: float = 0.1, gap: tuple[int, float, float] | None = None) -> pd.DataFrame:
    """Four straight flights 5 km apart at 5 km altitude (truth layout); ``gap = (agent, t0, t1)``
    removes that aircraft's rows for t0 <= t < t1 (it is not seen)."""
    t = np.round(np.arange(int(round(duration_s / dt))) * dt, 6)
    rows = []
    for a in range(4):
        vel = np.array([150.0 + 20 * a, 40.0, 0.0])
        pos = np.array([-10000.0 + 5000.0 * a, 5000.0 * (a % 2), 5000.0]) + t[:, None] * vel
        rows.append(pd.DataFrame({
            "scenario_id": "toy", "time": t, "agent_id": a + 1,
            "x": pos[:, 0], "y": pos[:, 1], "z": pos[:, 2], "vx": vel[0], "vy": vel[1], "vz": vel[2],
            "roll": 0.0, "pitch": 0.0, "yaw": float(np.arctan2(vel[0], vel[1])),
            "team_id": TEAMS[a], "intent": INTENTS[a], "role": ROLES[a],
            "phase": np.where(t < duration_s / 2, 1, 2) if INTENTS[a] != "NM" else 0, "airframe": f"jet{a}",
        }))
    df = pd.concat(rows)
    if gap is not None:
        agent, t0, t1 = gap
        df = df[~((df["agent_id"] == agent) & (df["time"] >= t0) & (df["time"] < t1))]
    df = df.sort_values(["time", "agent_id"], kind="stable").reset_index(drop=True)
    return df.astype({"agent_id": "int64", "team_id": "int64", "phase": "int64"})


def clean(**kw) -> RadarObservation:
    """One radar, every aircraft detected, no clutter."""
    base = dict(radar_positions_m=((0.0, -30000.0, 10.0),), detection_probability=1.0, clutter_rate_per_scan=0.0,
                revisit_interval_s=1.0, range_sigma_m=50.0, bearing_sigma_deg=0.2, elevation_sigma_deg=0.2,
                track_timeout_s=3.0)
    base.update(kw)
    return RadarObservation(**base)


def nearest_truth(out: pd.DataFrame, df: pd.DataFrame) -> tuple[pd.DataFrame, np.ndarray]:
    """The truth row nearest each observed row at the same time, and its distance (m),
    computed independently of the level."""
    pairs = out.reset_index(drop=True).reset_index().merge(df, on="time", suffixes=("", "_t"))
    pairs["dist"] = np.linalg.norm(pairs[["x", "y", "z"]].to_numpy() - pairs[["x_t", "y_t", "z_t"]].to_numpy(),
                                   axis=1)
    best = pairs.loc[pairs.groupby("index")["dist"].idxmin()].sort_values("index")
    assert len(best) == len(out)
    truth = best[[f"{c}_t" for c in ("team_id", "intent", "role", "phase", "airframe")]]
    return truth.set_axis(["team_id", "intent", "role", "phase", "airframe"], axis=1), best["dist"].to_numpy()


# -- the observed table ------------------------------------------------------------------------

@needs_stonesoup
def test_layout_and_labels_follow_the_assigned_truth():
    df = flights()
    out = observe(df, clean(), 3)
    assert list(out.columns) == [*df.columns, "track_start"]
    assert (out.dtypes.drop("track_start") == df.dtypes).all() and out["track_start"].dtype == bool
    assert out.equals(out.sort_values(["time", "agent_id"], kind="stable"))
    assert not out.duplicated(["time", "agent_id"]).any()
    # four well separated aircraft, no clutter, no misses: four tracks, one slot each, no false track
    assert sorted(out["agent_id"].unique()) == [1, 2, 3, 4] and int(out["track_start"].sum()) == 4
    truth, dist = nearest_truth(out, df)
    assert (dist < 1000.0).all()  # hold lags the truth by at most a revisit (<= 230 m) plus noise
    for col in ("team_id", "intent", "role", "phase", "airframe"):
        np.testing.assert_array_equal(out[col].to_numpy(), truth[col].to_numpy(), err_msg=col)
    # tracks start after the confirming updates (two scans), never before the first sample
    assert out["time"].min() >= 1.0 - 1e-9
    # the velocity estimate is the tracker's: close to the truth after a few updates
    late = out[out["time"] > 10.0].merge(df, on=["time", "team_id", "role"], suffixes=("", "_t"))
    assert np.abs(late["vx"] - late["vx_t"]).median() < 10.0


@needs_stonesoup
def test_deterministic_in_seed_and_scenario():
    df = flights(duration_s=12.0)
    spec = clean(detection_probability=0.8, clutter_rate_per_scan=3.0)
    a = observe(df, spec, 1)
    pd.testing.assert_frame_equal(a, observe(df.copy(), spec, 1))
    for other in (observe(df, dataclasses.replace(spec, seed=1), 1), observe(df, spec, 2),
                  observe(df.assign(scenario_id="toy2"), spec, 1)):
        assert len(other) != len(a) or not np.array_equal(other["x"].to_numpy(), a["x"].to_numpy())


@needs_stonesoup
def test_a_false_track_is_its_own_team_with_intent_nm(monkeypatch):
    """The radar also sees a ghost 20 km east of aircraft 1 that is in no truth table: its
    track is labelled as no aircraft's."""
    draw = R.draw_scans

    def with_ghost(time, pos, active, spec, rng):
        ghost = pos[:, :1] + np.array([20000.0, 0.0, 0.0])
        return draw(time, np.concatenate([pos, ghost], axis=1), np.concatenate([active, active[:, :1]], axis=1),
                    spec, rng)

    monkeypatch.setattr(R, "draw_scans", with_ghost)
    df = flights()
    out = observe(df, clean(), 0)
    far = nearest_truth(out, df)[1] > 5000.0
    assert far.any() and (~far).any()
    ghost = out[far]
    assert ghost["agent_id"].nunique() == 1 and ghost["team_id"].nunique() == 1
    assert int(ghost["team_id"].iloc[0]) > df["team_id"].max()
    assert (ghost["intent"] == "NM").all() and (ghost["role"] == "nm").all() and (ghost["phase"] == 0).all()
    assert (ghost["airframe"] == R.FALSE_TRACK_AIRFRAME).all()
    assert not out[~far]["team_id"].isin(ghost["team_id"]).any()


@needs_stonesoup
def test_a_lost_track_restarts_in_its_slot_marked_by_track_start():
    """Aircraft 2 is unseen for 8 s: its track is deleted and the aircraft comes back as a new
    track in the same slot (the slot count stays 4), its first row marked."""
    df = flights(duration_s=24.0, gap=(2, 6.0, 14.0))
    out = observe(df, clean(), 0)
    assert out["agent_id"].nunique() == 4
    starts = out[out["track_start"]]
    assert len(starts) == 5 and starts["agent_id"].value_counts().max() == 2
    slot = int(starts["agent_id"].value_counts().idxmax())
    track = out[out["agent_id"] == slot]
    seen = (track["time"] < 6.0) | (track["time"] >= 14.0)
    assert (track.loc[seen, "role"] == ROLES[1]).all()  # aircraft 2 in both lives
    # coasting while the aircraft is not there: a track of no aircraft
    coast = track[~seen]
    assert len(coast) and (coast["intent"] == "NM").all() and (coast["team_id"] > df["team_id"].max()).all()
    gaps = np.diff(track["time"].to_numpy())
    new_life = np.flatnonzero(gaps > 0.1 + 1e-6) + 1
    assert len(new_life) == 1
    np.testing.assert_array_equal(np.flatnonzero(track["track_start"].to_numpy()), [0, new_life[0]])
    # the second life starts after the aircraft is seen again and confirmed
    assert track["time"].iloc[new_life[0]] >= 14.0


@needs_stonesoup
def test_slots_are_bounded_and_track_start_marks_each_new_life():
    df = flights(duration_s=25.0)
    spec = clean(detection_probability=0.6, clutter_rate_per_scan=4.0, track_timeout_s=1.5, seed=5)
    out = observe(df, spec, 0)
    assert out["track_start"].sum() > out["agent_id"].nunique()  # tracks broke and slots were reused
    live = out.groupby("time")["agent_id"].nunique().max()
    assert out["agent_id"].nunique() <= live + out["track_start"].sum()  # never more slots than tracks
    assert out["agent_id"].max() == out["agent_id"].nunique()  # slots 1..S, none skipped
    for _, track in out.groupby("agent_id"):
        gap_before = np.diff(track["time"].to_numpy(), prepend=-1.0) > 0.1 + 1e-6
        np.testing.assert_array_equal(track["track_start"].to_numpy(), gap_before)


@needs_stonesoup
def test_between_reports_hold_predict_mask():
    df = flights()
    hold = observe(df, clean(), 0)
    predict = observe(df, clean(between_reports="predict"), 0)
    mask = observe(df, clean(between_reports="mask"), 0)
    assert len(mask) < len(hold) == len(predict)
    key = ["time", "agent_id"]
    both = hold.merge(mask, on=key, suffixes=("", "_m"))
    assert len(both) == len(mask)
    np.testing.assert_array_equal(both["x"], both["x_m"])  # at updates all agree
    for slot, track in hold.groupby("agent_id"):
        updates = mask[mask["agent_id"] == slot].set_index("time")["x"]
        held = updates.reindex(track["time"], method="ffill").to_numpy()
        np.testing.assert_array_equal(track["x"].to_numpy(), held)
    # predicted: position advanced by the velocity since the update
    p = predict.merge(hold, on=key, suffixes=("", "_h"))
    moved = p["x"] - p["x_h"]
    assert (moved.abs() > 0).any() and (np.sign(moved[moved != 0]) == np.sign(p["vx"][moved != 0])).all()


# -- the tracker's cheap parts are exact -------------------------------------------------------

@needs_stonesoup
def test_analytic_jacobians_match_central_differences():
    from stonesoup.types.state import State
    _, ebr, br = R._fast_models()
    x = np.array([12000.0, 100.0, -3000.0, 50.0, 4000.0, 0.0])
    radar = np.array([100.0, -200.0, 30.0])
    for model, source, n in ((ebr, "elevation", 3), (br, "transponder", 2)):
        mapping = (0, 2, 4)[:n]
        fast = model(ndim_state=6, mapping=mapping, noise_covar=np.eye(n),
                     translation_offset=radar[:n, None]).jacobian(State(x[:, None]))
        numeric = np.zeros((n, 6))
        for i, col in enumerate(mapping):
            step = np.zeros(3)
            step[i] = 0.01
            rel = x[[0, 2, 4]] - radar
            diff = R.polar(rel + step, source) - R.polar(rel - step, source)
            numeric[:, col] = (diff[[0, 1, 2]] if n == 3 else diff[[0, 1]]) / 0.02
        np.testing.assert_allclose(fast, numeric, rtol=1e-6, atol=1e-12)


@needs_stonesoup
def test_pregated_hypothesiser_gives_the_plain_one_tracks(monkeypatch):
    from stonesoup.hypothesiser.distance import DistanceHypothesiser
    from stonesoup.measures import Mahalanobis
    df = flights(duration_s=12.0)
    spec = clean(detection_probability=0.8, clutter_rate_per_scan=6.0)
    fast = observe(df, spec, 4)
    monkeypatch.setattr(R, "gated_hypothesiser", lambda spec, p, u, positions: DistanceHypothesiser(
        p, u, measure=Mahalanobis(), missed_distance=spec.gate_sigmas))
    pd.testing.assert_frame_equal(fast, observe(df, spec, 4))


def test_polar_and_cartesian_are_inverse():
    rel = np.array([[1000.0, -2000.0, 3000.0], [-5.0, 7.0, -1.0]])
    for source in R.ALTITUDE_SOURCES:
        np.testing.assert_allclose(R.cartesian(R.polar(rel, source), source), rel, atol=1e-9)
    elev, bearing, rng = R.polar(rel[:1], "elevation")[0]
    assert rng == pytest.approx(np.sqrt(14e6)) and bearing == pytest.approx(np.arctan2(-2000.0, 1000.0))
    assert elev == pytest.approx(np.arcsin(3000.0 / np.sqrt(14e6)))


def test_scan_samples_one_per_revisit():
    time = np.round(np.arange(100) * 0.1, 6)
    np.testing.assert_array_equal(R.scan_samples(time, 2.0, 0.5), [10, 30, 50, 70, 90])
    np.testing.assert_array_equal(R.scan_samples(time, 1.0, 0.0), np.arange(0, 100, 10))


# -- spec, TOML, the optional dependency -------------------------------------------------------

def test_missing_stonesoup_is_one_line_with_the_install_command(monkeypatch):
    monkeypatch.setitem(sys.modules, "stonesoup", None)  # import stonesoup -> ImportError
    spec = load_observation(SPECS / "radar.toml")  # reading the spec needs no Stone Soup
    with pytest.raises(MrtgnError) as err:
        observe(flights(duration_s=2.0), spec, 0)
    message = str(err.value)
    assert "pip install -e '.[radar]'" in message and "\n" not in message


def test_shipped_radar_spec_loads():
    spec = load_observation(SPECS / "radar.toml")
    assert isinstance(spec, RadarObservation) and spec.level == "radar"
    assert len(spec.radar_positions_m) >= 1 and spec.clutter_rate_per_scan > 0
    assert 1.0 <= spec.revisit_interval_s <= 4.0 and 50.0 <= spec.range_sigma_m <= 150.0
    assert 0.2 <= spec.bearing_sigma_deg <= 0.5
    assert all(len(p) == 3 and all(isinstance(v, float) for v in p) for p in spec.radar_positions_m)


@pytest.mark.parametrize("field,value", [
    ("revisit_interval_s", 0.5), ("detection_probability", 0.0), ("range_sigma_m", 0.0),
    ("bearing_sigma_deg", -1.0), ("clutter_rate_per_scan", float("nan")), ("confirm_updates", 0),
    ("altitude_source", "baro"), ("between_reports", "keep"), ("level", "noise"), ("seed", -1),
    ("radar_positions_m", ()), ("gate_sigmas", True),
])
def test_bad_field_is_one_line_naming_it(field, value):
    with pytest.raises(MrtgnError) as err:
        RadarObservation(**{field: value})
    assert err.value.field == field and "\n" not in str(err.value)


@pytest.mark.parametrize("text,key", [
    ("[observation]\nlevel = 'radar'\nradar_positions_m = [[0.0, 0.0]]\n", "observation.radar_positions_m[0]"),
    ("[observation]\nlevel = 'radar'\nradar_positions_m = [[0.0, 'a', 1.0]]\n", "observation.radar_positions_m[0][1]"),
    ("[observation]\nlevel = 'radar'\nradar_positions_m = 3.0\n", "observation.radar_positions_m"),
    ("[observation]\nlevel = 'radar'\nrevisit_interval_s = 0.1\n", "observation.revisit_interval_s"),
    ("[observation]\nlevel = 'radar'\nposition_sigma_h_m = 25.0\n", "observation.position_sigma_h_m"),
    ("[observation]\nlevel = 'sonar'\n", "observation.level"),
])
def test_bad_toml_is_one_line_naming_file_and_key(tmp_path, text, key):
    path = tmp_path / "radar.toml"
    path.write_text(text)
    with pytest.raises(MrtgnError) as err:
        load_observation(path)
    message = str(err.value)
    assert message.startswith(f"{path}: {key}: ") and "\n" not in message


def test_elevation_or_altitude_sigma_needed_for_its_source():
    with pytest.raises(MrtgnError, match="altitude_sigma_m"):
        RadarObservation(altitude_source="transponder", altitude_sigma_m=0.0)
    RadarObservation(altitude_source="transponder", elevation_sigma_deg=0.0)  # not used there


# -- track_start through the raw reader and the graph file -------------------------------------

def _graph_of(df: pd.DataFrame, tmp_path: Path):
    from mrtgn.dataset.build import graph_from_dense
    from mrtgn.dataset.graphs import load_scenario, save_scenario
    from mrtgn.dataset.raw import read_mrtgn_parquet
    from mrtgn.dataset.synthetic import write_raw_parquet
    write_raw_parquet(df, tmp_path / "s.parquet", {})
    save_scenario(graph_from_dense(read_mrtgn_parquet(tmp_path / "s.parquet"), "mrtgn"), tmp_path / "s.npz")
    return load_scenario(tmp_path / "s.npz")


def test_track_start_round_trips_into_the_graph(tmp_path):
    df = flights(duration_s=3.0)
    start = (df["time"] == 0.0) | ((df["agent_id"] == 2) & (df["time"] == 1.5))
    graph = _graph_of(df.assign(track_start=start.to_numpy()), tmp_path)
    assert graph.track_start is not None and graph.track_start.dtype == bool
    expect = np.zeros((30, 4), dtype=bool)
    expect[0, :] = True
    expect[15, 1] = True
    np.testing.assert_array_equal(graph.track_start, expect)


def test_a_table_without_track_start_gives_the_same_graph_file_as_before(tmp_path):
    graph = _graph_of(flights(duration_s=3.0), tmp_path)
    assert graph.track_start is None
    assert "track_start" not in np.load(tmp_path / "s.npz").files


def test_track_start_must_be_bool(tmp_path):
    from mrtgn.dataset.raw import read_mrtgn_parquet
    from mrtgn.dataset.synthetic import write_raw_parquet
    df = flights(duration_s=1.0)
    write_raw_parquet(df.assign(track_start=1), tmp_path / "s.parquet", {})
    with pytest.raises(MrtgnError) as err:
        read_mrtgn_parquet(tmp_path / "s.parquet")
    assert err.value.field == "track_start" and "\n" not in str(err.value)


@needs_stonesoup
def test_radar_table_builds_a_graph_with_its_slots(tmp_path):
    df = flights(duration_s=24.0, gap=(2, 6.0, 14.0))
    out = observe(df, clean(), 0)
    graph = _graph_of(out, tmp_path)
    assert graph.num_agents == out["agent_id"].nunique() == 4
    assert int(graph.track_start.sum()) == int(out["track_start"].sum()) == 5
    # the features restart at every new track: first_sample wherever a track starts
    assert graph.first_sample[graph.track_start].all()


@needs_stonesoup
def test_transponder_altitude_tracks_the_reported_altitude():
    df = flights(duration_s=12.0)
    spec = clean(altitude_source="transponder", altitude_sigma_m=10.0, elevation_sigma_deg=0.0)
    out = observe(df, spec, 0)
    assert sorted(out["agent_id"].unique()) == [1, 2, 3, 4]
    truth, dist = nearest_truth(out, df)
    np.testing.assert_array_equal(out["role"].to_numpy(), truth["role"].to_numpy())
    assert np.abs(out["z"] - 5000.0).max() < 40.0  # 10 m altitude reports, level flight
