"""The sim commands through the CLI: simulate, plot-scenario, export-acmi, and every bad input."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from typer.testing import CliRunner

from mrtgn.cli import app
from mrtgn.sim.scenario import dumps_toml
from scenario_docs import sss_and_nm_scenario

runner = CliRunner()


def scenario_doc() -> dict:
    return sss_and_nm_scenario("cli")


def write(tmp_path: Path, doc: dict, name: str = "spec.toml") -> Path:
    path = tmp_path / name
    path.write_text(dumps_toml(doc))
    return path


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("cli")
    spec = write(tmp, scenario_doc())
    out = tmp / "out"
    res = runner.invoke(app, ["simulate", str(spec), "--out", str(out)])
    assert res.exit_code == 0, res.output
    return out


def test_simulate_explicit_scenario(simulated):
    entries = json.loads((simulated / "manifest.json").read_text())["scenarios"]
    assert [(e["scenario_id"], e["status"], e["agents"], e["samples"]) for e in entries] == [("cli", "ok", 5, 30)]
    # 4 aircraft x 30 samples + the NM aircraft for its 2 s
    assert entries[0]["rows"] == 4 * 30 + 20


def test_simulate_recipe_count_and_seed(tmp_path):
    recipe = Path(__file__).resolve().parents[1] / "scenarios" / "default.toml"
    text = recipe.read_text().replace("duration_s = 50.0", "duration_s = 1.0")
    spec = tmp_path / "short.toml"
    spec.write_text(text)
    res = runner.invoke(app, ["simulate", str(spec), "--out", str(tmp_path / "o"), "--count", "2"])
    assert res.exit_code == 2 and "recipe.geometry.nm_spawn_s: must lie within [0, duration_s = 1)" in res.output
    text = text.replace("nm_spawn_s = [5.0, 25.0]", "nm_spawn_s = [0.2, 0.5]").replace(
        "nm_exit_s = [30.0, 48.0]", "nm_exit_s = [0.6, 1.0]")
    spec.write_text(text)
    res = runner.invoke(app, ["simulate", str(spec), "--out", str(tmp_path / "o"), "--count", "2", "--seed", "4"])
    assert res.exit_code == 0, res.output
    assert "2 scenarios asked for (the recipe's own count is 74): 2 flown, 0 already done, 0 failed" in res.output
    ids = [e["scenario_id"] for e in json.loads((tmp_path / "o" / "manifest.json").read_text())["scenarios"]]
    assert ids == ["default_000", "default_001"]
    res = runner.invoke(app, ["simulate", str(spec), "--out", str(tmp_path / "o"), "--count", "2", "--seed", "4"])
    assert res.exit_code == 0 and "0 flown, 2 already done" in res.output


def test_count_on_an_explicit_scenario_is_one_line_exit_2(tmp_path):
    spec = write(tmp_path, scenario_doc())
    out = tmp_path / "out"
    res = runner.invoke(app, ["simulate", str(spec), "--out", str(out), "--count", "3"])
    assert res.exit_code == 2 and len(res.output.rstrip("\n").split("\n")) == 1, res.output
    assert str(spec) in res.output and "--count: an explicit scenario file holds one scenario" in res.output
    assert not out.exists()


def test_plot_scenario_writes_a_png(simulated, tmp_path):
    png = tmp_path / "plot.png"
    res = runner.invoke(app, ["plot-scenario", str(simulated / "cli.parquet"), "--out", str(png)])
    assert res.exit_code == 0, res.output
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000


def test_acmi_escape_keeps_a_value_on_one_record():
    from mrtgn.sim.acmi import escape

    assert escape("plain") == "plain"
    assert escape("a,b") == "a\\,b"                      # the property separator
    assert escape("c:\\x") == "c:\\\\x"                # a backslash is doubled first
    # a line break, from any platform, becomes Tacview's continuation: backslash + newline
    assert escape("one\ntwo\r\nthree\rfour") == "one\\\ntwo\\\nthree\\\nfour"
    # every physical line but the last ends in an unescaped backslash, so a reader joins them
    lines = escape("x\n,\\\ny").split("\n")
    assert lines == ["x\\", "\\,\\\\\\", "y"]


def test_export_acmi_header_and_one_object_per_aircraft(simulated, tmp_path):
    acmi = tmp_path / "cli.acmi"
    res = runner.invoke(app, ["export-acmi", str(simulated / "cli.parquet"), "--out", str(acmi)])
    assert res.exit_code == 0, res.output
    lines = acmi.read_text().splitlines()
    assert lines[:2] == ["FileType=text/acmi/tacview", "FileVersion=2.2"]
    assert "0,ReferenceLongitude=-115.000000" in lines and "0,ReferenceLatitude=36.000000" in lines
    declared = [l for l in lines if "Type=Air+FixedWing" in l]
    ids = [l.split(",")[0] for l in declared]
    assert sorted(ids) == sorted(f"{a + 1:x}" for a in (1, 2, 3, 4, 9))  # each aircraft declared once
    striker = next(l for l in declared if l.startswith("2,"))
    assert "Name=f16 striker #1" in striker and "Coalition=Team 1 SSS" in striker and "Color=Red" in striker
    assert "Color=Grey" in next(l for l in declared if l.startswith("a,"))  # NM aircraft 9
    frames = [l for l in lines if l.startswith("#")]
    assert frames[0] == "#0.00" and len(frames) == 30
    assert "-a" in lines  # the NM aircraft leaves at 2 s
    first = next(l for l in lines if l.startswith("2,T="))
    lon, lat, alt = (float(v) for v in first.split("T=")[1].split(",")[0].split("|")[:3])
    assert abs(lon) < 0.01 and abs(lat) < 0.01 and alt == pytest.approx(3000.0, abs=5.0)


def _bad(edit):
    doc = scenario_doc()
    edit(doc)
    return doc


BAD_SCENARIOS = {
    "unknown mission": (_bad(lambda d: d["teams"][0].update(mission="CAS")), "teams[0].mission"),
    "unknown role": (_bad(lambda d: d["teams"][0]["aircraft"][1].update(role="wingman")), "teams[0].aircraft[1].role"),
    "unknown airframe": (
        _bad(lambda d: d["teams"][0]["aircraft"][0].update(airframe="a10")), "teams[0].aircraft[0].airframe"),
    "untuned airframe": (
        _bad(lambda d: d["teams"][1]["aircraft"][0].update(airframe="f15")), "teams[1].aircraft[0].airframe"),
    "missing field": (
        _bad(lambda d: d["teams"][0]["aircraft"][2].pop("heading_deg")), "teams[0].aircraft[2].heading_deg"),
    "mistyped field": (_bad(lambda d: d["teams"][0]["aircraft"][0].update(alt_m="high")), "teams[0].aircraft[0].alt_m"),
    "negative duration": (_bad(lambda d: d["scenario"].update(duration_s=-1.0)), "scenario.duration_s"),
    "below terrain": (_bad(lambda d: d["scenario"].update(terrain_elevation_m=3500.0)), "teams[0].aircraft[0].alt_m"),
    "too slow": (
        _bad(lambda d: d["teams"][0]["aircraft"][3].update(speed_mps=100.0)), "teams[0].aircraft[3].speed_mps"),
    "too fast": (
        _bad(lambda d: d["teams"][1]["aircraft"][0].update(speed_mps=600.0)), "teams[1].aircraft[0].speed_mps"),
}


@pytest.mark.parametrize("case", sorted(BAD_SCENARIOS))
def test_bad_scenario_is_one_line_exit_2_nothing_written(case, tmp_path):
    doc, field = BAD_SCENARIOS[case]
    spec = write(tmp_path, doc, "bad.toml")
    out = tmp_path / "out"
    res = runner.invoke(app, ["simulate", str(spec), "--out", str(out)])
    assert res.exit_code == 2, res.output
    text = res.output.rstrip("\n")
    assert len(text.split("\n")) == 1 and text.startswith("error: "), text  # no blank line, no bar
    assert str(spec) in text and f": {field}: " in text
    assert not out.exists()


def test_bad_recipe_field_and_bad_options(tmp_path):
    recipe = (Path(__file__).resolve().parents[1] / "scenarios" / "default.toml").read_text()
    spec = tmp_path / "r.toml"
    spec.write_text(recipe.replace("count = 74", "count = \"many\""))
    out = tmp_path / "out"
    res = runner.invoke(app, ["simulate", str(spec), "--out", str(out)])
    assert res.exit_code == 2 and "recipe.count: expected int" in res.output and not out.exists()
    spec.write_text(recipe)
    for option, value in (("--count", "0"), ("--workers", "0"), ("--seed", "-3")):
        res = runner.invoke(app, ["simulate", str(spec), "--out", str(out), option, value])
        assert res.exit_code == 2 and option in res.output and not out.exists(), res.output


@pytest.mark.parametrize(
    "content, message",
    [("[scenario\nid = 1\n", "not valid TOML"), (None, "file not found"), (b"\xff\xfe\x00", "cannot read file")],
)
def test_unreadable_spec(content, message, tmp_path):
    spec = tmp_path / "broken.toml"
    if isinstance(content, str):
        spec.write_text(content)
    elif isinstance(content, bytes):
        spec.write_bytes(content)
    out = tmp_path / "out"
    res = runner.invoke(app, ["simulate", str(spec), "--out", str(out)])
    assert res.exit_code == 2 and message in res.output and str(spec) in res.output, res.output
    assert len(res.output.rstrip("\n").split("\n")) == 1 and not out.exists()


def test_plot_and_export_refuse_non_trajectories(tmp_path):
    junk = tmp_path / "junk.parquet"
    junk.write_text("not parquet")
    for cmd in ("plot-scenario", "export-acmi"):
        res = runner.invoke(app, [cmd, str(junk), "--out", str(tmp_path / "x")])
        assert res.exit_code == 2 and "junk.parquet" in res.output, res.output
        res = runner.invoke(app, [cmd, str(tmp_path / "missing.parquet"), "--out", str(tmp_path / "x")])
        assert res.exit_code == 2 and "file not found" in res.output
        assert not (tmp_path / "x").exists()


def test_every_sim_command_has_help():
    for cmd in ("simulate", "plot-scenario", "export-acmi"):
        res = runner.invoke(app, [cmd, "--help"])
        assert res.exit_code == 0 and re.search(r"--out", res.output)
