"""Node and edge features against hand-computed values; causality; online == batch."""

import math

import numpy as np
import pytest

from mrtgn.dataset.build import graph_from_dense
from mrtgn.dataset.features import (
    EDGE_FEATURE_NAMES, NODE_FEATURE_NAMES, OnlineFeatures, scenario_features, wrap_angle,
)
from mrtgn.dataset.raw import read_mrtgn_parquet
from mrtgn.dataset.synthetic import toy_raw_scenario, write_raw_parquet

N = {name: i for i, name in enumerate(NODE_FEATURE_NAMES)}
E = {name: i for i, name in enumerate(EDGE_FEATURE_NAMES)}


def raw_table(rows):
    """rows: (time, agent_id, x, y, z, vx, vy, vz) -> a raw table in the simulator schema."""
    import pandas as pd

    df = pd.DataFrame(rows, columns=["time", "agent_id", "x", "y", "z", "vx", "vy", "vz"])
    df.insert(0, "scenario_id", "hand")
    for col in ("roll", "pitch"):
        df[col] = 0.0
    df["yaw"] = np.arctan2(df["vx"], df["vy"])
    df["team_id"] = np.where(df["agent_id"] == 3, 2, 1)
    df["intent"] = np.where(df["agent_id"] == 3, "NM", "SSS")
    df["role"] = np.where(df["agent_id"] == 3, "nm", "striker")
    df["phase"] = np.where(df["agent_id"] == 3, 0, 1)
    df["airframe"] = "f16"
    return df.astype({"agent_id": "int64", "team_id": "int64", "phase": "int64"})


# Agent 1 flies south and turns from SSW (heading -pi + atan(0.1)) to SSE (pi - atan(0.1)):
# the heading crosses +-pi. Agent 2 enters late (first row at t = 0.1). Agent 3 accelerates.
HAND_ROWS = [
    (0.0, 1, 0.0, 0.0, 1000.0, -10.0, -100.0, 0.0),
    (0.0, 3, 300.0, 400.0, 1500.0, 0.0, 50.0, 0.0),
    (0.1, 1, 0.0, 0.0, 1000.0, 10.0, -100.0, 0.0),
    (0.1, 2, 100.0, 0.0, 1000.0, 30.0, 40.0, 0.0),
    (0.1, 3, 300.0, 400.0, 1500.0, 0.0, 60.0, 0.0),
    (0.2, 1, 0.0, 0.0, 1000.0, 10.0, -100.0, 0.0),
    (0.2, 2, 100.0, 0.0, 1000.0, 40.0, 30.0, 0.0),
    (0.2, 3, 300.0, 400.0, 1500.0, 0.0, 60.0, 10.0),
]


@pytest.fixture
def hand_graph(tmp_path):
    path = tmp_path / "hand.parquet"
    write_raw_parquet(raw_table(HAND_ROWS), path, {})
    return graph_from_dense(read_mrtgn_parquet(path), "mrtgn")


def test_wrap_angle_interval():
    a = np.array([math.pi, -math.pi, 3 * math.pi, 0.0, -0.5, 2 * math.pi + 0.25])
    np.testing.assert_allclose(wrap_angle(a), [math.pi, math.pi, math.pi, 0.0, -0.5, 0.25], atol=1e-12)


def test_node_features_by_hand(hand_graph):
    g = hand_graph
    x = g.node_features.astype(np.float64)
    assert g.node_features.shape == (3, 3, 10) and g.node_features.dtype == np.float32
    np.testing.assert_array_equal(g.active, [[True, False, True], [True, True, True], [True, True, True]])
    np.testing.assert_array_equal(g.first_sample, [[True, False, True], [False, True, False], [False, False, False]])
    # agent 1: heading wraps from -3.041924 to +3.041924: a left turn of 2 atan(0.1) in 0.1 s
    np.testing.assert_allclose(x[:, 0, N["heading"]], [-3.0419240010986313, 3.0419240010986313, 3.0419240010986313], atol=1e-6)
    np.testing.assert_allclose(x[:, 0, N["turn_rate"]], [0.0, -1.9933730476618066, 0.0], atol=1e-5)
    np.testing.assert_allclose(x[:, 0, N["speed"]], [100.4987562] * 3, atol=1e-4)
    np.testing.assert_allclose(x[:, 0, N["acceleration"]], [0.0, 0.0, 0.0], atol=1e-3)
    # agent 2: inactive at t=0 (all zeros), first sample at t=0.1 (rates 0), then its own differences
    np.testing.assert_array_equal(x[0, 1], np.zeros(10))
    np.testing.assert_allclose(x[1, 1], [100, 0, 1000, 30, 40, 0, 50, math.atan2(30, 40), 0, 0], atol=1e-4)
    turn = (math.atan2(40, 30) - math.atan2(30, 40)) / 0.1  # 2.8379 rad/s clockwise
    np.testing.assert_allclose(x[2, 1, [N["speed"], N["turn_rate"], N["acceleration"]]], [50, turn, 0.0], atol=1e-3)
    # agent 3: speed 50 -> 60 -> sqrt(3700); heading 0 (north) throughout
    np.testing.assert_allclose(x[:, 2, N["acceleration"]], [0.0, 100.0, (math.sqrt(3700) - 60) / 0.1], atol=1e-3)
    np.testing.assert_allclose(x[:, 2, N["heading"]], 0.0, atol=1e-7)


