"""Scenario files and recipes: typed parsing, validation, TOML round trips, recipe expansion."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import pytest

from mrtgn.errors import MrtgnError
from mrtgn.labels import MISSION_ROLES
from mrtgn.sim.recipe import expand_spec, generate_scenario, load_recipe, load_spec, scenario_id
from mrtgn.sim.scenario import (
    MISSION_PARAMS,
    Range,
    Rates,
    StrikeParams,
    build_dataclass,
    dumps_toml,
    load_scenario,
    scenario_from_dict,
    scenario_to_toml,
)

REPO = Path(__file__).resolve().parents[1]
DEFAULT = REPO / "scenarios" / "default.toml"
ALL_MISSIONS = REPO / "scenarios" / "examples" / "all_missions.toml"


def nm_doc(**head) -> dict:
    """A two-aircraft NM scenario document (what a scenario TOML parses to)."""
    scenario = {"id": "tiny", "seed": 3, "duration_s": 2.0, **head}
    return {
        "scenario": scenario,
        "origin": {"lat_deg": 36.0, "lon_deg": -115.0},
        "teams": [
            {"id": 1, "mission": "NM", "params": {"pattern": "transit"},
             "aircraft": [{"id": 1, "role": "nm", "x_m": 0.0, "y_m": 0.0, "alt_m": 3000.0,
                           "heading_deg": 90.0, "speed_mps": 220.0}]},
            {"id": 2, "mission": "NM", "params": {"pattern": "wander"},
             "aircraft": [{"id": 2, "role": "nm", "x_m": 5000.0, "y_m": 0.0, "alt_m": 4000,
                           "heading_deg": 0.0, "speed_mps": 230.0, "spawn_s": 1.0}]},
        ],
    }


def test_build_dataclass_types_defaults_and_names():
    p = build_dataclass(StrikeParams, {"wez_range_m": 3000, "attack_range_m": 5000.5}, "f.toml", "teams[0].params")
    assert p.wez_range_m == 3000.0 and isinstance(p.wez_range_m, float)  # int accepted for float
    assert p.separate_range_m == StrikeParams().separate_range_m  # default kept
    with pytest.raises(MrtgnError, match=r"f.toml: teams\[0\].params.wez_range_m: expected float"):
        build_dataclass(StrikeParams, {"wez_range_m": True}, "f.toml", "teams[0].params")
    with pytest.raises(MrtgnError, match=r"f.toml: teams\[0\].params.wez_rng: unknown key"):
        build_dataclass(StrikeParams, {"wez_rng": 1.0}, "f.toml", "teams[0].params")
    with pytest.raises(MrtgnError, match=r"rates.physics_hz: expected float, got str"):
        build_dataclass(Rates, {"physics_hz": "60"}, "f.toml", "rates")


def test_range_fields_parse_and_reject_reversed():
    from mrtgn.sim.recipe import GeometryConfig

    g = build_dataclass(GeometryConfig, {"phase1_s": [10, 12.5]}, "r.toml", "recipe.geometry")
    assert g.phase1_s == Range(10.0, 12.5)
    with pytest.raises(MrtgnError, match=r"recipe.geometry.phase1_s: range low 12 is above high 10"):
        build_dataclass(GeometryConfig, {"phase1_s": [12, 10]}, "r.toml", "recipe.geometry")
    with pytest.raises(MrtgnError, match=r"recipe.geometry.phase1_s: expected a range"):
        build_dataclass(GeometryConfig, {"phase1_s": [1, 2, 3]}, "r.toml", "recipe.geometry")


def test_scenario_parses_and_round_trips_through_toml():
    s = scenario_from_dict(nm_doc(), "tiny.toml")
    assert s.num_samples == 20  # 2 s at 10 Hz
    assert s.aircraft[1][1].spawn_s == 1.0 and s.aircraft[1][1].alt_m == 4000.0
    text = scenario_to_toml(s)
    assert scenario_from_dict(tomllib.loads(text), "again.toml") == s


def test_shipped_example_holds_all_five_intents():
    s = load_scenario(ALL_MISSIONS)
    sizes = {}
    for team in s.teams:
        sizes.setdefault(team.mission, []).append(len(team.aircraft))
    assert sizes == {"SSS": [4], "EPS": [4], "ASS": [4], "Recon": [3], "NM": [1, 1, 1]}
    assert {t.params.pattern for t in s.teams if t.mission == "NM"} == {"transit", "wander", "loiter"}
    assert any(a.spawn_s > 0 for _, a in s.aircraft) and any(a.exit_s is not None for _, a in s.aircraft)


@pytest.mark.parametrize(
    "edit, field",
    [
        (lambda d: d["teams"][0].update(mission="Strike"), "teams[0].mission"),
        (lambda d: d["teams"][0]["aircraft"][0].update(role="striker"), "teams[0].aircraft[0].role"),
        (lambda d: d["teams"][0]["aircraft"][0].update(airframe="f22"), "teams[0].aircraft[0].airframe"),
        (lambda d: d["teams"][0]["aircraft"][0].pop("alt_m"), "teams[0].aircraft[0].alt_m"),
        (lambda d: d["teams"][0]["aircraft"][0].update(speed_mps="fast"), "teams[0].aircraft[0].speed_mps"),
        (lambda d: d["scenario"].update(duration_s=-5.0), "scenario.duration_s"),
        (lambda d: d["teams"][0]["aircraft"][0].update(alt_m=20.0), "teams[0].aircraft[0].alt_m"),
        (lambda d: d["teams"][0]["aircraft"][0].update(speed_mps=90.0), "teams[0].aircraft[0].speed_mps"),
        (lambda d: d["teams"][1]["aircraft"][0].update(id=1), "teams[1].aircraft[0].id"),
        (lambda d: d["teams"][1]["aircraft"][0].update(exit_s=0.5), "teams[1].aircraft[0].exit_s"),
        (lambda d: d["teams"][0]["params"].update(pattern="zigzag"), "teams[0].params.pattern"),
        (lambda d: d["teams"][0].update(target="T9"), "teams[0].target"),
        (lambda d: d.update(rates={"physics_hz": 55.0}), "rates.physics_hz"),
    ],
)
def test_every_bad_field_is_named(edit, field):
    doc = nm_doc()
    edit(doc)
    with pytest.raises(MrtgnError) as err:
        scenario_from_dict(doc, "bad.toml")
    assert str(err.value).startswith(f"bad.toml: {field}: ")
    assert "\n" not in str(err.value)


def test_altitude_below_terrain_names_terrain():
    doc = nm_doc(terrain_elevation_m=2990.0)  # 3000 m < 2990 m + 30 m clearance
    with pytest.raises(MrtgnError, match=r"teams\[0\].aircraft\[0\].alt_m: 3000 m is below terrain"):
        scenario_from_dict(doc, "bad.toml")


def test_mission_team_composition_is_enforced():
    doc = nm_doc()
    doc["targets"] = [{"id": "T1", "kind": "ground", "x_m": 0.0, "y_m": 20000.0}]
    ac = dict(doc["teams"][0]["aircraft"][0])
    doc["teams"] = [{"id": 1, "mission": "SSS", "target": "T1", "aircraft": [
        {**ac, "id": k, "role": role, "x_m": 300.0 * k}
        for k, role in enumerate(["striker", "left_flanker", "decoy", "decoy"])
    ]}]
    with pytest.raises(MrtgnError, match=r"teams\[0\].aircraft: SSS teams have 1..1 right_flanker, got 0"):
        scenario_from_dict(doc, "bad.toml")
    doc["teams"][0]["target"] = None
    del doc["teams"][0]["target"]
    with pytest.raises(MrtgnError, match=r"teams\[0\].target: missing required field"):
        scenario_from_dict(doc, "bad.toml")


def test_mission_params_registry_covers_every_intent():
    from mrtgn.labels import INTENT_NAMES
    from mrtgn.sim.missions import MISSIONS

    assert set(MISSION_PARAMS) == set(INTENT_NAMES) == set(MISSIONS)
    for mission, cls in MISSION_PARAMS.items():
        assert cls.lead_role in MISSION_ROLES[mission]


def test_dumps_toml_nesting():
    text = dumps_toml({"a": {"x": 1, "y": [1.5, 2.0]}, "t": [{"k": "v", "sub": {"z": True}, "items": [{"n": 1}]}]})
    assert tomllib.loads(text) == {"a": {"x": 1, "y": [1.5, 2.0]},
                                   "t": [{"k": "v", "sub": {"z": True}, "items": [{"n": 1}]}]}


# --- recipes -----------------------------------------------------------------------------------


def test_default_recipe_expands_to_the_paper_sized_dataset():
    scenarios = load_spec(DEFAULT)
    assert len(scenarios) == 74
    assert len({s.id for s in scenarios}) == 74
    for s in scenarios:
        assert s.num_samples == 500 and s.rates.record_hz == 10.0
        assert 8 <= len(s.aircraft) <= 24
        missions = [t.mission for t in s.teams if t.mission != "NM"]
        nm = [t for t in s.teams if t.mission == "NM"]
        assert 1 <= len(missions) <= 4 and nm and all(len(t.aircraft) == 1 for t in nm)
    mixes = {tuple(sorted(t.mission for t in s.teams if t.mission != "NM")) for s in scenarios}
    assert len(mixes) > 10  # genuinely mixed
    counts = [len(s.aircraft) for s in scenarios]
    assert min(counts) <= 10 and max(counts) >= 20
    assert any(a.spawn_s > 0 for s in scenarios for _, a in s.aircraft)
    assert any(a.exit_s is not None for s in scenarios for _, a in s.aircraft)


def test_recipe_is_deterministic_prefix_stable_and_seed_overridable():
    first3 = load_spec(DEFAULT, count=3)
    assert first3 == load_spec(DEFAULT, count=5)[:3]
    assert first3 == load_spec(DEFAULT, count=3)
    other = load_spec(DEFAULT, count=3, seed=7)
    assert [s.id for s in other] == [s.id for s in first3] and other != first3


def test_count_past_the_recipe_draws_more_of_the_same_distribution():
    """--count 296 = the 74 default scenarios, then 222 more: scenario i never depends on N."""
    default = load_spec(DEFAULT)
    four_x = expand_spec(DEFAULT, count=296)
    assert four_x.recipe_count == 74 and len(four_x.scenarios) == 296
    assert four_x.scenarios[:74] == default  # ids, seeds, geometry: everything
    assert load_spec(DEFAULT, count=80)[:80] == four_x.scenarios[:80]
    ids = [s.id for s in four_x.scenarios]
    assert ids[73:76] == ["default_073", "default_074", "default_075"] and ids[-1] == "default_295"
    assert sorted(ids) == ids and len(set(ids)) == 296
    assert len({s.seed for s in four_x.scenarios}) == 296  # new draws, not copies of the first 74
    # the extra scenarios come from the same recipe: same ranges, same mix bounds
    for s in four_x.scenarios[74:]:
        assert s.num_samples == 500 and 8 <= len(s.aircraft) <= 24
        assert 1 <= sum(t.mission != "NM" for t in s.teams) <= 4


def test_scenario_ids_sort_in_index_order_for_any_count():
    assert [scenario_id("default", i, 74) for i in (0, 9, 73)] == ["default_000", "default_009", "default_073"]
    assert scenario_id("r", 999, 1000) == "r_999"  # up to 1000 scenarios: today's 3-digit ids
    assert scenario_id("r", 0, 1001) == "r_0000" and scenario_id("r", 1000, 1001) == "r_1000"
    assert scenario_id("r", 0, 1) == "r_000" and scenario_id("r", 12344, 12345) == "r_12344"
    for total in (1, 2, 10, 11, 999, 1000, 1001, 10001):
        ids = [scenario_id("r", i, total) for i in range(total)]
        assert sorted(ids) == ids and len(set(ids)) == total, total


def test_count_on_an_explicit_scenario_is_refused():
    assert len(load_spec(ALL_MISSIONS, count=1)) == 1
    with pytest.raises(MrtgnError, match="--count: an explicit scenario file holds one scenario, got 3") as err:
        load_spec(ALL_MISSIONS, count=3)
    assert str(ALL_MISSIONS) in str(err.value)


def test_strike_geometry_is_planned_from_speed_and_phase_durations():
    """initial range = separate_range + v p1 and separate_range = attack_range + v p2, with
    p1, p2 inside the recipe's phase ranges (hand-derived in the recipe docstring)."""
    recipe = load_recipe(DEFAULT)
    g = recipe.geometry
    checked = 0
    for i in range(12):
        s = generate_scenario(recipe, i)
        for team in s.teams:
            if team.mission not in ("SSS", "ASS", "EPS"):
                continue
            lead = next(a for a in team.aircraft if a.role == team.params.lead_role)
            target = s.target(team.target)
            start = math.hypot(lead.x_m - target.x_m, lead.y_m - target.y_m)
            p1 = (start - team.params.separate_range_m) / lead.speed_mps
            p2 = (team.params.separate_range_m - team.params.attack_range_m) / lead.speed_mps
            assert g.phase1_s.lo - 0.05 <= p1 <= g.phase1_s.hi + 0.05
            assert g.phase2_s.lo - 0.05 <= p2 <= g.phase2_s.hi + 0.05
            checked += 1
    assert checked >= 5


def test_spec_that_is_neither_recipe_nor_scenario(tmp_path):
    f = tmp_path / "x.toml"
    f.write_text("[something]\na = 1\n")
    with pytest.raises(MrtgnError, match="neither a recipe"):
        load_spec(f)
