"""The benchmark test set recipe and the study spec that scores the paper's claims on it."""

import tomllib
from collections import Counter
from pathlib import Path

from mrtgn import study as ex

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"


def test_benchmark_recipe_is_the_default_mix_with_its_own_seed():
    bench = tomllib.loads((SCENARIOS / "benchmark.toml").read_text())["recipe"]
    default = tomllib.loads((SCENARIOS / "default.toml").read_text())["recipe"]
    assert bench["count"] >= 200 and bench["name"] == "benchmark"
    own = {"name", "count", "seed"}
    assert {k: v for k, v in bench.items() if k not in own} == {k: v for k, v in default.items() if k not in own}
    others = [tomllib.loads(p.read_text()).get("recipe", {}).get("seed") for p in SCENARIOS.rglob("*.toml")
              if p.name != "benchmark.toml"]
    assert bench["seed"] not in others


def test_paper_claims_spec_plan():
    spec = ex.load_spec(SCENARIOS / "experiments" / "paper-claims-benchmark.toml")
    plan = ex.plan_study(spec)
    kinds = Counter(j.kind for j in plan.jobs)
    assert kinds == {"simulate": 2, "build-graphs": 2, "train": 30, "evaluate": 120}
    assert spec.seeds == (0, 1, 2, 3, 4) and spec.train["epochs"] == 6 and spec.protocols == ("full", "from-phase-2")
    assert [v.name for v in plan.variants] == ["tgn", "mr-tgn", *(f"mr-tgn-{a}" for a in ex.ABLATIONS)]
    assert [es.name for es in spec.eval_sets] == ["benchmark"] and spec.eval_sets[0].recipe == SCENARIOS / "benchmark.toml"
    assert len(plan.eval_set_jobs()) == 60 and spec.splits == ("test",)
