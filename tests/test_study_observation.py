"""Observation specs in a study (issue 23): ``[data] observation``, a variant's
``observation``, an ``[[eval_sets]]`` ``observation`` of the study's own data; the plan (one
build per spec, unchanged hashes elsewhere, the study's splits) and one toy study end to end
(``trained_on`` / ``observation`` in results.csv)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from mrtgn import study as ex
from mrtgn.errors import MrtgnError
from mrtgn.study import runner
from test_study_run import write_spec  # toy_graphs: conftest's shared toy graph folder

OBS = """[observation]
position_sigma_h_m = 10.0
position_sigma_v_m = 10.0
update_interval_s = 0.5
"""

BASE = """
name = "obs"
models = ["tgn"]
seeds = [0]
protocols = ["full"]

[data]
recipe = "recipe.toml"

[train]
epochs = 1
batch_size = 4
num_threads = 1

[model]
embed_dim = 8
memory_dim = 8
message_dim = 8
num_heads = 2
team_dim = 4
use_team_head = false

[output]
plots = false
"""

OBSERVED = """
[[variants]]
name = "tgn-obs"
model = "tgn"
observation = "obs/tracker.toml"

[[eval_sets]]
name = "seen"
observation = "obs/tracker.toml"
"""


def spec_folder(tmp_path: Path, text: str, name: str = "spec.toml") -> Path:
    (tmp_path / "obs").mkdir(parents=True, exist_ok=True)
    (tmp_path / "obs" / "tracker.toml").write_text(OBS)
    (tmp_path / "recipe.toml").write_text("# the toy simulate job below ignores it\n")
    return write_spec(tmp_path, text, name)


def test_plan_builds_each_spec_once_and_keeps_other_hashes(tmp_path):
    plain = ex.plan_study(ex.load_spec(spec_folder(tmp_path, BASE, "plain.toml")))
    plan = ex.plan_study(ex.load_spec(spec_folder(tmp_path, BASE + OBSERVED)))
    before = {j.job_id: j.hash for j in plain.jobs}
    assert all(before[j.job_id] == j.hash for j in plan.jobs if j.job_id in before)
    observed = [j for j in plan.jobs if j.job_id.startswith("data/observed/")]
    assert [(j.job_id, j.kind, j.folder, j.depends) for j in observed] == [
        ("data/observed/tracker", "build-graphs", "data/observed/tracker", ("data/simulate",))]
    record = observed[0].params["observation"]
    assert record["name"] == "tracker" and record["spec"]["update_interval_s"] == 0.5
    assert observed[0].params["split_seed"] is None  # the study's own split settings
    train = {j.variant: j for j in plan.train_jobs()}
    assert train["tgn-obs"].depends == ("data/observed/tracker",)
    assert plan.graphs_for(train["tgn-obs"]) == Path("data/observed/tracker")
    assert plan.graphs_for(train["tgn"]) == Path("data/graphs")
    assert dict(plan.trained_on) == {"tgn": "perfect", "tgn-obs": "tracker"} and plan.observed
    seen = plan.eval_set_jobs()
    assert [j.job_id for j in seen] == ["eval/tgn/seed-0/seen-test-full", "eval/tgn-obs/seed-0/seen-test-full"]
    assert all(j.params["split"] == "test" and j.observation == "tracker" for j in seen)  # not split `all`
    assert plan.graphs_for(seen[0]) == Path("data/observed/tracker")
    assert [j.observation for j in plan.eval_jobs()] == ["perfect", "perfect"]
    assert not plain.observed
    # a changed spec file changes its build and what depends on it, nothing else
    (tmp_path / "obs" / "tracker.toml").write_text(OBS.replace("10.0", "20.0"))
    other = {j.job_id: j.hash for j in ex.plan_study(ex.load_spec(tmp_path / "spec.toml")).jobs}
    changed = sorted(j.job_id for j in plan.jobs if other[j.job_id] != j.hash)
    assert changed == ["data/observed/tracker", "eval/tgn-obs/seed-0/seen-test-full",
                       "eval/tgn-obs/seed-0/test-full", "eval/tgn/seed-0/seen-test-full", "train/tgn-obs/seed-0"]


def test_an_eval_set_scores_only_the_variants_it_names(tmp_path):
    text = BASE + OBSERVED + 'variants = ["tgn-obs"]\n'
    plan = ex.plan_study(ex.load_spec(spec_folder(tmp_path, text)))
    full = {j.job_id: j.hash for j in ex.plan_study(ex.load_spec(spec_folder(tmp_path, BASE + OBSERVED, "all.toml"))).jobs}
    assert [j.job_id for j in plan.eval_set_jobs()] == ["eval/tgn-obs/seed-0/seen-test-full"]
    assert all(full[j.job_id] == j.hash for j in plan.jobs)  # the same jobs, fewer of them
    assert len(full) == len(plan.jobs) + 1
    with pytest.raises(MrtgnError, match=r"eval_sets\[0\]\.variants: unknown variant 'gat'"):
        ex.plan_study(ex.load_spec(spec_folder(tmp_path, BASE + OBSERVED + 'variants = ["gat"]\n', "bad.toml")))


HELD_OUT = """
[[eval_sets]]
name = "bench-tracked"
recipe = "recipe.toml"
observation = "obs/tracker.toml"

