"""Fixtures shared by several test modules."""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import pytest


STUDY_TOY = dict(scenarios=8, seed=0, samples=24)
"""The toy graph folder of the study tests: 8 scenarios (every split has one) of 24 samples, so
each phase lasts a few samples and the toy study's trainings and evaluations take seconds."""


@pytest.fixture(scope="session")
def toy_graphs(tmp_path_factory) -> Path:
    """One toy graph folder for every study test (``test_study_run``, ``test_study_variants``):
    the studies only read it, their outputs go to their own folders."""
    from mrtgn.dataset.synthetic import write_toy_dataset

    root = tmp_path_factory.mktemp("toy")
    write_toy_dataset(root / "raw", root / "graphs", **STUDY_TOY)
    return root / "graphs"


@pytest.fixture(scope="session")
def ray_cluster():
    """One local Ray (2 CPUs, no dashboard) for every test that needs one: its start-up costs
    seconds. Executors opened on it use it and leave it running (``RayExecutor`` only shuts down
    a Ray it started); what they unpack into the node cache is content-addressed, so tests
    sharing it see the same files a fresh Ray would. Skips where Ray is not installed."""
    ray = pytest.importorskip("ray")
    from mrtgn.executor import CACHE_DIR

    cache = Path(tempfile.gettempdir()) / CACHE_DIR
    before = set(cache.iterdir()) if cache.is_dir() else set()
    # address="local": a new Ray for the session, whatever cluster this machine may run or have left behind
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()
    for stale in (set(cache.iterdir()) if cache.is_dir() else set()) - before:  # folders unpacked here
        shutil.rmtree(stale, ignore_errors=True)
