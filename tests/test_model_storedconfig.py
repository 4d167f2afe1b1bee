"""Stored configs (run folders, checkpoints) read through ``model.storedconfig``: fields added
since checkpoint format 1 take their legacy values, retired fields are accepted only at the
value now built in, anything else is a one-line error naming the field."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from mrtgn.errors import MrtgnError
from mrtgn.model.checkpoint import Checkpoint, load_checkpoint, save_checkpoint
from mrtgn.model.config import ModelConfig
from mrtgn.model.runfolder import config_toml, load_run_config
from mrtgn.model.storedconfig import (
    LEGACY_MODEL_FIELDS,
    LEGACY_TRAIN_FIELDS,
    RETIRED_MODEL_FIELDS,
    RETIRED_TRAIN_FIELDS,
    stored_model_table,
    stored_train_table,
)
from mrtgn.model.trainconfig import TrainConfig

# ModelConfig's fields when the checkpoint format was introduced (commit 8305380)
FORMAT1_MODEL_FIELDS = {
    "embed_dim", "memory_dim", "message_dim", "edge_embed_dim", "num_heads", "dropout", "num_prototypes", "window",
    "use_role_memory", "use_node_memory", "use_attention", "use_team_head", "edge_encoder", "behaviour_window",
    "behaviour_descriptor", "role_similarity", "role_temperature", "fuse", "team_score", "team_dim", "team_decoder",
    "team_threshold", "intent_pooling", "pool_grad_to_team", "temporal_kernel", "gat_layers", "intent_loss_weight",
    "team_loss_weight", "role_balance_weight",
}

# a stored value of each retired field that today's code cannot rebuild
NOT_BUILT_IN = {
    "model": {"activity_window": 5, "behaviour_descriptor": "both", "team_pool_stats": "mean-std",
              "intent_input": "agent", "intent_pooling": "teacher", "ambiguous_phase1_intents": ["SSS", "EPS"],
              "role_head": "mlp", "edge_encoder": "mlp", "edge_embed_dim": 16, "pool_grad_to_team": True},
    "train": {"augment_rotate": True, "augment_translate_m": 20000.0, "augment_mirror": True, "input_noise": 0.1},
}


def _stored_toml(tmp_path, model_lines=(), train_lines=(), drop=()):
    """Today's resolved config.toml with extra lines in each table and some keys left out."""
    text = config_toml(ModelConfig(), TrainConfig())
    lines = [ln for ln in text.splitlines() if ln.split(" = ")[0].strip() not in drop]
    at = lines.index("[model]") + 1
    lines = lines[:at] + list(model_lines) + lines[at:]
    at = lines.index("[train]") + 1
    lines = lines[:at] + list(train_lines) + lines[at:]
    path = tmp_path / "config.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def test_every_model_field_added_since_format_1_has_the_value_older_runs_had():
    """A run folder or checkpoint written before a field existed must still load: the field then
    takes its legacy value (the one that builds the same model), not today's default."""
    fields = {f.name for f in dataclasses.fields(ModelConfig)}
    assert fields - FORMAT1_MODEL_FIELDS == set(LEGACY_MODEL_FIELDS)
    assert FORMAT1_MODEL_FIELDS - fields == set(RETIRED_MODEL_FIELDS) & FORMAT1_MODEL_FIELDS
    assert LEGACY_MODEL_FIELDS["role_loss_weight"] == 0.0 and LEGACY_MODEL_FIELDS["input_features"] == "paper"
    # a run from before the hidden-layer default rebuilds the linear team head its weights fit
    assert LEGACY_MODEL_FIELDS["team_head_hidden"] == 0 and ModelConfig().team_head_hidden == 32
    assert not set(RETIRED_MODEL_FIELDS) & fields


def test_a_stored_config_without_the_added_fields_loads_with_their_legacy_values(tmp_path):
    path = _stored_toml(tmp_path, drop=set(LEGACY_MODEL_FIELDS) | set(LEGACY_TRAIN_FIELDS))
    loaded = load_run_config(path, stored=True)
    assert loaded.model == ModelConfig().replace(**LEGACY_MODEL_FIELDS)
    train_fields = {f.name for f in dataclasses.fields(TrainConfig)}
    assert loaded.train == TrainConfig().replace(**{k: v for k, v in LEGACY_TRAIN_FIELDS.items() if k in train_fields})


