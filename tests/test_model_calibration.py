"""Team-decoder calibration on validation, the learning-rate schedule, and run folders written
before the new config fields (they load with the values that reproduce them)."""

from __future__ import annotations

import json
import math

import pytest
import torch

from mrtgn.dataset.synthetic import write_toy_dataset
from mrtgn.errors import MrtgnError
from mrtgn.model.calibration import DISTANCE_CUTS, THRESHOLDS, _Counts, _key, candidate_thresholds
from mrtgn.model.checkpoint import load_checkpoint, save_checkpoint
from mrtgn.model.config import ModelConfig
from mrtgn.model.decode import PARTITIONERS
from mrtgn.model.registry import build_model
from mrtgn.model.run import load_run
from mrtgn.model.runfolder import RunPaths, load_run_config
from mrtgn.model.train import TrainConfig, learning_rate, train

SMALL = ModelConfig(embed_dim=8, memory_dim=8, message_dim=8, num_heads=2,
                    num_prototypes=4, window=10, behaviour_window=5, team_dim=4)
FAST = TrainConfig(epochs=2, batch_size=2, seed=0, num_threads=1)


def _two_cliques(bridge: float) -> torch.Tensor:
    """Agents {0, 1, 2} and {3, 4, 5}: 0.95 inside each, 0.05 across, one bridge pair 2-3."""
    p = torch.full((6, 6), 0.05)
    p[:3, :3] = 0.95
    p[3:, 3:] = 0.95
    p[2, 3] = p[3, 2] = bridge
    return p[None]


@pytest.mark.parametrize("decoder", list(PARTITIONERS))
def test_decoders_keep_well_separated_cliques_apart(decoder):
    observed = torch.ones(1, 6, dtype=torch.bool)
    teams = PARTITIONERS[decoder](_two_cliques(0.05), observed, 0.5)[0].tolist()
    assert teams == [0, 0, 0, 1, 1, 1]


def test_a_bridge_chains_components_at_05_but_not_at_a_higher_threshold_or_average_linkage():
    observed = torch.ones(1, 6, dtype=torch.bool)
    p = _two_cliques(0.6)
    assert PARTITIONERS["components"](p, observed, 0.5)[0].tolist() == [0] * 6  # chained
    assert PARTITIONERS["components"](p, observed, 0.7)[0].tolist() == [0, 0, 0, 1, 1, 1]
    # average linkage: the two cliques' mean similarity is (0.6 + 8 * 0.05) / 9 < 0.5
    assert PARTITIONERS["average-linkage"](p, observed, 0.5)[0].tolist() == [0, 0, 0, 1, 1, 1]


def test_candidate_thresholds_add_cuts_under_the_distance_scores_ceiling():
    model = build_model("mr-tgn", SMALL)  # distance team score
    with torch.no_grad():
        model.team_head.beta.fill_(2.0)
    cands = candidate_thresholds(model)
    ceiling = 1.0 / (1.0 + math.exp(-2.0))  # 0.8808: no pair can score above it
    # c = 0.01 -> sigmoid(1.99) = 0.8797; c = 1.0 -> sigmoid(1.0) = 0.7311
    assert 0.8797 in cands and 0.7311 in cands
    assert set(THRESHOLDS) <= set(cands) and list(cands) == sorted(set(cands))
    extra = sorted(set(cands) - set(THRESHOLDS))
    assert len(extra) == len(DISTANCE_CUTS) and all(t < ceiling for t in extra)
    assert candidate_thresholds(build_model("mr-tgn", SMALL.replace(team_score="bilinear"))) == THRESHOLDS
    assert candidate_thresholds(build_model("mr-tgn", SMALL.replace(use_team_head=False))) == THRESHOLDS


def test_counts_by_hand():
    # truth {0, 1} {2}; prediction all together: pairs (0,1) TP, (0,2) FP, (1,2) FP
    c = _Counts()
    team = torch.tensor([[0, 0, 1]])
    c.add(torch.tensor([[0, 0, 0]]), team, torch.tensor([[1, 1, 2]]), torch.tensor([[1, 1, 1]]),
          torch.ones(1, 3, dtype=torch.bool))
    row = c.row(0.5)
    assert row["ta_accuracy"] == pytest.approx(1 / 3)
    assert row["pair_precision"] == pytest.approx(1 / 3) and row["pair_recall"] == 1.0
    assert row["pair_f1"] == pytest.approx(2 * 1 / (3 + 1))
    assert row["ip_accuracy"] == pytest.approx(2 / 3)
    # the selection key: F1 first, then TA, then the lower threshold
    rows = [{"threshold": 0.5, "pair_f1": 0.8, "ta_accuracy": 0.9}, {"threshold": 0.7, "pair_f1": 0.8, "ta_accuracy": 0.95},
            {"threshold": 0.9, "pair_f1": 0.8, "ta_accuracy": 0.95}, {"threshold": 0.3, "pair_f1": 0.7, "ta_accuracy": 0.99}]
    assert max(rows, key=_key)["threshold"] == 0.7


