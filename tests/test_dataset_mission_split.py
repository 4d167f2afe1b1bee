"""The mission-stratified split (``build-graphs --split-by mission``) and the team counts it uses."""

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from mrtgn.cli import app
from mrtgn.dataset import make_splits
from mrtgn.dataset.composition import composition, mission_team_counts, scenario_mission_teams
from mrtgn.dataset.splits import SplitConfig, read_splits, stratify, write_splits
from mrtgn.dataset.synthetic import toy_raw_scenario, write_raw_parquet
from mrtgn.errors import MrtgnError
from mrtgn.labels import INTENT_INDEX

SSS, EPS, ASS, RECON, NM = (INTENT_INDEX[k] for k in ("SSS", "EPS", "ASS", "Recon", "NM"))


def hand_made(n=60):
    """n scenarios: every 10th holds one Recon team (6 in all), the rest SSS / EPS / ASS teams
    in a fixed pattern."""
    teams = {}
    for i in range(n):
        row = [1 + i % 2, i % 3 == 0, 1 + (i % 4 == 0), i % 10 == 0]
        teams[f"s{i:03d}"] = tuple(int(v) for v in row)
    return teams


def shares(splits, teams):
    totals = np.sum(list(teams.values()), axis=0)
    return {name: np.sum([teams[s] for s in splits[name]], axis=0) / totals for name in ("train", "val", "test")}


def test_mission_split_puts_each_mission_in_each_split_at_its_share():
    teams = hand_made()
    sp = make_splits(list(teams), SplitConfig(seed=3, by="mission"), teams)
    assert sorted(sp.train + sp.val + sp.test) == sorted(teams)  # every scenario in exactly one split
    assert len(set(sp.train) | set(sp.val) | set(sp.test)) == len(teams)
    got = shares(sp, teams)
    for name, want in (("train", 0.70), ("val", 0.15), ("test", 0.15)):
        # Recon has 6 teams: one team is 1/6 of it, so the tolerance is one team
        np.testing.assert_allclose(got[name][:3], want, atol=0.05)
        assert abs(got[name][3] - want) <= 1 / 6 + 1e-9
    assert abs(len(sp.val) - 9) <= 1 and abs(len(sp.test) - 9) <= 1 and sp.by == "mission"


def test_mission_split_is_deterministic_and_seeded():
    teams = hand_made()
    a = make_splits(list(teams), SplitConfig(seed=3, by="mission"), teams)
    assert make_splits(list(reversed(list(teams))), SplitConfig(seed=3, by="mission"), teams) == a
    assert make_splits(list(teams), SplitConfig(seed=4, by="mission"), teams) != a


def test_stratify_by_hand():
    # 4 examples: label 0 held by examples 0, 1; label 1 (the rarer: one holder) by example 2;
    # example 3 holds none. Shares 0.5 / 0.25 / 0.25.
    counts = np.array([[1, 0], [1, 0], [0, 2], [0, 0]], dtype=float)
    out = stratify(counts, np.array([0.5, 0.25, 0.25]), np.random.default_rng(0))
    # label 1 first: example 2 wants most in split 0 (wants 1.0 of label 1 vs 0.5 / 0.5);
    # label 0: split 0 wants 1.0 -> first holder there, then 0.0 vs 0.5 / 0.5 with a tie on
    # examples wanted (0.0 vs 1.0 / 1.0): split 1 or 2; example 3 goes to the split that is
    # still short of one example.
    assert out[2] == 0 and sorted(out[[0, 1]].tolist())[0] == 0 and sorted(out.tolist()) == [0, 0, 1, 2]


def test_random_split_unchanged_and_splits_json_keeps_its_keys(tmp_path):
    ids = [f"s{i:02d}" for i in range(20)]
    sp = make_splits(ids)
    assert sp.by == "random" and make_splits(ids, SplitConfig(by="random")) == sp
    write_splits(tmp_path / "a.json", sp)
    assert set(json.loads((tmp_path / "a.json").read_text())) == {"seed", "train", "val", "test"}
    teams = {sid: (1, 0, 0, 0) for sid in ids}
    write_splits(tmp_path / "b.json", make_splits(ids, SplitConfig(by="mission"), teams))
    assert read_splits(tmp_path / "b.json").by == "mission" and read_splits(tmp_path / "a.json") == sp


