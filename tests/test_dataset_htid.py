"""The published dataset's CSV reader on a small file written in that format."""

import numpy as np
import pytest
from typer.testing import CliRunner

from mrtgn.cli import app
from mrtgn.dataset import load_graphs, observation_mask
from mrtgn.dataset.build import graph_from_dense
from mrtgn.dataset.htid import read_htid_csv
from mrtgn.errors import MrtgnError
from mrtgn.labels import INTENT_INDEX

HEADER = "time,id,x,y,z,vx,vy,vz,yaw,pitch,roll,Team_id,Intent_id"
NODE_HEADER = ("time,id,pos_x,pos_y,pos_z,vel_x,vel_y,vel_z,speed,heading_angle,turn_rate,"
               "acceleration,Team_id,Intent_id")
# ids 1, 2: team 1 flying Recon (intent 4); ids 7, 9: NM (intent 5) sharing team number 3;
# id 4: team 2, SSS (intent 1).
AGENTS = [(1.0, 1, 4), (2.0, 1, 4), (4.0, 2, 1), (7.0, 3, 5), (9.0, 3, 5)]


def write_htid(path, samples=4, node_features=False, padding=3):
    lines = [HEADER]
    node_lines = [NODE_HEADER]
    for k in range(samples):
        t = round(0.1 * (k + 1), 1)
        for aid, team, intent in AGENTS:
            v = (0.0, 0.0) if k == 0 else (10.0 * aid, 5.0)  # zero velocities at the first sample
            x, y = 100.0 * aid + v[0] * 0.1 * k, v[1] * 0.1 * k
            ident = f"{aid:.1f}" if k % 2 == 0 else f"{int(aid)}"  # ids sometimes written as floats
            lines.append(f"{t},{ident},{x},{y},500.0,{v[0]},{v[1]},0.0,0.3,0.0,0.0,{team}.0,{intent}.0")
            node_lines.append(f"{t},{aid},{x},{y},500.0,{v[0]},{v[1]},0.0,{11.0 + k},{0.5 * aid},{-0.25},{7.0},{team},{intent}")
    lines += [",,,,,,,,,,,,"] * padding
    path.write_text("\n".join(lines) + "\n")
    if node_features:
        path.with_name(path.stem + "_nodefeatures.csv").write_text("\n".join(node_lines) + "\n")
    return path


def test_reader_handles_the_published_quirks(tmp_path):
    dense = read_htid_csv(write_htid(tmp_path / "scenario_01.csv"))
    assert dense.scenario_id == "scenario_01"
    np.testing.assert_allclose(dense.time, [0.1, 0.2, 0.3, 0.4])  # padding rows dropped
    np.testing.assert_array_equal(dense.agent_ids, [1, 2, 4, 7, 9])
    assert dense.agent_ids.dtype == np.int64 and dense.active.all()
    # intents by name: 4 -> Recon, 1 -> SSS, 5 -> NM
    assert [int(i) for i in dense.intent[0]] == [INTENT_INDEX[n] for n in ("Recon", "Recon", "SSS", "NM", "NM")]
    # NM aircraft become singleton teams above the largest source team number
    np.testing.assert_array_equal(dense.team[0], [1, 1, 2, 4, 5])
    assert (dense.phase == -1).all() and (dense.role == -1).all()
    g = graph_from_dense(dense, "htid")
    # first sample: zero velocity, heading from yaw; next sample: the start-up acceleration spike
    np.testing.assert_allclose(g.node_features[0, :, 7], 0.3, atol=1e-6)
    speed1 = np.hypot(10.0 * dense.agent_ids, 5.0)
    np.testing.assert_allclose(g.node_features[1, :, 9], speed1 / 0.1, rtol=1e-5)
    assert not g.has_phases
    with pytest.raises(MrtgnError, match="from-phase-2"):
        observation_mask(g, "from-phase-2")


def test_node_feature_csv_values_are_used_as_given(tmp_path):
    g = graph_from_dense(read_htid_csv(write_htid(tmp_path / "scenario_02.csv", node_features=True)), "htid")
    np.testing.assert_allclose(g.node_features[:, :, 6], np.array([11.0, 12, 13, 14])[:, None].repeat(5, 1))
    np.testing.assert_allclose(g.node_features[2, :, 7], 0.5 * np.array([1, 2, 4, 7, 9]))
    np.testing.assert_allclose(g.node_features[:, :, 8], -0.25)
    np.testing.assert_allclose(g.node_features[:, :, 9], 7.0)
    # edges use the given speeds/headings: speed difference of equal speeds is 0
    assert np.all(g.edge_features[:, :, :, 7] == 0)


def test_partly_empty_row_is_an_error(tmp_path):
    path = write_htid(tmp_path / "scenario_03.csv")
    lines = path.read_text().splitlines()
    lines[3] = lines[3].replace(",500.0,", ",,")
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(MrtgnError, match="scenario_03.csv: z: non-finite"):
        read_htid_csv(path)


def test_cli_builds_htid_folder(tmp_path):
    raw = tmp_path / "raw"
    raw.mkdir()
    for i in range(1, 4):
        write_htid(raw / f"scenario_{i:02d}.csv", node_features=(i == 2))
    res = CliRunner().invoke(app, ["build-graphs", str(raw), "--out", str(tmp_path / "g"), "--format", "htid"])
    assert res.exit_code == 0, res.output
    ds = load_graphs(tmp_path / "g")
    assert [s.scenario_id for s in ds] == ["scenario_01", "scenario_02", "scenario_03"]
    assert all(s.source_format == "htid" for s in ds)
