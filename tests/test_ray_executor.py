"""The Ray executor on a local Ray started inside the test session (conftest's ``ray_cluster``:
2 CPUs, no dashboard): simulate, build-graphs and a two-job study give the local pool's tables
and files, with no path of a worker's scratch folder in them; a failing task is recorded as
failed with its reason; a re-run after an interrupted run redoes nothing finished; bad input
(no Ray, an unreachable address) exits 2 with one line and writes nothing.

One Ray for the whole session (its start-up costs seconds): keep the tests here few and small.
"""

from __future__ import annotations

import dataclasses
import filecmp
import json
import shutil
import socket
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

ray = pytest.importorskip("ray")

from mrtgn.cli import app  # noqa: E402
from mrtgn.dataset.build import BuildConfig, build_graphs  # noqa: E402
from mrtgn.errors import MrtgnError  # noqa: E402
from mrtgn import study as ex  # noqa: E402
from mrtgn.executor import CACHE_DIR, ExecutorConfig  # noqa: E402
from mrtgn.executor.ray import SCRATCH_PREFIX  # noqa: E402
from mrtgn.io import relative_path, resolve_stored  # noqa: E402
from mrtgn.model.runfolder import RunPaths, read_run_json, recorded_graph_dir  # noqa: E402
from mrtgn.sim import batch  # noqa: E402

from test_study_run import TOY_SPEC  # noqa: E402
from test_sim_batch import TINY_RECIPE  # noqa: E402

RAY = ExecutorConfig("ray")
TEXT_SUFFIXES = (".json", ".toml", ".md", ".log", ".csv", ".txt")


TOY_SCENARIOS = 4
"""The toy dataset's size: small, and its splits still give the study two training scenarios, a
validation and a test one."""


@pytest.fixture(scope="module")
def toy(tmp_path_factory) -> Path:
    from mrtgn.dataset.synthetic import write_toy_dataset

    root = tmp_path_factory.mktemp("toy")
    write_toy_dataset(root / "raw", root / "graphs", scenarios=TOY_SCENARIOS, seed=0, samples=24)
    return root


class InterruptAfter:
    """A progress sink that raises KeyboardInterrupt (a Ctrl-C of the driver) once ``n`` tasks
    have been recorded."""

    def __init__(self, n: int):
        self.n, self.finished = n, 0

    def start(self, total: int, description: str) -> None:
        pass

    def advance(self, n: int = 1, **info) -> None:
        if info.get("status") in ("ok", "done"):
            self.finished += 1
            if self.finished >= self.n:
                raise KeyboardInterrupt

    def log(self, message: str) -> None:
        pass


def same_files(a: Path, b: Path, skip: tuple[str, ...] = ()) -> list[str]:
    """Relative paths of every file under ``a``, asserting each has the same bytes under ``b``."""
    names = sorted(p.relative_to(a).as_posix() for p in a.rglob("*") if p.is_file())
    assert names == sorted(p.relative_to(b).as_posix() for p in b.rglob("*") if p.is_file())
    for name in names:
        if name not in skip:
            assert filecmp.cmp(a / name, b / name, shallow=False), name
    return names


@pytest.mark.usefixtures("ray_cluster")
def test_simulate_on_ray_equals_the_local_pool_and_resumes(tmp_path):
    recipe = tmp_path / "tiny.toml"
    recipe.write_text(TINY_RECIPE)
    pool = batch.simulate(recipe, tmp_path / "pool")  # local, in this process (== a pool: test_sim_batch)
    assert (pool.ran, pool.failed) == (3, 0)

    out = tmp_path / "ray"
    with pytest.raises(KeyboardInterrupt):  # the driver is stopped once one scenario is recorded
        batch.simulate(recipe, out, executor=RAY, progress=InterruptAfter(1))
    done = [e["scenario_id"] for e in json.loads((out / "manifest.json").read_text())["scenarios"]]
    assert len(done) == 1 and (out / f"{done[0]}.parquet").is_file()
    stamp = (out / f"{done[0]}.parquet").stat().st_mtime_ns

    resumed = batch.simulate(recipe, out, executor=RAY)
    assert (resumed.ran, resumed.skipped, resumed.failed) == (2, 1, 0)
    assert (out / f"{done[0]}.parquet").stat().st_mtime_ns == stamp  # not flown again
    names = same_files(tmp_path / "pool", out)  # manifest, trajectories, events: byte for byte
    assert "manifest.json" in names and "tiny_002.events.parquet" in names
    assert not [n for n in names if n.endswith(".tmp")]
    assert batch.simulate(recipe, out, executor=RAY).ran == 0