def test_errors():
    with pytest.raises(MrtgnError, match="split_by: unknown split method 'bogus'"):
        SplitConfig(by="bogus")
    with pytest.raises(MrtgnError, match="needs each scenario's teams"):
        make_splits(["a", "b"], SplitConfig(by="mission"))
    with pytest.raises(MrtgnError, match="no mission team counts for scenario 'b'"):
        make_splits(["a", "b"], SplitConfig(by="mission"), {"a": (1, 0, 0, 0)})


def test_mission_team_counts_by_hand():
    # teams 0, 1 SSS; team 2 Recon; teams 3, 4 NM; -1 inactive
    team = np.array([[0, 0, 1, 2, 3, -1], [0, 0, 1, 2, 3, 4]])
    intent = np.array([[SSS, SSS, SSS, RECON, NM, -1], [SSS, SSS, SSS, RECON, NM, NM]])
    assert mission_team_counts(team, intent) == (2, 0, 0, 1)
    assert mission_team_counts(np.full((1, 2), -1), np.full((1, 2), -1)) == (0, 0, 0, 0)


def test_build_graphs_split_by_mission_cli(tmp_path):
    raw = tmp_path / "raw"
    mixes = [("SSS", "NM"), ("EPS", "NM"), ("ASS", "NM"), ("Recon", "NM")]
    for i in range(8):
        write_raw_parquet(toy_raw_scenario(f"t{i}", i, teams=mixes[i % 4], samples=6), raw / f"t{i}.parquet", {})
    res = CliRunner().invoke(app, ["build-graphs", str(raw), "--out", str(tmp_path / "g"), "--split-by", "mission"])
    assert res.exit_code == 0, res.output
    sp = read_splits(tmp_path / "g" / "splits.json")
    teams = scenario_mission_teams(tmp_path / "g")
    assert sp == make_splits(list(teams), SplitConfig(by="mission"), teams)
    assert sorted(sp.train + sp.val + sp.test) == [f"t{i}" for i in range(8)]
    c = composition(tmp_path / "g", sp.test)
    assert c.scenarios == len(sp.test) and sum(c.mission_teams) == len(sp.test)  # one mission team each
    bad = CliRunner().invoke(app, ["build-graphs", str(raw), "--out", str(tmp_path / "h"), "--split-by", "bogus"])
    assert bad.exit_code == 2 and "split_by: unknown split method 'bogus'" in bad.stderr
    assert not (tmp_path / "h").exists()


def test_study_data_split_by(tmp_path):
    from mrtgn import study as ex

    recipe = Path(__file__).resolve().parent.parent / "scenarios" / "default.toml"
    text = f'name = "r"\nmodels = ["tgn"]\n[data]\nrecipe = "{recipe}"\ncount = 4\n'
    (tmp_path / "a.toml").write_text(text)
    (tmp_path / "b.toml").write_text(text + 'split_by = "mission"\n')
    (tmp_path / "c.toml").write_text(text + 'split_by = "bogus"\n')
    plain, mission = (ex.plan_study(ex.load_spec(tmp_path / f"{k}.toml")) for k in "ab")
    # the default split's build job keeps its parameters (and so its hash and every later job's)
    assert plain.job("data/graphs").params == {"split_seed": None}
    assert mission.job("data/graphs").params == {"split_seed": None, "split_by": "mission"}
    assert plain.job("data/simulate").hash == mission.job("data/simulate").hash
    assert plain.job("train/tgn/seed-0").hash != mission.job("train/tgn/seed-0").hash
    with pytest.raises(MrtgnError, match=r"c.toml: data.split_by: unknown split method 'bogus'"):
        ex.load_spec(tmp_path / "c.toml")
