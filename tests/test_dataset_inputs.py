"""Model input feature sets: hand-computed values on tiny scenes, invariance of the
``invariant`` set under rigid motions, normalisation files per feature set."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from mrtgn.dataset.features import edge_features, node_features
from mrtgn.dataset.inputs import FEATURE_SETS, invariant_edges, invariant_nodes
from mrtgn.dataset.loader import WindowLoader
from mrtgn.dataset.pipeline import InputPipeline, fit_pipeline
from mrtgn.dataset.synthetic import write_toy_dataset


def _scene(positions, velocities):
    """Stored (paper) features of one sample: positions/velocities (N, 3) -> nodes (1, N, 10), edges (1, N, N, 11)."""
    p = np.asarray(positions, dtype=np.float64)[None]
    v = np.asarray(velocities, dtype=np.float64)[None]
    active = np.ones(p.shape[:2], dtype=bool)
    nodes, _ = node_features(np.array([0.0]), p, v, active)
    return nodes, edge_features(nodes, active), active


def test_invariant_edges_by_hand():
    # agent 0 flies north at 200 m/s; agent 1 is 1 km east (to its right), flying east at 200 m/s
    nodes, edges, _ = _scene([[0, 0, 1000], [1000, 0, 1100]], [[0, 200, 0], [200, 0, 0]])
    e = invariant_edges(nodes, edges)[0]  # (2, 2, 11)
    names = FEATURE_SETS["invariant"].edge_names
    got = dict(zip(names, e[0, 1].tolist()))
    assert got["log_distance"] == pytest.approx(math.log1p(math.hypot(1000, 100) / 100), rel=1e-6)
    assert got["fwd"] == pytest.approx(0.0, abs=1e-6)
    assert got["right"] == pytest.approx(math.log1p(10.0), rel=1e-6)  # slog(1000 m), 100 m unit
    assert got["dz"] == pytest.approx(math.log1p(10.0), rel=1e-6)  # slog(100 m), 10 m unit
    # relative velocity (200, -200) in agent 0's frame: forward -200, right +200
    assert got["dv_fwd"] == pytest.approx(-200.0, rel=1e-6)
    assert got["dv_right"] == pytest.approx(200.0, rel=1e-6)
    assert got["sin_dheading"] == pytest.approx(1.0, rel=1e-6)  # j heads 90 deg clockwise of i
    assert got["cos_dheading"] == pytest.approx(0.0, abs=1e-6)
    # seen from agent 1 (heading east), agent 0 is 1 km behind... to the west = behind-left? west is behind
    back = dict(zip(names, e[1, 0].tolist()))
    assert back["fwd"] == pytest.approx(-math.log1p(10.0), rel=1e-6)
    assert back["right"] == pytest.approx(0.0, abs=1e-6)
    assert np.all(e[0, 0] == 0.0) and np.all(e[1, 1] == 0.0)  # no self-edges


def test_invariant_nodes_drop_absolute_horizontal_state():
    nodes, _, _ = _scene([[5000, -3000, 800]], [[30, 40, 10]])
    x = invariant_nodes(nodes)[0, 0]
    names = FEATURE_SETS["invariant"].node_names
    got = dict(zip(names, x.tolist()))
    assert got == pytest.approx({"z": 800.0, "vz": 10.0, "speed": math.sqrt(2600.0), "turn_rate": 0.0,
                                 "acceleration": 0.0, "climb_angle": math.atan2(10.0, 50.0)}, rel=1e-6)


def test_invariant_set_is_invariant_under_rigid_motion():
    rng = np.random.default_rng(0)
    p = rng.normal(0, 5000, (1, 6, 3))
    v = rng.normal(0, 150, (1, 6, 3))
    nodes, edges, active = _scene(p[0], v[0])
    fs = FEATURE_SETS["invariant"]
    base_n, base_e = fs.nodes(nodes), fs.edges(nodes, edges)
    paper_changed = False
    for angle in (0.3, 2.0, -2.9):
        # rotate clockwise by ``angle`` about the vertical axis (heading th -> th + angle), then shift
        c, s = math.cos(angle), math.sin(angle)
        turn = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])  # (u, v) -> (u c + v s, -u s + v c)
        n, e, _ = _scene(p[0] @ turn + [1234.0, -777.0, 0.0], v[0] @ turn)
        np.testing.assert_allclose(fs.nodes(n), base_n, rtol=1e-5, atol=1e-4)
        np.testing.assert_allclose(fs.edges(n, e), base_e, rtol=1e-4, atol=1e-3)
        paper_changed |= not np.allclose(n, nodes, atol=1.0)
    assert paper_changed  # the stored features themselves did move


@pytest.fixture(scope="module")
def toy(tmp_path_factory):
    root = tmp_path_factory.mktemp("inputs")
    return write_toy_dataset(root / "raw", root / "graphs", scenarios=4, seed=1, samples=12)


def test_invariant_features_through_the_loader(toy):
    norm = fit_pipeline(toy.split("train"), "invariant")
    batch = next(iter(WindowLoader(list(toy), norm, window=5, batch_size=4, shuffle=False)))
    assert batch.node_features.shape[-1] == 6 and batch.edge_features.shape[-1] == 11
    obs = batch.observed.numpy()
    assert np.all(batch.node_features.numpy()[~obs] == 0.0)
    n = obs.shape[-1]
    diag = batch.edge_features.numpy()[:, :, np.arange(n), np.arange(n)]
    assert np.all(diag == 0.0)


def test_normalization_files_per_feature_set(toy, tmp_path):
    paper = fit_pipeline(toy.split("train"))
    assert "features" not in paper.to_json()  # the paper's files stay as they were
    inv = fit_pipeline(toy.split("train"), "invariant")
    obj = json.loads(json.dumps(inv.to_json()))
    assert obj["features"] == "invariant" and obj["node"]["names"] == list(FEATURE_SETS["invariant"].node_names)
    back = InputPipeline.from_json(obj)
    assert back.features == "invariant"
    np.testing.assert_array_equal(back.statistics.node_scale, inv.statistics.node_scale)
    obj["node"]["names"] = obj["node"]["names"][::-1]
    with pytest.raises(ValueError, match="node feature names"):
        InputPipeline.from_json(obj)


def test_wide_scale_takes_the_larger_spread():
    from mrtgn.dataset.normalization import robust_center_scale

    # 90 % level flight (vz = 0) and 10 % climbs at 30 m/s: the IQR is 0, the 1-99 % range is not
    values = np.concatenate([np.zeros(900), np.full(100, 30.0)])[:, None]
    _, iqr_scale = robust_center_scale(values)
    _, wide = robust_center_scale(values, wide=True)
    assert wide[0] == pytest.approx(30.0 / 4.653) and iqr_scale[0] == pytest.approx(30.0 / 4.653)
    values = np.concatenate([np.linspace(-1, 1, 980), np.full(20, 30.0)])[:, None]
    _, iqr_scale = robust_center_scale(values)
    _, wide = robust_center_scale(values, wide=True)
    q01, q25, q75, q99 = np.quantile(values[:, 0], [0.01, 0.25, 0.75, 0.99])
    assert iqr_scale[0] == pytest.approx((q75 - q25) / 1.349)
    assert wide[0] == pytest.approx(max((q75 - q25) / 1.349, (q99 - q01) / 4.653)) and wide[0] > iqr_scale[0]