def test_edge_features_by_hand(hand_graph):
    e = hand_graph.edge_features.astype(np.float64)
    assert e.shape == (3, 3, 3, 11)
    # edge 1 -> 3 at t = 0.1: p3 - p1 = (300, 400, 500), v3 - v1 = (-10, 160, 0)
    d = math.sqrt(300**2 + 400**2 + 500**2)
    expected = [d, 300, 400, 500, -10, 160, 0, 60 - math.sqrt(10100), 500,
                wrap_angle(0.0 - 3.0419240010986313), -(300 * -10 + 400 * 160) / d]
    np.testing.assert_allclose(e[1, 0, 2], expected, rtol=1e-6, atol=1e-3)
    # the reverse edge: antisymmetric differences, same distance and closing velocity
    sign = np.array([1, -1, -1, -1, -1, -1, -1, -1, -1, -1, 1])
    np.testing.assert_allclose(e[1, 2, 0], sign * np.array(expected), rtol=1e-6, atol=1e-3)
    assert e[1, 0, 2, E["closing_velocity"]] < 0  # they move apart
    # self-edges and edges to the not-yet-active agent 2 are zero
    assert not e[:, [0, 1, 2], [0, 1, 2]].any()
    assert not e[0, 1].any() and not e[0, :, 1].any()
    assert (e[1, 0, 1] != 0).any()


def test_closing_velocity_positive_when_closing():
    pos = np.array([[[0.0, 0, 0], [1000.0, 0, 0]]])
    vel = np.array([[[100.0, 0, 0], [-100.0, 0, 0]]])
    f = scenario_features(np.array([0.0]), pos, vel, np.ones((1, 2), bool))
    assert f.edge_features[0, 0, 1, E["closing_velocity"]] == pytest.approx(200.0)
    assert f.edge_features[0, 1, 0, E["closing_velocity"]] == pytest.approx(200.0)


def test_gap_restarts_differences():
    t = np.arange(4) * 0.1
    vel = np.zeros((4, 2, 3))
    vel[:, 0] = [[0, 10, 0], [0, 20, 0], [0, 30, 0], [0, 50, 0]]
    vel[:, 1] = [0, 10, 0]
    active = np.array([[1, 1], [1, 1], [0, 1], [1, 1]], bool)  # agent 0 missing at sample 2
    f = scenario_features(t, np.zeros((4, 2, 3)), vel, active)
    np.testing.assert_array_equal(f.first_sample[:, 0], [True, False, False, True])
    # no difference across the gap: 50 - 20 is never divided by anything
    np.testing.assert_allclose(f.node_features[:, 0, N["acceleration"]], [0, 100, 0, 0], atol=1e-4)


def test_heading_falls_back_to_yaw_when_not_moving():
    vel = np.zeros((1, 2, 3))
    yaw = np.array([[0.7, -2.0]])
    f = scenario_features(np.array([0.1]), np.zeros((1, 2, 3)), vel, np.ones((1, 2), bool), yaw)
    np.testing.assert_allclose(f.node_features[0, :, N["heading"]], [0.7, -2.0], atol=1e-6)


def _dense_toy(seed=3):
    import tempfile
    from pathlib import Path

    df = toy_raw_scenario("toy", seed, teams=("SSS", "Recon", "NM"), samples=40)
    df = df[~((df.agent_id == 2) & df.time.between(1.0, 1.45))]  # a gap of a few samples
    path = Path(tempfile.mkdtemp()) / "toy.parquet"
    write_raw_parquet(df, path, {})
    return read_mrtgn_parquet(path)


def test_causality_future_samples_change_nothing():
    dense = _dense_toy()
    cut = 17
    base = scenario_features(dense.time, dense.position, dense.velocity, dense.active, dense.yaw)
    rng = np.random.default_rng(0)
    pos, vel, yaw, active = dense.position.copy(), dense.velocity.copy(), dense.yaw.copy(), dense.active.copy()
    pos[cut + 1:] += rng.normal(0, 500, pos[cut + 1:].shape)
    vel[cut + 1:] += rng.normal(0, 50, vel[cut + 1:].shape)
    yaw[cut + 1:] = rng.uniform(-3, 3, yaw[cut + 1:].shape)
    active[cut + 1:, 0] = False  # an agent leaves
    pert = scenario_features(dense.time, pos, vel, active, yaw)
    np.testing.assert_array_equal(pert.node_features[: cut + 1], base.node_features[: cut + 1])
    np.testing.assert_array_equal(pert.edge_features[: cut + 1], base.edge_features[: cut + 1])
    np.testing.assert_array_equal(pert.first_sample[: cut + 1], base.first_sample[: cut + 1])
    assert not np.array_equal(pert.node_features[cut + 1:], base.node_features[cut + 1:])


def test_online_features_equal_batch():
    dense = _dense_toy()
    batch = scenario_features(dense.time, dense.position, dense.velocity, dense.active, dense.yaw)
    online = OnlineFeatures()
    assert dense.active.all(axis=0).sum() < dense.active.shape[1]  # late entry and a gap exercised
    for t in range(dense.time.shape[0]):
        idx = np.flatnonzero(dense.active[t])
        states = np.concatenate([dense.position[t, idx], dense.velocity[t, idx], dense.yaw[t, idx, None]], axis=1)
        nodes, edges, first = online.update(float(dense.time[t]), dense.agent_ids[idx], states)
        np.testing.assert_allclose(nodes, batch.node_features[t, idx], rtol=1e-6, atol=1e-5)
        np.testing.assert_allclose(edges, batch.edge_features[t][np.ix_(idx, idx)], rtol=1e-6, atol=1e-4)
        np.testing.assert_array_equal(first, batch.first_sample[t, idx])


def test_online_features_reject_bad_input():
    online = OnlineFeatures()
    online.update(0.0, np.array([1, 2]), np.zeros((2, 6)))
    with pytest.raises(ValueError):
        online.update(0.0, np.array([1, 2]), np.zeros((2, 6)))  # time must increase
    with pytest.raises(ValueError):
        online.update(0.1, np.array([1, 2]), np.zeros((2, 5)))
