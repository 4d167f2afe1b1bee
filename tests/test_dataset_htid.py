"""The published dataset's CSV reader on a small file written in that format."""

import math

import numpy as np
import pytest
from typer.testing import CliRunner

from mrtgn.cli import app
from mrtgn.dataset import load_graphs, observation_mask
from mrtgn.dataset.build import graph_from_dense
from mrtgn.dataset.features import wrap_angle
from mrtgn.dataset.htid import read_htid_csv
from mrtgn.errors import MrtgnError
from mrtgn.labels import INTENT_INDEX

HEADER = "time,id,x,y,z,vx,vy,vz,yaw,pitch,roll,Team_id,Intent_id"
NODE_HEADER = ("time,id,pos_x,pos_y,pos_z,vel_x,vel_y,vel_z,speed,heading_angle,turn_rate,"
               "acceleration,Team_id,Intent_id")
# ids 1, 2: team 1 flying Recon (intent 4); ids 7, 9: NM (intent 5) sharing team number 3;
# id 4: team 2, SSS (intent 1).
AGENTS = [(1.0, 1, 4), (2.0, 1, 4), (4.0, 2, 1), (7.0, 3, 5), (9.0, 3, 5)]
DT = 0.1


def velocity(aid, k):
    """SCRIMMAGE-style: zero at the first sample, then turning counter-clockwise (ENU)."""
    if k == 0:
        return 0.0, 0.0
    phi = 0.3 * k + aid  # rad, counter-clockwise from east
    speed = 10.0 * aid + k
    return speed * math.cos(phi), speed * math.sin(phi)


def write_htid(path, samples=5, node_features=False, padding=3):
    """A scenario in the published format; node features as the published files define them
    (heading = atan2(vy, vx), 0 at the first sample; wrapped differences over 0.1 s)."""
    lines, node_lines = [HEADER], [NODE_HEADER]
    prev = {}
    for k in range(samples):
        t = round(DT * (k + 1), 1)
        for aid, team, intent in AGENTS:
            vx, vy = velocity(aid, k)
            x, y = 100.0 * aid + vx * k * DT, vy * k * DT
            yaw = math.atan2(vy, vx) if k else 0.3  # SCRIMMAGE yaw: counter-clockwise from east
            ident = f"{aid:.1f}" if k % 2 == 0 else f"{int(aid)}"  # ids sometimes written as floats
            lines.append(f"{t},{ident},{x},{y},500.0,{vx},{vy},0.0,{yaw},0.0,0.0,{team}.0,{intent}.0")
            speed, heading = math.hypot(vx, vy), math.atan2(vy, vx)
            p_speed, p_heading = prev.get(aid, (speed, heading))
            turn = math.remainder(heading - p_heading, 2 * math.pi) / DT
            acc = (speed - p_speed) / DT
            prev[aid] = (speed, heading)
            node_lines.append(f"{t},{aid},{x},{y},500.0,{vx},{vy},0.0,{speed},{heading},{turn},{acc},{team},{intent}")
    lines += [",,,,,,,,,,,,"] * padding
    path.write_text("\n".join(lines) + "\n")
    if node_features:
        path.with_name(path.stem + "_nodefeatures.csv").write_text("\n".join(node_lines) + "\n")
    return path


def test_reader_handles_the_published_quirks(tmp_path):
    dense = read_htid_csv(write_htid(tmp_path / "scenario_01.csv"))
    assert dense.scenario_id == "scenario_01"
    np.testing.assert_allclose(dense.time, [0.1, 0.2, 0.3, 0.4, 0.5])  # padding rows dropped
    np.testing.assert_array_equal(dense.agent_ids, [1, 2, 4, 7, 9])
    assert dense.agent_ids.dtype == np.int64 and dense.active.all()
    # intents by name: 4 -> Recon, 1 -> SSS, 5 -> NM
    assert [int(i) for i in dense.intent[0]] == [INTENT_INDEX[n] for n in ("Recon", "Recon", "SSS", "NM", "NM")]
    # NM aircraft become singleton teams above the largest source team number
    np.testing.assert_array_equal(dense.team[0], [1, 1, 2, 4, 5])
    assert (dense.phase == -1).all() and (dense.role == -1).all()
    g = graph_from_dense(dense, "htid")
    # first sample: zero velocity, heading from the yaw (0.3 rad from east = pi/2 - 0.3 compass)
    np.testing.assert_allclose(g.node_features[0, :, 7], math.pi / 2 - 0.3, atol=1e-6)
    # compass heading of a velocity at angle phi from east: pi/2 - phi; e.g. agent 1 at k = 1
    np.testing.assert_allclose(g.node_features[1, 0, 7], wrap_angle(np.array(math.pi / 2 - 1.3)), atol=1e-6)
    # the next sample's acceleration is the start-up spike (speed / 0.1 s), as in the published data
    speed1 = 10.0 * dense.agent_ids + 1
    np.testing.assert_allclose(g.node_features[1, :, 9], speed1 / 0.1, rtol=1e-5)
    # counter-clockwise turning at 0.3 rad per sample = -3 rad/s in the compass convention
    np.testing.assert_allclose(g.node_features[2:, :, 8], -3.0, atol=1e-4)
    assert not g.has_phases
    with pytest.raises(MrtgnError, match="from-phase-2"):
        observation_mask(g, "from-phase-2")


def test_node_feature_csv_agrees_with_computed_features(tmp_path):
    (tmp_path / "with").mkdir()
    (tmp_path / "without").mkdir()
    given = graph_from_dense(read_htid_csv(write_htid(tmp_path / "with" / "s.csv", node_features=True)), "htid")
    computed = graph_from_dense(read_htid_csv(write_htid(tmp_path / "without" / "s.csv")), "htid")
    # the file's values are used, converted to compass angles: its first-sample heading is 0 from
    # east (= pi/2 compass), where the computed one falls back to the yaw ...
    np.testing.assert_allclose(given.node_features[0, :, 7], math.pi / 2, atol=1e-6)
    # ... and its second-sample turn rate is the jump from 0 to phi(k=1) = 1.3 + ... rad in 0.1 s
    jump = np.array([math.remainder(0.3 + aid, 2 * math.pi) for aid, _, _ in AGENTS])
    np.testing.assert_allclose(given.node_features[1, :, 8], -jump / DT, atol=1e-3)
    # after the start-up samples the published definitions and mrtgn's agree
    np.testing.assert_allclose(given.node_features[1:, :, 6:8], computed.node_features[1:, :, 6:8], atol=1e-4)
    np.testing.assert_allclose(given.node_features[2:, :, 8:], computed.node_features[2:, :, 8:], atol=1e-3)
    np.testing.assert_allclose(given.edge_features[2:], computed.edge_features[2:], rtol=1e-5, atol=1e-3)


def test_published_folder_layout(tmp_path):
    root = tmp_path / "Sample Dataset"
    (root / "Raw").mkdir(parents=True)
    (root / "Node Features").mkdir()
    write_htid(root / "Raw" / "scenario_01.csv", node_features=True)
    (root / "Raw" / "scenario_01_nodefeatures.csv").rename(root / "Node Features" / "scenario_01_nodefeatures.csv")
    res = CliRunner().invoke(app, ["build-graphs", str(root), "--out", str(tmp_path / "g"), "--format", "htid"])
    assert res.exit_code == 0, res.output
    g = load_graphs(tmp_path / "g")[0]
    np.testing.assert_allclose(g.node_features[0, :, 7], math.pi / 2, atol=1e-6)  # from the node-feature file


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