def test_cosine_schedule_by_hand():
    cfg = TrainConfig(epochs=4, lr=0.002, lr_schedule="cosine")
    assert [learning_rate(cfg, e) for e in range(4)] == pytest.approx(
        [0.002, 0.001 * (1 + math.cos(math.pi / 4)), 0.001, 0.001 * (1 + math.cos(3 * math.pi / 4))])
    assert learning_rate(TrainConfig(epochs=4, lr=0.002, lr_schedule="constant"), 3) == 0.002
    with pytest.raises(MrtgnError, match="lr_schedule"):
        TrainConfig(lr_schedule="step")


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    root = tmp_path_factory.mktemp("calib")
    write_toy_dataset(root / "raw", root / "graphs", scenarios=5, seed=0, samples=20)
    out = root / "run"
    train(root / "graphs", out, model_name="mr-tgn", model_config=SMALL, train_config=FAST)
    return root, out


def test_training_writes_a_calibration_that_load_run_applies(run_dir):
    root, out = run_dir
    paths = RunPaths(out)
    cal = json.loads(paths.calibration.read_text())
    assert set(cal["thresholds"]) == set(PARTITIONERS) and cal["split"] == "val"
    run = load_run(out)
    for decoder, rows in cal["sweep"].items():
        assert [r["threshold"] for r in rows] == list(candidate_thresholds(run.model))
        best = max(rows, key=_key)
        assert cal["thresholds"][decoder] == best["threshold"]
    assert run.model.config.team_threshold == cal["thresholds"][run.model.config.team_decoder]
    run.use_team_decoder("average-linkage")
    assert run.model.config.team_threshold == cal["thresholds"]["average-linkage"]
    # the last checkpoint was not calibrated: it decodes at the configured threshold
    assert load_run(out, checkpoint="last").model.config.team_threshold == SMALL.team_threshold


def test_a_stale_calibration_is_refused(run_dir, tmp_path):
    _, out = run_dir
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    ckpt = load_checkpoint(copy / "checkpoints" / "best.pt")
    ckpt.epoch += 100
    save_checkpoint(copy / "checkpoints" / "best.pt", ckpt)
    with pytest.raises(MrtgnError, match="calibration.json"):
        load_run(copy)


def test_runs_written_before_the_new_fields_load_as_they_were(run_dir, tmp_path):
    root, _ = run_dir
    old = tmp_path / "old"
    # what every run was before these fields: the paper's features, constant rate, no calibration
    train(root / "graphs", old, model_name="mr-tgn", model_config=SMALL.replace(input_features="paper"),
          train_config=FAST.replace(lr_schedule="constant", calibrate_team_decoder=False))
    assert not (old / "calibration.json").exists()
    # strip the fields that did not exist yet from config.toml and both checkpoints
    new_model = {"input_features"}
    new_train = {"lr_schedule", "weight_decay", "tbptt_window", "augment_rotate", "augment_translate_m", "input_noise",
                 "calibrate_team_decoder"}
    text = "\n".join(line for line in (old / "config.toml").read_text().splitlines()
                     if line.split("=")[0].strip() not in new_model | new_train)
    (old / "config.toml").write_text(text + "\n")
    for name in ("best.pt", "last.pt"):
        path = old / "checkpoints" / name
        payload = torch.load(path, weights_only=True)
        payload["model_config"] = {k: v for k, v in payload["model_config"].items() if k not in new_model}
        payload["train_config"] = {k: v for k, v in payload["train_config"].items() if k not in new_train}
        torch.save(payload, path)
    cfg = load_run_config(old / "config.toml", stored=True)
    assert cfg.model.input_features == "paper" and cfg.train.calibrate_team_decoder is False
    assert cfg.train.lr_schedule == "constant"
    run = load_run(old)
    assert run.model.config.team_threshold == SMALL.team_threshold and run.team_thresholds == {}
    # and it resumes: the stored config, read with the old values, equals what it was trained with
    train(root / "graphs", old, model_name="mr-tgn", model_config=SMALL.replace(input_features="paper"),
          train_config=FAST.replace(lr_schedule="constant", calibrate_team_decoder=False, epochs=3), resume=True)
    assert load_checkpoint(old / "checkpoints" / "last.pt").epoch == 3


def test_average_linkage_cuts_equal_one_partition_per_threshold():
    from mrtgn.model.decode import average_linkage_cuts, partition_average_linkage

    gen = torch.Generator().manual_seed(3)
    prob = torch.rand(2, 5, 7, 7, generator=gen)
    observed = torch.rand(2, 5, 7, generator=gen) > 0.3
    cuts = average_linkage_cuts(prob, observed, THRESHOLDS)
    for t, cut in zip(THRESHOLDS, cuts):
        assert torch.equal(cut, partition_average_linkage(prob, observed, t))
    assert len({tuple(c.flatten().tolist()) for c in cuts}) > 1  # the thresholds do cut differently