[[eval_sets]]
name = "bench"
recipe = "recipe.toml"
"""


def test_a_recipe_seen_through_specs_is_simulated_once(tmp_path):
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "coarse.toml").write_text(OBS.replace("0.5", "2.0"))
    text = BASE + HELD_OUT + '\n[[eval_sets]]\nname = "bench-coarse"\nrecipe = "recipe.toml"\nobservation = "b/coarse.toml"\n' \
        + '\n[[eval_sets]]\nname = "fewer"\nrecipe = "recipe.toml"\ncount = 3\n'
    plan = ex.plan_study(ex.load_spec(spec_folder(tmp_path, text)))
    data = {j.job_id: j for j in plan.jobs if j.job_id.startswith("eval-sets/")}
    assert sorted(data) == ["eval-sets/bench-coarse/graphs", "eval-sets/bench-tracked/graphs",
                            "eval-sets/bench-tracked/simulate", "eval-sets/bench/graphs",
                            "eval-sets/fewer/graphs", "eval-sets/fewer/simulate"]
    assert all(data[f"eval-sets/{name}/graphs"].depends == ("eval-sets/bench-tracked/simulate",)
               for name in ("bench-tracked", "bench", "bench-coarse"))
    assert data["eval-sets/fewer/graphs"].depends == ("eval-sets/fewer/simulate",)  # another count
    seen = {name: data[f"eval-sets/{name}/graphs"].params.get("observation", {}).get("name")
            for name in ("bench-tracked", "bench", "bench-coarse")}
    assert seen == {"bench-tracked": "tracker", "bench": None, "bench-coarse": "coarse"}
    assert data["eval-sets/bench-coarse/graphs"].params["observation"]["spec"]["update_interval_s"] == 2.0
    jobs = {j.eval_set: j for j in plan.eval_set_jobs()}
    assert {name: (j.job_id, j.params["split"], j.observation) for name, j in jobs.items()} == {
        "bench-tracked": ("eval/tgn/seed-0/bench-tracked-full", "all", "tracker"),
        "bench": ("eval/tgn/seed-0/bench-full", "all", "perfect"),
        "bench-coarse": ("eval/tgn/seed-0/bench-coarse-full", "all", "coarse"),
        "fewer": ("eval/tgn/seed-0/fewer-full", "all", "perfect")}
    assert plan.graphs_for(jobs["bench-coarse"]) == Path("eval-sets/bench-coarse/graphs") and plan.observed


def test_whole_study_observed(tmp_path):
    text = BASE.replace('recipe = "recipe.toml"', 'recipe = "recipe.toml"\nobservation = "obs/tracker.toml"')
    plan = ex.plan_study(ex.load_spec(spec_folder(tmp_path, text)))
    assert plan.job("data/graphs").params["observation"]["name"] == "tracker"
    assert dict(plan.trained_on) == {"tgn": "tracker"} and plan.eval_jobs()[0].observation == "tracker"


def test_graphs_option_refuses_a_data_observation_it_cannot_apply(tmp_path, toy_graphs):
    text = BASE.replace('recipe = "recipe.toml"', 'recipe = "recipe.toml"\nobservation = "obs/tracker.toml"')
    spec = ex.load_spec(spec_folder(tmp_path, text))
    with pytest.raises(MrtgnError, match="does not apply to the graphs given with --graphs") as err:
        spec.with_graphs(toy_graphs)
    assert err.value.field == "data.observation" and err.value.path == str(spec.path)
    split = ex.load_spec(spec_folder(tmp_path, BASE.replace('recipe = "recipe.toml"', 'recipe = "recipe.toml"\nsplit_by = "mission"'), "s.toml"))
    with pytest.raises(MrtgnError, match="--split-by") as err:
        split.with_graphs(toy_graphs)
    assert err.value.field == "data.split_by"
    plain = ex.load_spec(spec_folder(tmp_path, BASE, "plain.toml")).with_graphs(toy_graphs)
    assert plain.data.graphs == toy_graphs.resolve() and plain.data.observation is None


@pytest.mark.parametrize("extra, key, message", [
    ('[[variants]]\nname = "v"\nmodel = "tgn"\nobservation = "nope.toml"\n', "variants[0].observation", "not found"),
    ('[[eval_sets]]\nname = "e"\nobservation = "obs/tracker.toml"\ngraphs = "g"\n', "eval_sets[0]", "exactly one"),
    ('[[eval_sets]]\nname = "e"\nobservation = "obs/tracker.toml"\ncount = 2\n', "eval_sets[0].count", "recipe"),
])
def test_bad_observation_keys_name_the_key(tmp_path, extra, key, message):
    with pytest.raises(MrtgnError, match=message) as err:
        ex.load_spec(spec_folder(tmp_path, BASE + extra))
    assert err.value.field == key and "\n" not in str(err.value)


def test_bad_observation_file_names_its_own_key(tmp_path):
    spec = spec_folder(tmp_path, BASE + OBSERVED)
    (tmp_path / "obs" / "tracker.toml").write_text('[observation]\nbetween_reports = "blink"\n')
    with pytest.raises(MrtgnError) as err:
        ex.load_spec(spec)
    assert err.value.path == str(tmp_path / "obs" / "tracker.toml")
    assert err.value.field == "observation.between_reports"


def test_observation_needs_simulated_data(tmp_path, toy_graphs):
    text = BASE.replace('recipe = "recipe.toml"', f'graphs = "{toy_graphs}"')
    with pytest.raises(MrtgnError, match="recipe") as err:
        ex.load_spec(spec_folder(tmp_path, text.replace("[data]", '[data]\nobservation = "obs/tracker.toml"')))
    assert err.value.field == "data.observation"
    with pytest.raises(MrtgnError, match="recipe") as err:
        ex.plan_study(ex.load_spec(spec_folder(tmp_path, text + OBSERVED)))
    assert err.value.field == "eval_sets[0].observation"


def test_same_stem_other_fields_is_an_error(tmp_path):
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "tracker.toml").write_text(OBS.replace("0.5", "1.0"))
    text = BASE + OBSERVED.replace('name = "seen"\nobservation = "obs/tracker.toml"',
                                   'name = "seen"\nobservation = "b/tracker.toml"')
    with pytest.raises(MrtgnError, match="another observation spec") as err:
        ex.plan_study(ex.load_spec(spec_folder(tmp_path, text)))
    assert err.value.field == "variants[0].observation"


def _toy_simulate(job, ctx):
    """The simulate job on toy trajectories (seconds, not the recipe's minutes)."""
    from mrtgn.dataset.synthetic import toy_raw_scenario, toy_teams, write_raw_parquet
    import numpy as np

    out = ctx.folder(job)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(0)
    for i in range(8):
        sid = f"toy_{i:03d}"
        write_raw_parquet(toy_raw_scenario(sid, int(rng.integers(2**31)), teams=toy_teams(rng), samples=24),
                          out / f"{sid}.parquet", {"generator": "test"})
    (out / "manifest.json").write_text("{}")
    return ("manifest.json",)


def test_observed_study_end_to_end(tmp_path, monkeypatch):
    monkeypatch.setitem(runner.JOB_KINDS, "simulate",
                        runner.JobKind(_toy_simulate, can_continue=lambda job, folder: True, on_driver=True))
    spec = ex.load_spec(spec_folder(tmp_path, BASE + OBSERVED))
    out = tmp_path / "out"
    result = ex.run_study(spec, out)
    assert len(result.ran) == 3 + 2 + 4
    manifest = json.loads((out / "data/observed/tracker/manifest.json").read_text())
    assert manifest["observation"]["name"] == "tracker" and "observation" not in json.loads(
        (out / "data/graphs/manifest.json").read_text())
    with open(out / "results.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    header = list(rows[0])
    at = header.index("eval_set")
    assert header[at + 1:at + 3] == ["trained_on", "observation"]
    assert [(r["variant"], r["split"], r["eval_set"], r["trained_on"], r["observation"]) for r in rows] == [
        ("tgn", "test", "test", "perfect", "perfect"), ("tgn-obs", "test", "test", "tracker", "perfect"),
        ("tgn", "test", "seen", "perfect", "tracker"), ("tgn-obs", "test", "seen", "tracker", "tracker")]
    metrics = json.loads((out / "runs/tgn-obs/seed-0/eval/seen-test-full/metrics.json").read_text())
    # [output] plots = false: the evaluations draw no figure either
    assert metrics["plots"] == [] and not list((out / "runs").rglob("*.png"))
    assert float(rows[3]["ip_accuracy"]) == metrics["ip"]["accuracy"]
    assert rows[2]["ip_accuracy"] != rows[0]["ip_accuracy"]  # the observed graphs score otherwise
    report = (out / "REPORT.md").read_text().split("## Extra evaluation sets")[1]
    assert "### seen (the study's data observed through" in report and "| tgn-obs | full |" in report
    again = ex.run_study(spec, out)
    assert not again.ran


def test_held_out_recipe_through_a_spec_end_to_end(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setitem(runner.JOB_KINDS, "simulate",
                        runner.JobKind(_toy_simulate, can_continue=lambda job, folder: True, on_driver=True))
    out = tmp_path / "out"
    result = ex.run_study(ex.load_spec(spec_folder(tmp_path, BASE + HELD_OUT)), out)
    # data (simulate, graphs), one held-out simulation and its two builds, train, three evaluations
    assert len(result.ran) == 2 + 3 + 1 + 3 and not (out / "eval-sets/bench/raw").exists()
    assert json.loads((out / "eval-sets/bench-tracked/graphs/manifest.json").read_text())["observation"]["name"] == "tracker"
    assert "observation" not in json.loads((out / "eval-sets/bench/graphs/manifest.json").read_text())
    with open(out / "results.csv", newline="") as fh:
        rows = {r["eval_set"]: r for r in csv.DictReader(fh)}
    assert {k: (r["split"], r["trained_on"], r["observation"]) for k, r in rows.items()} == {
        "test": ("test", "perfect", "perfect"), "bench-tracked": ("all", "perfect", "tracker"),
        "bench": ("all", "perfect", "perfect")}
    assert rows["bench-tracked"]["ip_accuracy"] != rows["bench"]["ip_accuracy"]
    report = (out / "REPORT.md").read_text()  # paths inside the working folder: relative
    assert "### bench-tracked (simulated from `recipe.toml`, observed through `obs/tracker.toml`)" in report
    assert "| Data | simulated from `recipe.toml` into `out/data/graphs` (" in report
