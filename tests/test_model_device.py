"""Devices, testable without a GPU: a checkpoint written on a GPU loads and predicts on a
CPU-only machine; asking for ``cuda`` where there is none is one line and exit 2, nothing
written; a study's training on ``cuda`` asks its executor for a GPU. (The GPU itself is measured
by ``bench/gpu_check.py`` on a machine that has one.)"""

from __future__ import annotations

import io
import json
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from mrtgn.cli import app
from mrtgn.dataset import load_graphs
from mrtgn.dataset.synthetic import write_toy_dataset
from mrtgn.errors import MrtgnError
from mrtgn import study as ex
from mrtgn.model.config import ModelConfig
from mrtgn.model.device import resolve_device
from mrtgn.model.run import load_run
from mrtgn.model.train import TrainConfig, train

SMALL = ModelConfig(embed_dim=8, memory_dim=8, message_dim=8, num_heads=2,
                    num_prototypes=4, window=10, behaviour_window=5, team_dim=4)
NO_GPU = not torch.cuda.is_available()


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    root = tmp_path_factory.mktemp("dev")
    write_toy_dataset(root / "raw", root / "graphs", scenarios=5, seed=0, samples=20)
    train(root / "graphs", root / "run", model_name="mr-tgn", model_config=SMALL,
          train_config=TrainConfig(epochs=1, batch_size=2, num_threads=1))
    return root / "run", root / "graphs"


def as_if_saved_on_gpu(path: Path) -> None:
    """Rewrite a torch checkpoint so that every tensor says it was stored from ``cuda:0``
    (what ``torch.save`` of a model on a GPU writes): the storage location in its pickle."""
    src = zipfile.ZipFile(io.BytesIO(path.read_bytes()))
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", zipfile.ZIP_STORED) as dst:
        for info in src.infolist():
            data = src.read(info.filename)
            if info.filename.endswith("/data.pkl"):
                assert data.count(b"X\x03\x00\x00\x00cpu") == 1  # protocol-2 string, memoised after
                data = data.replace(b"X\x03\x00\x00\x00cpu", b"X\x06\x00\x00\x00cuda:0")
            dst.writestr(info.filename, data)
    path.write_bytes(out.getvalue())


@pytest.mark.skipif(not NO_GPU, reason="checks the CPU-only machine's side")
def test_a_checkpoint_saved_on_a_gpu_loads_and_predicts_on_cpu(run, tmp_path):
    run_dir, graphs = run
    gpu_run = tmp_path / "gpu-run"
    shutil.copytree(run_dir, gpu_run)
    for name in ("best.pt", "last.pt"):
        as_if_saved_on_gpu(gpu_run / "checkpoints" / name)
    # a run trained on a GPU calibrates its team decoder against the file saved there
    cal_path = gpu_run / "calibration.json"
    if cal_path.is_file():
        from mrtgn.io import file_hash

        cal = json.loads(cal_path.read_text())
        cal["checkpoint_hash"] = file_hash(gpu_run / "checkpoints" / "best.pt")
        cal_path.write_text(json.dumps(cal))
    with pytest.raises(RuntimeError, match="CUDA"):  # the file really claims a GPU
        torch.load(gpu_run / "checkpoints" / "best.pt", weights_only=True)

    scenario = load_graphs(graphs)[0]
    reference = load_run(run_dir).predict_scenario(scenario)
    loaded = load_run(gpu_run)
    assert loaded.device == torch.device("cpu")
    assert all(p.device.type == "cpu" for p in loaded.model.parameters())
    pred = loaded.predict_scenario(scenario)
    for name in ("team_pred", "intent_pred", "intent_prob", "observed"):
        np.testing.assert_array_equal(getattr(pred, name), getattr(reference, name))
    out = loaded.predictor().step(0.0, [1, 2], np.zeros((2, 6)) + [[0, 0, 3000, 200, 0, 0], [500, 0, 3000, 200, 0, 0]])
    assert out.intent_prob.shape == (2, 5)


@pytest.mark.skipif(not NO_GPU, reason="needs a machine without a GPU")
def test_cuda_without_a_gpu_is_one_line_and_writes_nothing(run, tmp_path):
    run_dir, graphs = run
    with pytest.raises(MrtgnError, match="sees no CUDA GPU"):
        resolve_device("cuda")
    with pytest.raises(MrtgnError, match="not a torch device"):
        resolve_device("gpu")
    assert resolve_device("cpu") == torch.device("cpu")
    runner = CliRunner()
    res = runner.invoke(app, ["train", str(graphs), "--model", "tgn", "--out", str(tmp_path / "r"), "--device", "cuda"])
    assert res.exit_code == 2 and "train.device" in res.output and "cuda" in res.output
    assert len(res.output.strip().splitlines()) == 1 and not (tmp_path / "r").exists()
    res = runner.invoke(app, ["evaluate", str(run_dir), "--data", str(graphs), "--out", str(tmp_path / "e"),
                              "--device", "cuda"])
    assert res.exit_code == 2 and "sees no CUDA GPU" in res.output and not (tmp_path / "e").exists()


def test_a_training_on_cuda_asks_its_executor_for_a_gpu():
    def job(device: str, threads: int) -> ex.Job:
        return ex.Job("train/x/seed-0", "train", "runs/x/seed-0",
                      {"train_config": {"device": device, "num_threads": threads}})

    resources = ex.JOB_KINDS["train"].resources
    assert (resources(job("cuda", 1)).gpus, resources(job("cuda", 1)).cpus) == (1.0, 1)
    assert resources(job("cuda:1", 2)).gpus == 1.0 and resources(job("cuda:1", 2)).cpus == 2
    assert resources(job("cpu", 0)).gpus == 0.0 and resources(job("cpu", 0)).cpus == 1
    assert ex.JOB_KINDS["evaluate"].resources(job("cuda", 1)).gpus == 0.0  # evaluations score on CPU
