"""Fresh observation draws for training (``TrainConfig.observation_redraw``, issue 23): draw 0 is
the folder's graph exactly, other draws differ and repeat, labels stay the truth, every way the
raw folder can go missing or stale fails with one error, and a training run with redraws resumes
to the same weights as an uninterrupted one."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import torch

from mrtgn.dataset.build import BuildConfig, build_graphs
from mrtgn.dataset.folder import MANIFEST, read_manifest
from mrtgn.dataset.graphs import load_scenario
from mrtgn.dataset.observation import NamedObservation, NoiseObservation
from mrtgn.dataset.redraw import ObservationRedraw, draw_seed
from mrtgn.dataset.splits import SplitConfig
from mrtgn.dataset.synthetic import toy_raw_scenario, write_raw_parquet
from mrtgn.errors import MrtgnError
from mrtgn.model.checkpoint import load_checkpoint
from mrtgn.model.config import ModelConfig
from mrtgn.model.runfolder import RunPaths
from mrtgn.model.train import TrainConfig, train
from test_model_train import _KillAt  # a progress sink that kills the run after n steps

NOISY = NamedObservation("noisy", NoiseObservation(position_sigma_h_m=30.0, position_sigma_v_m=30.0,
                                                   update_interval_s=0.5, detection_probability=0.9))
SMALL = ModelConfig(embed_dim=8, memory_dim=8, message_dim=8, num_heads=2, num_prototypes=4, window=10,
                    behaviour_window=5, team_dim=4)


def _raw(root, count=5):
    root.mkdir(parents=True)
    for i in range(count):
        sid = f"toy_{i:03d}"
        df = toy_raw_scenario(sid, 200 + i, teams=("SSS", "ASS", "NM"), samples=20)
        write_raw_parquet(df, root / f"{sid}.parquet", {"generator": "test", "seed": 200 + i})
    return root


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    """(raw, observed graphs, perfect graphs) side by side, as a study lays them out."""
    root = tmp_path_factory.mktemp("redraw")
    raw = _raw(root / "raw")
    build_graphs(raw, root / "obs", BuildConfig(observation=NOISY, splits=SplitConfig(seed=0)))
    build_graphs(raw, root / "clean")
    return raw, root / "obs", root / "clean"


def test_manifest_names_the_raw_folder_relative(folders):
    raw, obs, clean = folders
    assert read_manifest(obs)["raw_dir"] == "../raw"
    assert "raw_dir" not in read_manifest(clean)  # perfect states have nothing to redraw


def test_draw_zero_is_the_folders_graph_and_other_draws_differ_and_repeat(folders):
    _, obs, clean = folders
    redraw = ObservationRedraw.from_folder(obs)
    stored = load_scenario(obs / "toy_001.npz")
    zero = redraw.scenario("toy_001", 0)
    for name in ("node_features", "edge_features", "active", "team", "intent", "phase", "role", "time"):
        np.testing.assert_array_equal(getattr(zero, name), getattr(stored, name), err_msg=name)
    one, again = redraw.scenario("toy_001", 1), redraw.scenario("toy_001", 1)
    np.testing.assert_array_equal(one.node_features, again.node_features)
    both = one.active & stored.active
    assert both.sum() > 20 and not np.allclose(one.node_features[both], stored.node_features[both])
    assert one.node_features.shape == stored.node_features.shape
    truth = load_scenario(clean / "toy_001.npz")  # labels stay the truth wherever the track is up
    for name in ("team", "intent", "phase", "role"):
        np.testing.assert_array_equal(getattr(one, name)[one.active], getattr(truth, name)[one.active])
    assert draw_seed(7, 0) == 7 and draw_seed(7, 1) != draw_seed(7, 2)


def _edit_manifest(folder, change):
    manifest = json.loads((folder / MANIFEST).read_text())
    change(manifest)
    (folder / MANIFEST).write_text(json.dumps(manifest))


def test_every_stale_or_missing_source_fails_with_one_error(folders, tmp_path):
    raw, obs, clean = folders
    with pytest.raises(MrtgnError, match="perfect states") as err:
        ObservationRedraw.from_folder(clean)
    assert err.value.field == "observation"
    moved = tmp_path / "elsewhere" / "obs"
    shutil.copytree(obs, moved)  # the graphs without their raw folder beside them
    with pytest.raises(MrtgnError, match="raw folder .* not found") as err:
        ObservationRedraw.from_folder(moved)
    assert err.value.field == "raw_dir" and err.value.path == str(moved / MANIFEST)
    shutil.copytree(raw, tmp_path / "elsewhere" / "raw")
    assert len(ObservationRedraw.from_folder(moved).sources) == 5  # moved together: fine
    df = toy_raw_scenario("toy_002", 999, teams=("SSS", "ASS", "NM"), samples=20)
    write_raw_parquet(df, tmp_path / "elsewhere" / "raw" / "toy_002.parquet", {"generator": "test", "seed": 999})
    with pytest.raises(MrtgnError, match="toy_002.parquet changed") as err:
        ObservationRedraw.from_folder(moved)
    assert err.value.field == "source_hash"
    (tmp_path / "elsewhere" / "raw" / "toy_002.parquet").unlink()
    with pytest.raises(MrtgnError, match="raw file of toy_002 not found"):
        ObservationRedraw.from_folder(moved)
    _edit_manifest(moved, lambda m: m.pop("raw_dir"))
    with pytest.raises(MrtgnError, match="names no raw folder") as err:
        ObservationRedraw.from_folder(moved)
    assert err.value.field == "raw_dir"
    _edit_manifest(moved, lambda m: m["observation"]["spec"].update(level="radar"))
    with pytest.raises(MrtgnError, match="'radar' level is drawn once per dataset") as err:
        ObservationRedraw.from_folder(moved)
    assert err.value.field == "observation.level"


def _last_weights(out):
    return load_checkpoint(RunPaths(out).last).model_state


def test_training_with_redraws_differs_and_resumes_to_the_same_weights(folders, tmp_path):
    _, obs, clean = folders
    fixed = TrainConfig(epochs=3, batch_size=2, seed=0, num_threads=1)
    redrawn = fixed.replace(observation_redraw=True)
    train(obs, tmp_path / "fixed", model_name="mr-tgn", model_config=SMALL, train_config=fixed)
    train(obs, tmp_path / "a", model_name="mr-tgn", model_config=SMALL, train_config=redrawn)
    a, f = _last_weights(tmp_path / "a"), _last_weights(tmp_path / "fixed")
    assert any(not torch.equal(a[k], f[k]) for k in a)  # epochs 2 and 3 saw other draws
    with pytest.raises(KeyboardInterrupt):
        train(obs, tmp_path / "b", model_name="mr-tgn", model_config=SMALL, train_config=redrawn,
              progress=_KillAt(2 * 4 + 1))  # inside epoch 3 (3 training scenarios: 4 steps per epoch)
    train(obs, tmp_path / "b", model_name="mr-tgn", model_config=SMALL, train_config=redrawn, resume=True)
    b = _last_weights(tmp_path / "b")
    assert all(torch.equal(a[k], b[k]) for k in a)
    with pytest.raises(MrtgnError, match="train.observation_redraw: built from perfect states"):
        train(clean, tmp_path / "c", model_name="mr-tgn", model_config=SMALL, train_config=redrawn)
    assert not (tmp_path / "c").exists()  # refused before the run folder is made
