"""Study specs with named config variants (a run-config preset file and inline tables) and extra
evaluation sets: validation, planning, and one tiny study end to end (results.csv, REPORT.md,
resume)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from mrtgn import study as ex
from mrtgn.errors import MrtgnError
from test_study_run import TOY_SPEC, write_spec  # toy_graphs: conftest's shared toy graph folder

REPO = Path(__file__).resolve().parent.parent

PRESET = """
[model]
embed_dim = 12
[train]
lr = 0.002
"""

VARIANT_SPEC = """
name = "variants"
models = ["tgn"]
seeds = [0]
protocols = ["full"]

[data]
graphs = "{graphs}"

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
use_team_head = false  # no team decoding: the evaluations take a fraction of the time

[output]
plots = false

[[variants]]
name = "tgn-preset"
model = "tgn"
config = "presets/small.toml"

[[variants]]
name = "mr-tgn-k2"
model = "mr-tgn"
[variants.model_config]
num_prototypes = 2
[variants.train_config]
batch_size = 8

[[eval_sets]]
name = "toy-all"
graphs = "{eval_graphs}"
"""


@pytest.fixture(scope="module")
def eval_graphs(tmp_path_factory) -> Path:
    """A second, smaller toy graph folder (2 scenarios) to serve as an extra evaluation set."""
    from mrtgn.dataset.synthetic import write_toy_dataset

    root = tmp_path_factory.mktemp("toy-eval")
    write_toy_dataset(root / "raw", root / "graphs", scenarios=2, seed=1, samples=20)
    return root / "graphs"


def variant_spec(folder: Path, graphs: Path, eval_graphs: Path) -> Path:
    (folder / "presets").mkdir(parents=True, exist_ok=True)
    (folder / "presets" / "small.toml").write_text(PRESET)
    return write_spec(folder, VARIANT_SPEC.format(graphs=graphs, eval_graphs=eval_graphs))


def test_variants_in_the_plan(tmp_path, toy_graphs, eval_graphs):
    spec = ex.load_spec(variant_spec(tmp_path, toy_graphs, eval_graphs))
    preset, inline = spec.variants
    assert preset.config == tmp_path / "presets" / "small.toml"
    assert dict(preset.model_overrides) == {"embed_dim": 12} and dict(preset.train_overrides) == {"lr": 0.002}
    assert dict(inline.model_overrides) == {"num_prototypes": 2} and dict(inline.train_overrides) == {"batch_size": 8}
    plan = ex.plan_study(spec)
    assert [v.name for v in plan.variants] == ["tgn", "tgn-preset", "mr-tgn-k2"]
    train = {j.variant: j.params for j in plan.train_jobs()}
    assert train["tgn-preset"]["model_config"]["embed_dim"] == 12  # the preset over the study's [model]
    assert train["tgn-preset"]["model_config"]["memory_dim"] == 8  # the study's [model] still applies
    assert train["tgn-preset"]["train_config"]["lr"] == 0.002
    assert train["tgn"]["model_config"]["embed_dim"] == 8 and train["tgn"]["train_config"]["batch_size"] == 4
    assert train["mr-tgn-k2"]["model_config"]["num_prototypes"] == 2
    assert train["mr-tgn-k2"]["train_config"]["batch_size"] == 8
    assert plan.variants[2].k == 2 and plan.variants[2].tables == {"models"}
    # the CLI's --epochs reaches every variant; the same spec plans the same hashes
    longer = ex.plan_study(spec.with_train_overrides(epochs=3))
    assert all(j.params["train_config"]["epochs"] == 3 for j in longer.train_jobs())
    assert [j.hash for j in ex.plan_study(ex.load_spec(spec.path)).jobs] == [j.hash for j in plan.jobs]
    # a changed preset changes its variant's jobs only
    (tmp_path / "presets" / "small.toml").write_text(PRESET.replace("12", "16"))
    other = {j.job_id: j.hash for j in ex.plan_study(ex.load_spec(spec.path)).jobs}
    changed = sorted(j.job_id for j in plan.jobs if other[j.job_id] != j.hash)
    assert changed == ["eval/tgn-preset/seed-0/test-full", "eval/tgn-preset/seed-0/toy-all-full",
                       "train/tgn-preset/seed-0"]


def test_eval_sets_in_the_plan(tmp_path, toy_graphs, eval_graphs):
    plan = ex.plan_study(ex.load_spec(variant_spec(tmp_path, toy_graphs, eval_graphs)))
    extra = plan.eval_set_jobs()
    assert len(extra) == 3 and len(plan.eval_jobs()) == 3
    job = extra[0]
    assert (job.job_id, job.folder) == ("eval/tgn/seed-0/toy-all-full", "runs/tgn/seed-0/eval/toy-all-full")
    assert job.params["split"] == "all" and job.eval_set == "toy-all" and job.depends == ("train/tgn/seed-0",)
    assert plan.graphs_for(job) == eval_graphs
    # a recipe: simulated and built by the study, its own data jobs, resumable like the others
    recipe = REPO / "scenarios" / "default.toml"
    text = TOY_SPEC.format(graphs=toy_graphs) + f'\n[[eval_sets]]\nname = "bench"\nrecipe = "{recipe}"\ncount = 2\nseed = 5\n'
    plan = ex.plan_study(ex.load_spec(write_spec(tmp_path, text, "r.toml")))
    sim, graphs = plan.jobs[:2]
    assert (sim.job_id, sim.kind, sim.folder) == ("eval-sets/bench/simulate", "simulate", "eval-sets/bench/raw")
    assert (sim.params["count"], sim.params["seed"]) == (2, 5)
    assert (graphs.job_id, graphs.folder, graphs.depends) == ("eval-sets/bench/graphs", "eval-sets/bench/graphs",
                                                               ("eval-sets/bench/simulate",))
    bench = plan.eval_set_jobs()
    assert len(bench) == 3 * 2 and all(j.depends[1:] == ("eval-sets/bench/graphs",) for j in bench)
    assert plan.graphs_for(bench[0]) == Path("eval-sets/bench/graphs")
    other = ex.plan_study(ex.load_spec(write_spec(tmp_path, text.replace("count = 2", "count = 3"), "r2.toml")))
    changed = {a.job_id for a, b in zip(plan.jobs, other.jobs) if a.hash != b.hash}
    assert changed == {"eval-sets/bench/simulate", "eval-sets/bench/graphs", *(j.job_id for j in bench)}


@pytest.mark.parametrize("extra, where, key", [
    ('[[variants]]\nname = "v"\nmodel = "tgn"\n[variants.model_config]\nembed_dimm = 3\n', "spec", "variants[0].model_config.embed_dimm"),
    ('[[variants]]\nname = "v"\nmodel = "tgn"\n[variants.train_config]\nseed = 3\n', "spec", "variants[0].train_config.seed"),
    ('[[variants]]\nname = "v"\nmodel = "tgm"\n', "spec", "variants[0].model"),
    ('[[variants]]\nmodel = "tgn"\n', "spec", "variants[0].name"),
    ('[[variants]]\nname = "a/b"\nmodel = "tgn"\n', "spec", "variants[0].name"),
    ('[[variants]]\nname = "v"\nmodel = "tgn"\nconfig = "nope.toml"\n', "spec", "variants[0].config"),
    ('[[variants]]\nname = "v"\nmodel = "tgn"\ncolour = 1\n', "spec", "variants[0].colour"),
    ('[[variants]]\nname = "v"\nmodel = "tgn"\nconfig = "bad.toml"\n', "bad", "train.epochs"),
    ('[[eval_sets]]\nname = "x"\n', "spec", "eval_sets[0]"),
    ('[[eval_sets]]\nname = "test"\ngraphs = "g"\n', "spec", "eval_sets[0].name"),
    ('[[eval_sets]]\nname = "x"\ngraphs = "g"\ncount = 2\n', "spec", "eval_sets[0].count"),
    ('[[eval_sets]]\nname = "x"\nrecipe = "r.toml"\ncount = 0\n', "spec", "eval_sets[0].count"),
    ('[[eval_sets]]\nname = "x"\nrecipe = "r.toml"\n[[eval_sets]]\nname = "x"\nrecipe = "r.toml"\n', "spec",
     "eval_sets[1].name"),
    ("eval_sets = 3\n", "spec", "eval_sets"),
])
def test_bad_variants_and_eval_sets(tmp_path, toy_graphs, extra, where, key):
    (tmp_path / "bad.toml").write_text('[train]\nepochs = "2"\n')
    toy = TOY_SPEC.format(graphs=toy_graphs)
    spec = write_spec(tmp_path, toy + "\n" + extra if extra.startswith("[") else extra + toy)
    with pytest.raises(MrtgnError) as err:
        ex.load_spec(spec)
    assert err.value.path == str(tmp_path / f"{where}.toml") and err.value.field == key, str(err.value)
    assert "\n" not in str(err.value)


def test_variant_name_taken_and_missing_eval_graphs(tmp_path, toy_graphs):
    text = TOY_SPEC.format(graphs=toy_graphs) + '\n[[variants]]\nname = "mr-tgn-k4"\nmodel = "mr-tgn"\n'
    with pytest.raises(MrtgnError) as err:
        ex.plan_study(ex.load_spec(write_spec(tmp_path, text)))
    assert err.value.field == "variants[0].name" and "already used" in err.value.message
    text = TOY_SPEC.format(graphs=toy_graphs) + f'\n[[eval_sets]]\nname = "e"\ngraphs = "{tmp_path}"\n'
    with pytest.raises(MrtgnError, match="not a graph folder") as err:
        ex.plan_study(ex.load_spec(write_spec(tmp_path, text)))
    assert err.value.field == "eval_sets[0].graphs"


def read_results(out: Path) -> list[dict[str, str]]:
    with open(out / "results.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def test_variants_and_eval_sets_end_to_end(tmp_path, toy_graphs, eval_graphs):
    spec = ex.load_spec(variant_spec(tmp_path, toy_graphs, eval_graphs))
    out = tmp_path / "out"
    result = ex.run_study(spec, out)
    assert len(result.ran) == 3 + 3 + 3 and not result.skipped
    rows = read_results(out)
    header = list(rows[0])
    assert header[header.index("split") + 1] == "eval_set"
    assert [(r["variant"], r["split"], r["eval_set"]) for r in rows] == [
        ("tgn", "test", "test"), ("tgn-preset", "test", "test"), ("mr-tgn-k2", "test", "test"),
        ("tgn", "all", "toy-all"), ("tgn-preset", "all", "toy-all"), ("mr-tgn-k2", "all", "toy-all")]
    metrics = json.loads((out / "runs/tgn-preset/seed-0/eval/toy-all-full/metrics.json").read_text())
    assert float(rows[4]["ip_accuracy"]) == metrics["ip"]["accuracy"]
    assert "embed_dim = 12" in (out / "runs/tgn-preset/seed-0/config.toml").read_text()
    report = (out / "REPORT.md").read_text()
    headline = report.split("## Headline scores, full history")[1].split("\n## ")[0]
    assert "| tgn-preset |" in headline and "| mr-tgn-k2 |" in headline and "| TGN |" in headline
    extra = report.split("## Extra evaluation sets")[1]
    assert "### toy-all" in extra and "| tgn-preset | full |" in extra and "| mr-tgn-k2 | full |" in extra
    study = json.loads((out / "study.json").read_text())
    assert [v["name"] for v in study["variants"]] == ["tgn", "tgn-preset", "mr-tgn-k2"]
    # resume: nothing redone; a lost eval-set metrics.json is redone alone
    again = ex.run_study(spec, out)
    assert not again.ran and len(again.skipped) == 9
    (out / "runs/mr-tgn-k2/seed-0/eval/toy-all-full/metrics.json").unlink()
    again = ex.run_study(spec, out)
    assert again.ran == ("eval/mr-tgn-k2/seed-0/toy-all-full",) and read_results(out) == rows


def test_lever_round_specs_load():
    """The lever rounds as study specs (validation only: split val)."""
    levers = REPO / "docs" / "results" / "levers"
    r25 = ex.load_spec(levers / "r25-team-edge-score.toml")
    assert r25.splits == ("val",) and r25.seeds == (0, 1, 2) and r25.train["epochs"] == 6
    assert [v.name for v in r25.variants] == ["grad0.1", "edge16", "grad0.1-edge16"]
    assert [v.name for v in ex.plan_variants(r25)] == ["mr-tgn", "grad0.1", "edge16", "grad0.1-edge16"]
    r27 = ex.load_spec(levers / "r27-epochs-12.toml")
    assert r27.splits == ("val",) and r27.models == ("tgn", "mr-tgn")


def test_a_study_of_variants_alone(tmp_path, toy_graphs, eval_graphs):
    """``models = []``: only the named variants train; the report and results hold just them."""
    path = variant_spec(tmp_path, toy_graphs, eval_graphs)
    path.write_text(path.read_text().replace('models = ["tgn"]', "models = []"))
    spec = ex.load_spec(path)
    assert [v.name for v in ex.plan_variants(spec)] == ["tgn-preset", "mr-tgn-k2"]
    out = tmp_path / "out"
    result = ex.run_study(spec, out)
    assert len(result.ran) == 2 + 2 + 2
    assert [(r["variant"], r["eval_set"]) for r in read_results(out)] == [
        ("tgn-preset", "test"), ("mr-tgn-k2", "test"), ("tgn-preset", "toy-all"), ("mr-tgn-k2", "toy-all")]
    headline = (out / "REPORT.md").read_text().split("## Headline scores, full history")[1].split("\n## ")[0]
    assert "| tgn-preset |" in headline and "| TGN |" not in headline