@pytest.mark.usefixtures("ray_cluster")
def test_build_graphs_on_ray_equals_local_and_records_a_bad_source(toy, tmp_path):
    build_graphs(toy / "raw", tmp_path / "pool", BuildConfig(workers=1))  # == a pool: test_dataset_build
    report = build_graphs(toy / "raw", tmp_path / "ray", executor=RAY)
    assert len(report.built) == TOY_SCENARIOS
    same_files(tmp_path / "pool", tmp_path / "ray")  # graphs, manifest, splits, statistics

    raw = tmp_path / "raw"  # one unreadable source among good ones
    shutil.copytree(toy / "raw", raw)
    (raw / "toy_bad.parquet").write_bytes(b"not a parquet file")
    reasons = {}
    for name, executor in (("local", ExecutorConfig("local")), ("ray", RAY)):
        with pytest.raises(MrtgnError) as err:
            build_graphs(raw, tmp_path / f"bad-{name}", executor=executor)
        entries = {e["scenario_id"]: e for e in json.loads((tmp_path / f"bad-{name}" / "manifest.json").read_text())["scenarios"]}
        assert entries["toy_bad"]["status"] == "failed" and len(entries) == TOY_SCENARIOS + 1
        assert sum(e["status"] == "ok" for e in entries.values()) == TOY_SCENARIOS
        assert str(raw / "toy_bad.parquet") in str(err.value)  # the driver's path, not a worker's
        reasons[name] = entries["toy_bad"]["reason"]
    assert reasons["ray"] == reasons["local"] and str(raw / "toy_bad.parquet") in reasons["ray"]
    assert SCRATCH_PREFIX not in reasons["ray"]
    assert not (tmp_path / "bad-ray" / "toy_bad.npz").exists()


TWO_JOBS = {"k_sweep = [4, 8]": "", 'models = ["tgn", "mr-tgn"]': 'models = ["tgn"]',
            '["full", "from-phase-2"]': '["full"]'}


def two_job_spec(folder: Path, graphs: Path) -> ex.ExperimentSpec:
    """The toy study cut to one training and one evaluation (tgn, full history), no figures."""
    text = TOY_SPEC.format(graphs=graphs)
    for old, new in TWO_JOBS.items():
        text = text.replace(old, new)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "spec.toml").write_text(text + "\n[output]\nplots = false\n")
    return ex.load_spec(folder / "spec.toml")


@pytest.mark.usefixtures("ray_cluster")
def test_two_job_study_on_ray_equals_local_and_resumes(toy, tmp_path):
    spec = two_job_spec(tmp_path, toy / "graphs")
    local = ex.run_study(spec, tmp_path / "local")
    assert local.ran == ("train/tgn/seed-0", "eval/tgn/seed-0/test-full")

    out = tmp_path / "ray"
    with pytest.raises(KeyboardInterrupt):  # the driver is stopped once the training is recorded
        ex.run_study(spec, out, executor=RAY, progress=InterruptAfter(1))
    journal = json.loads((out / "journal.json").read_text())["jobs"]
    assert journal["train/tgn/seed-0"]["status"] == "done"
    best = out / "runs/tgn/seed-0/checkpoints/best.pt"
    stamp = best.stat().st_mtime_ns

    resumed = ex.run_study(spec, out, executor=RAY)
    assert resumed.ran == ("eval/tgn/seed-0/test-full",) and resumed.skipped == ("train/tgn/seed-0",)
    assert best.stat().st_mtime_ns == stamp  # the finished training was not redone
    assert (out / "results.csv").read_text() == (tmp_path / "local/results.csv").read_text()
    run_l, run_r = tmp_path / "local/runs/tgn/seed-0", out / "runs/tgn/seed-0"
    for name in ("eval/test-full/predictions.parquet",):
        assert pq.read_table(run_l / name).equals(pq.read_table(run_r / name))
    for name in ("config.toml", "normalization.json"):
        assert (run_l / name).read_bytes() == (run_r / name).read_bytes()

    import torch

    weights = [torch.load(run / "checkpoints/best.pt", weights_only=True)["model_state"] for run in (run_l, run_r)]
    assert weights[0].keys() == weights[1].keys()
    assert all(torch.equal(weights[0][k], weights[1][k]) for k in weights[0])
    # recorded paths name the driver's folders, as if the job had run there (relative to the file's folder)
    infos = [read_run_json(RunPaths(run)) for run in (run_l, run_r)]
    assert recorded_graph_dir(RunPaths(run_r), infos[1]) == toy / "graphs"
    assert [info.pop("created_utc") for info in infos] and infos[0] == infos[1]
    metrics = [json.loads((run / "eval/test-full/metrics.json").read_text()) for run in (run_l, run_r)]
    where = run_r / "eval/test-full"
    assert resolve_stored(where, metrics[1]["run"]["dir"]) == run_r
    assert resolve_stored(where, metrics[1]["data"]["dir"]) == toy / "graphs"
    for m in metrics:
        m["run"].pop("checkpoint_hash")  # the checkpoint holds each run's epoch times
    assert metrics[0] == metrics[1]
    logs = [(run / "train.log").read_text().splitlines()[0] for run in (run_l, run_r)]
    assert logs[0] == logs[1] and logs[1].startswith(f"train tgn on {relative_path(toy / 'graphs', run_r)}: ")
    # no task wrote a path of its worker: neither its scratch folder nor the node's cache, nor
    # any absolute path at all into the job folders (the driver's own study.json may name them)
    for path in sorted(p for p in out.rglob("*") if p.is_file() and p.suffix in TEXT_SUFFIXES):
        text = path.read_text(encoding="utf-8")
        assert SCRATCH_PREFIX not in text and CACHE_DIR not in text, path
        if out / "runs" in path.parents:
            assert str(tmp_path) not in text and str(toy) not in text, path


