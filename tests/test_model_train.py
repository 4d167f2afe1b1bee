"""Training runs: checkpoint round trip, resume after a kill == uninterrupted, fixed-seed
determinism, run-folder contents, TOML configs, validation figures on hand-made inputs."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest
import torch

from mrtgn.dataset.pipeline import fit_pipeline
from mrtgn.dataset.synthetic import write_toy_dataset
from mrtgn.errors import MrtgnError
from mrtgn.model.checkpoint import Checkpoint, load_checkpoint, save_checkpoint
from mrtgn.model.config import ModelConfig
from mrtgn.model.run import load_run
from mrtgn.model.runfolder import RunPaths, load_run_config, read_metrics_csv, read_run_json, recorded_graph_dir
from mrtgn.model.seeding import restore_rng_state, rng_state, seed_everything
from mrtgn.model.tomlconfig import config_sections, dataclass_from_table, dump_toml, read_toml
from mrtgn.model.train import TrainConfig, train
from mrtgn.model.validation import pairwise_team_counts

SMALL = ModelConfig(embed_dim=8, memory_dim=8, message_dim=8, num_heads=2,
                    num_prototypes=4, window=10, behaviour_window=5, team_dim=4)
FAST = TrainConfig(epochs=3, batch_size=2, seed=0, num_threads=1)


@pytest.fixture(scope="module")
def graphs(tmp_path_factory):
    root = tmp_path_factory.mktemp("toy")
    write_toy_dataset(root / "raw", root / "graphs", scenarios=5, seed=0, samples=20)
    return root / "graphs"


@pytest.fixture(scope="module")
def three_epochs(graphs, tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "a"
    result = train(graphs, out, model_name="mr-tgn", model_config=SMALL, train_config=FAST)
    return out, result


def _weights(path):
    return load_checkpoint(path).model_state


def _same_weights(a, b) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def _without_time(rows):
    return [{k: v for k, v in r.items() if not k.startswith("time/")} for r in rows]


class _KillAt:
    """A progress sink that raises after ``n`` training steps (a killed process)."""

    def __init__(self, n: int):
        self.left = n

    def start(self, total, description):
        pass

    def advance(self, n=1, **info):
        self.left -= n
        if self.left <= 0:
            raise KeyboardInterrupt

    def log(self, message):
        pass


def test_run_folder_contents(graphs, three_epochs):
    out, result = three_epochs
    paths = RunPaths(out)
    for p in (paths.config, paths.run_json, paths.normalization, paths.best, paths.last, paths.metrics, paths.log):
        assert p.is_file(), p
    rows = read_metrics_csv(paths.metrics)
    assert [r["epoch"] for r in rows] == [1.0, 2.0, 3.0]
    for col in ("train/loss", "train/loss_intent", "train/loss_team", "val/ip_accuracy", "val/ta_accuracy",
                "val/loss", "val/role_perplexity", "time/epoch_s"):
        assert col in rows[0], col
    assert all(0.0 <= r["val/ip_accuracy"] <= 1.0 and 0.0 <= r["val/ta_accuracy"] <= 1.0 for r in rows)
    assert 1.0 <= rows[-1]["val/role_perplexity"] <= SMALL.num_prototypes + 1e-6
    # best.pt is the epoch with the highest val/ip_accuracy (first one on ties)
    best = max(range(3), key=lambda i: (rows[i]["val/ip_accuracy"], -i))
    assert result.best_epoch == best + 1 == load_checkpoint(paths.best).epoch
    assert load_checkpoint(paths.last).epoch == 3
    log = paths.log.read_text().splitlines()
    assert log[0].startswith("train mr-tgn on ") and "3 train / 1 val scenarios, 4 steps per epoch" in log[0]
    # the graph folder is stored relative to the run folder (no machine's disk in the run's files);
    # an older run's absolute path resolves as it is
    info = read_run_json(paths)
    assert not info["graph_dir"].startswith("/") and recorded_graph_dir(paths, info) == graphs
    assert log[0].startswith(f"train mr-tgn on {info['graph_dir']}: ")
    assert recorded_graph_dir(paths, {**info, "graph_dir": str(graphs)}) == graphs
    assert [line.split()[:2] for line in log[1:4]] == [["epoch", "1"], ["epoch", "2"], ["epoch", "3"]]
    assert log[4].startswith("team decoder calibrated on val") and len(log) == 5
    assert paths.calibration.is_file()
    # config.toml is the resolved config and parses back to the same dataclasses
    cfg = load_run_config(paths.config)
    assert cfg.model == SMALL and cfg.train == FAST


def test_resume_after_kill_equals_uninterrupted(graphs, three_epochs, tmp_path):
    out_a, result_a = three_epochs
    out_b = tmp_path / "b"
    steps_per_epoch = 2 * 2  # 3 training scenarios in 2 groups x ceil(20 / 10) windows
    with pytest.raises(KeyboardInterrupt):
        train(graphs, out_b, model_name="mr-tgn", model_config=SMALL, train_config=FAST,
              progress=_KillAt(2 * steps_per_epoch + 2))  # killed inside epoch 3
    assert load_checkpoint(RunPaths(out_b).last).epoch == 2
    assert len(read_metrics_csv(RunPaths(out_b).metrics)) == 2
    # mess with every RNG: resume must restore them from the checkpoint
    random.random(), np.random.rand(), torch.rand(3)
    result_b = train(graphs, out_b, model_name="mr-tgn", model_config=SMALL, train_config=FAST, resume=True)
    assert result_b.epochs_run == 1
    assert _same_weights(_weights(RunPaths(out_a).last), _weights(RunPaths(out_b).last))
    assert _same_weights(_weights(RunPaths(out_a).best), _weights(RunPaths(out_b).best))
    assert _without_time(read_metrics_csv(RunPaths(out_b).metrics)) == _without_time(read_metrics_csv(RunPaths(out_a).metrics))
    assert "resume after epoch 2" in RunPaths(out_b).log.read_text()


def test_resume_of_a_run_killed_in_its_first_epoch_starts_over(graphs, three_epochs, tmp_path):
    out_a, _ = three_epochs
    with pytest.raises(KeyboardInterrupt):
        train(graphs, tmp_path / "k", model_name="mr-tgn", model_config=SMALL, train_config=FAST, progress=_KillAt(1))
    assert (tmp_path / "k" / "run.json").is_file() and not RunPaths(tmp_path / "k").last.exists()
    train(graphs, tmp_path / "k", model_name="mr-tgn", model_config=SMALL, train_config=FAST, resume=True)
    assert _same_weights(_weights(RunPaths(tmp_path / "k").last), _weights(RunPaths(out_a).last))


def test_fixed_seed_is_deterministic_and_seed_matters(graphs, three_epochs, tmp_path):
    """Same seed, separate run: identical weights and metrics; another seed: different.
    (Constant rate: a cosine schedule depends on the epochs asked for, so a 2-epoch run is not
    the first two epochs of a 3-epoch one.)"""
    out_a = tmp_path / "a"
    const = FAST.replace(lr_schedule="constant")
    train(graphs, out_a, model_name="mr-tgn", model_config=SMALL, train_config=const)
    two = const.replace(epochs=2)
    train(graphs, tmp_path / "c", model_name="mr-tgn", model_config=SMALL, train_config=two)
    train(graphs, tmp_path / "e", model_name="mr-tgn", model_config=SMALL, train_config=two.replace(seed=1))
    rows_a = _without_time(read_metrics_csv(RunPaths(out_a).metrics))
    rows_c = _without_time(read_metrics_csv(RunPaths(tmp_path / "c").metrics))
    rows_e = _without_time(read_metrics_csv(RunPaths(tmp_path / "e").metrics))
    assert rows_c == rows_a[:2]
    assert rows_e[0]["train/loss"] != rows_c[0]["train/loss"]
    c, e = (_weights(RunPaths(tmp_path / x).last) for x in "ce")
    assert not _same_weights(c, e)
    # the 2-epoch run is the 3-epoch run's state after epoch 2: resume it to 3 -> run a's weights
    train(graphs, tmp_path / "c", model_name="mr-tgn", model_config=SMALL, train_config=const, resume=True)
    assert _same_weights(_weights(RunPaths(tmp_path / "c").last), _weights(RunPaths(out_a).last))


def test_resume_extends_a_finished_run_and_refuses_other_settings(graphs, tmp_path):
    out = tmp_path / "r"
    one = FAST.replace(epochs=1)
    train(graphs, out, model_name="tgn", model_config=SMALL, train_config=one)
    with pytest.raises(MrtgnError, match="not empty"):
        train(graphs, out, model_name="tgn", model_config=SMALL, train_config=one)
    with pytest.raises(MrtgnError, match="holds model 'tgn', not 'gat'"):
        train(graphs, out, model_name="gat", model_config=SMALL, train_config=one, resume=True)
    with pytest.raises(MrtgnError, match="lr"):
        train(graphs, out, model_name="tgn", model_config=SMALL, train_config=one.replace(lr=0.01), resume=True)
    with pytest.raises(MrtgnError, match="num_prototypes"):
        train(graphs, out, model_name="tgn", model_config=SMALL.replace(num_prototypes=5), train_config=one, resume=True)
    result = train(graphs, out, model_name="tgn", model_config=SMALL, train_config=one.replace(epochs=2), resume=True)
    assert result.epochs_run == 1 and len(result.metrics) == 2
    assert load_run_config(RunPaths(out).config).train.epochs == 2
    done = train(graphs, out, model_name="tgn", model_config=SMALL, train_config=one.replace(epochs=2), resume=True)
    assert done.epochs_run == 0 and len(done.metrics) == 2
    with pytest.raises(MrtgnError, match="last.pt: epoch: run already trained 2 epochs, more than the 1"):
        train(graphs, out, model_name="tgn", model_config=SMALL, train_config=one, resume=True)
    assert load_run_config(RunPaths(out).config).train.epochs == 2  # nothing rewritten


def test_checkpoint_round_trip(tmp_path):
    seed_everything(3)
    model = torch.nn.Linear(3, 2)
    opt = torch.optim.Adam(model.parameters())
    model(torch.randn(4, 3)).sum().backward()
    opt.step()
    state = rng_state()
    draws = (random.random(), float(np.random.rand()), float(torch.rand(())))
    ckpt = Checkpoint(model_name="m", model_config={"a": 1}, train_config={"lr": 0.1}, fingerprint={"x": [1, 2]},
                      epoch=4, model_state=model.state_dict(), optimizer_state=opt.state_dict(), rng_state=state,
                      best_value=0.5, best_epoch=2, metrics=[{"epoch": 1.0, "val/ip_accuracy": math.nan}])
    save_checkpoint(tmp_path / "c.pt", ckpt)
    back = load_checkpoint(tmp_path / "c.pt", model_name="m")
    assert back.epoch == 4 and back.best_value == 0.5 and back.best_epoch == 2 and back.fingerprint == {"x": [1, 2]}
    assert _same_weights(back.model_state, ckpt.model_state)
    assert math.isnan(back.metrics[0]["val/ip_accuracy"])
    opt2 = torch.optim.Adam(torch.nn.Linear(3, 2).parameters())
    opt2.load_state_dict(back.optimizer_state)
    assert torch.equal(opt2.state_dict()["state"][0]["exp_avg"], opt.state_dict()["state"][0]["exp_avg"])
    # restoring the RNG state replays the same draws from all three generators
    restore_rng_state(back.rng_state)
    assert (random.random(), float(np.random.rand()), float(torch.rand(()))) == draws
    with pytest.raises(MrtgnError, match="from model 'm', not 'other'"):
        load_checkpoint(tmp_path / "c.pt", model_name="other")
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(MrtgnError, match="junk.pt"):
        load_checkpoint(tmp_path / "junk.pt")
    torch.save({"format": "something-else"}, tmp_path / "foreign.pt")
    with pytest.raises(MrtgnError, match="foreign.pt: format"):
        load_checkpoint(tmp_path / "foreign.pt")


def test_load_run_refuses_a_checkpoint_of_another_model(graphs, tmp_path):
    one = FAST.replace(epochs=1)
    train(graphs, tmp_path / "m", model_name="mr-tgn", model_config=SMALL, train_config=one)
    train(graphs, tmp_path / "g", model_name="gat", model_config=SMALL, train_config=one)
    run = load_run(tmp_path / "m")
    assert run.model_name == "mr-tgn" and run.epoch == 1 and run.config.model == SMALL
    (tmp_path / "m" / "checkpoints" / "best.pt").write_bytes((tmp_path / "g" / "checkpoints" / "best.pt").read_bytes())
    with pytest.raises(MrtgnError, match="from model 'gat', not 'mr-tgn'"):
        load_run(tmp_path / "m")


def test_state_resets_between_groups_and_carries_within(graphs):
    """carried_windows: scenario A then B (two groups) gives B's outputs exactly as B alone;
    within a group the state is carried (B in one long window == B in short windows)."""
    from mrtgn.dataset.folder import load_graphs
    from mrtgn.dataset.loader import WindowLoader
    from mrtgn.model.registry import build_model
    from mrtgn.model.windows import carried_windows

    dataset = load_graphs(graphs)
    norm = fit_pipeline(dataset.split("train"), SMALL.input_features)
    a, b = dataset[0], dataset[1]
    torch.manual_seed(0)
    model = build_model("mr-tgn", SMALL).eval()

    def intent_logits(scenarios, window):
        loader = WindowLoader(scenarios, norm, window=window, batch_size=1, shuffle=False)
        with torch.no_grad():
            return [(batch.scenario_ids[0], out.intent_logits) for batch, out in carried_windows(model, loader)]

    both = intent_logits([a, b], SMALL.window)
    alone = [x for _, x in intent_logits([b], SMALL.window)]
    b_after_a = [x for sid, x in both if sid == b.scenario_id]
    assert len(b_after_a) == len(alone) == 2 and len(both) == 4
    for x, y in zip(b_after_a, alone):
        assert torch.equal(x, y)
    long_window = intent_logits([b], b.num_samples)[0][1]
    short = torch.cat(alone, dim=1)[:, :b.num_samples]
    torch.testing.assert_close(short, long_window, rtol=0, atol=1e-5)


def test_pairwise_team_accuracy_by_hand():
    pred = torch.tensor([[0, 0, 1, 2]])
    true = torch.tensor([[5, 5, 5, 7]])
    obs = torch.tensor([[True, True, True, False]])
    # pairs among 0,1,2: (0,1) same/same ok, (0,2) diff/same wrong, (1,2) diff/same wrong
    assert pairwise_team_counts(pred, true, obs) == (1, 3)
    obs_all = torch.ones(1, 4, dtype=torch.bool)
    # + (0,3), (1,3), (2,3): all diff/diff -> correct
    assert pairwise_team_counts(pred, true, obs_all) == (4, 6)


def test_toml_config_errors_name_file_and_key(tmp_path):
    path = tmp_path / "cfg.toml"

    def load(text):
        path.write_text(text)
        return load_run_config(path)

    cfg = load("[model]\nembed_dim = 16\nnum_heads = 4\n[train]\nepochs = 2\nlr = 1\n")
    assert cfg.model.embed_dim == 16 and cfg.train.epochs == 2 and cfg.train.lr == 1.0
    assert isinstance(cfg.train.lr, float)
    cases = {
        "[train]\nepoch = 2\n": "cfg.toml: train.epoch: unknown key",
        "[train]\nepochs = \"2\"\n": "cfg.toml: train.epochs: expected int, got str",
        "[train]\nepochs = true\n": "cfg.toml: train.epochs: expected int, got bool",
        "[train]\nepochs = 0\n": "cfg.toml: train.epochs: must be a positive integer",
        "[model]\nfuse = \"max\"\n": "cfg.toml: model.fuse: expected one of",
        "[model]\ndropout = 1.5\n": "cfg.toml: model.dropout: must be in",
        "[optim]\nlr = 1\n": "cfg.toml: optim: unknown key",
        "model = 3\n": "cfg.toml: model: expected a table",
        "[train\n": "cfg.toml: not valid TOML",
    }
    for text, message in cases.items():
        with pytest.raises(MrtgnError) as err:
            load(text)
        assert str(err.value).startswith(message.replace("cfg.toml", str(path))), (text, str(err.value))
        assert "\n" not in str(err.value)
    with pytest.raises(MrtgnError, match="missing.toml: config file not found"):  # noqa: PT012
        load_run_config(tmp_path / "missing.toml")


def test_dump_toml_round_trips_every_config_field(tmp_path):
    model = SMALL.replace(fuse="gate", role_temperature=0.25, use_attention=False)
    train_cfg = FAST.replace(lr=3e-4, observe="from-phase-2", grad_clip_norm=0.0)
    text = dump_toml({"model": model.to_dict(), "train": train_cfg.to_dict()})
    (tmp_path / "c.toml").write_text(text)
    sections = config_sections(read_toml(tmp_path / "c.toml"), tmp_path / "c.toml")
    assert dataclass_from_table(ModelConfig, sections["model"], path=None, section="model") == model
    assert dataclass_from_table(TrainConfig, sections["train"], path=None, section="train") == train_cfg


def test_train_config_validation():
    for bad in ({"epochs": 0}, {"lr": 0.0}, {"batch_size": -1}, {"observe": "half"},
                {"best_metric": "val/loss"}, {"grad_clip_norm": -1.0}, {"device": "gpu0"},
                {"num_threads": -1}, {"ema_decay": 1.0}, {"ema_decay": -0.1}):
        with pytest.raises(MrtgnError) as err:
            TrainConfig(**bad)
        assert err.value.field == next(iter(bad))


def test_weight_average_update_by_hand():
    """ema_decay d: the first update copies theta, then avg <- d avg + (1 - d) theta."""
    from mrtgn.model.train import make_weight_average

    layer = torch.nn.Linear(1, 1, bias=False)
    fresh = Checkpoint(model_name="x", model_config={}, train_config={}, fingerprint={}, epoch=0, model_state={})
    average = make_weight_average(layer, FAST.replace(ema_decay=0.75), fresh)
    with torch.no_grad():
        for value in (4.0, 8.0, 0.0):
            layer.weight.fill_(value)
            average.update_parameters(layer)
    # 4 -> 0.75 * 4 + 0.25 * 8 = 5 -> 0.75 * 5 + 0.25 * 0 = 3.75
    assert average.module.weight.item() == 3.75
    assert make_weight_average(layer, FAST.replace(ema_decay=0.0), fresh) is None


def test_weight_average_is_what_validation_and_checkpoints_see_and_resumes_exactly(graphs, tmp_path):
    from mrtgn.model.trainingdata import load_training_data
    from mrtgn.model.registry import build_model
    from mrtgn.model.validation import validate

    ema = FAST.replace(ema_decay=0.5)
    out_a, out_b = tmp_path / "a", tmp_path / "b"
    train(graphs, out_a, model_name="mr-tgn", model_config=SMALL, train_config=ema)
    last = load_checkpoint(RunPaths(out_a).last)
    assert last.raw_model_state is not None and not _same_weights(last.model_state, last.raw_model_state)
    assert load_checkpoint(RunPaths(out_a).best).raw_model_state is not None
    # the epoch's validation figures are those of the averaged weights
    data = load_training_data(graphs, "full", SMALL.input_features)
    model = build_model("mr-tgn", SMALL)
    model.load_state_dict(last.model_state)
    scores = validate(model, data.val, data.pipeline, model_config=model.config, batch_size=2, observe="full")
    assert scores["val/loss"] == pytest.approx(last.metrics[-1]["val/loss"], rel=1e-6)
    model.load_state_dict(last.raw_model_state)
    raw = validate(model, data.val, data.pipeline, model_config=model.config, batch_size=2, observe="full")
    assert raw["val/loss"] != pytest.approx(last.metrics[-1]["val/loss"], rel=1e-6)
    # killed inside epoch 3, resumed: the same averaged and raw weights as the uninterrupted run
    with pytest.raises(KeyboardInterrupt):
        train(graphs, out_b, model_name="mr-tgn", model_config=SMALL, train_config=ema, progress=_KillAt(2 * 4 + 2))
    train(graphs, out_b, model_name="mr-tgn", model_config=SMALL, train_config=ema, resume=True)
    resumed = load_checkpoint(RunPaths(out_b).last)
    assert _same_weights(resumed.model_state, last.model_state)
    assert _same_weights(resumed.raw_model_state, last.raw_model_state)
    assert load_run(out_b).model.state_dict().keys() == last.model_state.keys()
