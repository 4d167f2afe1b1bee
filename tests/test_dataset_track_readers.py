"""The track readers of ``mrtgn.dataset``: Tacview ACMI (text and zip) and CSV tracks.

ACMI is read back from the project's own export of a tiny simulated scenario (to the recorded
x, y, z) and from hand-written text covering every ``T`` shape, empty fields, removals, escaped
commas, continuations, the ``Air`` filter and ``.zip.acmi``; CSV in feet and knots equals the
same tracks in metres; every bad file is one MrtgnError naming the file and the field.
"""

from __future__ import annotations

import math
import zipfile

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from mrtgn.cli import app
from mrtgn.dataset.acmi_reader import read_acmi
from mrtgn.dataset.track_csv import FT_M, KT_MPS, read_track_csv
from mrtgn.errors import MrtgnError
from mrtgn.sim.frames import EnuProjector, GeoOrigin
from mrtgn.sim.scenario import dumps_toml
from scenario_docs import sss_and_nm_scenario

runner = CliRunner()


# --- the project's own export -------------------------------------------------------------------


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    root = tmp_path_factory.mktemp("tracks")
    doc = sss_and_nm_scenario("rt")
    doc["origin"] = {"lat_deg": 36.1234567, "lon_deg": -115.7654321}  # more decimals than the header keeps
    spec = root / "spec.toml"
    spec.write_text(dumps_toml(doc))
    res = runner.invoke(app, ["simulate", str(spec), "--out", str(root / "raw")])
    assert res.exit_code == 0, res.output
    acmi = root / "rt.acmi"
    res = runner.invoke(app, ["export-acmi", str(root / "raw" / "rt.parquet"), "--out", str(acmi)])
    assert res.exit_code == 0, res.output
    return pd.read_parquet(root / "raw" / "rt.parquet"), acmi


def test_own_export_reads_back_to_the_recorded_positions(exported):
    df, acmi = exported
    got = read_acmi(acmi)
    assert set(got.columns) >= {"time", "agent_id", "name", "lat", "lon", "alt_m", "x", "y", "z"}
    assert set(got.agent_id) == {int(a) + 1 for a in df.agent_id}  # the export's ids: agent id + 1
    assert len(got) == len(df)  # targets (Ground/Sea) filtered out; the NM aircraft leaves at 2 s
    want = df.assign(agent_id=df.agent_id.astype(np.int64) + 1, time=df.time - df.time.min())
    m = got.merge(want, on="agent_id", suffixes=("", "_rec"))
    m = m[np.isclose(m.time, m.time_rec, atol=1e-6)]
    assert len(m) == len(df)
    for c in "xyz":
        assert np.abs(m[c] - m[f"{c}_rec"]).max() < 1.0, c
    for agent in set(df.agent_id):
        assert (got.name[got.agent_id == int(agent) + 1] == got.name[got.agent_id == int(agent) + 1].iloc[0]).all()
        assert got.name[got.agent_id == int(agent) + 1].iloc[0].endswith(f"#{int(agent)}")


# --- hand-written ACMI --------------------------------------------------------------------------


HAND = """\ufeffFileType=text/acmi/tacview
FileVersion=2.1
// a comment
0,ReferenceTime=2020-01-01T00:00:00Z
0,ReferenceLongitude=10
0,ReferenceLatitude=45
0,Comments=two \\
lines
#100.5
a1,T=0.01|0.02|1000,Type=Air+FixedWing,Name=Viper\\, lead
b2,T=0.03|0.04|2000|5|6,Type=Air+Rotorcraft,Name=Helo
c3,T=0.05|0.06|3000|1|2|90,Type=Ground+Vehicle,Name=Truck
d4,T=0.07|0.08|4000|1|2|45|7|8|44,Type=Air+FixedWing,Name=Eagle
#101.5
a1,T=|0.025|
b2,T=0.031||2100||
d4,T=||4100||||||
c3,T=0.051|0.061|3000|||
#102.5
a1,T=0.011|0.026|1009
d4,T=0.07|0.08|4100
-d4
-b2
a1,T=0.011|0.026|1010
#103.5
b2,T=0.5|0.5|500,Type=Air+FixedWing,Name=Back
"""