@pytest.mark.usefixtures("ray_cluster")
def test_a_failing_job_on_ray_is_recorded_failed_with_its_reason(toy, tmp_path):
    # a training that raises once it starts (its spec is valid): no team head to select by
    spec = two_job_spec(tmp_path, toy / "graphs").with_train_overrides(best_metric="val/ta_accuracy")
    spec = dataclasses.replace(spec, model={**spec.model, "use_team_head": False})
    entries = {}
    for name, executor in (("local", ExecutorConfig("local")), ("ray", RAY)):
        with pytest.raises(MrtgnError, match="no team head"):
            ex.run_study(spec, tmp_path / name, executor=executor)
        entries[name] = json.loads((tmp_path / name / "journal.json").read_text())["jobs"]
    for journal in entries.values():
        assert journal["train/tgn/seed-0"]["status"] == "failed"
        assert "no team head" in journal["train/tgn/seed-0"]["reason"]
        assert "eval/tgn/seed-0/test-full" not in journal  # never started: it depends on the training
    assert entries["ray"]["train/tgn/seed-0"]["reason"] == entries["local"]["train/tgn/seed-0"]["reason"]


def test_ray_not_installed_says_how_to_install_it(tmp_path, monkeypatch):
    recipe = tmp_path / "tiny.toml"
    recipe.write_text(TINY_RECIPE)
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` now raises ImportError
    res = CliRunner().invoke(app, ["simulate", str(recipe), "--out", str(tmp_path / "out"), "--executor", "ray"])
    assert res.exit_code == 2, res.output
    assert "pip install -e '.[ray]'" in res.output and len(res.output.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_unreachable_address_exits_2_fast_and_writes_nothing(toy, tmp_path, monkeypatch):
    """Refused before Ray is asked to connect (``ray.init`` may retry for ever): fast by
    construction, checked without timing it."""
    def no_init(*args, **kwargs):
        raise AssertionError("ray.init was called for an unreachable address")

    monkeypatch.setattr(ray, "init", no_init)
    with socket.socket() as s:  # a loopback port nothing listens on
        s.bind(("127.0.0.1", 0))
        address = f"127.0.0.1:{s.getsockname()[1]}"
    recipe = tmp_path / "tiny.toml"
    recipe.write_text(TINY_RECIPE)
    spec = two_job_spec(tmp_path, toy / "graphs").path
    ray_args = ["--executor", "ray", "--address", address]
    for name, argv in {
        "sim": ["simulate", str(recipe), "--out", str(tmp_path / "sim"), *ray_args],
        "graphs": ["build-graphs", str(toy / "raw"), "--out", str(tmp_path / "graphs"), *ray_args],
        "study": ["experiment", str(spec), "--out", str(tmp_path / "study"), *ray_args],
    }.items():
        res = CliRunner().invoke(app, argv)
        assert res.exit_code == 2, (name, res.output, res.exception)
        line = res.output.strip()
        assert "\n" not in line and address in line and "--address" in line, (name, line)
        assert "no Ray cluster answers" in line, (name, line)
        assert not (tmp_path / name).exists()


def test_what_an_address_means(tmp_path, monkeypatch):
    from mrtgn.executor import check_reachable, resolve_address

    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    assert resolve_address(None) == "local"  # a private Ray for the command
    monkeypatch.setenv("RAY_ADDRESS", "10.1.2.3:6379")
    assert resolve_address(None) == "10.1.2.3:6379" and resolve_address("h:1") == "h:1"
    monkeypatch.setenv("RAY_TMPDIR", str(tmp_path))
    with pytest.raises(MrtgnError, match="no Ray cluster started on this machine"):
        resolve_address("auto")
    (tmp_path / "ray").mkdir()
    (tmp_path / "ray" / "ray_current_cluster").write_text("127.0.0.1:1\n")  # left by a dead `ray start`
    assert resolve_address("auto") == "127.0.0.1:1"
    monkeypatch.setenv("RAY_ADDRESS", "auto")  # Ray's own convention: the environment may say auto too
    assert resolve_address(None) == "127.0.0.1:1"
    with pytest.raises(MrtgnError, match="expected HOST:PORT"):
        check_reachable("nowhere")