def test_retired_fields_at_their_built_in_value_are_accepted_and_dropped(tmp_path):
    model_lines = ['activity_window = 0', 'behaviour_descriptor = "mean-diff"', 'team_pool_stats = "mean"',
                   'intent_input = "team"', 'intent_pooling = "soft"', 'ambiguous_phase1_intents = []',
                   'role_head = "linear"', 'edge_encoder = "linear"', 'edge_embed_dim = 32', 'pool_grad_to_team = false']
    train_fields = {f.name for f in dataclasses.fields(TrainConfig)}
    train_lines = [ln for ln in ('augment_rotate = false', 'augment_translate_m = 0.0', 'augment_mirror = false',
                                 'input_noise = 0.0') if ln.split(" = ")[0] not in train_fields]
    path = _stored_toml(tmp_path, model_lines, train_lines)
    loaded = load_run_config(path, stored=True)
    assert loaded.model == ModelConfig() and loaded.train == TrainConfig()
    # the linear edge encoder is as wide as the embedding: edge_embed_dim follows embed_dim
    assert stored_model_table({"embed_dim": 8, "edge_embed_dim": 8}) == {"embed_dim": 8, **LEGACY_MODEL_FIELDS}
    with pytest.raises(MrtgnError, match="model.edge_embed_dim"):
        stored_model_table({"embed_dim": 8, "edge_embed_dim": 32})
    with pytest.raises(MrtgnError, match="activity_window"):              # a new config may not use them
        load_run_config(path)


@pytest.mark.parametrize("section,name", [(s, n) for s in NOT_BUILT_IN for n in NOT_BUILT_IN[s]])
def test_a_retired_field_at_another_value_is_a_one_line_error_naming_it(section, name):
    read = stored_model_table if section == "model" else stored_train_table
    if section == "train" and name in {f.name for f in dataclasses.fields(TrainConfig)}:
        # not retired from TrainConfig in this code yet: passed through, TrainConfig reads it
        assert read({name: NOT_BUILT_IN[section][name]})[name] == NOT_BUILT_IN[section][name]
        return
    with pytest.raises(MrtgnError) as err:
        read({name: NOT_BUILT_IN[section][name]}, "run/config.toml")
    line = err.value.format()
    assert f"run/config.toml: {section}.{name}" in line and "built in" in line and "\n" not in line


def test_retired_bools_are_not_confused_with_numbers():
    with pytest.raises(MrtgnError, match="pool_grad_to_team"):
        stored_model_table({"pool_grad_to_team": 0})
    with pytest.raises(MrtgnError, match="activity_window"):
        stored_model_table({"activity_window": False})


def test_a_run_folder_with_a_retired_value_exits_2_naming_the_field(tmp_path):
    from typer.testing import CliRunner

    from mrtgn.cli import app

    path = _stored_toml(tmp_path, ['edge_encoder = "mlp"'])
    (tmp_path / "checkpoints").mkdir()
    (tmp_path / "checkpoints" / "best.pt").write_bytes(b"")
    (tmp_path / "run.json").write_text('{"format": "mrtgn-run/1", "model": "mr-tgn", "seed": 0, "dataset": {}}')
    res = CliRunner().invoke(app, ["evaluate", str(tmp_path), "--data", str(tmp_path), "--out", str(tmp_path / "e")])
    assert res.exit_code == 2, res.output
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and f"{path}: model.edge_encoder" in lines[0], res.stderr


def test_a_checkpoint_goes_through_the_same_mapping(tmp_path):
    """An old checkpoint's config dicts: the retired fields at their built-in values are dropped,
    the added ones filled, so it compares equal to the model built from config.toml."""
    old_model = {k: v for k, v in ModelConfig().to_dict().items() if k not in LEGACY_MODEL_FIELDS}
    old_model.update(edge_encoder="linear", edge_embed_dim=32, team_pool_stats="mean", pool_grad_to_team=False)
    old_train = {**TrainConfig().to_dict(), "augment_rotate": False, "input_noise": 0.0}
    ckpt = Checkpoint("mr-tgn", old_model, old_train, {}, 1, {"w": torch.zeros(1)})
    save_checkpoint(tmp_path / "c.pt", ckpt)
    back = load_checkpoint(tmp_path / "c.pt")
    assert back.model_config == ModelConfig().replace(**LEGACY_MODEL_FIELDS).to_dict()
    assert back.train_config == TrainConfig().to_dict()
    save_checkpoint(tmp_path / "d.pt", dataclasses.replace(ckpt, model_config={**old_model, "edge_encoder": "mlp"}))
    with pytest.raises(MrtgnError, match="model.edge_encoder"):
        load_checkpoint(tmp_path / "d.pt")
