"""``plot-scenario --observation`` (issue 23): the observed tracks drawn over the truth."""

from __future__ import annotations

import numpy as np
import pytest
from typer.testing import CliRunner

from mrtgn.cli import app
from mrtgn.dataset.synthetic import toy_raw_scenario, write_raw_parquet
from mrtgn.sim.plots import read_scenario_table, scenario_figure

OBS = '[observation]\nposition_sigma_h_m = 300.0\nposition_sigma_v_m = 100.0\nupdate_interval_s = 1.0\n'


@pytest.fixture()
def files(tmp_path):
    df = toy_raw_scenario("toy_000", 3, teams=("SSS", "NM"), samples=40)
    write_raw_parquet(df, tmp_path / "toy_000.parquet", {})
    (tmp_path / "obs.toml").write_text(OBS)
    return tmp_path / "toy_000.parquet", tmp_path / "obs.toml"


def test_cli_writes_the_overlay_png(files, tmp_path):
    traj, spec = files
    res = CliRunner().invoke(app, ["plot-scenario", str(traj), "--out", str(tmp_path / "o.png"),
                                   "--observation", str(spec)])
    assert res.exit_code == 0, res.output
    plain = CliRunner().invoke(app, ["plot-scenario", str(traj), "--out", str(tmp_path / "p.png")])
    assert plain.exit_code == 0, plain.output
    png = (tmp_path / "o.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 1000
    assert png != (tmp_path / "p.png").read_bytes()


def test_observed_lines_differ_from_truth(files):
    from mrtgn.dataset.build import file_seed
    from mrtgn.dataset.observation import load_observation, observe

    traj, spec = files
    df, meta = read_scenario_table(traj)
    observed = observe(df, load_observation(spec), file_seed(traj))
    fig = scenario_figure(df, meta, "toy_000", observed)
    lines = {line.get_gid(): line for ax in fig.axes for line in ax.get_lines() if line.get_gid()}
    agents = sorted(df.agent_id.unique())
    assert {f"overlay:{a}" for a in agents} <= set(lines) and {f"truth:{a}" for a in agents} <= set(lines)
    for a in agents:
        truth, seen = lines[f"truth:{a}"], lines[f"overlay:{a}"]
        n = len(seen.get_xdata())
        assert 0 < n <= len(truth.get_xdata())  # hold: from the first report on
        diff = np.asarray(seen.get_xdata()) - np.asarray(truth.get_xdata())[-n:]
        assert np.abs(diff).max() > 0.01  # km: the 300 m noise shows
    assert "observed" in [t.get_text() for t in fig.axes[0].get_legend().get_texts()]


def test_bad_observation_file_exits_2(files, tmp_path):
    traj, spec = files
    spec.write_text('[observation]\nupdate_interval_s = 0.0\n')
    res = CliRunner().invoke(app, ["plot-scenario", str(traj), "--out", str(tmp_path / "o.png"),
                                   "--observation", str(spec)])
    assert res.exit_code == 2 and "update_interval_s" in res.output
    assert not (tmp_path / "o.png").exists()
