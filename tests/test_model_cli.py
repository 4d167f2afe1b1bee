"""``mrtgn train`` at toy size, and every kind of bad input: one line on stderr, exit code 2."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from typer.testing import CliRunner

from mrtgn.cli import app
from mrtgn.errors import MrtgnError
from mrtgn.dataset.synthetic import write_toy_dataset
from mrtgn.model.run import load_run
from mrtgn.model.runfolder import RunPaths, load_run_config, read_metrics_csv

SMALL_TOML = """\
[model]
embed_dim = 8
memory_dim = 8
message_dim = 8
num_heads = 2
num_prototypes = 4
window = 10
behaviour_window = 4
team_dim = 4

[train]
batch_size = 2
num_threads = 1
"""


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    root = tmp_path_factory.mktemp("cli")
    write_toy_dataset(root / "raw", root / "graphs", scenarios=5, seed=2, samples=20)
    (root / "small.toml").write_text(SMALL_TOML)
    return root


@pytest.fixture(scope="module")
def trained(setup):
    """A 1-epoch mr-tgn run made through the CLI."""
    res = _train(setup, "mr-tgn", setup / "run", "--epochs", "1")
    assert res.exit_code == 0, res.output
    return setup / "run", res


def _train(root, model, out, *extra, config=True):
    args = ["train", str(root / "graphs"), "--model", model, "--out", str(out)]
    if config:
        args += ["--config", str(root / "small.toml")]
    return CliRunner().invoke(app, args + list(extra))


def _one_line_error(res, expected: str):
    assert res.exit_code == 2, res.output
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("error:") and expected in lines[0], lines[0]


def test_train_writes_a_run_and_resume_extends_it(trained):
    out, res = trained
    assert "1 epoch(s) run; best epoch 1" in res.stdout
    paths = RunPaths(out)
    assert paths.best.is_file() and paths.last.is_file() and paths.log.is_file()
    cfg = load_run_config(paths.config)
    assert cfg.model.embed_dim == 8 and cfg.train.epochs == 1 and cfg.train.batch_size == 2
    # --resume without --config continues with the run's own config
    res = CliRunner().invoke(app, ["train", str(out.parent / "graphs"), "--model", "mr-tgn", "--out", str(out),
                                   "--resume", "--epochs", "2"])
    assert res.exit_code == 0, res.output
    assert "1 epoch(s) run" in res.stdout
    assert [r["epoch"] for r in read_metrics_csv(paths.metrics)] == [1.0, 2.0]
    assert load_run_config(paths.config).train.epochs == 2
    assert load_run(out, checkpoint="last").epoch == 2


def test_ablation_options_reach_the_resolved_config(setup, tmp_path):
    res = _train(setup, "mr-tgn", tmp_path / "abl", "--epochs", "1", "--no-role-memory", "--no-attention",
                 "--no-node-memory", "--no-team-head", "--k", "3", "--seed", "5")
    assert res.exit_code == 0, res.output
    cfg = load_run_config(RunPaths(tmp_path / "abl").config)
    assert (cfg.model.use_role_memory, cfg.model.use_attention, cfg.model.use_node_memory,
            cfg.model.use_team_head) == (False, False, False, False)
    assert cfg.model.num_prototypes == 3 and cfg.train.seed == 5 and cfg.model.embed_dim == 8
    run = load_run(tmp_path / "abl")
    assert run.model.team_head is None
    # without a team head the validation TA is NaN -> empty cells, IP still present
    row = read_metrics_csv(RunPaths(tmp_path / "abl").metrics)[0]
    assert np.isnan(row["val/ta_accuracy"]) and 0.0 <= row["val/ip_accuracy"] <= 1.0


def test_bad_graph_folders(setup, tmp_path):
    _one_line_error(CliRunner().invoke(app, ["train", str(tmp_path / "nope"), "--model", "mr-tgn", "--out", str(tmp_path / "r")]),
                    "nope: graph folder not found")
    (tmp_path / "empty").mkdir()
    _one_line_error(CliRunner().invoke(app, ["train", str(tmp_path / "empty"), "--model", "mr-tgn", "--out", str(tmp_path / "r")]),
                    "not a graph folder")
    # a graph file with 9 node features instead of 10
    bad = tmp_path / "bad"
    shutil.copytree(setup / "graphs", bad)
    victim = sorted(bad.glob("*.npz"))[0]
    with np.load(victim) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["node_features"] = arrays["node_features"][..., :9]
    with open(victim, "wb") as fh:
        np.savez(fh, **arrays)
    _one_line_error(CliRunner().invoke(app, ["train", str(bad), "--model", "mr-tgn", "--out", str(tmp_path / "r")]),
                    f"{victim.name}: node_features: shape")
    assert not (tmp_path / "r").exists()


def test_bad_model_options_and_configs(setup, tmp_path):
    out = tmp_path / "r"
    _one_line_error(_train(setup, "mr-gnn", out), "model: unknown model 'mr-gnn'")
    res = _train(setup, "mr-tgn", out, "--no-such-option")
    assert res.exit_code == 2 and "No such option" in res.output
    _one_line_error(_train(setup, "mr-tgn", out, "--epochs", "0"), "epochs: must be a positive integer")
    _one_line_error(_train(setup, "mr-tgn", out, "--k", "0"), "num_prototypes: must be a positive integer")
    for text, expected in (("[train]\nlearning_rate = 0.1\n", "bad.toml: train.learning_rate: unknown key"),
                           ("[model]\nembed_dim = 8.5\n", "bad.toml: model.embed_dim: expected int, got float"),
                           ("[model]\nuse_attention = 1\n", "bad.toml: model.use_attention: expected bool, got int")):
        (tmp_path / "bad.toml").write_text(text)
        _one_line_error(CliRunner().invoke(app, ["train", str(setup / "graphs"), "--model", "mr-tgn", "--out", str(out),
                                                 "--config", str(tmp_path / "bad.toml")]), expected)
    _one_line_error(_train(setup, "mr-tgn", out, "--config", str(tmp_path / "missing.toml"), config=False),
                    "missing.toml: config file not found")
    assert not out.exists()


def test_bad_resumes(setup, trained, tmp_path):
    run, _ = trained
    _one_line_error(_train(setup, "mr-tgn", run), "run folder is not empty: pass --resume")
    _one_line_error(_train(setup, "tgn", run, "--resume"), "run folder holds model 'mr-tgn', not 'tgn'")
    _one_line_error(_train(setup, "mr-tgn", tmp_path / "never", "--resume"), "not a run folder")
    # a checkpoint from another model in the run folder: resume and load_run both refuse it
    other = tmp_path / "gat"
    assert _train(setup, "gat", other, "--epochs", "1").exit_code == 0
    copy = tmp_path / "copy"
    shutil.copytree(run, copy)
    shutil.copy(other / "checkpoints" / "last.pt", copy / "checkpoints" / "last.pt")
    _one_line_error(_train(setup, "mr-tgn", copy, "--resume", "--epochs", "9", config=False),
                    "last.pt: model_name: checkpoint is from model 'gat', not 'mr-tgn'")
    with pytest.raises(MrtgnError, match="checkpoint is from model 'gat'"):
        load_run(copy, checkpoint="last")
    # the same through a command that loads a run (evaluate reads best.pt)
    shutil.copy(other / "checkpoints" / "best.pt", copy / "checkpoints" / "best.pt")
    _one_line_error(CliRunner().invoke(app, ["evaluate", str(copy), "--data", str(setup / "graphs")]),
                    "best.pt: model_name: checkpoint is from model 'gat', not 'mr-tgn'")
    # a checkpoint file that is not one
    (copy / "checkpoints" / "last.pt").write_bytes(b"\0" * 10)
    _one_line_error(_train(setup, "mr-tgn", copy, "--resume", "--epochs", "9", config=False),
                    "last.pt: not a readable mrtgn checkpoint")
