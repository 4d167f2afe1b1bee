"""``build-graphs --observation`` (issue 23): observed graphs, truth labels, the spec in the
manifest and the source hashes, determinism, and the truth's grid under ``mask``."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

from mrtgn.dataset.build import BuildConfig, build_graphs
from mrtgn.dataset.folder import PERFECT, observation_name, read_manifest
from mrtgn.dataset.graphs import load_scenario
from mrtgn.dataset.observation import NamedObservation, NoiseObservation
from mrtgn.dataset.synthetic import toy_raw_scenario, write_raw_parquet
from mrtgn.errors import MrtgnError

HOLD = NamedObservation("hold-25m", NoiseObservation(position_sigma_h_m=25.0, position_sigma_v_m=25.0,
                                                     update_interval_s=1.0, detection_probability=0.9))
MASK = NamedObservation("mask-1s", NoiseObservation(update_interval_s=1.0, between_reports="mask"))


@pytest.fixture(scope="module")
def raw(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("raw")
    for i in range(3):
        sid = f"toy_{i:03d}"
        df = toy_raw_scenario(sid, 100 + i, teams=("SSS", "NM", "NM"), samples=40)
        write_raw_parquet(df, root / f"{sid}.parquet", {"generator": "test", "seed": 100 + i})
    return root


def members(path: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(path) as zf:
        return {name: zf.read(name) for name in zf.namelist()}


def test_observed_graphs_differ_labels_stay_truth(raw, tmp_path):
    build_graphs(raw, tmp_path / "clean")
    build_graphs(raw, tmp_path / "obs", BuildConfig(observation=HOLD))
    clean = load_scenario(tmp_path / "clean" / "toy_000.npz")
    obs = load_scenario(tmp_path / "obs" / "toy_000.npz")
    np.testing.assert_array_equal(clean.time, obs.time)
    np.testing.assert_array_equal(clean.agent_ids, obs.agent_ids)
    assert not np.allclose(clean.node_features, obs.node_features)
    # hold: an agent is active from its first report on; there its labels are the truth's
    assert (obs.active <= clean.active).all() and obs.active.sum() < clean.active.sum()
    for name in ("team", "intent", "phase", "role"):
        np.testing.assert_array_equal(getattr(obs, name)[obs.active], getattr(clean, name)[obs.active])
        assert (getattr(obs, name)[~obs.active] == -1).all()
    assert json.loads((tmp_path / "obs" / "splits.json").read_text()) == \
        json.loads((tmp_path / "clean" / "splits.json").read_text())


def test_manifest_records_the_spec_and_clean_has_none(raw, tmp_path):
    build_graphs(raw, tmp_path / "clean")
    build_graphs(raw, tmp_path / "obs", BuildConfig(observation=HOLD))
    assert "observation" not in read_manifest(tmp_path / "clean")
    record = read_manifest(tmp_path / "obs")["observation"]
    assert record["name"] == "hold-25m"
    assert record["spec"]["position_sigma_h_m"] == 25.0 and record["spec"]["between_reports"] == "hold"
    assert record["spec"]["level"] == "noise" and record["spec"]["seed"] == 0
    assert observation_name(tmp_path / "obs") == "hold-25m" and observation_name(tmp_path / "clean") == PERFECT


def test_same_spec_skips_changed_spec_rebuilds(raw, tmp_path):
    first = build_graphs(raw, tmp_path / "g", BuildConfig(observation=HOLD))
    assert len(first.built) == 3
    renamed = NamedObservation("other-name", HOLD.spec)  # the name does not change a graph
    assert build_graphs(raw, tmp_path / "g", BuildConfig(observation=renamed)).built == ()
    changed = NamedObservation("hold-25m", NoiseObservation(position_sigma_h_m=10.0, update_interval_s=1.0))
    assert len(build_graphs(raw, tmp_path / "g", BuildConfig(observation=changed)).built) == 3
    assert len(build_graphs(raw, tmp_path / "g").built) == 3  # back to perfect states
    assert "observation" not in read_manifest(tmp_path / "g")


def test_deterministic_same_spec_same_graph_bytes(raw, tmp_path):
    build_graphs(raw, tmp_path / "a", BuildConfig(observation=HOLD))
    build_graphs(raw, tmp_path / "b", BuildConfig(observation=HOLD))
    for name in ("toy_000.npz", "toy_002.npz"):
        assert members(tmp_path / "a" / name) == members(tmp_path / "b" / name)
    reseeded = NamedObservation("hold-25m", NoiseObservation(**{**HOLD.resolved_fields(), "seed": 1}))
    build_graphs(raw, tmp_path / "c", BuildConfig(observation=reseeded))
    assert members(tmp_path / "a" / "toy_000.npz") != members(tmp_path / "c" / "toy_000.npz")


def test_two_scenarios_get_different_draws(raw, tmp_path):
    build_graphs(raw, tmp_path / "g", BuildConfig(observation=MASK))
    a = load_scenario(tmp_path / "g" / "toy_000.npz").active
    b = load_scenario(tmp_path / "g" / "toy_001.npz").active
    assert a.shape == b.shape and not np.array_equal(a, b)


def test_mask_keeps_the_truth_grid(raw, tmp_path):
    build_graphs(raw, tmp_path / "clean")
    build_graphs(raw, tmp_path / "mask", BuildConfig(observation=MASK))
    clean = load_scenario(tmp_path / "clean" / "toy_000.npz")
    obs = load_scenario(tmp_path / "mask" / "toy_000.npz")
    np.testing.assert_array_equal(obs.time, clean.time)  # 10 Hz although reports are 1 Hz
    per_agent = obs.active.sum(axis=0)
    assert ((per_agent >= 3) & (per_agent <= 5)).all()  # 4 s of truth: one report a second
    assert (obs.intent[~obs.active] == -1).all()


def test_htid_sources_cannot_be_observed(tmp_path):
    (tmp_path / "raw").mkdir()
    (tmp_path / "raw" / "a.csv").write_text("x\n")
    with pytest.raises(MrtgnError, match="format"):
        build_graphs(tmp_path / "raw", tmp_path / "g", BuildConfig(source_format="htid", observation=HOLD))
    assert not (tmp_path / "g").exists()
