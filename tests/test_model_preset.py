"""The paper preset (``scenarios/presets/paper-letter.toml``) reads as a run config, and each
field it sets departs from today's default (a field equal to its default would say nothing)."""

from __future__ import annotations

import tomllib
from pathlib import Path

from mrtgn.model.config import ModelConfig
from mrtgn.model.runfolder import load_run_config
from mrtgn.model.trainconfig import TrainConfig

PRESET = Path(__file__).resolve().parent.parent / "scenarios" / "presets" / "paper-letter.toml"


def test_the_paper_preset_loads_and_every_field_it_sets_differs_from_the_default():
    config = load_run_config(PRESET)
    tables = tomllib.loads(PRESET.read_text(encoding="utf-8"))
    assert set(tables) == {"model", "train"} and tables["model"] and tables["train"]
    for name, value in tables["model"].items():
        assert getattr(config.model, name) == value != getattr(ModelConfig(), name), name
    for name, value in tables["train"].items():
        assert getattr(config.train, name) == value != getattr(TrainConfig(), name), name
    # the paper's hyper-parameter table
    assert (config.train.lr, config.train.lr_schedule, config.train.ema_decay) == (0.001, "constant", 0.0)
    assert (config.model.input_features, config.model.team_head_hidden, config.model.team_edge_hidden,
            config.model.team_grad_scale, config.model.role_loss_weight) == ("paper", 0, 0, 1.0, 0.0)


def test_the_preset_ships_with_the_package():
    pyproject = tomllib.loads((PRESET.parent.parent.parent / "pyproject.toml").read_text(encoding="utf-8"))
    setuptools = pyproject["tool"]["setuptools"]
    assert "mrtgn.scenarios.presets" in setuptools["packages"]
    assert "*.toml" in setuptools["package-data"]["mrtgn.scenarios.presets"]