def hand_frame(tmp_path, text=HAND, name="hand.acmi"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def expect(t, oid, lon_off, lat_off, alt):
    lat, lon = 45.0 + lat_off, 10.0 + lon_off
    x, y = EnuProjector(GeoOrigin(45.0, 10.0)).to_en(lat, lon)
    return t, oid, lat, lon, alt, x, y, alt


HAND_ROWS = [
    expect(0.0, 0xA1, 0.01, 0.02, 1000.0), expect(0.0, 0xB2, 0.03, 0.04, 2000.0), expect(0.0, 0xD4, 0.07, 0.08, 4000.0),
    expect(1.0, 0xA1, 0.01, 0.025, 1000.0), expect(1.0, 0xB2, 0.031, 0.04, 2100.0), expect(1.0, 0xD4, 0.07, 0.08, 4100.0),
    expect(2.0, 0xA1, 0.011, 0.026, 1010.0), expect(2.0, 0xD4, 0.07, 0.08, 4100.0),
    expect(3.0, 0xB2, 0.5, 0.5, 500.0),
]


def check_hand(got):
    cols = ["time", "agent_id", "lat", "lon", "alt_m", "x", "y", "z"]
    want = pd.DataFrame(HAND_ROWS, columns=cols)
    pd.testing.assert_frame_equal(got[cols], want, check_exact=False, rtol=0, atol=1e-9)
    assert list(got.name) == ["Viper, lead", "Helo", "Eagle", "Viper, lead", "Helo", "Eagle", "Viper, lead", "Eagle", "Back"]
    assert got.attrs["origin"] == GeoOrigin(45.0, 10.0) and got.attrs["time_offset_s"] == 100.5
    assert got.attrs["reference_time"] == "2020-01-01T00:00:00Z"


def test_hand_written_acmi_every_shape_removal_escape_and_filter(tmp_path):
    check_hand(read_acmi(hand_frame(tmp_path)))


def test_zip_acmi_reads_the_same(tmp_path):
    path = tmp_path / "hand.zip.acmi"
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("hand.txt.acmi", HAND.encode("utf-8"))
    check_hand(read_acmi(path))


def test_acmi_version_22_and_crlf(tmp_path):
    text = HAND.replace("FileVersion=2.1", "FileVersion=2.2").replace("\n", "\r\n")
    check_hand(read_acmi(hand_frame(tmp_path, text)))


# --- frames -------------------------------------------------------------------------------------


@pytest.mark.parametrize("lat0,lon0", [(36.0, -115.0), (-33.9, 151.2), (69.5, 19.0), (0.0, 0.0)])
def test_lat_lon_project_frame_round_trip(lat0, lon0):
    p = EnuProjector(GeoOrigin(lat0, lon0))
    assert p.to_en(lat0, lon0) == pytest.approx((0.0, 0.0), abs=1e-9)
    for dlat, dlon in [(0.5, 0.0), (0.0, 0.8), (-0.7, 0.6), (0.9, -0.9)]:
        lat, lon = lat0 + dlat, lon0 + dlon
        x, y = p.to_en(lat, lon)
        assert math.hypot(x, y) < 150_000
        lat2, lon2, z = p.to_geodetic(x, y, 1234.0)
        assert (lat2, lon2, z) == pytest.approx((lat, lon, 1234.0), abs=1e-8)
    # one degree of latitude north of the equator is ~110.6 km due north on the ellipsoid
    if lat0 == 0.0 and lon0 == 0.0:
        x, y = p.to_en(1.0, 0.0)
        assert abs(x) < 1e-6 and 110_000 < y < 110_700


# --- CSV ----------------------------------------------------------------------------------------


def tracks() -> pd.DataFrame:
    rows = []
    for t in np.arange(0.0, 2.0, 0.1):
        for a in (3, 7):
            rows.append((round(t, 1), a, 100.0 * a + 200.0 * t, -50.0 * a + 10 * t, 3000.0 + a,
                         200.0, 10.0 * a, -1.0, 0.1 * a))
    return pd.DataFrame(rows, columns=["time", "id", "x", "y", "z", "vx", "vy", "vz", "yaw"])


def test_csv_feet_knots_equals_metres(tmp_path):
    df = tracks()
    metres = tmp_path / "m.csv"
    df.rename(columns={"time": "Time", "id": "ID", "x": "X"}).to_csv(metres, index=False)
    feet = tmp_path / "ft.csv"
    f = df.copy()
    f[["x", "y", "z"]] /= FT_M
    f[["vx", "vy", "vz"]] /= KT_MPS
    f.to_csv(feet, index=False)
    a = read_track_csv(metres)
    b = read_track_csv(feet, units="ft", speed_units="kt")
    assert list(a.columns) == ["time", "agent_id", "x", "y", "z", "vx", "vy", "vz", "yaw"]
    pd.testing.assert_frame_equal(a, b, check_exact=False, rtol=1e-12, atol=1e-9)
    assert np.array_equal(a.x.to_numpy(), df.sort_values(["time", "id"]).x.to_numpy())


def test_csv_lat_lon_origin_argument_or_first_row(tmp_path):
    df = tracks()
    p = EnuProjector(GeoOrigin(36.0, -115.0))
    geo = np.array([p.to_geodetic(x, y, z) for x, y, z in zip(df.x, df.y, df.z)])
    g = pd.DataFrame({"time": df.time, "id": df.id, "LAT": geo[:, 0], "Lon": geo[:, 1], "alt": geo[:, 2] / FT_M})
    path = tmp_path / "geo.csv"
    g.to_csv(path, index=False, float_format="%.10f")
    got = read_track_csv(path, units="ft", origin=(36.0, -115.0))
    want = df.sort_values(["time", "id"]).reset_index(drop=True)
    for c in "xyz":
        assert np.abs(got[c].to_numpy() - want[c].to_numpy()).max() < 0.01, c
    assert {"lat", "lon", "alt_m"} <= set(got.columns) and "vx" not in got.columns
    first = read_track_csv(path, units="ft")
    o = first.attrs["origin"]
    assert (o.lat_deg, o.lon_deg) == pytest.approx((g.LAT.iloc[0], g.Lon.iloc[0]), abs=1e-9)
    assert first.x.iloc[0] == pytest.approx(0.0, abs=1e-6) and first.y.iloc[0] == pytest.approx(0.0, abs=1e-6)


def test_csv_aircraft_may_appear_and_leave(tmp_path):
    path = tmp_path / "a.csv"
    path.write_text("time,id,x,y,z\n0,1,0,0,100\n0.1,1,1,0,100\n0.1,2,5,5,200\n0.3,2,6,5,200\n")
    got = read_track_csv(path)
    assert list(zip(got.time, got.agent_id)) == [(0.0, 1), (0.1, 1), (0.1, 2), (0.3, 2)]


# --- errors -------------------------------------------------------------------------------------


def one_line(err: MrtgnError, path, *needles):
    text = str(err)
    assert "\n" not in text and str(path) in text, text
    for n in needles:
        assert n in text, text


ACMI_BAD = [
    ("FileType=text/acmi/tacview\nFileVersion=3.0\n", ["FileVersion", "unknown ACMI version '3.0'"]),
    ("FileType=text/xml\nFileVersion=2.2\n", ["FileType", "text/xml"]),
    ("FileVersion=2.2\n", ["FileType", "expected the FileType header"]),
    ("", ["FileType", "missing"]),
    ("FileType=text/acmi/tacview\nFileVersion=2.2\n#0\n1,T=1|x|3\n", ["line 4: T", "bad number 'x'"]),
    ("FileType=text/acmi/tacview\nFileVersion=2.2\n#0\n1,T=1|2|3|4\n", ["line 4: T", "4 fields"]),
    ("FileType=text/acmi/tacview\nFileVersion=2.2\n#zero\n", ["line 3: frame time", "'zero'"]),
    ("FileType=text/acmi/tacview\nFileVersion=2.2\n#0\nzz,T=1|2|3\n", ["line 4: id", "'zz'"]),
    ("FileType=text/acmi/tacview\nFileVersion=2.2\n0,ReferenceLatitude=north\n", ["bad.acmi: ReferenceLatitude: bad number 'north'"]),
]


@pytest.mark.parametrize("text,needles", ACMI_BAD)
def test_acmi_errors_name_file_and_field(tmp_path, text, needles):
    path = hand_frame(tmp_path, text, "bad.acmi")
    with pytest.raises(MrtgnError) as err:
        read_acmi(path)
    one_line(err.value, path, *needles)


def test_acmi_missing_binary_and_bad_zip(tmp_path):
    with pytest.raises(MrtgnError) as err:
        read_acmi(tmp_path / "none.acmi")
    one_line(err.value, tmp_path / "none.acmi", "file not found")
    binary = tmp_path / "bin.acmi"
    binary.write_bytes(b"\xff\xfe\x00\x01garbage")
    with pytest.raises(MrtgnError) as err:
        read_acmi(binary)
    one_line(err.value, binary, "encoding")
    empty = tmp_path / "empty.zip.acmi"
    with zipfile.ZipFile(empty, "w"):
        pass
    with pytest.raises(MrtgnError) as err:
        read_acmi(empty)
    one_line(err.value, empty, "zip")


CSV_BAD = [
    ("time,id,x,y\n0,1,0,0\n", {}, ["z", "missing column 'z'"]),
    ("time,x,y,z\n0,0,0,0\n", {}, ["id", "missing column 'id'"]),
    ("time,id,lat,lon\n0,1,0,0\n", {}, ["missing column 'x'"]),
    ("time,id,x,y,z\n0,1,0,0,0\n0.1,1,0,abc,0\n", {}, ["y", "bad number 'abc' on line 3"]),
    ("time,id,x,y,z\n0,1,0,0,0\n0.1,1,0,,0\n", {}, ["y", "bad number '' on line 3"]),
    ("time,id,x,y,z,vx\n0,1,0,0,0,fast\n", {}, ["vx", "line 2"]),
    ("time,id,x,y,z\n0,1.5,0,0,0\n", {}, ["id", "not an integer"]),
    ("time,id,x,y,z\n0,1,0,0,0\n0,1,1,0,0\n", {}, ["id", "appears twice"]),
    ("time,id,x,Y,y,z\n0,1,0,0,0,0\n", {}, ["'y' given twice"]),
    ("time,id,x,y,z\n0,1,0,0,0\n", {"units": "km"}, ["units", "'km'"]),
    ("time,id,x,y,z\n0,1,0,0,0\n", {"speed_units": "mph"}, ["speed_units", "'mph'"]),
    ("time,id,lat,lon,alt\n0,1,95,0,0\n", {}, ["origin", "latitude"]),
]


@pytest.mark.parametrize("text,kwargs,needles", CSV_BAD)
def test_csv_errors_name_file_and_field(tmp_path, text, kwargs, needles):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(MrtgnError) as err:
        read_track_csv(path, **kwargs)
    one_line(err.value, path, *needles)


def test_csv_missing_file(tmp_path):
    with pytest.raises(MrtgnError) as err:
        read_track_csv(tmp_path / "none.csv")
    one_line(err.value, tmp_path / "none.csv", "file not found")
