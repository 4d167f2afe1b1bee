"""Round trips of ``mrtgn predict`` with the bundled model: a simulated recording predicted from its
parquet and from its own ACMI export; the same tracks as CSV in metres and in feet and knots.
(lat/lon -> project frame -> lat/lon on known points: test_dataset_track_readers.py.)"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from mrtgn.cli import app
from mrtgn.dataset.track_csv import FT_M, KT_MPS
from mrtgn.sim.scenario import dumps_toml
from scenario_docs import sss_and_nm_scenario

runner = CliRunner()


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    root = tmp_path_factory.mktemp("roundtrip")
    spec = root / "spec.toml"
    spec.write_text(dumps_toml(sss_and_nm_scenario("rt")))
    res = runner.invoke(app, ["simulate", str(spec), "--out", str(root / "raw")])
    assert res.exit_code == 0, res.output
    return root


def predicted(inputs, out, *extra):
    res = runner.invoke(app, ["predict", *map(str, inputs), "--out", str(out), *extra])
    assert res.exit_code == 0, res.output
    return pd.read_parquet(out / "predictions.parquet")


def same_team(table: pd.DataFrame) -> dict[float, np.ndarray]:
    """Per sample time, the (n, n) same-team relation (independent of the labels' names)."""
    out = {}
    for t, rows in table.groupby("time"):
        team = rows.team_pred.to_numpy()
        out[round(t, 3)] = team[:, None] == team[None, :]
    return out


def test_acmi_export_predicts_as_the_parquet(flown, tmp_path):
    parquet = flown / "raw" / "rt.parquet"
    acmi = tmp_path / "rt.acmi"
    res = runner.invoke(app, ["export-acmi", str(parquet), "--out", str(acmi)])
    assert res.exit_code == 0, res.output
    a = predicted([parquet], tmp_path / "a")
    b = predicted([acmi], tmp_path / "b")
    # mrtgn's export writes id = agent id + 1: predict maps it back; same samples, same aircraft
    assert list(zip(a.time.round(3), a.agent_id)) == list(zip(b.time.round(3), b.agent_id))
    assert (b.source == "rt").all()
    assert np.abs(a[["x", "y"]].to_numpy() - b[["x", "y"]].to_numpy()).max() < 1.0  # ACMI keeps ~1 cm, 0.1 m alt
    # velocities come from the track for the ACMI input (resampling noise): nearly the same predictions
    assert (a.intent_pred.to_numpy() == b.intent_pred.to_numpy()).mean() >= 0.95
    ta, tb = same_team(a), same_team(b)
    assert np.mean([np.array_equal(ta[t], tb[t]) for t in ta]) >= 0.95
    assert np.abs(a.p_SSS.to_numpy() - b.p_SSS.to_numpy()).max() < 0.2


def test_csv_in_feet_and_knots_predicts_as_in_metres(flown, tmp_path):
    raw = pd.read_parquet(flown / "raw" / "rt.parquet")
    metres = raw[["time", "agent_id", "x", "y", "z", "vx", "vy", "vz", "yaw"]].rename(columns={"agent_id": "id"})
    feet = metres.copy()
    feet[["x", "y", "z"]] = metres[["x", "y", "z"]] / FT_M
    feet[["vx", "vy", "vz"]] = metres[["vx", "vy", "vz"]] / KT_MPS
    (tmp_path / "m").mkdir()
    (tmp_path / "f").mkdir()
    metres.to_csv(tmp_path / "m" / "rt.csv", index=False)
    feet.rename(columns=str.upper).to_csv(tmp_path / "f" / "rt.csv", index=False)  # names are case-insensitive
    a = predicted([tmp_path / "m" / "rt.csv"], tmp_path / "a")
    b = predicted([tmp_path / "f" / "rt.csv"], tmp_path / "b", "--units", "ft", "--speed-units", "kt")
    assert list(a.intent_pred) == list(b.intent_pred) and list(a.team_pred) == list(b.team_pred)
    assert np.allclose(a[["x", "y", "z"]], b[["x", "y", "z"]], atol=1e-6)
    probs = [c for c in a.columns if c.startswith("p_")]
    assert np.allclose(a[probs], b[probs], atol=1e-5)
    # and the CSV in metres, velocities given, predicts as the parquet itself
    c = predicted([flown / "raw" / "rt.parquet"], tmp_path / "c")
    assert list(a.intent_pred) == list(c.intent_pred) and np.allclose(a[probs], c[probs], atol=1e-5)
