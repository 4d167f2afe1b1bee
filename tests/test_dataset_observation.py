"""The ``noise`` observation level (issue 23, item 1): Kalman filter, schedule, hold / mask,
determinism, labels and the spec's one-line errors."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from mrtgn.dataset.observation import (
    INITIAL_VELOCITY_SIGMA_MPS,
    NoiseObservation,
    kalman_cv,
    load_observation,
    observe_trajectory,
)
from mrtgn.errors import MrtgnError

SPECS = Path(__file__).resolve().parent.parent / "scenarios" / "observation"
LABELS = ["scenario_id", "time", "agent_id", "team_id", "intent", "role", "phase", "airframe"]


def straight_table(n_agents: int = 4, n_samples: int = 200, dt: float = 0.1) -> pd.DataFrame:
    """Constant-velocity truth tracks in the simulator's layout (time, then agent order)."""
    t = np.arange(n_samples) * dt
    rows = []
    for a in range(n_agents):
        vel = np.array([100.0 + 10 * a, -50.0 + 5 * a, 2.0 * (a % 3 - 1)])
        start = np.array([1000.0 * a, 500.0, 5000.0 + 100 * a])
        pos = start + t[:, None] * vel
        rows.append(pd.DataFrame({
            "scenario_id": "s0", "time": t, "agent_id": a + 1,
            "x": pos[:, 0], "y": pos[:, 1], "z": pos[:, 2],
            "vx": vel[0], "vy": vel[1], "vz": vel[2],
            "roll": 0.0, "pitch": 0.0, "yaw": float(np.arctan2(vel[0], vel[1])),
            "team_id": a % 2, "intent": ["NM", "AT"][a % 2], "role": "leader", "phase": (np.arange(n_samples) // 50),
            "airframe": "f16",
        }))
    df = pd.concat(rows).sort_values(["time", "agent_id"], kind="stable").reset_index(drop=True)
    return df.astype({"agent_id": "int64", "team_id": "int64", "phase": "int64"})


def exact(**kw) -> NoiseObservation:
    """Zero noise, a report at every sample, every report detected."""
    base = dict(position_sigma_h_m=0.0, position_sigma_v_m=0.0, update_interval_s=0.1,
                detection_probability=1.0, kalman_accel_sigma_mps2=0.0)
    base.update(kw)
    return NoiseObservation(**base)


# -- the Kalman filter against a hand-computed case --------------------------------------------

def test_kalman_matches_hand_computed_updates():
    r, s_a = 4.0, 1.0  # measurement variance (sigma 2 m) and accel sigma
    time = np.array([0.0, 1.0, 3.0])
    zs = np.array([0.0, 10.0, 31.0])
    z = np.repeat(zs[:, None, None], 3, axis=2)  # (T, 1, 3): same on every axis
    report = np.ones((3, 1), dtype=bool)
    p, v, cov = kalman_cv(time, report, z, np.full(3, 2.0), s_a)

    # after the first report: x = (z0, 0), P = diag(R, V0^2)
    v0 = INITIAL_VELOCITY_SIGMA_MPS ** 2
    assert p[0, 0, 0] == 0.0 and v[0, 0, 0] == 0.0
    np.testing.assert_array_equal(cov[0, 0, 0], [r, 0.0, v0])

    # the second, by hand: dt = 1, F = [[1,1],[0,1]], Q = [[1/4,1/2],[1/2,1]]
    a = r + v0 + 0.25  # F P F^T + Q, (0, 0)
    b = v0 + 0.5
    c = v0 + 1.0
    s = a + r
    assert p[1, 0, 0] == pytest.approx(10.0 * a / s, rel=1e-12)
    assert v[1, 0, 0] == pytest.approx(10.0 * b / s, rel=1e-12)
    np.testing.assert_allclose(cov[1, 0, 0], [a * r / s, b * r / s, c - b * b / s], rtol=1e-12)

    # the third with matrices: dt = 2
    x = np.array([p[1, 0, 0], v[1, 0, 0]])
    P = np.array([[cov[1, 0, 0, 0], cov[1, 0, 0, 1]], [cov[1, 0, 0, 1], cov[1, 0, 0, 2]]])
    F = np.array([[1.0, 2.0], [0.0, 1.0]])
    G = np.array([[2.0], [2.0]])  # [dt^2 / 2, dt]
    Q = s_a ** 2 * G @ G.T
    H = np.array([[1.0, 0.0]])
    x = F @ x
    P = F @ P @ F.T + Q
    K = P @ H.T / (H @ P @ H.T + r)
    x = x + (K * (31.0 - H @ x)).ravel()
    P = (np.eye(2) - K @ H) @ P
    np.testing.assert_allclose([p[2, 0, 0], v[2, 0, 0]], x, rtol=1e-10)
    np.testing.assert_allclose(cov[2, 0, 0], [P[0, 0], P[0, 1], P[1, 1]], rtol=1e-9)
    # the axes are independent and equal here
    np.testing.assert_array_equal(p[:, 0, 0], p[:, 0, 2])


# -- the observed table ------------------------------------------------------------------------

def test_zero_noise_full_rate_gives_truth():
    df = straight_table()
    out = observe_trajectory(df, exact(), scenario_seed=3)
    assert list(out.columns) == list(df.columns)
    assert (out.dtypes == df.dtypes).all()
    assert len(out) == len(df)
    np.testing.assert_allclose(out[["x", "y", "z"]].to_numpy(), df[["x", "y", "z"]].to_numpy(), atol=1e-2)
    late = out["time"].to_numpy() > 1.0
    np.testing.assert_allclose(out.loc[late, ["vx", "vy", "vz"]].to_numpy(),
                               df.loc[late, ["vx", "vy", "vz"]].to_numpy(), atol=1e-3)
    np.testing.assert_allclose(out.loc[late, "yaw"], df.loc[late, "yaw"], atol=1e-5)
    # truth-plus-noise with no noise: exactly the truth
    out = observe_trajectory(df, exact(velocity="truth-plus-noise"))
    np.testing.assert_array_equal(out[["x", "y", "z", "vx", "vy", "vz"]].to_numpy(),
                                  df[["x", "y", "z", "vx", "vy", "vz"]].to_numpy())


def test_labels_stay_the_truth():
    df = straight_table()
    spec = NoiseObservation(update_interval_s=1.0, detection_probability=0.8)
    for between in ("hold", "mask"):
        out = observe_trajectory(df, dataclasses.replace(spec, between_reports=between))
        merged = out[LABELS].merge(df[LABELS], on=["time", "agent_id"], suffixes=("", "_truth"))
        assert len(merged) == len(out)
        for col in ("scenario_id", "team_id", "intent", "role", "phase", "airframe"):
            assert (merged[col] == merged[f"{col}_truth"]).all(), col


def test_deterministic_in_seed_and_scenario():
    df = straight_table()
    spec = NoiseObservation(detection_probability=0.9, dropout_rate_per_s=0.05, dropout_mean_s=2.0)
    a = observe_trajectory(df, spec, scenario_seed=1)
    pd.testing.assert_frame_equal(a, observe_trajectory(df.copy(), spec, scenario_seed=1))
    for other in (observe_trajectory(df, dataclasses.replace(spec, seed=1), scenario_seed=1),
                  observe_trajectory(df, spec, scenario_seed=2),
                  observe_trajectory(df.assign(scenario_id="s1"), spec, scenario_seed=1)):
        assert len(other) != len(a) or not np.array_equal(other["x"].to_numpy(), a["x"].to_numpy())


def test_update_interval_and_detection_probability_respected():
    n_agents, n_samples, dt, interval = 20, 500, 0.1, 1.0
    df = straight_table(n_agents, n_samples, dt)
    spec = NoiseObservation(update_interval_s=interval, detection_probability=1.0, between_reports="mask", seed=7)
    due = observe_trajectory(df, spec)
    per_agent = due.groupby("agent_id").size().to_numpy()
    duration = n_samples * dt
    assert ((per_agent >= duration / interval) & (per_agent <= duration / interval + 1)).all()
    # the report times are one interval apart
    gaps = due.groupby("agent_id")["time"].diff().dropna().to_numpy()
    np.testing.assert_allclose(gaps, interval, atol=1e-6)

    p = 0.9
    got = len(observe_trajectory(df, dataclasses.replace(spec, detection_probability=p)))
    n = len(due)  # the same seed draws the same schedule: these are the due reports
    assert abs(got - n * p) <= 4 * np.sqrt(n * p * (1 - p))

    bursts = dataclasses.replace(spec, dropout_rate_per_s=0.1, dropout_mean_s=3.0)
    assert len(observe_trajectory(df, bursts)) < n


def test_mask_drops_rows_and_hold_keeps_the_last_estimate():
    df = straight_table(n_agents=3, n_samples=100)
    spec = NoiseObservation(update_interval_s=1.0, detection_probability=1.0, position_sigma_h_m=10.0)
    held = observe_trajectory(df, spec)
    masked = observe_trajectory(df, dataclasses.replace(spec, between_reports="mask"))
    assert len(masked) < len(held)
    for agent, track in held.groupby("agent_id"):
        reports = masked[masked["agent_id"] == agent].set_index("time")
        first = reports.index.min()
        truth_rows = (df["agent_id"] == agent) & (df["time"] >= first - 1e-9)
        assert len(track) == truth_rows.sum()  # every truth sample from the first report on
        for col in ("x", "vx", "yaw"):
            at = track.set_index("time")[col]
            np.testing.assert_array_equal(at.loc[reports.index], reports[col])
            # between reports: the value of the last report
            last = reports[col].reindex(at.index, method="ffill")
            np.testing.assert_array_equal(at.to_numpy(), last.to_numpy())


def test_noise_has_the_asked_sigma():
    df = straight_table(n_agents=20, n_samples=500)
    spec = NoiseObservation(position_sigma_h_m=25.0, position_sigma_v_m=5.0, update_interval_s=0.1,
                            velocity="truth-plus-noise", velocity_sigma_mps=3.0, between_reports="mask")
    out = observe_trajectory(df, spec)
    err = out[["x", "y", "z", "vx"]].to_numpy() - df[["x", "y", "z", "vx"]].to_numpy()
    np.testing.assert_allclose(err.std(axis=0), [25.0, 25.0, 5.0, 3.0], rtol=0.05)


# -- the spec: fields and TOML -----------------------------------------------------------------

@pytest.mark.parametrize("field,value", [
    ("position_sigma_h_m", -1.0), ("position_sigma_v_m", float("nan")), ("update_interval_s", 0.0),
    ("detection_probability", 0.0), ("detection_probability", 1.5), ("dropout_rate_per_s", -0.1),
    ("dropout_mean_s", -1.0), ("between_reports", "keep"), ("velocity", "diff"), ("velocity_sigma_mps", -2.0),
    ("kalman_accel_sigma_mps2", float("inf")), ("seed", -1), ("seed", 1.5), ("level", "radar"),
    ("position_sigma_h_m", True),
])
def test_bad_field_is_one_line_naming_it(field, value):
    with pytest.raises(MrtgnError) as err:
        NoiseObservation(**{field: value})
    assert err.value.field == field and "\n" not in str(err.value)


def test_dropout_length_needed_with_a_rate():
    with pytest.raises(MrtgnError, match="dropout_mean_s"):
        NoiseObservation(dropout_rate_per_s=0.1)


@pytest.mark.parametrize("text,key", [
    ("[observation]\nsigma_m = 3\n", "observation.sigma_m"),
    ("[observation]\nposition_sigma_h_m = '25'\n", "observation.position_sigma_h_m"),
    ("[observation]\nseed = 1.0\n", "observation.seed"),
    ("[observation]\ndetection_probability = 2\n", "observation.detection_probability"),
    ("[observation]\nvelocity = 'exact'\n", "observation.velocity"),
    ("[observation]\ndropout_rate_per_s = 1\n", "observation.dropout_mean_s"),
    ("[observer]\n", "observer"),
    ("observation = 3\n", "observation"),
    ("", "observation"),
])
def test_bad_toml_is_one_line_naming_file_and_key(tmp_path, text, key):
    path = tmp_path / "obs.toml"
    path.write_text(text)
    with pytest.raises(MrtgnError) as err:
        load_observation(path)
    message = str(err.value)
    assert message.startswith(f"{path}: {key}: ") and "\n" not in message


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(MrtgnError, match="observation file not found"):
        load_observation(tmp_path / "nope.toml")
    (tmp_path / "bad.toml").write_text("[observation\n")
    with pytest.raises(MrtgnError, match="not valid TOML"):
        load_observation(tmp_path / "bad.toml")


def test_shipped_specs_load():
    a = load_observation(SPECS / "tracker-25m-1hz.toml")
    assert (a.position_sigma_h_m, a.update_interval_s, a.detection_probability) == (25.0, 1.0, 0.95)
    b = load_observation(SPECS / "tracker-50m-2s.toml")
    assert (b.position_sigma_h_m, b.update_interval_s, b.detection_probability) == (50.0, 2.0, 0.9)
    assert load_observation(SPECS / "tracker-25m-1hz.toml") == a  # frozen, comparable


def test_held_observation_reads_back_as_a_raw_table(tmp_path):
    from mrtgn.dataset.raw import read_mrtgn_parquet
    from mrtgn.dataset.synthetic import toy_raw_scenario, write_raw_parquet
    df = toy_raw_scenario("toy0", 1)
    out = observe_trajectory(df, load_observation(SPECS / "tracker-25m-1hz.toml"), scenario_seed=1)
    write_raw_parquet(out, tmp_path / "toy0.parquet", {})
    dense = read_mrtgn_parquet(tmp_path / "toy0.parquet")
    assert dense.active.sum() == len(out) <= len(df)


# -- between_reports = "predict" ----------------------------------------------------------------

def test_predict_extrapolates_at_the_reported_velocity():
    """Exact reports of straight tracks, true velocity: the constant-velocity prediction between
    reports is the truth itself (x(t) = x0 + v t, by hand), where holding lags behind."""
    df = straight_table(n_agents=3, n_samples=60)
    spec = exact(update_interval_s=1.0, velocity="truth-plus-noise", between_reports="predict")
    pred = observe_trajectory(df, spec).set_index(["time", "agent_id"])
    held = observe_trajectory(df, dataclasses.replace(spec, between_reports="hold")).set_index(["time", "agent_id"])
    truth = df.set_index(["time", "agent_id"]).loc[pred.index]
    np.testing.assert_allclose(pred[["x", "y", "z"]].to_numpy(), truth[["x", "y", "z"]].to_numpy(), atol=1e-9)
    lag = np.abs(held["x"].to_numpy() - truth["x"].to_numpy())
    assert lag.max() == pytest.approx(0.9 * 120.0)  # agent 3 (vx 120 m/s), 0.9 s after a report
    np.testing.assert_array_equal(pred[["vx", "vy", "vz", "yaw"]].to_numpy(), held[["vx", "vy", "vz", "yaw"]].to_numpy())


def test_predict_moves_the_kalman_estimate_on_from_each_report():
    df = straight_table(n_agents=2, n_samples=50)
    spec = NoiseObservation(position_sigma_h_m=20.0, update_interval_s=1.0, between_reports="predict")
    pred = observe_trajectory(df, spec)
    reports = observe_trajectory(df, dataclasses.replace(spec, between_reports="mask"))
    for agent, track in pred.groupby("agent_id"):
        rep = reports[reports["agent_id"] == agent].set_index("time")
        t = track["time"].to_numpy()
        last = rep.index.to_numpy()[np.searchsorted(rep.index.to_numpy(), t + 1e-9) - 1]
        for pos, vel in (("x", "vx"), ("y", "vy"), ("z", "vz")):
            expected = rep[pos].loc[last].to_numpy() + (t - last) * rep[vel].loc[last].to_numpy()
            np.testing.assert_allclose(track[pos].to_numpy(), expected, rtol=1e-12)
